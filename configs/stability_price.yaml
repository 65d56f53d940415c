# Issue 14: the price of open-loop stability. For each slope, the gait without a
# stability bound, then a bound rho on every |multiplier| of the step map under the
# feedforward torques alone, walked down from that gait's rho0 to 0.05 (continuation
# in rho, each solve warm-started from the last feasible one), and bisected where it
# first fails: the smallest feasible rho and the effort it costs (experiments.price).
# Measured (December 2026, 118 s on 2 cores, each NLP built once and reused):
# uphill 2 deg, eq. 14: rho0 1.651, effort 45.83; the effort ratio rises as the bound
# falls: 1.006 at 1.16, 1.020 at 0.82, 1.032 at 0.58, 1.064 at 0.41, 1.247 at 0.29,
# and the smallest feasible bound found is 0.231 (ratio 1.45; minimize: true finds
# 0.224 at 1.48). Downhill 3 deg, eq. 13: rho0 0.580 at zero effort (the passive gait);
# the effort rises from 0.044 at 0.45 to 1.57 at 0.10, and the smallest feasible bound
# is 0.095 (effort 1.59, torques 1.2-1.6 N m RMS). Below it the solves end at IPOPT's
# iteration limit or at degenerate points of the Jury rows (Stability_Not_Met).
description: "price of open-loop stability: effort against the bound on max |multiplier|, 2 deg uphill (eq. 14) and 3 deg downhill (eq. 13)"
slope_deg: -2.0
passive: {enabled: false}
optimizer:
  enabled: false                 # the price stage runs its own solves (price.cases)
  transcription: hermite_simpson
  intervals: 40
price:
  enabled: true
  cases:
    - {label: uphill_2deg, slope_deg: -2.0, objective: effort_per_length, seed: paper_small}   # eq. 14
    - {label: downhill_3deg, slope_deg: 3.0, objective: effort, seed: passive}                # eq. 13
  points: 10                     # bounds geometric from rho0 to rho_floor
  rho_floor: 0.05
  bisections: 3
  max_iter: 200
