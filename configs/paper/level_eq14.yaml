# Level ground with eq. 14 alone (the paper's level-ground claim). Measured: the optimum is the
# degenerate minimum-lead shuffle, whose forward integration strikes early, so the optimizer
# rejects it (status Invalid_Step). That failure is the result: it is declared in `expect`, so the
# run is ok only if it happens (and validation, with no gait to validate, is skipped).
description: "level ground, eq. 14 alone from the small seed (degenerates; failure recorded as data)"
slope_deg: 0.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
validation: {multipliers: false}
expect:
  optimizer: Invalid_Step          # eq. 14 alone degenerates on level ground (REPRODUCTION.md)
