# A period-4 passive gait (issue 13): past the second period doubling of the
# mu = beta = 0.5, L = 1 m walker (period 1 -> 2 at 4.3909 deg), the gait repeats
# only every 4 steps. The passive stage climbs the cascade (find_gait, least period
# 4) and reports each of the 4 steps and the multipliers of the 4-step map; the
# paper's simulation from (+15, -15) deg, (-60, 0) deg/s shows that it attracts, and
# MuJoCo walks it passively from its first post-impact state. No optimizer yet (it
# handles one step or a stride).
description: "period-4 passive gait at 4.95 deg (mu=beta=0.5, L=1): 4 steps, 4-step multipliers, MuJoCo passive"
slope_deg: 4.95
steps: 4
walker: {mass_ratio: 0.5, mass_distribution: 0.5, leg_length: 1.0, hip_mass: 10.0, gravity: 9.81}
passive:
  simulate_steps: 300
  initial_state: [18.0, -18.0, -67.0, -3.0]   # deg, deg, deg/s, deg/s: the unstable period-1 gait, rounded
  require_stable: true
optimizer: {enabled: false}
mujoco:
  modes: [passive]
  steps: 40
  # The period-4 gait amplifies MuJoCo's per-step model error (it attracts slowly):
  # at 1e-4 s its worst step period is 0.46 % off, at 5e-5 s 0.23 %, against the
  # 0.5 % bar of the pattern check (experiments.pipeline.PATTERN_PERIOD_RTOL).
  timestep_s: 5.0e-5
