# Paper Figs. 1-2 and the eigenvalue remark, on the common walker (mu = beta = 0.5, L = 1 m):
# the passive limit cycle at 3 deg (Newton, exact multipliers), the paper's 100-step protocol
# from (+15, -15) deg, (-60, 0) deg/s, eq. 13 from the paper's small seed (+-1 deg, -+3 deg/s),
# which must come out torque-free; forward-integration validation; MuJoCo replays of the
# passive fixed point, the optimized torques open loop, and with tracking.
description: "paper Figs. 1-2: 3 deg passive cycle, 100 steps, eq. 13 from the +-1 deg seed, MuJoCo x3"
slope_deg: 3.0
walker: {mass_ratio: 0.5, mass_distribution: 0.5, leg_length: 1.0, hip_mass: 10.0, gravity: 9.81}
passive:
  simulate_steps: 100
  initial_state: [15.0, -15.0, -60.0, 0.0]
  require_stable: true
optimizer:
  objective: effort        # eq. 13
  seed: paper_small        # +-1 deg, -+3 deg/s
validation: {multipliers: true}
mujoco:
  modes: [passive, open_loop, tracking]
  steps: 50
