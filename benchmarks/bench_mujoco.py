"""Speed of the MuJoCo replay (issue 3: at timestep 1e-4 the passive walk should run
at least 15x faster than real time).

    python -m benchmarks.bench_mujoco [--repeat N] [--steps N]

Prints, for each configuration, the median over N runs (default 3) of the MuJoCo
steps per second and the real-time factor (simulated time / wall time) of the
passive walk from the analytic fixed point (mu = beta = 0.5, L = 1 m, 3 deg), and
the same for a bare ``mj_step(m, d, nstep)`` loop in C on the same model, which
bounds what any Python driver can reach. Building the model is not timed.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from walker import WalkerParams, find_limit_cycle
from walker.replay import ReplayOptions, build_model, passive_reference, replay

PARAMS = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)
SLOPE = float(np.deg2rad(3.0))
TARGET_RTF = 15.0


def time_replay(opts: ReplayOptions, mode: str, reference, x0: np.ndarray, repeat: int) -> tuple[float, float, str]:
    """(median steps/s, median real-time factor, status) of a replay."""
    rates, rtfs, status = [], [], ""
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = replay(PARAMS, SLOPE, mode, x0=x0, reference=reference, options=opts)
        wall = time.perf_counter() - t0
        status = f"{res.status}, {res.steps_completed} steps"
        rates.append(res.t[-1] / opts.timestep / wall)
        rtfs.append(res.t[-1] / wall)
    return statistics.median(rates), statistics.median(rtfs), status


def time_bare(opts: ReplayOptions, x0: np.ndarray, repeat: int, n: int = 20000) -> tuple[float, float]:
    """(median steps/s, real-time factor) of mj_step(m, d, n) in C, stance foot on the floor."""
    m = build_model(PARAMS, SLOPE, opts)
    d = mujoco.MjData(m)
    rates = []
    for _ in range(repeat):
        mujoco.mj_resetData(m, d)
        d.qpos[m.joint("hinge_0").qposadr[0]] = x0[0]
        d.qpos[m.joint("hinge_1").qposadr[0]] = x0[1]
        d.qpos[m.joint("hip_z").qposadr[0]] = PARAMS.leg_length * np.cos(x0[0])
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, n)
        rates.append(n / (time.perf_counter() - t0))
    rate = statistics.median(rates)
    return rate, rate * opts.timestep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=5, help="foot strikes per replay")
    args = ap.parse_args()

    lc = find_limit_cycle(PARAMS, SLOPE)
    ref = passive_reference(PARAMS, SLOPE, lc)
    replay(PARAMS, SLOPE, "passive", x0=lc.state, options=ReplayOptions(n_steps=1))  # warm up CasADi functions

    base = ReplayOptions(n_steps=args.steps)
    rows = [
        ("passive, contact, RK4, dt 1e-4", base, "passive"),
        ("passive, contact, Euler, dt 1e-4", ReplayOptions(n_steps=args.steps, integrator="Euler"), "passive"),
        ("passive, pinned, RK4, dt 1e-4", ReplayOptions(n_steps=args.steps, contact="pinned"), "passive"),
        ("passive, contact, RK4, dt 2e-4", ReplayOptions(n_steps=args.steps, timestep=2e-4), "passive"),
        ("tracking, contact, RK4, dt 1e-4", base, "tracking"),
    ]
    print(f"MuJoCo {mujoco.__version__}; medians of {args.repeat} runs of {args.steps} steps; target {TARGET_RTF:.0f}x")
    head = f"{'configuration':40s} {'steps/s':>10s} {'x real time':>12s} {'C-only steps/s':>15s} {'C-only x rt':>12s}"
    print(f"{head}  status")
    for name, opts, mode in rows:
        rate, rtf, status = time_replay(opts, mode, ref if mode != "passive" else None, lc.state, args.repeat)
        bare_rate, bare_rtf = time_bare(opts, lc.state, args.repeat)
        print(f"{name:40s} {rate:10.0f} {rtf:12.2f} {bare_rate:15.0f} {bare_rtf:12.2f}  {status}")


if __name__ == "__main__":
    main()
