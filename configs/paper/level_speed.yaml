# Level ground with eq. 14 and a target speed of 0.3 m/s (an addition to the paper's problem,
# without which eq. 14 shuffles): a bounded period, validation, MuJoCo tracking.
description: "level ground, eq. 14 at 0.3 m/s: bounded period, validation, MuJoCo tracking"
slope_deg: 0.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
  speed_m_s: 0.3
validation: {multipliers: true}
mujoco:
  modes: [open_loop, tracking]
  steps: 50
