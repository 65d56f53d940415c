# The 3%-shorter-right-leg walker of leg_length_discrepancy.yaml on a 3 deg downhill.
# Passive: the stride cycle (two steps) is followed from the mean walker (both legs
# 0.985 m, which has the paper's long-period gait) along a homotopy in the legs towards
# this walker; it stops existing in a fold at a discrepancy of about 1.38%, so a 3%
# discrepancy has no passive gait (a finding, declared in `expect`;
# the cycle is already unstable from 0.08-0.15%). The paper's 100-step simulation from
# (15, theta_N on the post-impact section, -60, 0) deg, deg/s falls (also declared). The optimizer then
# finds the cheapest periodic stride (eq. 13, from the paper's small seed since there is
# no passive stride to start from), which MuJoCo walks with tracking feedback.
description: "3% shorter right leg, 3 deg downhill: where the passive stride cycle stops existing, eq. 13 stride, MuJoCo tracking"
slope_deg: 3.0
walker:
  right:
    leg_length: 0.97
passive:
  simulate_steps: 100
optimizer:
  objective: effort                # eq. 13
validation:
  multipliers: true
mujoco:
  modes: [tracking]
  steps: 50
expect:
  passive: no_cycle                # no passive stride at 3%: the result
  simulation: fell                 # with no passive gait to converge to, the walker falls
