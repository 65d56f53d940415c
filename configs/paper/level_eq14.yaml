# Level ground with eq. 14 alone (the paper's level-ground claim). Measured: the optimum is the
# degenerate minimum-lead shuffle, whose forward integration strikes early; the failure is data,
# so neither the optimizer nor the validation is required here.
description: "level ground, eq. 14 alone from the small seed (degenerates; failure recorded as data)"
slope_deg: 0.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
  required: false
validation: {multipliers: false, required: false}
