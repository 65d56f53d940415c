# The period-doubling cascade of the passive compass gait, mu = beta = 0.5, L = 1 m
# (Goswami, Thuilot and Espiau 1996; issue 13): the post-impact stance angle theta_S+
# of 300 steps after 100 transient steps at each of 200 slopes from 4.0 deg to past
# the end of the walkable range, one dot per step, with the 1 -> 2, 2 -> 4 and
# 4 -> 8 doubling slopes located from the n-step gaits and marked. Each of the 4
# chains walks its slopes upward from the last state of its previous slope.
#   python -m experiments run configs/cascade.yaml        (about 1-2 minutes on 2 cores)
description: "bifurcation diagram: theta_S+ over 200 slopes 4.0-5.3 deg (falls past ~5.21), doublings 1->2, 2->4, 4->8 marked"
slope_deg: 4.0
passive:
  enabled: false
optimizer:
  enabled: false
validation:
  enabled: false
cascade:
  enabled: true
  slope_start_deg: 4.0
  slope_stop_deg: 5.3
  slopes: 200
  transient_steps: 100
  steps: 300
  chains: 4
  backend: local
  doubling_levels: 3
