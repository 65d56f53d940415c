# Issue 14: the price of open-loop stability. For each slope, the gait without a
# stability bound, then a bound rho on every |multiplier| of the step map under the
# feedforward torques alone, walked down from that gait's rho0 to 0.05 (continuation
# in rho, each solve warm-started from the last feasible one), and bisected where it
# first fails: the smallest feasible rho and the effort it costs (experiments.price).
# Measured (December 2026, 51 s on 2 loaded cores, each NLP built once and reused):
# uphill 2 deg, eq. 14: rho0 1.651, effort 45.83; the effort rises as the bound falls
# (ratio 1.006 at 1.16, 1.020 at 0.82, 1.032 at 0.58, 1.054 at 0.426), and the
# smallest feasible bound on the path is 0.426; downhill 3 deg, eq. 13: rho0 0.580 at
# zero effort (the passive gait); 0.454 costs 0.044, and every tighter bound tried
# (0.44 ... 0.28) ends "Unstable_Solution": IPOPT converges and the Jury rows hold,
# but the recomputed max |multiplier| lies 2-3e-5 above the bound. So these smallest
# feasible values are walker/spacetime.py's final check, not infeasibility: a
# standalone continuation (1.15, 0.82, 0.59, 0.42, 0.30, 0.27) solved uphill down to
# 0.27 (ratio 1.30), and minimize: true stopped at IPOPT's 1000 iterations (456 s)
# near rho 0.10 with 26 times the effort.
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
