# Eq. 13 (sum of squared torques) at 3 deg from the paper's large seed (+-30 deg, -+90 deg/s,
# linear in between), far outside the basin of attraction: it must find the passive gait.
description: "eq. 13 at 3 deg from the +-30 deg / +-90 deg/s seed: the passive gait, torque-free"
slope_deg: 3.0
passive: {simulate_steps: 0}
optimizer:
  objective: effort
  seed: paper_large
validation: {multipliers: true}
