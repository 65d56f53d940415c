# Level ground: no passive gait exists (the passive stage is skipped with a note).
# The eq. 14 objective (effort per step length) from the paper's small seed
# (+-1 deg, -+3 deg/s). Measured here: eq. 14 alone on level ground converges to a
# degenerate 1 cm shuffle (the optimizer's minimum step lead) whose forward
# integration strikes early, so validation rejects it; a target speed of 0.3 m/s
# (about 40% of the passive 3 deg walker's) gives a real gait.
description: "level ground: eq. 14 at 0.3 m/s from the paper's small seed, MuJoCo tracking replay"
slope_deg: 0.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length   # eq. 14
  seed: paper_small
  speed_m_s: 0.3                 # without it eq. 14 shuffles (see above)
validation:
  multipliers: true
mujoco:
  modes: [open_loop, tracking]
  steps: 50
