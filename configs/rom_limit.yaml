# Range-of-motion limitation: the swing leg cannot go beyond +-20 deg from the slope
# normal (the passive gait swings to about 24 deg). The optimizer shortens the swing
# and pays for it with hip torque.
description: "3 deg downhill with the swing leg limited to +-20 deg (range of motion)"
slope_deg: 3.0
passive:
  simulate_steps: 0
optimizer:
  objective: effort
  constraints:
    swing_angle_limits_deg: [-20.0, 20.0]
  compare_unconstrained: true
validation:
  multipliers: true
mujoco:
  modes: [tracking]
  steps: 50
