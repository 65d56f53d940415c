# Issue 14, deliverable 5: the open-loop basin of attraction of the passive 3 deg gait
# (max |multiplier| 0.58), 20 x 20 perturbations of the post-impact stance angle (+-5 deg)
# and stance rate (+-50 deg/s), each walked 20 steps in the analytic model and in MuJoCo
# (walker.basin); basin.png and basin/passive/... in the metrics. Measured here: 6.0 %
# (analytic) and 6.75 % (MuJoCo) of the grid, agreement 99.25 %, about 45 s of basin.
description: "basin of attraction of the passive 3 deg gait, 20 x 20 grid, analytic and MuJoCo"
slope_deg: 3.0
passive: {simulate_steps: 0}
optimizer: {enabled: false}
basin: {enabled: true, points: 20, stance_angle_deg: 5, stance_rate_deg_s: 50, steps: 20}
