"""Tracking with the scaled default PD gains over walkers of different size
(issue 15, deliverable 5).

    python -m benchmarks.bench_tracking_gains [--fixed] [--steps N] [--ankle A,Z] [--hip A,Z]

For hip masses M_H in {5, 30, 80} kg x leg lengths L in {0.5, 1.0, 1.5} m (other
parameters at their defaults), the 0.8 m / 60 kg walker and the reference walker
(10 kg, 1 m), it optimizes the gait of configs/uphill.yaml (2 deg uphill, eq. 14,
seed paper_small; through the config layer, ``--set walker.hip_mass=...
--set walker.leg_length=...``) and replays it in MuJoCo for the config's steps (50),
open loop and with tracking at the default gains (walker.gains.tracking_gains).
``--fixed`` adds a tracking replay with the fixed gains used before,
kp = (400, 100) N m/rad, kd = (60, 10) N m s/rad. ``--ankle A,Z`` / ``--hip A,Z``
track with other targets of the rule instead of the defaults (closed-loop natural
frequency A sqrt(g/L) and damping ratio Z of that loop; walker.gains), to see how
the figures depend on them.

Prints one table row per walker: the open loop's outcome and RMS error, the
tracking's RMS error (both angles against the reference, deg), feedback torque
fraction (mujoco/tracking/feedback_torque_fraction: RMS feedback over RMS
feedforward torque) and gains, and the verdict against the issue's requirement:
tracking completes every step with an RMS error below the open loop's (true
when the open loop falls) and below 0.1 deg, and a feedback fraction below 0.25.
Exits 1 if any walker misses it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace

import numpy as np

from experiments import config, pipeline
from walker.gains import tracking_gains
from walker.replay import replay

HIP_MASSES = (5.0, 30.0, 80.0)  # [kg]
LEG_LENGTHS = (0.5, 1.0, 1.5)  # [m]
EXTRA = ((60.0, 0.8), (10.0, 1.0))  # (M_H [kg], L [m]): the walker and the reference walker
FIXED_KP, FIXED_KD = (400.0, 100.0), (60.0, 10.0)  # the gains before issue 15 [N m/rad], [N m s/rad]
MAX_RMS_DEG = 0.1  # the bar on the tracking error [deg]
MAX_FEEDBACK = 0.25  # the bar on the feedback torque fraction [-]


def run(hip_mass: float, leg_length: float, steps: int | None, fixed: bool,
        targets: dict[str, tuple[float, float]]) -> dict:
    """Optimize the uphill gait of this walker and replay it; the row's figures."""
    overrides = [f"walker.hip_mass={hip_mass}", f"walker.leg_length={leg_length}"]
    if steps is not None:
        overrides.append(f"mujoco.steps={steps}")
    cfg = config.load("configs/uphill.yaml", overrides)
    params = pipeline.params_of(cfg)
    sol = pipeline.optimize(cfg, params, cfg.slope_rad, pipeline.optimizer_options(cfg))
    if not sol.success:
        return {"M_H": hip_mass, "L": leg_length, "error": f"optimizer: {sol.reason}"}
    opts = pipeline.replay_options(cfg)
    if targets:
        gains = tracking_gains(params, **targets)
        opts = replace(opts, kp=gains.kp, kd=gains.kd)
    x0 = np.asarray(sol.x[0, 0])
    row: dict = {"M_H": hip_mass, "L": leg_length, "T": sol.step_period, "steps": opts.n_steps}
    runs = [("open_loop", "open_loop", opts), ("tracking", "tracking", opts)]
    if fixed:
        runs.append(("fixed", "tracking", replace(opts, kp=FIXED_KP, kd=FIXED_KD)))
    for name, mode, o in runs:
        t0 = time.perf_counter()
        res = replay(params, cfg.slope_rad, mode, x0=x0, reference=sol, options=o, first_stance=sol.stance[0])
        m = res.metrics()
        row[name] = {
            "status": res.status,
            "steps": res.steps_completed,
            "rms": m[f"mujoco/{mode}/rms_error_deg"],
            "fb": m[f"mujoco/{mode}/feedback_torque_fraction"],
            "kp": tuple(res.kp[0]),
            "kd": tuple(res.kd[0]),
            "wall": time.perf_counter() - t0,
        }
    return row


def _pair(text: str) -> tuple[float, float]:
    a, z = (float(v) for v in text.split(","))
    return a, z


def verdict(row: dict, name: str = "tracking") -> tuple[bool, str]:
    """(meets the issue's requirement, why not)."""
    ol, tr = row["open_loop"], row[name]
    if tr["status"] != "completed" or tr["steps"] < row["steps"]:
        return False, f"{tr['status']} after {tr['steps']} steps"
    why = []
    if ol["status"] == "completed" and not tr["rms"] < ol["rms"]:
        why.append("rms >= open loop's")
    if not tr["rms"] < MAX_RMS_DEG:
        why.append(f"rms >= {MAX_RMS_DEG} deg")
    if not tr["fb"] < MAX_FEEDBACK:
        why.append(f"feedback >= {MAX_FEEDBACK}")
    return not why, ", ".join(why)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fixed", action="store_true", help="also track with the fixed gains used before")
    ap.add_argument("--steps", type=int, default=None, help="foot strikes per replay (default: the config's)")
    ap.add_argument("--ankle", type=_pair, default=None, help="ankle loop's A,Z (frequency / sqrt(g/L), damping)")
    ap.add_argument("--hip", type=_pair, default=None, help="hip loop's A,Z")
    args = ap.parse_args()
    targets = {name: v for name, v in (("ankle", args.ankle), ("hip", args.hip)) if v is not None}

    walkers = [(m, L) for m in HIP_MASSES for L in LEG_LENGTHS] + list(EXTRA)
    rows = [run(m, L, args.steps, args.fixed, targets) for m, L in walkers]
    print("configs/uphill.yaml (2 deg uphill, eq. 14, seed paper_small), mu = beta = 0.5; RMS errors in deg; "
          "fb = mujoco/<mode>/feedback_torque_fraction; tracking gains: "
          + (", ".join(f"{k} {a:g} sqrt(g/L), damping {z:g}" for k, (a, z) in targets.items()) or "the defaults"))
    head = (f"{'M_H kg':>6s} {'L m':>4s} {'T s':>6s} | {'open loop':>17s} {'rms':>7s} | {'tracking':>17s} {'rms':>7s} "
            f"{'fb':>6s} {'kp N m/rad':>14s} {'kd N m s/rad':>13s} verdict")
    if args.fixed:
        head += f" | {'fixed gains':>17s} {'rms':>7s} {'fb':>6s} verdict"
    print(head)
    failed = 0
    for row in rows:
        if "error" in row:
            print(f"{row['M_H']:6g} {row['L']:4g} {row['error']}")
            failed += 1
            continue
        ol, tr = row["open_loop"], row["tracking"]
        ok, why = verdict(row)
        failed += not ok
        line = (f"{row['M_H']:6g} {row['L']:4g} {row['T']:6.4f} | {ol['status']:>9s} {ol['steps']:3d} st. "
                f"{ol['rms']:7.4f} | {tr['status']:>9s} {tr['steps']:3d} st. {tr['rms']:7.4f} {tr['fb']:6.3f} "
                f"{tr['kp'][0]:7.1f} {tr['kp'][1]:6.1f} {tr['kd'][0]:6.1f} {tr['kd'][1]:6.2f} "
                f"{'PASS' if ok else 'FAIL: ' + why}")
        if args.fixed:
            fx = row["fixed"]
            fok, fwhy = verdict(row, "fixed")
            fb = fx["fb"] if math.isfinite(fx["fb"]) else math.nan
            line += (f" | {fx['status']:>9s} {fx['steps']:3d} st. {fx['rms']:7.4f} {fb:6.3f} "
                     f"{'pass' if fok else 'fail: ' + fwhy}")
        print(line, flush=True)
    print(f"{len(rows) - failed} of {len(rows)} walkers meet the requirement (the tracking gains above)")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
