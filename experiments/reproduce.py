"""``python -m experiments reproduce``: the numbers and figures of REPRODUCTION.md.

1. Runs every ``configs/paper/*.yaml`` through the pipeline, one run directory each
   under ``--out`` (default ``runs/reproduce/<timestamp>/<config>``).
2. Runs the analyses that are not pipeline stages:
   * the fit of the paper's unstated walker parameters (mu, beta, the slope of its
     Fig. 2, then L) to its example eigenvalues and its 648 ms mean period;
   * the closed-form relations (eqs. 18-20, as printed and corrected) against the
     numerical gaits of the slope sweep;
   * the period-2 gait of a 100-step simulation past the period-doubling slope;
   * exact (variational) against finite-difference multipliers;
   * the convergence order of each transcription of the optimizer.
3. Writes the figures (``*.png``) and every number quoted in REPRODUCTION.md
   (``numbers.json``: flat, slash-separated, units in the names) to ``<out>/docs``,
   or to ``--docs DIR``. The tracked ``docs/reproduction/`` is rewritten only with
   ``--update-docs``.

``--quick`` shortens the analyses (no configs, nothing written; used by the tests);
``--only NAME`` runs some configs only (an unknown name exits 2 before anything is
created).
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from experiments import baseline

REPO = Path(__file__).resolve().parent.parent
PAPER_CONFIGS = REPO / "configs" / "paper"
DOCS = REPO / "docs" / "reproduction"

# The paper's reported numbers (targets of the fit).
PAPER_EIGENVALUES = (complex(0.290, 0.623), complex(0.290, -0.623), 0.000, 0.068)
PAPER_MEAN_PERIOD_S = 0.648  # passive, mean over 0.25-8 deg
PAPER_PERIOD2_ONSET_DEG = 11.0  # "2-period gait patterns were observed at ground slopes in excess of 11 deg"
PAPER_THEORY_PERIOD_S = 0.784
SWEEP_SLOPES_DEG = np.linspace(0.25, 8.0, 32)
# Start of the local fit: the best point of a coarse (mu, beta, slope) grid (see fit_grid).
FIT_START = (0.35, 0.45, 1.7)

# Figures copied from the run directories: (config, figure in the run, name in docs/reproduction).
COPIED_FIGURES = (
    ("fig2_passive_3deg", "phase_portrait", "fig1_phase_portrait"),
    ("fig2_passive_3deg", "convergence", "fig2_convergence"),
    ("fig2_passive_3deg", "multipliers", "multipliers_3deg"),
    ("fig2_passive_3deg", "mujoco_vs_analytic", "mujoco_passive_3deg"),
    ("eq13_large_seed", "step", "eq13_large_seed_step"),
    ("uphill_2deg", "step", "fig3_uphill_2deg"),
    ("uphill_2deg", "mujoco_vs_analytic", "mujoco_uphill_2deg"),
    ("uphill_2deg", "multipliers", "multipliers_uphill_2deg"),
    ("level_speed", "step", "level_speed_step"),
    ("spasticity_3deg", "step", "fig4_spasticity_3deg"),
    ("spasticity_uphill", "step", "spasticity_uphill_step"),
    ("fitted_passive", "convergence", "fitted_fig2_convergence"),
    ("fitted_passive", "phase_portrait", "fitted_fig1_phase_portrait"),
)

Numbers = dict[str, Any]


def _deg(x: float) -> float:
    return math.degrees(float(x))


# ----------------------------------------------------------------------------- configs


def config_names() -> list[str]:
    return sorted(p.stem for p in PAPER_CONFIGS.glob("*.yaml"))


def run_configs(out: Path, names: list[str] | None = None, overrides: dict[str, list[str]] | None = None,
                log: Callable[[str], None] = print) -> dict[str, tuple[dict, Path]]:
    """Run the paper configs (all, or ``names``); returns {name: (metrics, run dir)}."""
    from experiments import pipeline
    from experiments.config import load

    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for name in names or config_names():
        path = PAPER_CONFIGS / f"{name}.yaml"
        sets = (overrides or {}).get(name, [])
        cfg = load(path, sets)
        argv = ["python", "-m", "experiments", "run", str(path.relative_to(REPO))]
        for s in sets:
            argv += ["--set", s]
        t0 = time.perf_counter()
        metrics = pipeline.run(cfg, out / name, argv=argv)
        log(f"  {name}: {metrics.get('run/status')} in {time.perf_counter() - t0:.1f} s -> {metrics['run/dir']}")
        results[name] = (metrics, Path(metrics["run/dir"]))
    return results


# ----------------------------------------------------------------------------- fit


def _eigen_residual(multipliers: np.ndarray) -> np.ndarray:
    """(re - 0.290, |im| - 0.623, lambda_real - 0.068) of the complex pair and the
    largest real multiplier; the 4th (structural zero) multiplier is not fitted."""
    ev = np.asarray(multipliers)
    cx = ev[np.abs(ev.imag) > 1e-9]
    real = sorted((float(e.real) for e in ev if abs(e.imag) <= 1e-9), key=lambda v: -abs(v))
    target = PAPER_EIGENVALUES
    if len(cx) != 2:  # a real pair: distance of the two largest reals from the complex target
        return np.array([real[0] - target[0].real, -target[0].imag, real[1] - target[3]])
    return np.array([cx[0].real - target[0].real, abs(cx[0].imag) - target[0].imag, real[0] - target[3]])


def eigenvalue_residual(mu: float, beta: float, slope_deg: float, guess=None):
    """Residual of the passive cycle's multipliers against the paper's example
    (independent of L and g: the stride map's eigenvalues are dimensionless)."""
    from walker import WalkerParams, find_limit_cycle

    p = WalkerParams(mass_ratio=float(mu), mass_distribution=float(beta))
    lc = None
    if guess is not None:
        try:
            lc = find_limit_cycle(p, math.radians(slope_deg), guess=guess)
            lc = lc if lc.gait == "long" else None
        except Exception:  # a failed continuation is retried cold
            lc = None
    lc = lc or find_limit_cycle(p, math.radians(slope_deg))
    return _eigen_residual(lc.multipliers), lc


def fit_eigenvalues(start=FIT_START) -> Numbers:
    """Least squares over (mu, beta, slope) of the eigenvalue residual."""
    from scipy.optimize import least_squares

    state: dict[str, Any] = {"lc": None}

    def fun(z):
        try:
            r, lc = eigenvalue_residual(*z, guess=state["lc"])
        except Exception:  # no gait at this point: a large residual
            return np.ones(3)
        state["lc"] = lc
        return r

    res = least_squares(fun, start, bounds=([0.01, 0.1, 0.1], [10.0, 1.0, 12.0]), diff_step=1e-4,
                        x_scale=[0.5, 0.1, 1.0])
    r, lc = eigenvalue_residual(*res.x)
    return {"mu": float(res.x[0]), "beta": float(res.x[1]), "slope_deg": float(res.x[2]),
            "residual": float(np.linalg.norm(r)), "residual_vec": [float(v) for v in r],
            "multipliers": lc.multipliers, "cycle": lc}


def fit_grid(mus=None, betas=None, slopes_deg=None) -> tuple[np.ndarray, list[str]]:
    """Coarse grid: rows (mu, beta, slope_deg, |residual|) over every gait found by
    continuation along the slope, and the errors met (as text)."""
    from walker import WalkerParams, find_limit_cycle

    mus = np.geomspace(0.02, 5.0, 8) if mus is None else mus
    betas = np.linspace(0.2, 0.9, 8) if betas is None else betas
    slopes_deg = np.arange(0.5, 4.01, 0.5) if slopes_deg is None else slopes_deg
    rows, errors = [], []
    for mu in mus:
        for beta in betas:
            p = WalkerParams(mass_ratio=float(mu), mass_distribution=float(beta))
            prev = None
            for s in slopes_deg:
                try:
                    lc = find_limit_cycle(p, math.radians(s), guess=prev) if prev is not None else None
                    lc = lc if lc is not None and lc.gait == "long" else find_limit_cycle(p, math.radians(s))
                except Exception as err:  # no gait, or a solver error: recorded, the grid goes on
                    if type(err).__name__ != "NoLimitCycleError":
                        errors.append(f"mu={mu:.4g} beta={beta:.4g} slope={s:g} deg: {type(err).__name__}: {err}")
                    if prev is not None:
                        break  # the gait is lost along the slope: the rest would be cold searches
                    continue
                prev = lc
                rows.append((mu, beta, s, float(np.linalg.norm(_eigen_residual(lc.multipliers)))))
    return np.array(rows), errors


def walker_summary(mu: float, beta: float, L: float = 1.0, g: float = 9.81, pd_max_deg: float = 14.0,
                   pd_points: int = 28) -> Numbers:
    """Mean passive period over 0.25-8 deg (32 slopes), period change, and the
    period-doubling slope (searched up to ``pd_max_deg``)."""
    from walker import WalkerParams, continue_slope

    p = WalkerParams(mass_ratio=mu, mass_distribution=beta, leg_length=L, gravity=g)
    sw = continue_slope(p, np.deg2rad(SWEEP_SLOPES_DEG), locate_period_doubling=False)
    T = sw.step_period
    pd = continue_slope(p, np.deg2rad(np.linspace(0.5, pd_max_deg, pd_points))).period_doubling_slope
    return {"mean_period_s": float(np.nanmean(T)), "period_first_s": float(T[0]), "period_last_s": float(T[-1]),
            "period_change_pct": float(100 * (T[-1] - T[0]) / T[0]), "found": int(np.sum(sw.found)),
            "period_doubling_deg": _deg(pd) if math.isfinite(pd) else math.nan, "sweep": sw}


def fit_parameters(grid: bool = True) -> Numbers:
    """The paper's walker: (mu, beta, slope) from its eigenvalues, then L from its
    648 ms mean period (T scales with sqrt(L / g)), then its period-doubling slope
    against the paper's > 11 deg."""
    out: Numbers = {}
    if grid:
        g, errors = fit_grid()
        best = g[np.argmin(g[:, 3])]
        out["grid"] = g
        out["grid_errors"] = errors
        out["grid_best"] = tuple(float(v) for v in best)
    fit = fit_eigenvalues()
    out.update(fit)
    summ = walker_summary(fit["mu"], fit["beta"])
    L = (PAPER_MEAN_PERIOD_S / summ["mean_period_s"]) ** 2
    out["leg_length_m"] = float(L)
    out["summary_L1"] = summ
    return out


# ----------------------------------------------------------------------------- theory


def theory_numbers(sw, params) -> Numbers:
    """Eqs. 18-20 against a passive slope sweep (walker.limit_cycle.SlopeSweep)."""
    from walker import theory

    n: Numbers = {}
    ok = sw.found
    slopes = sw.slopes[ok]
    th = sw.step_angle[ok]
    rate = -sw.rate_stance[ok]
    corr = np.array([theory.step_angle_from_slope_corrected(params, s) for s in slopes])
    printed = np.array([theory.slope_from_step_angle_printed(params, t) for t in th])
    e18 = np.array([theory.rate_from_energy_balance(params, t, s) for t, s in zip(th, slopes)])
    e19p = np.array([theory.rate_from_step_angle_printed(params, t, s) for t, s in zip(th, slopes)])
    n["theory/eq20_corrected_step_angle_error_deg_max"] = float(np.max(np.abs(np.rad2deg(corr - th))))
    n["theory/eq20_corrected_step_angle_error_pct_max"] = float(100 * np.max(np.abs(corr - th) / th))
    n["theory/eq20_printed_slope_at_3deg_deg"] = _deg(np.interp(math.radians(3.0), slopes, printed))
    n["theory/eq20_printed_negative_everywhere"] = bool(np.all(printed < 0))
    n["theory/eq19_printed_nan_everywhere"] = bool(np.all(np.isnan(e19p)))
    n["theory/eq18_rate_error_pct_max"] = float(100 * np.max(np.abs(e18 - rate) / rate))
    n["theory/eq18_rate_error_pct_mean"] = float(100 * np.mean(np.abs(e18 - rate) / rate))
    n["theory/step_period_s"] = theory.step_period(params)
    n["theory/numeric_mean_period_s"] = float(np.mean(sw.step_period[ok]))
    n["_curves"] = {"slopes": slopes, "theta": th, "corrected": corr, "rate": rate, "eq18": e18,
                    "period": sw.step_period[ok]}
    return n


# ----------------------------------------------------------------------------- period 2


def period2_numbers(params, slope_deg: float, steps: int = 100) -> Numbers:
    from walker import simulate
    from walker.limit_cycle import classify_gait

    x0 = np.deg2rad([15.0, -15.0, -60.0, 0.0])
    sim = simulate(params, math.radians(slope_deg), x0, steps)
    x = sim.post_impact_states
    kind = classify_gait(x) if sim.ok else sim.status
    return {"kind": kind, "steps": sim.steps_completed, "theta_last_deg": [float(v) for v in np.rad2deg(x[-4:, 0])],
            "period_last_s": [float(v) for v in sim.step_periods[-4:]]}


# ----------------------------------------------------------------------------- multipliers


def fd_vs_exact(params, slope_deg: float = 3.0) -> Numbers:
    from walker import find_limit_cycle
    from walker.limit_cycle import finite_difference_jacobian

    lc = find_limit_cycle(params, math.radians(slope_deg))
    t0 = time.perf_counter()
    J = finite_difference_jacobian(params, lc.slope, lc.state)
    t_fd = time.perf_counter() - t0
    ev = np.linalg.eigvals(J)
    ev = ev[np.argsort(-np.abs(ev))]
    exact = lc.multipliers
    diff = max(min(abs(e - f) for f in ev) for e in exact)
    return {"exact": exact, "fd": ev, "max_eig_diff": float(diff),
            "max_jacobian_diff": float(np.max(np.abs(J - lc.jacobian))), "fd_time_s": t_fd}


# ----------------------------------------------------------------------------- orders


def convergence_orders(params, slope_deg: float = 3.0, intervals=(10, 20, 40),
                       transcriptions=("paper", "trapezoidal", "hermite_simpson")) -> Numbers:
    """eq. 13 at a downhill slope: error of the optimized gait against the exact
    passive cycle (max over the post-impact state [rad, rad/s]) at each N."""
    from walker import find_limit_cycle
    from walker.spacetime import GaitOptions, optimize_gait

    lc = find_limit_cycle(params, math.radians(slope_deg))
    out: Numbers = {}
    for tr in transcriptions:
        errs, terr = [], []
        for N in intervals:
            sol = optimize_gait(params, lc.slope, GaitOptions(transcription=tr, intervals=N, objective="effort",
                                                              seed="passive"))
            errs.append(float(np.max(np.abs(sol.x[0, 0] - lc.state))) if sol.success else math.nan)
            terr.append(abs(sol.step_period - lc.step_period) if sol.success else math.nan)
        e = np.array(errs)
        orders = np.log2(e[:-1] / e[1:])
        out[tr] = {"N": list(intervals), "state_error": errs, "period_error_s": terr,
                   "orders": [float(v) for v in orders]}
    return out


# ----------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_trends(common, fitted, sweep_metrics, fitted_L, path: Path) -> Path:
    """Fig. 2 trends over 0.25-8 deg: passive (common and fitted walker) and eq. 14."""
    plt = _plt()
    s = np.rad2deg(common.slopes)
    panels = [
        ("step angle $\\theta_S^+$ [deg]", lambda w: np.rad2deg(w.step_angle), "opt/theta_s_deg"),
        ("step length [m]\n(paper: stride length)", lambda w: w.step_length, "opt/step_length_m"),
        ("stance rate $-\\dot\\theta_S^+$ [deg/s]", lambda w: -np.rad2deg(w.rate_stance), "opt/rate_s_deg_s"),
        ("swing rate $\\dot\\theta_N^+$ [deg/s]", lambda w: np.rad2deg(w.rate_swing), "opt/rate_n_deg_s"),
        ("speed [m/s]", lambda w: w.speed, "opt/speed_m_s"),
        ("step period [s]\n(paper: stride period)", lambda w: w.step_period, "opt/step_period_s"),
        ("max |multiplier|", lambda w: w.max_multiplier, None),
    ]
    fig, axes = plt.subplots(4, 2, figsize=(9.5, 10.5), sharex=True)
    for ax, (label, fn, key) in zip(axes.ravel(), panels):
        ax.plot(s, fn(common), "o-", ms=3, color="#1f77b4", label=r"passive, $\mu=\beta=0.5$, L=1 m")
        ax.plot(s, fn(fitted), "s-", ms=3, color="#2ca02c", label=f"passive, fitted walker (L={fitted_L:.2f} m)")
        if key is not None:
            v = np.array([m.get(key, np.nan) for m in sweep_metrics], float)
            if key == "opt/rate_s_deg_s":
                v = -v
            ax.plot(s, v, "x", ms=5, color="#d62728", label=r"eq. 14 optimum, $\mu=\beta=0.5$")
        if label.startswith("step period"):
            ax.axhline(PAPER_MEAN_PERIOD_S, color="k", ls=":", lw=1)
            ax.text(0.3, PAPER_MEAN_PERIOD_S, " paper: mean 648 ms", va="bottom", fontsize=7)
        if label.startswith("max"):
            ax.axhline(1.0, color="k", ls=":", lw=1)
        if label.startswith("swing"):
            ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    ax = axes[3, 1]
    ax.plot(s, 100 * (common.step_period / common.step_period[0] - 1), "o-", ms=3, color="#1f77b4")
    ax.plot(s, 100 * (fitted.step_period / fitted.step_period[0] - 1), "s-", ms=3, color="#2ca02c")
    ax.axhspan(-3, 3, color="k", alpha=0.08)
    ax.text(0.3, 2.0, "paper: within 3%", fontsize=7)
    ax.set_ylabel("step period change\nfrom 0.25 deg [%]", fontsize=9)
    ax.grid(alpha=0.3)
    for a in axes[-1]:
        a.set_xlabel("slope [deg] (downhill)")
    fig.suptitle("Passive gait and eq. 14 optimum against slope (paper Fig. 2 trends)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def figure_theory(th_common, th_fitted, fitted_label, path: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(12.5, 3.8))
    for th, color, label in ((th_common, "#1f77b4", r"$\mu=\beta=0.5$, L=1"), (th_fitted, "#2ca02c", fitted_label)):
        c = th["_curves"]
        s = np.rad2deg(c["slopes"])
        axes[0].plot(s, np.rad2deg(c["theta"]), "o", ms=3, color=color, label=f"numeric, {label}")
        axes[0].plot(s, np.rad2deg(c["corrected"]), "-", color=color, label="eq. 20 corrected (+beta)")
        axes[1].plot(s, np.rad2deg(c["rate"]), "o", ms=3, color=color, label=f"numeric, {label}")
        axes[1].plot(s, np.rad2deg(c["eq18"]), "-", color=color, label="eq. 18 at the numeric angle")
        axes[2].plot(s, c["period"], "o", ms=3, color=color, label=f"numeric, {label}")
        axes[2].axhline(th["theory/step_period_s"], color=color, ls="--", label=r"$\pi\sqrt{\beta L/g}$")
    axes[2].axhline(PAPER_THEORY_PERIOD_S, color="k", ls=":", label="paper: theory 784 ms")
    axes[2].axhspan(0.647, 0.669, color="k", alpha=0.1, label="paper: simulated 647-669 ms")
    axes[0].set_ylabel("step angle [deg]")
    axes[1].set_ylabel(r"stance rate $|\dot\theta_S^+|$ [deg/s]")
    axes[2].set_ylabel("step period [s]")
    for a in axes:
        a.set_xlabel("slope [deg]")
        a.grid(alpha=0.3)
        a.legend(fontsize=6)
    fig.suptitle("Closed-form relations (eqs. 18-20) against the numerical passive gaits; eq. 20 as printed is "
                 "negative and eq. 19 imaginary for every gait", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def figure_fit(fit: Numbers, common_multipliers, path: Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.6))
    g = fit.get("grid")
    ax = axes[0]
    if g is not None and len(g):
        mus, betas = np.unique(g[:, 0]), np.unique(g[:, 1])
        Z = np.full((len(betas), len(mus)), np.nan)
        for mu, beta, _s, r in g:
            i, j = np.searchsorted(betas, beta), np.searchsorted(mus, mu)
            Z[i, j] = r if not np.isfinite(Z[i, j]) else min(Z[i, j], r)
        pc = ax.pcolormesh(mus, betas, Z, shading="nearest", cmap="viridis_r", vmin=0, vmax=0.6)
        fig.colorbar(pc, ax=ax, label="min over slope of |eigenvalue residual|")
        ax.set_xscale("log")
    ax.plot(fit["mu"], fit["beta"], "r*", ms=14, label=f"least squares: residual {fit['residual']:.3f}")
    ax.plot(0.5, 0.5, "wo", mec="k", ms=8, label=r"$\mu=\beta=0.5$")
    ax.set_xlabel(r"mass ratio $\mu = m_L/M_H$")
    ax.set_ylabel(r"mass distribution $\beta = d_{CM}/L$")
    ax.set_title("Fit of (mu, beta, slope) to the paper's eigenvalues", fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    ax = axes[1]
    t = np.linspace(0, 2 * np.pi, 300)
    ax.plot(np.cos(t), np.sin(t), "k", lw=0.8)
    pe = np.array(PAPER_EIGENVALUES, complex)
    ax.scatter(pe.real, pe.imag, s=90, facecolors="none", edgecolors="k", lw=1.5, label="paper (Fig. 2 walker)")
    fm = np.asarray(fit["multipliers"])
    ax.scatter(fm.real, fm.imag, marker="*", s=90, color="r",
               label=f"fitted: mu={fit['mu']:.2f}, beta={fit['beta']:.2f}, {fit['slope_deg']:.2f} deg")
    cm = np.asarray(common_multipliers)
    ax.scatter(cm.real, cm.imag, marker="o", s=40, color="#1f77b4", label=r"$\mu=\beta=0.5$, 3 deg")
    ax.set_aspect("equal")
    ax.set_xlim(-1.1, 1.1)
    ax.set_ylim(-1.1, 1.1)
    ax.axhline(0, color="k", lw=0.3)
    ax.axvline(0, color="k", lw=0.3)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("Stride-map multipliers", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def figure_orders(orders: Numbers, path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for (tr, d), color in zip(orders.items(), ("#9467bd", "#ff7f0e", "#2ca02c")):
        ax.loglog(d["N"], d["state_error"], "o-", color=color,
                  label=f"{tr}: orders {', '.join(f'{o:.2f}' for o in d['orders'])}")
    N = np.array([10, 40])
    ax.loglog(N, 1e-3 * (N / 10.0) ** -2, "k:", lw=1, label="slope 2")
    ax.loglog(N, 1e-5 * (N / 10.0) ** -4, "k--", lw=1, label="slope 4")
    ax.set_xlabel("intervals N")
    ax.set_ylabel("max |x0 - x*| [rad, rad/s]")
    ax.set_title("eq. 13 at 3 deg vs the exact passive cycle", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- main


def _flat_multipliers(prefix: str, z) -> Numbers:
    out = {}
    for i, e in enumerate(np.asarray(z)):
        out[f"{prefix}_{i}_re"] = float(e.real)
        out[f"{prefix}_{i}_im"] = float(e.imag)
    return out


def analyses(quick: bool = False, log: Callable[[str], None] = print) -> tuple[Numbers, dict]:
    """The non-pipeline analyses: (flat numbers, data for the figures)."""
    from walker import WalkerParams

    common = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0)
    n: Numbers = {}
    data: dict = {}
    t0 = time.perf_counter()
    fit = fit_parameters(grid=not quick)
    n.update({"fit/mu": fit["mu"], "fit/beta": fit["beta"], "fit/slope_deg": fit["slope_deg"],
              "fit/eigen_residual": fit["residual"], "fit/leg_length_m": fit["leg_length_m"],
              "fit/mean_period_L1_s": fit["summary_L1"]["mean_period_s"]})
    n.update(_flat_multipliers("fit/multiplier", fit["multipliers"]))
    if "grid_best" in fit:
        n["fit/grid_best_residual"] = fit["grid_best"][3]
        n["fit/grid_best_mu"], n["fit/grid_best_beta"], n["fit/grid_best_slope_deg"] = fit["grid_best"][:3]
        n["fit/grid_points"] = len(fit["grid"])
        n["fit/grid_errors"] = len(fit["grid_errors"])
        for e in fit["grid_errors"]:
            log(f"  grid: {e}")
    log(f"  fit: mu={fit['mu']:.4f} beta={fit['beta']:.4f} slope={fit['slope_deg']:.3f} deg "
        f"residual={fit['residual']:.4f} L={fit['leg_length_m']:.4f} m ({time.perf_counter() - t0:.1f} s)")
    fitted = WalkerParams(mass_ratio=fit["mu"], mass_distribution=fit["beta"], leg_length=fit["leg_length_m"])
    data["fit"] = fit

    for tag, p in (("common", common), ("fitted", fitted)):
        summ = walker_summary(p.mass_ratio, p.mass_distribution, p.leg_length, pd_max_deg=14.0 if quick else 16.0,
                              pd_points=14 if quick else 31)
        sw = summ.pop("sweep")
        for k, v in summ.items():
            n[f"{tag}/{k}"] = v
        th = theory_numbers(sw, p)
        data[f"theory_{tag}"] = th
        data[f"sweep_{tag}"] = sw
        for k, v in th.items():
            if not k.startswith("_"):
                n[f"{tag}/{k}"] = v
        mono = {"step_angle": sw.step_angle, "step_length": sw.step_length, "stance_rate": -sw.rate_stance,
                "speed": sw.speed}
        for k, v in mono.items():
            n[f"{tag}/trend/{k}_increasing"] = bool(np.all(np.diff(v) > 0))
        rn = np.rad2deg(sw.rate_swing)
        n[f"{tag}/trend/swing_rate_first_deg_s"] = float(rn[0])
        n[f"{tag}/trend/swing_rate_last_deg_s"] = float(rn[-1])
        up = np.nonzero((rn[:-1] < 0) & (rn[1:] >= 0))[0]
        sd = np.rad2deg(sw.slopes)
        n[f"{tag}/trend/swing_rate_zero_slope_deg"] = (
            float(sd[up[-1]] - rn[up[-1]] * (sd[up[-1] + 1] - sd[up[-1]]) / (rn[up[-1] + 1] - rn[up[-1]]))
            if len(up) else -1.0)
        n[f"{tag}/trend/max_multiplier_first"] = float(sw.max_multiplier[0])
        n[f"{tag}/trend/max_multiplier_min"] = float(np.min(sw.max_multiplier))
        n[f"{tag}/trend/max_multiplier_min_slope_deg"] = float(np.rad2deg(sw.slopes[np.argmin(sw.max_multiplier)]))
        n[f"{tag}/trend/max_multiplier_last"] = float(sw.max_multiplier[-1])
        n[f"{tag}/trend/all_stable"] = bool(np.all(sw.max_multiplier < 1))
        log(f"  {tag}: mean period {summ['mean_period_s']:.4f} s, change {summ['period_change_pct']:.2f}%, "
            f"period doubling {summ['period_doubling_deg']:.3f} deg")
    pd = n["common/period_doubling_deg"]
    p2 = period2_numbers(common, round(pd + 0.2, 2))
    n["common/period2_sim_slope_deg"] = round(pd + 0.2, 2)
    n["common/period2_sim_kind"] = p2["kind"]
    p1 = period2_numbers(common, round(pd - 0.2, 2))
    n["common/period1_sim_slope_deg"] = round(pd - 0.2, 2)
    n["common/period1_sim_kind"] = p1["kind"]
    data["period2"] = p2
    # fitted walker multipliers at the paper's Fig. 2 protocol
    from walker import find_limit_cycle

    lc_fit = find_limit_cycle(fitted, math.radians(fit["slope_deg"]))
    n["fitted/fig2_step_period_s"] = lc_fit.step_period
    n["fitted/fig2_theta_s_deg"] = _deg(lc_fit.step_angle)
    lc3 = find_limit_cycle(common, math.radians(3.0))
    data["common_multipliers"] = lc3.multipliers
    n.update(_flat_multipliers("common/multiplier_3deg", lc3.multipliers))
    n["common/max_multiplier_3deg"] = lc3.max_multiplier
    fd = fd_vs_exact(common)
    n["fd/max_eigenvalue_diff"] = fd["max_eig_diff"]
    n["fd/max_jacobian_diff"] = fd["max_jacobian_diff"]
    data["fd"] = fd
    t1 = time.perf_counter()
    orders = convergence_orders(common, intervals=(10, 20) if quick else (10, 20, 40))
    for tr, d in orders.items():
        for N, e in zip(d["N"], d["state_error"]):
            n[f"order/{tr}/N{N}_state_error"] = e
        for i, o in enumerate(d["orders"]):
            n[f"order/{tr}/order_{i}"] = o
    log(f"  convergence orders ({time.perf_counter() - t1:.1f} s): "
        + "; ".join(f"{tr} {d['orders']}" for tr, d in orders.items()))
    data["orders"] = orders
    return n, data


def _config_numbers(runs: dict[str, tuple[dict, Path]]) -> Numbers:
    """The pipeline metrics that REPRODUCTION.md quotes, prefixed by the config."""
    n: Numbers = {}
    for name, (m, _) in runs.items():
        for k, v in m.items():
            if k.startswith(("run/stage", "run/dir")) or baseline.is_timing(k):
                continue
            if k.startswith("sweep/") and k[6:8].isdigit():
                continue  # per-point sweep values: in the run directory
            if "/violation/" in k or "/multiplier_" in k or "/active/" in k:
                continue
            n[f"{name}/{k}"] = v
    sweep = runs.get("slope_trends")
    if sweep:
        m = sweep[0]
        pts = int(m.get("sweep/points", 0))
        d_ang = [m[f"sweep/{k:02d}/opt/theta_s_deg"] - m[f"sweep/{k:02d}/passive/theta_s_deg"] for k in range(pts)
                 if m.get(f"sweep/{k:02d}/opt/success")]
        d_T = [m[f"sweep/{k:02d}/opt/step_period_s"] - m[f"sweep/{k:02d}/passive/step_period_s"] for k in range(pts)
               if m.get(f"sweep/{k:02d}/opt/success")]
        d_L = [m[f"sweep/{k:02d}/opt/step_length_m"] / m[f"sweep/{k:02d}/passive/step_length_m"] - 1 for k in range(pts)
               if m.get(f"sweep/{k:02d}/opt/success")]
        tq = [max(m[f"sweep/{k:02d}/opt/torque_rms_ankle"], m[f"sweep/{k:02d}/opt/torque_rms_hip"])
              for k in range(pts) if m.get(f"sweep/{k:02d}/opt/success")]
        n["slope_trends/eq14_minus_passive/step_angle_deg_max_abs"] = float(np.max(np.abs(d_ang)))
        n["slope_trends/eq14_minus_passive/step_period_s_max_abs"] = float(np.max(np.abs(d_T)))
        n["slope_trends/eq14_minus_passive/step_length_rel_max_abs"] = float(np.max(np.abs(d_L)))
        n["slope_trends/eq14/torque_rms_max"] = float(np.max(tq))
        n["slope_trends/eq14/points_ok"] = len(d_ang)
    return n


def _jsonable(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def reproduce(out: Path | None = None, docs: Path | None = None, only: list[str] | None = None, quick: bool = False,
              log: Callable[[str], None] = print) -> Numbers:
    """Run the paper configs (unless ``quick``) and the analyses; write the figures
    and numbers.json to ``docs`` (default ``<out>/docs``; nothing with ``quick``).
    Returns the flat numbers."""
    t_start = time.perf_counter()
    from experiments.rundir import default_run_dir

    out = out or default_run_dir("reproduce", "runs")
    docs = docs or out / "docs"
    if not quick:
        docs.mkdir(parents=True, exist_ok=True)
    numbers: Numbers = {}
    runs = {}
    if not quick:
        log(f"configs/paper -> {out}")
        runs = run_configs(out, only, log=log)
        numbers.update(_config_numbers(runs))
        for cfg, fig, name in COPIED_FIGURES:
            src = runs.get(cfg, (None, None))[1]
            if src is not None and (src / "figures" / f"{fig}.png").is_file():
                shutil.copyfile(src / "figures" / f"{fig}.png", docs / f"{name}.png")
    log("analyses")
    n, data = analyses(quick=quick, log=log)
    numbers.update(n)
    fit = data["fit"]
    if not quick:
        sweep_metrics = []
        if "slope_trends" in runs:
            m = runs["slope_trends"][0]
            sweep_metrics = [{k.split("/", 2)[2]: v for k, v in m.items() if k.startswith(f"sweep/{i:02d}/")}
                             for i in range(int(m.get("sweep/points", 0)))]
        figure_trends(data["sweep_common"], data["sweep_fitted"], sweep_metrics, fit["leg_length_m"],
                      docs / "fig2_trends.png")
        figure_theory(data["theory_common"], data["theory_fitted"],
                      f"fitted (mu={fit['mu']:.2f}, beta={fit['beta']:.2f}, L={fit['leg_length_m']:.2f})",
                      docs / "theory_eqs18_20.png")
        figure_fit(fit, data["common_multipliers"], docs / "parameter_fit.png")
        figure_orders(data["orders"], docs / "convergence_order.png")
    numbers["reproduce/wall_time_s"] = time.perf_counter() - t_start
    if not quick:
        (docs / "numbers.json").write_text(
            json.dumps({k: _jsonable(v) for k, v in sorted(numbers.items())}, indent=1) + "\n")
        log(f"wrote {docs}/numbers.json and figures in {numbers['reproduce/wall_time_s']:.0f} s")
    return numbers


def add_parser(sub) -> None:
    """The ``reproduce`` subcommand (hooked into experiments.cli)."""
    r = sub.add_parser("reproduce", help="run configs/paper/* and the analyses of REPRODUCTION.md; write the "
                       "figures and numbers.json (to <out>/docs, or docs/reproduction/ with --update-docs)")
    r.add_argument("--out", metavar="DIR", help="root of the run directories (default runs/reproduce/<timestamp>)")
    r.add_argument("--docs", metavar="DIR", help="where figures and numbers.json go (default <out>/docs)")
    r.add_argument("--update-docs", action="store_true",
                   help=f"rewrite the tracked {DOCS.relative_to(REPO)}/ (figures and numbers.json)")
    r.add_argument("--only", action="append", metavar="NAME", help="run only this paper config (repeatable)")
    r.add_argument("--quick", action="store_true", help="analyses only, shortened (no configs, nothing written)")


def _bad_input(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def cmd_reproduce(args) -> int:
    """Checks every argument before anything is created; exit 2 on bad input."""
    names = config_names()
    unknown = [n for n in args.only or [] if n not in names]
    if unknown:
        return _bad_input(f"--only {unknown[0]}: no such paper config (known: {', '.join(names)})")
    if args.docs and args.update_docs:
        return _bad_input(f"--update-docs writes {DOCS}; do not combine it with --docs")
    docs = DOCS if args.update_docs else (Path(args.docs) if args.docs else None)
    if docs is not None and not args.update_docs and docs.resolve() == DOCS.resolve():
        return _bad_input(f"--docs {args.docs}: the tracked {DOCS}; pass --update-docs to rewrite it")
    if docs is not None and docs.exists() and not docs.is_dir():
        return _bad_input(f"--docs {docs}: exists and is not a directory")
    if args.out and Path(args.out).exists() and not Path(args.out).is_dir():
        return _bad_input(f"--out {args.out}: exists and is not a directory")
    numbers = reproduce(Path(args.out) if args.out else None, docs, args.only, args.quick)
    failed = [k for k, v in numbers.items() if k.endswith("/run/status") and v != "ok"]
    if failed:
        print("runs not ok: " + ", ".join(failed))
        return 1
    return 0
