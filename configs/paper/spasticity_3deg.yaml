# Paper Fig. 4: hamstring spasticity, |swing rate| <= 50 deg/s, at 3 deg downhill with eq. 13,
# against the unconstrained (passive) gait; validation and MuJoCo tracking.
description: "paper Fig. 4: 3 deg downhill, swing rate <= 50 deg/s, eq. 13, vs unconstrained"
slope_deg: 3.0
passive: {simulate_steps: 0}
optimizer:
  objective: effort
  constraints: {swing_rate_limit_deg_s: 50.0}
  compare_unconstrained: true
validation: {multipliers: true}
mujoco:
  modes: [open_loop, tracking]
  steps: 50
