# Paper Fig. 3 on the fitted walker (see fitted_passive.yaml): 2 deg uphill, eq. 14 from the
# small seed, validation with feedforward multipliers, MuJoCo open loop and tracking. Measured:
# the feedforward-only cycle is unstable (max |multiplier| 1.77), so the open-loop replay falls
# before 50 steps (after 16): a finding, declared in `expect`. Tracking walks all 50.
description: "fitted walker, 2 deg uphill, eq. 14 (paper Fig. 3): torques, period bound, multipliers"
slope_deg: -2.0
walker: {mass_ratio: 0.3514, mass_distribution: 0.4510, leg_length: 0.8013, hip_mass: 10.0, gravity: 9.81}
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
validation: {multipliers: true}
mujoco:
  modes: [open_loop, tracking]
  steps: 50
expect:
  mujoco:
    open_loop: fell                # unstable feedforward-only cycle (|multiplier| 1.77)
