# Hamstring spasticity (paper Fig. 4): the swing leg may not rotate faster than
# 50 deg/s. The optimizer finds the trajectory and torques that satisfy it; the
# unconstrained (passive) gait is solved too and overlaid in the figures.
description: "3 deg downhill with swing rate <= 50 deg/s (spasticity), against the unconstrained gait"
slope_deg: 3.0
passive:
  simulate_steps: 0
optimizer:
  objective: effort
  constraints:
    swing_rate_limit_deg_s: 50.0
  compare_unconstrained: true
validation:
  multipliers: true
mujoco:
  modes: [tracking]
  steps: 50
