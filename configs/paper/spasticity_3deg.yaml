# Paper Fig. 4: hamstring spasticity, |swing rate| <= 50 deg/s, at 3 deg downhill with eq. 13,
# against the unconstrained (passive) gait; validation and MuJoCo tracking. Measured: with the
# limit the feedforward-only cycle is unstable (max |multiplier| 1.71), so the open-loop replay
# falls before 50 steps (after 17): a finding, declared in `expect`. Tracking walks all 50.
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
expect:
  mujoco:
    open_loop: fell                # unstable feedforward-only cycle (|multiplier| 1.71)
