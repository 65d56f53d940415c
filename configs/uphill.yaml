# The paper's Fig. 3: walking up a 2 deg slope, where no passive gait exists. The
# eq. 14 objective (effort per step length) finds the gait and its ankle and hip
# torques together; the gait is checked by forward integration (state error,
# multipliers) and replayed in MuJoCo open loop and with tracking feedback.
# Measured: with its feedforward torques alone the optimized cycle is unstable (max
# |multiplier| 1.65, validate/max_multiplier), so the open-loop replay falls before 50
# steps (after 17 here; the step is chaotic, a 1e-15 change in the torques moves
# it): a true finding, declared in `expect`. Tracking walks all 50.
description: "2 deg uphill, eq. 14 (paper Fig. 3): optimize, validate, MuJoCo open-loop and tracking replay"
slope_deg: -2.0
passive: {enabled: false}
optimizer:
  transcription: hermite_simpson
  intervals: 40
  objective: effort_per_length   # eq. 14
  seed: paper_small              # +-1 deg, -+3 deg/s, linear in between
validation:
  multipliers: true
mujoco:
  modes: [open_loop, tracking]
  steps: 50
# video.mp4 of the tracking replay: off, as its 1280 frames add 35-60 s to this 50-step run
# (medians of 3, load 2-8 on 2 cores; benchmarks/bench_video.py); --set outputs.video=true
outputs:
  video: false
expect:
  mujoco:
    open_loop: fell                # unstable feedforward-only cycle (|multiplier| 1.65)
