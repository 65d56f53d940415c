# Hemiplegic spasticity: the symmetric walker of spasticity.yaml, but only the right
# leg's swing is limited to |theta_dot_N| <= 50 deg/s (paper Fig. 4 had both legs).
# A per-side limit makes the run two-step (steps: auto), so the optimizer
# may give the two steps different periods, lengths and torques: the compensation.
# The same stride without the limit (the passive gait, torque-free) is solved too and
# overlaid; the asymmetry metrics compare both. MuJoCo tracking must walk it.
description: "3 deg downhill, right swing rate <= 50 deg/s only: the compensating stride against the passive one, MuJoCo tracking"
slope_deg: 3.0
passive:
  simulate_steps: 0
optimizer:
  objective: effort                # eq. 13
  constraints:
    right:
      swing_rate_limit_deg_s: 50.0 # acts while the right leg swings (the right step)
  compare_unconstrained: true
validation:
  multipliers: true
mujoco:
  modes: [tracking]
  steps: 50
