"""Figures and numbers of the asymmetric-walker study (issue 6), printed as tables.

    python docs/asymmetric/make_figures.py [--out docs/asymmetric]

1. lld_existence.png: the passive two-step gait of the reference walker (mu = beta
   = 0.5, L = 1 m mean) followed from equal legs towards a shorter right leg, at
   several slopes (walker.stride.follow_leg_homotopy): max |multiplier| against the
   leg-length discrepancy, and the discrepancy at which the gait stops existing.
2. hemiplegic.png: per-side step periods, step lengths and RMS torques of the 3 deg
   gait with no limit, a 50 deg/s swing-rate limit on the right leg only, and on
   both legs (walker.spacetime.optimize_gait with steps=2, eq. 13).
3. lld_level.png: the level-ground gait of a walker with a 3% shorter right leg at
   0.7 m/s (eq. 14): angles and torques of the two steps.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from walker.params import AsymmetricWalkerParams, LegParams, WalkerParams
from walker.spacetime import GaitOptions, SideLimits, optimize_gait
from walker.stride import follow_leg_homotopy

DEG = math.pi / 180
SHORT3 = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.97))


def lld_existence(out: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    print("\n| slope [deg] | passive stride gait lost at discrepancy [%] | max |multiplier| there |")
    print("|---|---|---|")
    for deg in (0.5, 1.0, 2.0, 3.0, 4.0):
        path = follow_leg_homotopy(SHORT3, deg * DEG, tol=1e-6, max_step=0.01)
        d = 100 * path.discrepancies
        ax.semilogy(d, path.max_multipliers, ".-", ms=3, label=f"{deg:g} deg")
        lo, hi = path.lost_discrepancy
        ax.axvline(100 * hi, color=ax.lines[-1].get_color(), lw=0.6, ls=":")
        print(f"| {deg:g} | {100 * lo:.4f}-{100 * hi:.4f} | {path.max_multipliers[-1]:.3f} |")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("leg-length discrepancy (L_left - L_right) / L [%]")
    ax.set_ylabel("max |multiplier| of the stride map")
    ax.set_title("Passive two-step gait, shorter right leg: stable below 1, lost at the dotted line")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "lld_existence.png", dpi=120)
    plt.close(fig)


def hemiplegic(out: Path) -> None:
    params = WalkerParams()
    limit = SideLimits(swing_rate_limit=50 * DEG)
    cases = {
        "no limit": GaitOptions(),
        "right leg 50 deg/s": GaitOptions(right=limit),
        "both legs 50 deg/s": GaitOptions(left=limit, right=limit),
    }
    rows = {}
    for name, opts in cases.items():
        sol = optimize_gait(params, 3 * DEG, opts, steps=2)
        assert sol.success, (name, sol.reason)
        rows[name] = sol.asymmetry() | {"objective": sol.objective}
    keys = [
        ("step_period_{}_s", "step period [s]"),
        ("step_length_{}_m", "step length [m]"),
        ("torque_rms_ankle_{}_Nm", "ankle RMS (stance) [N m]"),
        ("torque_rms_hip_{}_Nm", "hip RMS (swing) [N m]"),
    ]
    print("\n| case | " + " | ".join(f"{label} L / R" for _, label in keys) + " | eq. 13 |")
    print("|---|" + "---|" * (len(keys) + 1))
    for name, r in rows.items():
        cells = [f"{r[k.format('left')]:.4f} / {r[k.format('right')]:.4f}" for k, _ in keys]
        print(f"| {name} | " + " | ".join(cells) + f" | {r['objective']:.4g} |")
    fig, axes = plt.subplots(1, len(keys), figsize=(13, 3.6))
    x = np.arange(len(rows))
    for ax, (k, label) in zip(axes, keys):
        ax.bar(x - 0.18, [r[k.format("left")] for r in rows.values()], 0.36, label="left (unaffected)")
        ax.bar(x + 0.18, [r[k.format("right")] for r in rows.values()], 0.36, label="right (limited)")
        ax.set_xticks(x, [n.replace(" 50", "\n50") for n in rows], fontsize=8)
        ax.set_title(label, fontsize=10)
    axes[0].legend(fontsize=8)
    fig.suptitle("Hemiplegic spasticity, 3 deg downhill: a swing-rate limit on the right leg only")
    fig.tight_layout()
    fig.savefig(out / "hemiplegic.png", dpi=120)
    plt.close(fig)


def lld_level(out: Path) -> None:
    sol = optimize_gait(SHORT3, 0.0, GaitOptions(objective="effort_per_length", seed="paper_small", speed=0.7), steps=2)
    assert sol.success, sol.reason
    a = sol.asymmetry()
    print("\n3% shorter right leg, level ground, 0.7 m/s, eq. 14:")
    for k, v in a.items():
        print(f"  {k}: {v:.4f}")
    print(f"  strike rates [rad/s]: {np.round(sol.strike_rates, 4)}")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    t0 = 0.0
    for k, stance in enumerate(sol.stance):
        t = t0 + sol.t[k]
        swing = AsymmetricWalkerParams.other(stance)
        axes[0].plot(t, np.rad2deg(sol.x[k, :, 0]), label=f"stance ({stance})")
        axes[0].plot(t, np.rad2deg(sol.x[k, :, 1]), "--", label=f"swing ({swing})")
        axes[1].plot(t, sol.u[k, :, 0], label=f"ankle ({stance} stance)")
        axes[1].plot(t, sol.u[k, :, 1], "--", label=f"hip ({swing} swing)")
        t0 += sol.step_periods[k]
    for ax in axes:
        ax.axvline(sol.step_periods[0], color="k", lw=0.6)
        ax.set_xlabel("time in the stride [s]")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("leg angle [deg]")
    axes[1].set_ylabel("torque [N m]")
    fig.suptitle("3% shorter right leg on level ground at 0.7 m/s: right step (left stance), then left step")
    fig.tight_layout()
    fig.savefig(out / "lld_level.png", dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(Path(__file__).parent))
    out = Path(parser.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    for fn in (lld_existence, hemiplegic, lld_level):
        t = time.perf_counter()
        fn(out)
        print(f"({fn.__name__}: {time.perf_counter() - t:.1f} s)")


if __name__ == "__main__":
    main()
