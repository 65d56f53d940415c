# Spasticity (|swing rate| <= 50 deg/s) on the powered gait: 2 deg uphill, eq. 14, against the
# unconstrained uphill gait.
description: "spasticity on 2 deg uphill: swing rate <= 50 deg/s, eq. 14, vs unconstrained"
slope_deg: -2.0
passive: {enabled: false}
optimizer:
  objective: effort_per_length
  seed: paper_small
  constraints: {swing_rate_limit_deg_s: 50.0}
  compare_unconstrained: true
validation: {multipliers: true}
mujoco:
  modes: [tracking]
  steps: 50
