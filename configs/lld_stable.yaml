# Issue 14: the 3% leg-length-discrepancy stride of configs/leg_length_discrepancy.yaml
# (right leg 0.97 m, level ground, eq. 14 at 0.7 m/s, a stride of two steps) with
# open-loop stability as a constraint: every multiplier of the stride map under the
# feedforward torques alone |lambda| <= 0.8 (optimizer.stability).
# Measured (December 2026): the stride without the bound has rho 129.9 and falls open
# loop at the third step. With rho <= 0.8 alone the solve succeeds, but its stride map
# is far from normal (Frobenius norm 116 in the scaled state, a double multiplier at
# 0.8): MuJoCo's ~1e-4 per-step departures grow 100x in one stride and it falls after
# 5 steps. With the transient gain bounded too (max_gain 10, the order of the 2 deg
# uphill gait's 11.5) the NLP's rho 0.7999 and validate's agree to 2e-5, the effort
# ratio is 1.31, and MuJoCo walks all the steps open loop. Tracking walks them too.
description: "3% shorter right leg, level ground, eq. 14 stride at 0.7 m/s, open-loop stable (rho <= 0.8, gain <= 10): MuJoCo open loop"
slope_deg: 0.0
walker:
  right:
    leg_length: 0.97               # left leg: walker.leg_length = 1.0 m
passive: {enabled: false}
optimizer:
  objective: effort_per_length     # eq. 14, per stride length
  seed: paper_small
  speed_m_s: 0.7                   # stride length / stride period
  stability:
    max_multiplier: 0.8            # the stride without the bound has 130 (the NLP's map)
    max_gain: 10.0                 # transient gain of the stride map (without it: 116, and MuJoCo falls)
validation:
  multipliers: true
  require_stable: true             # validate's stride multipliers (central differences) must be < 1
mujoco:
  modes: [open_loop, tracking]
  steps: 60
