# The paper: "at shallow uphill slopes, i.e. 0.5 deg, the simulation converges upon a bounded
# stride period". Eq. 14 at 0.5 deg uphill from the paper's small seed.
description: "0.5 deg uphill, eq. 14 from the small seed: is the period bounded?"
slope_deg: -0.5
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
validation: {multipliers: true}
