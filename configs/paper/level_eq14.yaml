# Level ground with eq. 14 alone (the paper's level-ground claim). Measured: the optimum is the
# degenerate minimum-lead shuffle (step length at the optimizer's minimum lead of 1 cm, eq. 14
# ~3e-8). Its swing foot passes the stance foot at the slope and emerges a hair below it; until
# issue 15 forward integration called that an early strike (Invalid_Step), and by the graze
# rule (walker.simulate.GRAZE_DEPTH = 0.01 mm) it is a valid, degenerate, 1 cm shuffle.
description: "level ground, eq. 14 alone from the small seed (degenerates to a 1 cm shuffle)"
slope_deg: 0.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
validation: {multipliers: false}
