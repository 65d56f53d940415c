# Range-of-motion limitation: the swing leg cannot go beyond +-20 deg from the slope
# normal (the passive gait swings to about 24 deg). The cheapest gait within it (the
# optimizer's auto strategy, issue 15) is a torque-assisted short step (0.60 s, eq. 13 =
# 0.0113) whose swing stays inside the range, so the limit is not active; shortening the
# long step to fit (the continuation's branch) costs 0.0428 in hip torque.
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
