# Issue 14, deliverable 5: the open-loop basin of attraction of the 2 deg uphill eq. 14 gait
# from the paper's small seed, without a stability bound (feedforward-only max |multiplier|
# 1.65): 20 x 20 perturbations of the post-impact stance angle (+-5 deg) and stance rate
# (+-50 deg/s), each walked 20 steps open loop in the analytic model and in MuJoCo
# (walker.basin). Measured here: no grid point stays on the cycle in either engine (0 %,
# agreement 100 %); 31 MuJoCo points walk the 20 steps on other motions (shuffling steps).
description: "basin of attraction of the unconstrained 2 deg uphill eq. 14 gait (unstable), analytic and MuJoCo"
slope_deg: -2.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
validation: {multipliers: true}
basin: {enabled: true, points: 20, stance_angle_deg: 5, stance_rate_deg_s: 50, steps: 20}
