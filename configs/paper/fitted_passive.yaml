# The paper's walker as fitted by `python -m experiments reproduce` (REPRODUCTION.md, "The
# walker's parameters"): (mu, beta, slope) by least squares on the paper's example eigenvalues
# 0.290 +- 0.623i, 0.068 (residual 0.13: no exact fit), then L from its 648 ms mean passive
# period over 0.25-8 deg. Figs. 1-2 at the fitted slope: passive cycle, the 100-step protocol,
# eq. 13 from the small seed, MuJoCo passive and tracking. Measured: from the paper's initial
# state (15, -15) deg, (-60, 0) deg/s the fitted walker falls at the first step (REPRODUCTION.md,
# claim 1: the state is outside its basin), a finding declared in `expect`.
description: "fitted walker (mu 0.351, beta 0.451, L 0.801 m) at its fitted 1.678 deg: Figs. 1-2, eq. 13, MuJoCo"
slope_deg: 1.678
walker: {mass_ratio: 0.3514, mass_distribution: 0.4510, leg_length: 0.8013, hip_mass: 10.0, gravity: 9.81}
passive:
  simulate_steps: 100
  initial_state: [15.0, -15.0, -60.0, 0.0]
  require_stable: true
optimizer:
  objective: effort
  seed: paper_small
validation: {multipliers: true}
mujoco:
  modes: [passive, tracking]
  steps: 50
expect:
  simulation: fell                 # the Fig. 2 protocol falls at step 1 on the fitted walker
