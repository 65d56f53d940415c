# Level ground: no passive gait exists (the passive stage is skipped with a note).
# The eq. 14 objective (effort per step length) rewards a real step; the paper's
# small seed (+-1 deg, -+3 deg/s) starts the search.
description: "level ground: eq. 14 from the paper's small seed, MuJoCo tracking replay"
slope_deg: 0.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length   # eq. 14
  seed: paper_small
validation:
  multipliers: true
mujoco:
  modes: [open_loop, tracking]
  steps: 10
  require_walking: [tracking]
