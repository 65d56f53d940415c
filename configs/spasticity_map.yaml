# Issue 15, deliverable 4: the spasticity feasibility map. Hamstring spasticity (paper
# Fig. 4: the swing leg may not rotate faster than a limit) over the terrain: a 9 x 13
# grid of slope (-2 to 6 deg, > 0 downhill) against the swing-rate limit (150 down to
# 30 deg/s), one optimized step per cell. Where the compensation gets expensive (effort)
# and where it gets unstable (open-loop max |multiplier| of the step map under the
# feedforward torques alone, GaitSolution.max_multiplier), with success and the step
# period: figures/feasibility_map.png (experiments.feasibility), map/* metrics.
#
# Objective by slope (sweep.by_slope), as in the paper: eq. 13 (effort) downhill from
# the passive gait, eq. 14 (effort per step length) uphill from the paper's small seed,
# where no passive gait exists, and on level ground at level.yaml's target speed of 0.3 m/s
# (sweep.by_slope.level.speed_m_s): eq. 14 alone there is the degenerate 1 cm shuffle
# (REPRODUCTION.md 9c), a valid step by the graze rule (walker.simulate.GRAZE_DEPTH) but
# no gait. The effort map has two colour bars (eq. 13 and eq. 14 are different
# quantities).
#
# Each cell is solved on its own with the optimizer's auto strategy (the least effort it
# finds: continuation in the limit, the other seeds, the overshoot; issue 15), on a
# local pool of 2 workers (sweep.backend): 84 s here. `--set
# sweep.chain=optimizer.constraints.swing_rate_limit_deg_s` walks each slope as one chain
# from the loosest limit to the tightest instead, each cell warm-started from the last
# (24 s): the gait a walker reaches as the limit tightens, not always the least effort
# (at 4 deg and 120 deg/s 0.057 on the long-step branch, against 0.0059 on the short one).
# A point is a success only if the optimizer found a valid step and its forward
# integration (validation, without the 0.2 s multipliers) agrees; failed points are
# drawn hatched in every panel and counted (map/status/<reason>).
# A failed point is data here (sweep.allow_failed_points): the run fails only for a
# point that raised or was not computed. Measured (December 2026, 2 cores): see
# README, "Sweeps at scale".
description: "spasticity feasibility map: slope -2..6 deg x swing-rate limit 30..150 deg/s; success, effort, step period, open-loop max |multiplier|"
slope_deg: 3.0
passive: {enabled: false}
optimizer:
  enabled: false                 # the sweep runs it per point (sweep.stages)
  transcription: hermite_simpson
  intervals: 40
  objective: effort              # eq. 13 downhill (sweep.by_slope below)
  seed: passive
  compare_unconstrained: false   # the 150 deg/s row is (close to) the gait without the limit
validation:
  multipliers: false             # the map's max |multiplier| is the optimizer's own (opt/max_multiplier)
sweep:
  grid: true
  chain: null                    # every cell on its own (auto strategy); see above
  stages: [optimizer, validation]
  backend: local
  allow_failed_points: true      # infeasible or failed cells are the map's result
  axes:
    - key: slope_deg
      range: {start: -2.0, stop: 6.0, num: 9}
    - key: optimizer.constraints.swing_rate_limit_deg_s
      range: {start: 150.0, stop: 30.0, num: 13}   # descending: the continuation tightens the limit
  by_slope:
    downhill: {objective: effort, seed: passive}                                  # eq. 13
    level: {objective: effort_per_length, seed: paper_small, speed_m_s: 0.3}      # eq. 14 at level.yaml's speed
    uphill: {objective: effort_per_length, seed: paper_small}                     # eq. 14
