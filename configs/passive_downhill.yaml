# The paper's control task: passive walking down a 3 deg slope.
# The passive limit cycle (Newton, exact multipliers) and the 100-step simulation from
# (+15, -15) deg, (-60, 0) deg/s (paper Figs. 1-2); the effort-optimal gait (eq. 13),
# which must come out torque-free and equal to the passive gait; and MuJoCo replays
# of the passive fixed point and of the optimized gait with tracking.
description: "3 deg downhill: passive limit cycle + 100 steps, eq. 13 optimum = passive gait, MuJoCo passive and tracking"
slope_deg: 3.0
walker: {mass_ratio: 0.5, mass_distribution: 0.5, leg_length: 1.0, hip_mass: 10.0, gravity: 9.81}
passive:
  simulate_steps: 100
  initial_state: [15.0, -15.0, -60.0, 0.0]   # deg, deg, deg/s, deg/s
  require_stable: true
optimizer:
  transcription: hermite_simpson
  intervals: 40
  objective: effort          # eq. 13
  seed: paper_large          # the paper's +-30 deg, +-90 deg/s seed, far from the gait
validation:
  multipliers: true
mujoco:
  modes: [passive, tracking]
  steps: 50
