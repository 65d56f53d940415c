# Issue 14: the 2 deg uphill eq. 14 gait of configs/uphill.yaml (paper Fig. 3), with
# open-loop stability as a constraint of the space-time optimization: every
# multiplier of the step map under the feedforward torques alone |lambda| <= 0.8
# (optimizer.stability; the NLP's own map Jacobian from the transcription's flow
# sensitivities, the saltation projection and the impact Jacobian).
# Measured (December 2026): the solve succeeds (one warm-started solve from the
# unconstrained gait, rho0 1.651); the NLP's max |multiplier| 0.8000000, validate's
# (central differences of forward integration) 0.8000001, a gap of 1.4e-7; effort
# 46.79 against 45.83 without the bound, effort ratio 1.021 (the price of stability).
# MuJoCo open loop walks all 100 steps (the unconstrained gait of uphill.yaml falls
# after 17); tracking walks 100. Started 0.5 deg off the cycle (mujoco.perturbation_deg),
# MuJoCo's open-loop deviation decays by 0.772 per step (mujoco/open_loop/decay_rate),
# the analytic model's by 0.798 (validate/decay_rate), against rho = 0.7999.
description: "2 deg uphill, eq. 14, open-loop stable (rho <= 0.8): optimize, validate, MuJoCo open loop and tracking (100 steps)"
slope_deg: -2.0
passive: {enabled: false}
optimizer:
  transcription: hermite_simpson
  intervals: 40
  objective: effort_per_length   # eq. 14
  seed: paper_small              # +-1 deg, -+3 deg/s, linear in between
  stability:
    max_multiplier: 0.8          # rho: every |multiplier| <= 0.8 (the unconstrained gait has 1.65)
validation:
  multipliers: true
  require_stable: true           # validate's own multipliers (central differences) must be < 1
mujoco:
  modes: [open_loop, tracking]
  steps: 100
  perturbation_deg: 0.5          # start 0.5 deg off the cycle: mujoco/<mode>/decay_rate against rho
