# Paper Fig. 2 trends and the eq. 14 comparison over 0.25-8 deg (32 slopes), common walker:
# passive gait by slope continuation (period-doubling slope located) and the eq. 14 optimum
# at each slope, warm-started along the sweep, validated by forward integration.
description: "Fig. 2 trends: passive gait and eq. 14 optimum at 32 slopes 0.25-8 deg (mu=beta=0.5, L=1)"
slope_deg: 3.0
passive: {simulate_steps: 0}
optimizer:
  enabled: false
  objective: effort_per_length   # eq. 14
  intervals: 30
sweep:
  axes:
    - key: slope_deg
      range: {start: 0.25, stop: 8.0, num: 32}
  stages: [passive, optimizer]
