# Passive gait along the slope, 0.25 to 8 deg (paper Fig. 2 trends and its eigenvalue
# remark): step angle, step period ("stride period"), speed and multipliers by slope
# continuation, with the period-doubling slope located; and the eq. 14 optimum at each
# slope (warm-started along the sweep) for the paper's passive-vs-optimized comparison.
description: "passive gait and eq. 14 optimum at 32 slopes 0.25-8 deg; period-doubling slope"
slope_deg: 3.0
passive:
  simulate_steps: 100
optimizer:
  enabled: false            # the sweep runs it per point (sweep.stages)
  objective: effort_per_length
  intervals: 30
sweep:
  axes:
    - key: slope_deg
      range: {start: 0.25, stop: 8.0, num: 32}
  stages: [passive, optimizer]
