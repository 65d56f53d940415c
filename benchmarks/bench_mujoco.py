"""Speed of the MuJoCo replay (issue 3: at timestep 1e-4 the passive walk should run
at least 15x faster than real time).

    python -m benchmarks.bench_mujoco [--repeat N] [--steps N]

Prints one table: for each configuration, the median over N runs (default 5) of the
MuJoCo steps per second and the real-time factor (simulated time / wall time of the
whole ``replay`` call, model building included) of the walk from the analytic fixed
point (mu = beta = 0.5, L = 1 m, 3 deg), with its accuracy figures (mean step period
against the analytic one, worst strike angle error, worst post-impact rate error).
The rows "C loop" time a bare ``mj_step(m, d, nstep)`` call on the same model, walker
in stance, measured in the same run, interleaved with the replays: the bound any
Python driver can reach on this machine at that moment. The machine has two cores
shared with other jobs, so absolute numbers move by tens of percent between runs.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import mujoco
import numpy as np

from walker import WalkerParams, find_limit_cycle
from walker.replay import ReplayOptions, _disable_unused, _Walker, build_model, passive_reference, replay

PARAMS = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)
SLOPE = float(np.deg2rad(3.0))
TARGET_RTF = 15.0


def run_replay(opts: ReplayOptions, mode: str, reference, x0: np.ndarray, cycle) -> tuple[float, float, str]:
    """(steps/s, real-time factor, accuracy and status text) of one replay."""
    t0 = time.perf_counter()
    res = replay(PARAMS, SLOPE, mode, x0=x0, reference=reference, options=opts)
    wall = time.perf_counter() - t0
    n = res.steps_completed
    if n:
        period = 100.0 * (np.mean(res.step_periods) / cycle.step_period - 1.0)
        strike = float(np.max(np.rad2deg(np.abs(res.post_impact_states[1:, 0] - cycle.state[0]))))
        acc = f"period {period:+.4f}%, strike {strike:.3f} deg, rates {100 * np.max(res.rate_errors):.2f}%"
        if mode != "passive":
            acc += f", feedback fraction {res.metrics()[f'mujoco/{mode}/feedback_torque_fraction']:.3f}"
    else:
        acc = "-"
    return res.t[-1] / opts.timestep / wall, res.t[-1] / wall, f"{res.status}, {n} steps; {acc}"


def run_bare(opts: ReplayOptions, x0: np.ndarray, n: int = 5000) -> float:
    """steps/s of one mj_step(m, d, n) call in C from the walker's initial state
    (stance foot on the floor, swing foot's contact off; 0.5 s, before the strike
    the bare loop could not handle), the model as replay runs it in passive mode."""
    m = build_model(PARAMS, SLOPE, opts)
    _disable_unused(m, "passive", opts.contact)
    w = _Walker(m, opts)
    w.place(0, x0)
    t0 = time.perf_counter()
    mujoco.mj_step(m, w.d, n)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10, help="foot strikes per replay")
    args = ap.parse_args()

    lc = find_limit_cycle(PARAMS, SLOPE)
    ref = passive_reference(PARAMS, SLOPE, lc)
    replay(PARAMS, SLOPE, "passive", x0=lc.state, options=ReplayOptions(n_steps=1))  # warm up CasADi functions

    # the defaults: Euler (passive) / implicitfast (torques), log (and batch) every 10 ms
    base = ReplayOptions(n_steps=args.steps)
    per_interval = replace(base, log_interval=base.control_interval)
    rows: list[tuple[str, ReplayOptions, str]] = [
        ("passive, Euler (default)", base, "passive"),
        ("passive, Euler, batch 20 ms", replace(base, log_interval=2e-2), "passive"),
        ("passive, implicitfast", replace(base, integrator="implicitfast"), "passive"),
        ("passive, RK4", replace(base, integrator="RK4"), "passive"),
        ("passive, Euler, per-interval checks", replace(per_interval, integrator="Euler"), "passive"),
        ("passive, RK4, per-interval checks", replace(per_interval, integrator="RK4"), "passive"),
        ("passive, Euler, pinned", replace(base, contact="pinned"), "passive"),
        ("tracking, implicitfast (default)", base, "tracking"),
        ("tracking, Euler", replace(base, integrator="Euler"), "tracking"),
        ("tracking, RK4", replace(base, integrator="RK4"), "tracking"),
    ]
    bare = {name: replace(base, integrator=name) for name in ("Euler", "implicitfast", "RK4")}
    rates: dict[str, list[float]] = {name: [] for name, _, _ in rows}
    rtfs: dict[str, list[float]] = {name: [] for name, _, _ in rows}
    notes: dict[str, str] = {}
    bare_rates: dict[str, list[float]] = {name: [] for name in bare}
    for _ in range(args.repeat):  # interleaved, so that load changes hit every row alike
        for name, opts, mode in rows:
            rate, rtf, notes[name] = run_replay(opts, mode, ref if mode != "passive" else None, lc.state, lc)
            rates[name].append(rate)
            rtfs[name].append(rtf)
        for name, opts in bare.items():
            bare_rates[name].append(run_bare(opts, lc.state))

    print(
        f"MuJoCo {mujoco.__version__}; timestep 1e-4 s; medians of {args.repeat} runs; "
        f"{args.steps} strikes per replay; target {TARGET_RTF:.0f}x real time"
    )
    print(f"{'configuration':38s} {'steps/s':>9s} {'x real time':>12s}  accuracy (last run) / status")
    for name, _, _ in rows:
        rate, rtf = statistics.median(rates[name]), statistics.median(rtfs[name])
        print(f"{name:38s} {rate:9.0f} {rtf:12.2f}  {notes[name]}")
    for name, values in bare_rates.items():
        rate = statistics.median(values)
        print(f"{'C loop mj_step(nstep), ' + name:38s} {rate:9.0f} {rate * 1e-4:12.2f}  bound for a Python driver")


if __name__ == "__main__":
    main()
