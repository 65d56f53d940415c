# Paper Fig. 3: 2 deg uphill with eq. 14 from the paper's small seed. Both torques, the step
# period against its bound (2 pi sqrt(L/g) = 2.006 s), forward-integration validation with the
# multipliers of the feedforward-only gait, MuJoCo open loop and with tracking. Measured: the
# feedforward-only cycle is unstable (max |multiplier| 1.65), so the open-loop replay falls
# before 50 steps (after 17; which step is chaotic): a finding (REPRODUCTION.md), declared in `expect`.
description: "paper Fig. 3: 2 deg uphill, eq. 14, validation + feedforward multipliers, MuJoCo x2"
slope_deg: -2.0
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
    open_loop: fell                # unstable feedforward-only cycle (|multiplier| 1.65)
