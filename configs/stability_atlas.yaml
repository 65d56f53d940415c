# Stability atlas of the passive compass gait (issue 7): the long-period gait over a
# 20 x 20 grid of mass ratio mu = m_L / M_H and mass distribution beta = d_CM / L at
# 1, 3 and 5 deg. Per point: whether a period-one gait exists, max |multiplier|,
# step period (paper: stride period) and speed. Per walker (chain): the slope where
# the gait period-doubles (a multiplier through -1), scanned over 0.5-10 deg.
# Each walker is one chain walked up the slope with warm starts; the 400 chains run
# in parallel:  python -m experiments sweep configs/stability_atlas.yaml
description: "passive stability atlas: mu x beta (20 x 20) at 1, 3, 5 deg, and the period-doubling slope"
passive:
  simulate_steps: 0        # the fixed point and its multipliers only
optimizer:
  enabled: false
validation:
  enabled: false
sweep:
  grid: true
  chain: slope_deg
  stages: [passive]
  axes:
    - key: walker.mass_ratio
      range: {start: 0.1, stop: 2.0, num: 20}
    - key: walker.mass_distribution
      range: {start: 0.05, stop: 0.9, num: 20}
    - key: slope_deg
      values: [1.0, 3.0, 5.0]
  period_doubling_deg: [0.5, 10.0]
  period_doubling_step_deg: 0.5
