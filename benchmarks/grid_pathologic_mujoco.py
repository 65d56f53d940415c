"""MuJoCo tracking of the spasticity gaits of issue 15's grid.

    python -m benchmarks.grid_pathologic_mujoco [--slopes 2 4] [--steps 50]

For each objective (eq. 13, eq. 14), seed (passive, paper_small), downhill slope and
swing-rate limit (40, 50, 60, 80, 120 deg/s) it solves the gait with optimize_gait's
default "auto" strategy, replays it in MuJoCo with tracking for ``--steps`` strikes,
and prints the tracking RMS error [deg], the feedback torque fraction (RMS feedback
over RMS feedforward torque) and both RMS torques [N m], whether the limit binds, and
the open-loop max |multiplier|. The issue asks for at most 1 deg RMS and a feedback
fraction below 0.25 over 50 steps; a gait with no feedforward torque (the passive
gait, where the limit does not bind) has no fraction (nan). Exits 1 if a replay falls
or misses either bound where the fraction is defined.
"""

from __future__ import annotations

import argparse
import math
import sys

from walker.params import WalkerParams
from walker.replay import ReplayOptions, replay
from walker.spacetime import GaitOptions, optimize_gait

RATES_DEG_S = (40, 50, 60, 80, 120)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slopes", type=float, nargs="+", default=[2.0, 4.0], help="downhill slopes [deg]")
    ap.add_argument("--steps", type=int, default=50)
    args = ap.parse_args()
    walker = WalkerParams()
    bad = 0
    print(f"{'objective':17s} {'seed':11s} {'slope':>5s} {'limit':>5s} {'binds':>5s} {'T [s]':>6s} {'RMS deg':>8s} "
          f"{'fb frac':>8s} {'fb N m':>7s} {'ff N m':>7s} {'rho':>6s}")
    for objective in ("effort", "effort_per_length"):
        for seed in ("passive", "paper_small"):
            for slope in args.slopes:
                for rate in RATES_DEG_S:
                    opts = GaitOptions(objective=objective, seed=seed, swing_rate_limit=math.radians(rate))
                    sol = optimize_gait(walker, math.radians(slope), opts)
                    if not sol.success:
                        bad += 1
                        print(f"{objective:17s} {seed:11s} {slope:5g} {rate:5d} solve failed: {sol.reason}")
                        continue
                    res = replay(walker, sol.slope, "tracking", reference=sol,
                                 options=ReplayOptions(n_steps=args.steps))
                    m = res.metrics()
                    rms, frac = m["mujoco/tracking/rms_error_deg"], m["mujoco/tracking/feedback_torque_fraction"]
                    ok = res.ok and res.steps_completed >= args.steps and rms < 1.0 and not frac >= 0.25
                    bad += not ok
                    print(f"{objective:17s} {seed:11s} {slope:5g} {rate:5d} {sol.active.get('swing_rate')!s:>5s} "
                          f"{sol.step_periods[0]:6.3f} {rms:8.4f} {frac:8.4f} "
                          f"{m['mujoco/tracking/feedback_torque_rms_nm']:7.4f} "
                          f"{m['mujoco/tracking/feedforward_torque_rms_nm']:7.4f} {sol.max_multiplier:6.3g}"
                          f"{'' if ok else '  MISSED'}", flush=True)
    print(f"{bad} missed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
