# Period-2 gaits at steep slopes (paper: above 11 deg for its walker). The passive gait is
# continued to 14 deg; the slope where a multiplier passes through -1 is located by bisection.
# The 100-step simulation runs at 4.6 deg, just past this walker's period doubling (4.39 deg).
description: "period doubling: passive gait 0.5-14 deg (mu=beta=0.5, L=1); 100 steps at 4.6 deg"
slope_deg: 4.6
passive:
  simulate_steps: 100
  initial_state: [15.0, -15.0, -60.0, 0.0]
optimizer: {enabled: false}
sweep:
  axes:
    - key: slope_deg
      range: {start: 0.5, stop: 14.0, num: 28}
  stages: [passive]
