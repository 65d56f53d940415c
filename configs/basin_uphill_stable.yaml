# Issue 14, deliverable 5: the open-loop basin of attraction of the 2 deg uphill eq. 14
# gait with every multiplier bounded, rho <= 0.8 (configs/uphill_stable.yaml), beside
# the same map of the gait without the bound (configs/basin_uphill.yaml: 0 %) and of the
# passive 3 deg gait (configs/basin_passive.yaml): 20 x 20 perturbations of the
# post-impact stance angle (+-5 deg) and stance rate (+-50 deg/s), each walked 20 steps
# open loop in the analytic model and in MuJoCo (walker.basin).
description: "basin of attraction of the open-loop stable (rho <= 0.8) 2 deg uphill eq. 14 gait, analytic and MuJoCo"
slope_deg: -2.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
  stability: {max_multiplier: 0.8}
validation: {multipliers: true}
basin: {enabled: true, points: 20, stance_angle_deg: 5, stance_rate_deg_s: 50, steps: 20}
