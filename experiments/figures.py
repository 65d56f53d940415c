"""Paper-style PNG figures of a run (matplotlib, Agg backend).

* ``phase_portrait.png``    one leg through stance then swing, passive and optimized
                            (paper Fig. 1);
* ``convergence.png``       post-impact angles and rates over the 100-step
                            simulation from (+-15 deg, -60 deg/s) (paper Fig. 2);
* ``step.png``              angles, rates and normalized torques over one optimized
                            step, constrained against unconstrained (paper Figs. 3, 4);
* ``mujoco_vs_analytic.png``leg angles of each MuJoCo replay against the reference;
* ``multipliers.png``       passive and optimized multipliers with the unit circle;
* ``sweep.png``             metrics against the swept value (a sweep of one key, or of
                            zipped keys);
* ``feasibility_map.png``   a two-axis grid sweep with the optimizer: success, effort,
                            step period and open-loop max |multiplier| over the grid,
                            failed points hatched (experiments.feasibility);
* ``basin.png``             the open-loop basins of attraction (basin stage): per gait
                            (optimized, passive) the analytic map beside MuJoCo's over the
                            grid of post-impact stance angle and stance rate offsets,
                            each point coloured by its class (in the basin, fell,
                            diverged, another attractor), the cycle point marked with a
                            star and the points where the engines disagree circled;
* ``bifurcation.png``       the period-doubling cascade (cascade runs): every recorded
                            post-impact stance angle theta_S+ against slope, one dot
                            each (Goswami, Thuilot and Espiau's diagrams), the located
                            doubling slopes as labelled vertical lines, and where the
                            walker fell.

Two-step (stride) runs (``steps: 2``, experiments.pipeline):

* ``stride.png``            both steps of the optimized stride (right step = left
                            stance, then left step = right stance): each leg's angle
                            and rate, the ankle torque of each stance leg and the hip
                            torque on each swing leg, against the unconstrained stride;
                            bars of step length, step period and RMS torques per side
                            with their symmetry indices;
* ``phase_portrait.png``    each leg over one stride (left and right), passive and
                            optimized;
* ``homotopy.png``          the passive stride cycle along the leg homotopy from the
                            mean walker against the leg-length discrepancy, and where it
                            stops existing;
* ``convergence.png``, ``multipliers.png``, ``mujoco_vs_analytic.png`` as above, with
                            both fixed points, the stride-map multipliers, both legs.

Degrees in labels only; every figure says which paper term a quantity is.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from experiments.kinematics import leg_angles, periodic_samples, stride_samples
from walker.params import AsymmetricWalkerParams

_other = AsymmetricWalkerParams.other  # the other leg's name

C_PASSIVE = "#1f77b4"  # analytic passive
C_OPT = "#d62728"  # optimized (with constraints)
C_FREE = "#7f7f7f"  # optimized without constraints
C_MUJOCO = "#ff7f0e"
C_SIDE = {"left": "#d62728", "right": "#1f77b4"}  # gait-analysis habit: left red, right blue
SIDES = ("left", "right")
DPI = 130


def _leg0(x: np.ndarray, stance_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angle and rate of physical leg 0 [deg, deg/s]."""
    own = stance_leg == 0
    ang = np.where(own, x[:, 0], x[:, 1])
    rate = np.where(own, x[:, 2], x[:, 3])
    return np.rad2deg(ang), np.rad2deg(rate)


def _gait_two_steps(sol) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leg 0's angle [deg] and rate [deg/s] over two steps, and the stance leg (K,)."""
    _, x, _, step = periodic_samples(sol, 2)
    return (*_leg0(x, step % 2), step % 2)


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _plot_cycle(ax, ang, rate, stance, color, label, lw=2.0, ls="-"):
    """Phase path of one leg over a closed cycle (K,) [deg, deg/s], with the impact
    jumps drawn thin and dotted: where the stance leg (K,) changes between samples,
    and from the last sample back to the first, which closes the cycle (a leg's cycle
    has two, into swing and into stance). (A threshold on the rate's change between
    samples also cut the coarsely sampled swing into dotted pieces.)"""
    jumps = np.nonzero(np.diff(np.asarray(stance)) != 0)[0]
    start = 0
    for j in [*jumps, len(ang) - 1]:
        ax.plot(ang[start : j + 1], rate[start : j + 1], color=color, lw=lw, ls=ls, label=label if start == 0 else None)
        if j < len(ang) - 1:
            ax.plot(ang[j : j + 2], rate[j : j + 2], color=color, lw=1.0, ls=":")
        start = j + 1
    ax.plot(ang[[-1, 0]], rate[[-1, 0]], color=color, lw=1.0, ls=":")  # the closing impact
    # Direction of travel.
    k = len(ang) // 5
    ax.annotate("", xy=(ang[k + 1], rate[k + 1]), xytext=(ang[k], rate[k]),
                arrowprops={"arrowstyle": "->", "color": color, "lw": 1.5})


def phase_portrait(result, path: Path) -> Path | None:
    passive = result.passive
    opt = result.optimization
    if (passive is None or passive.gait is None) and (opt is None or not opt.solution.success):
        return None
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    if passive is not None and passive.gait is not None:
        tr = passive.cycle_trajectory
        ang, rate = _leg0(tr.x, tr.stance_leg)
        what = "limit cycle" if passive.gait.steps == 1 else f"{passive.gait.steps}-step gait"
        _plot_cycle(ax, ang, rate, tr.stance_leg, C_PASSIVE, f"passive {what} (forward integration)")
    if opt is not None:
        if opt.unconstrained is not None and opt.unconstrained.success:
            ang, rate, stance = _gait_two_steps(opt.unconstrained)
            _plot_cycle(ax, ang, rate, stance, C_FREE, "optimized, unconstrained", lw=1.5, ls="--")
        if opt.solution.success:
            ang, rate, stance = _gait_two_steps(opt.solution)
            label = f"optimized ({result.config.optimizer.objective.replace('_', ' ')})"
            _plot_cycle(ax, ang, rate, stance, C_OPT, label, lw=1.5, ls="-" if passive is None else "--")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("leg angle from slope normal [deg]")
    ax.set_ylabel("leg angular velocity [deg/s]")
    ax.set_title(f"Phase portrait of one leg, stance then swing ({result.config.slope_deg:g} deg slope)")
    ax.plot([], [], color="k", lw=1.0, ls=":", label="impact jumps (legs swap)")
    # below the axes: inside, any corner covered part of the cycle
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8, frameon=False)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def convergence(result, path: Path) -> Path | None:
    passive = result.passive
    if passive is None or passive.simulation is None or passive.simulation.steps_completed == 0:
        return None
    post = np.rad2deg(passive.simulation.post_impact_states)
    steps = np.arange(len(post))
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 5.8), sharey="row", gridspec_kw={"width_ratios": [2, 1]})
    # fixed points: the start of each step of the passive gait (one for a one-step gait)
    fps = [] if passive.gait is None else list(np.rad2deg(passive.gait.states))
    zoom = min(len(post) - 1, 15)
    for col, last in enumerate((len(post) - 1, zoom)):
        a1, a2 = axes[0, col], axes[1, col]
        sl = slice(0, last + 1)
        mk = "o" if col == 1 else None
        a1.plot(steps[sl], post[sl, 0], color=C_PASSIVE, ls="--", marker=mk, ms=3, label=r"stance angle $\theta_S^+$")
        a1.plot(steps[sl], post[sl, 1], color=C_OPT, ls="--", marker=mk, ms=3, label=r"swing angle $\theta_N^+$")
        a2.plot(steps[sl], post[sl, 2], color=C_PASSIVE, marker=mk, ms=3, label=r"stance rate $\dot\theta_S^+$")
        a2.plot(steps[sl], post[sl, 3], color=C_OPT, marker=mk, ms=3, label=r"swing rate $\dot\theta_N^+$")
        for fp in fps:
            for a, idx in ((a1, (0, 1)), (a2, (2, 3))):
                for i in idx:
                    a.axhline(fp[i], color="k", lw=0.6, alpha=0.5)
        for a in (a1, a2):
            a.grid(alpha=0.3)
        a2.set_xlabel("step" if col == 0 else f"first {zoom} steps")
    axes[0, 0].set_ylabel("angle [deg]")
    axes[1, 0].set_ylabel("angular velocity [deg/s]")
    axes[0, 0].legend(fontsize=8, loc="center right")
    axes[1, 0].legend(fontsize=8, loc="center right")
    x0 = post[0]  # the config's passive.initial_state (theta_N on the section for unequal legs)
    conv = result.metrics.get("passive/sim/converged_step")
    if not fps:
        n = passive.simulation.steps_completed
        note = f"no fixed point; {passive.simulation.status} after {n} step{'s' if n != 1 else ''}"
    else:
        what = "fixed point" if len(fps) == 1 else "fixed points of the two steps" if len(fps) == 2 else \
            f"fixed points of the {len(fps)} steps"
        note = f"thin lines: {what}; within 1e-4 of it from step {conv}"
    fig.suptitle(f"Passive walker from ({x0[0]:.4g}, {x0[1]:.4g}) deg, ({x0[2]:.4g}, {x0[3]:.4g}) deg/s on a "
                 f"{result.config.slope_deg:g} deg slope: state just after each foot strike\n({note})", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def step_profiles(result, path: Path) -> Path | None:
    opt = result.optimization
    if opt is None or not np.all(np.isfinite(opt.solution.x)):
        return None
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.6), sharex=False)
    cfg = result.config
    items = []
    if opt.unconstrained is not None and opt.unconstrained.success:
        items.append((opt.unconstrained, C_FREE, "unconstrained", "--"))
    label = "optimized" if opt.unconstrained is None else "with constraints"
    if not opt.solution.success:  # drawn, so that a rejected gait can be seen, and labelled as such
        label = f"REJECTED ({opt.solution.status})"
    items.append((opt.solution, C_OPT, label, "-"))
    for sol, color, name, ls in items:
        t, x, u, _ = periodic_samples(sol, 1)
        pct = 100.0 * t / sol.step_period
        un = u / result.params.torque_scale
        axes[0].plot(pct, np.rad2deg(x[:, 0]), color=color, ls=ls, label=rf"$\theta_S$ {name}")
        axes[0].plot(pct, np.rad2deg(x[:, 1]), color=color, ls=ls, lw=2.5, alpha=0.6, label=rf"$\theta_N$ {name}")
        axes[1].plot(pct, np.rad2deg(x[:, 2]), color=color, ls=ls, label=rf"$\dot\theta_S$ {name}")
        axes[1].plot(pct, np.rad2deg(x[:, 3]), color=color, ls=ls, lw=2.5, alpha=0.6, label=rf"$\dot\theta_N$ {name}")
        axes[2].plot(pct, un[:, 0], color=color, ls=ls, label=rf"ankle $\tau_A$ {name}")
        axes[2].plot(pct, un[:, 1], color=color, ls=ls, lw=2.5, alpha=0.6, label=rf"hip $\tau_H$ {name}")
    peak = max(float(np.max(np.abs(sol.u_normalized))) for sol, *_ in items)
    if peak < 1e-6:  # a passive solution: do not magnify round-off
        axes[2].set_ylim(-0.01, 0.01)
        axes[2].text(50, 0.005, f"torques are zero to {peak:.0e} rad/s$^2$ (passive gait)", ha="center", fontsize=9)
    lim = cfg.optimizer.constraints.swing_rate_limit_deg_s
    if lim is not None:
        for s in (-1, 1):
            axes[1].axhline(s * lim, color="k", ls=":", lw=1)
        axes[1].text(1, lim, f" swing-rate limit {lim:g} deg/s", va="bottom", fontsize=8)
    axes[0].set_ylabel("angle [deg]")
    axes[1].set_ylabel("rate [deg/s]")
    axes[2].set_ylabel(r"torque / $M_H L^2$ [rad/s$^2$]")
    axes[2].set_xlabel("percent of the step (paper: stride) period")
    sol = opt.solution
    head = "One optimized step" if sol.success else f"NOT A VALID GAIT ({sol.status}): the optimizer's last step"
    axes[0].set_title(f"{head}, {cfg.slope_deg:g} deg slope, objective {cfg.optimizer.objective}: "
                      f"T = {sol.step_period:.3f} s, length {sol.step_length:.3f} m", fontsize=10)
    for a in axes:
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=2, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def mujoco_vs_analytic(result, path: Path) -> Path | None:
    if not result.replays:
        return None
    modes = list(result.replays)
    fig, axes = plt.subplots(len(modes), 1, figsize=(7.5, 2.6 * len(modes) + 0.6), squeeze=False)
    for ax, mode in zip(axes[:, 0], modes):
        res = result.replays[mode]
        ref = result.replay_references.get(mode)
        t = np.asarray(res.t)
        ang, _ = _leg0(np.asarray(res.x), np.asarray(res.stance_leg))
        ax.plot(t, ang, color=C_MUJOCO, lw=2, label="MuJoCo, leg 0")
        if ref is not None and len(res.strike_times) + 1 > 0:
            n = max(int(res.steps_completed) + 1, 1)
            tr, xr, _, step, _ = stride_samples(ref, -(-n // len(ref.step_periods)))
            a_ref, _ = _leg0(xr, step % 2)  # the replay's legs alternate from leg 0
            keep = tr <= t[-1]
            ax.plot(tr[keep], a_ref[keep], color=C_PASSIVE, ls="--", lw=1.3, label="analytic reference, leg 0")
        for ts in np.asarray(res.strike_times):
            ax.axvline(ts, color="k", lw=0.4, alpha=0.4)
        m = result.metrics
        err = m.get(f"mujoco/{mode}/rms_error_deg")
        info = f"{res.steps_completed} steps, {res.status}" + (f", RMS error {err:.3g} deg" if err is not None else "")
        ax.set_title(f"{mode}: {info}", fontsize=10)
        ax.set_ylabel("leg angle [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time [s] (vertical lines: MuJoCo foot strikes)")
    fig.tight_layout()
    return _save(fig, path)


def multipliers(result, path: Path) -> Path | None:
    sets = []
    n = result.steps
    if result.passive is not None and result.passive.gait is not None:
        what = {1: "passive", 2: "passive stride cycle"}.get(n, f"passive {n}-step gait")
        sets.append((result.passive.gait.multipliers, C_PASSIVE, "o", f"{what} (exact)"))
    if result.validation is not None and np.all(np.isfinite(result.validation.multipliers)):
        label = ("optimized stride, open loop (central differences)" if result.two_step
                 else "optimized gait (forward integration)")
        sets.append((result.validation.multipliers, C_OPT, "x", label))
    if not sets:
        return None
    fig, ax = plt.subplots(figsize=(5.0, 5.0))
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="k", lw=0.8, label="unit circle")
    for z, color, marker, label in sets:
        ax.scatter(np.real(z), np.imag(z), color=color, marker=marker, s=60, label=label, zorder=3)
    ax.axhline(0, color="k", lw=0.3)
    ax.axvline(0, color="k", lw=0.3)
    ax.set_aspect("equal")
    r = max(1.1, 1.1 * max(float(np.max(np.abs(z))) for z, *_ in sets))
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_xlabel("real")
    ax.set_ylabel("imaginary")
    ax.set_title("Floquet multipliers of the " + {1: "stride map", 2: "two-step stride map"}.get(
        n, f"{n}-step return map"))
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(alpha=0.3)
    return _save(fig, path)


SWEEP_PANELS = (
    ("passive/theta_s_deg", "opt/theta_s_deg", r"step angle $\theta_S^+$ [deg]"),
    ("passive/step_period_s", "opt/step_period_s", "step period [s]\n(paper: stride period)"),
    ("passive/speed_m_s", "opt/speed_m_s", "speed [m/s]"),
    ("passive/max_multiplier", "validate/max_multiplier", "max |multiplier|"),
    ("passive/rate_s_deg_s", "opt/rate_s_deg_s", r"$\dot\theta_S^+$ [deg/s]"),
    ("passive/rate_n_deg_s", "opt/rate_n_deg_s", r"$\dot\theta_N^+$ [deg/s]"),
)


# Torques whose span over a sweep is below this are drawn flat at their mean, with
# a note, rather than magnified into a trend: where the optimum is the passive gait
# its torques are IPOPT round-off, measured 1e-11 rad/s^2 at tol = 1e-10, while the
# smallest actuated gait in the configs (2 deg uphill) needs about 0.1 rad/s^2, four
# orders of magnitude above the floor.
TORQUE_NOISE_FLOOR = 1e-6  # [rad/s^2], normalized torque tau / (M_H L^2)


def _plot_torque(ax, x: np.ndarray, y: np.ndarray, fmt: str, color: str, label: str) -> bool:
    """Plot a torque series (normalized, [rad/s^2]); flat at its mean when its span is
    below TORQUE_NOISE_FLOOR. Returns whether it was flattened."""
    finite = y[np.isfinite(y)]
    flat = len(finite) > 0 and float(np.ptp(finite)) < TORQUE_NOISE_FLOOR
    if flat:
        y = np.where(np.isfinite(y), float(np.mean(finite)), np.nan)
    ax.plot(x, y, fmt, color=color, ms=3, label=label)
    return flat


def sweep_figure(result, ncol: int = 2):
    """The sweep figure (a matplotlib Figure), or None: passive and optimized values
    of each SWEEP_PANELS metric against the swept value, and the optimized RMS
    torques, in ``ncol`` columns (the recording's wide panel takes 4)."""
    sw = result.sweep
    if sw is None or not len(sw.values):
        return None
    if len(sw.keys) > 1 and result.config.sweep.grid:  # curves over one key would mix the other's values
        return None
    x = sw.values[:, 0]
    key = sw.keys[0]

    def column(name):
        return np.array([m.get(name, np.nan) if m.get(name) is not None else np.nan for m in sw.metrics], float)

    panels = [p for p in SWEEP_PANELS if np.any(np.isfinite(column(p[0]))) or np.any(np.isfinite(column(p[1])))]
    if "opt/torque_rms_hip" in {k for m in sw.metrics for k in m}:
        panels.append(("opt/torque_rms_ankle", "opt/torque_rms_hip", r"RMS torque / $M_H L^2$ [rad/s$^2$]"))
    if not panels:
        return None
    nrow = -(-len(panels) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.5 * ncol, 2.6 * nrow + 0.5), squeeze=False, sharex=True)
    for ax, (a, b, label) in zip(axes.ravel(), panels):
        if a.startswith("opt/torque"):
            flat = [_plot_torque(ax, x, column(a), "o-", C_OPT, "ankle (optimized)"),
                    _plot_torque(ax, x, column(b), "s--", C_FREE, "hip (optimized)")]
            lo, hi = ax.get_ylim()
            if hi - lo < 10 * TORQUE_NOISE_FLOOR:  # no axis magnifies round-off into a trend
                mid = 0.5 * (lo + hi)
                ax.set_ylim(mid - 5 * TORQUE_NOISE_FLOOR, mid + 5 * TORQUE_NOISE_FLOOR)
            if any(flat):
                ax.text(0.02, 0.75, f"span < {TORQUE_NOISE_FLOOR:g} rad/s$^2$ (solver round-off):\n"
                        "drawn flat at the mean", transform=ax.transAxes, fontsize=7, va="center")
        else:
            if np.any(np.isfinite(column(a))):
                ax.plot(x, column(a), "o-", color=C_PASSIVE, ms=3, label="passive")
            if np.any(np.isfinite(column(b))):
                ax.plot(x, column(b), "x--", color=C_OPT, ms=4, label="optimized")
        if a == "passive/max_multiplier":
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
            pd = result.metrics.get("sweep/period_doubling_slope_deg")
            if pd is not None and key == "slope_deg":
                ax.axvline(pd, color="k", lw=0.8, ls="--")
                ax.text(pd, ax.get_ylim()[1], f" period doubling\n {pd:.2f} deg", va="top", fontsize=7)
        ax.set_ylabel(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    # The lowest visible panel of each column carries the x tick labels and label
    # (with sharex, only the bottom row had them: an odd count left the right column bare).
    xlabel = key.replace("_deg_s", " [deg/s]").replace("_deg", " [deg]")
    for col in range(ncol):
        shown = [ax for ax in axes[:, col] if ax.get_visible()]
        if shown:
            shown[-1].xaxis.set_tick_params(which="both", labelbottom=True)
            shown[-1].set_xlabel(xlabel)
    fig.suptitle(f"Sweep over {key} ({len(x)} points)", fontsize=11)
    fig.tight_layout()
    return fig


def sweep(result, path: Path) -> Path | None:
    fig = sweep_figure(result)
    return None if fig is None else _save(fig, path)


def bifurcation(result, path: Path) -> Path | None:
    """theta_S+ [deg] against slope [deg]: every recorded value a dot, the doublings
    (walker.cascade.locate_doublings) as vertical lines, falls as red ticks."""
    res = result.cascade
    if res is None:
        return None
    fig, (ax, ax_n) = plt.subplots(2, 1, figsize=(9.0, 6.6), sharex=True, gridspec_kw={"height_ratios": [4, 1]})
    x = np.concatenate([np.full(len(t), s) for s, t in zip(res.slopes_deg, res.theta_s_deg)])
    y = np.concatenate(res.theta_s_deg) if len(res.theta_s_deg) else np.zeros(0)
    steps = max((len(t) for t in res.theta_s_deg), default=0)
    ax.plot(x, y, ",", color="k", alpha=0.6, rasterized=True)
    ax.plot(x, y, ".", color="k", ms=0.8, alpha=0.35, mew=0, rasterized=True)
    # A legend proxy: the 0.8 px dots themselves would be invisible in the legend.
    ax.plot([], [], ".", color="k", ms=5, label=f"theta_S+ of {steps} steps per slope (after the transient)")
    fell = res.slopes_deg[res.fell]
    if fell.size:
        lo = np.nanmin(y) if y.size else 0.0
        ax.plot(fell, np.full(fell.size, lo), "|", color=C_OPT, ms=8, label=f"walker fell ({fell.size} slopes)")
    colors = ("#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2")
    for k, d in enumerate(res.doublings):
        if not np.isfinite(d.slope):
            continue
        deg = float(np.degrees(d.slope))
        for a in (ax, ax_n):
            a.axvline(deg, color=colors[k % len(colors)], lw=0.9, ls="--")
        # Alternate sides so that close doublings (2->4, 4->8) do not overprint.
        ax.text(deg, 1.0, f" {d.steps}→{2 * d.steps} \n {deg:.6f}° ", transform=ax.get_xaxis_transform(),
                rotation=0, ha="left" if k % 2 == 0 else "right", va="top", fontsize=7,
                color=colors[k % len(colors)])
    ax.set_ylabel(r"post-impact stance angle $\theta_S^+$ [deg]")
    ax.set_title(f"{result.config.name}: period-doubling cascade of the passive gait", fontsize=11)
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.25)
    ok = ~res.fell
    ax_n.semilogy(res.slopes_deg[ok], res.distinct[ok], ".", color=C_PASSIVE, ms=3)
    ax_n.set_ylabel("distinct\nvalues", fontsize=9)
    ax_n.set_xlabel("slope γ [deg]")
    ax_n.grid(alpha=0.25, which="both")
    fig.tight_layout()
    return _save(fig, path)


# ----------------------------------------------------------------------------- two-step runs


def _shade_phases(ax, sol, label: bool = False) -> None:
    """Phase 0 (left stance: the right step) shaded, the strike between the steps marked."""
    T0, T = float(sol.step_periods[0]), sol.stride_period
    ax.axvspan(0.0, T0, color="0.92", zorder=0)
    ax.axvline(T0, color="k", lw=0.6)
    if label:
        for t0, t1, side in ((0.0, T0, _other(sol.stance[0])), (T0, T, _other(sol.stance[1]))):
            ax.text(0.5 * (t0 + t1), 1.02, f"{side} step ({_other(side)} stance)", transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=8, color=C_SIDE[side])


def _per_leg(sol):
    """One stride: t [s], angles (K, 2) [deg], rates (K, 2) [deg/s], torques u (K, 2)
    [N m], stance_leg (K,) (0 left, 1 right)."""
    t, x, u, _, leg = stride_samples(sol, 1)
    ang, rate = leg_angles(x, leg)
    return t, np.rad2deg(ang), np.rad2deg(rate), u, leg


def _si(a: float, b: float) -> str:
    return f"{2 * (a - b) / (a + b):+.3f}".replace("-0.000", "+0.000") if max(a, b) > 1e-6 else "-"


def stride_profiles(result, path: Path) -> Path | None:
    opt = result.optimization
    if opt is None or not opt.solution.success:
        return None
    cfg, scale = result.config, result.params.torque_scale
    items = []
    if opt.unconstrained is not None and opt.unconstrained.success:
        items.append((opt.unconstrained, "--", 1.2, "unconstrained"))
    items.append((opt.solution, "-", 2.0, "optimized" if opt.unconstrained is None else "with limits"))
    fig = plt.figure(figsize=(8.8, 12.5))
    gs = fig.add_gridspec(6, 4, height_ratios=[1, 1, 0.8, 0.8, 0.12, 0.9], hspace=0.42, wspace=0.55, top=0.925,
                          bottom=0.06)
    ax_a, ax_r, ax_ta, ax_th = (fig.add_subplot(gs[i, :]) for i in range(4))
    bars = [fig.add_subplot(gs[5, j]) for j in range(4)]
    sol = opt.solution
    for ax in (ax_a, ax_r, ax_ta, ax_th):
        _shade_phases(ax, sol, label=ax is ax_a)
    for s_, ls, lw, name in items:
        t, ang, rate, u, leg = _per_leg(s_)
        un = u / scale
        if s_ is not sol:
            for ax in (ax_a, ax_r, ax_ta, ax_th):
                ax.axvline(float(s_.step_periods[0]), color="k", lw=0.6, ls="--")
        for j, side in enumerate(SIDES):
            c = C_SIDE[side]
            ax_a.plot(t, ang[:, j], color=c, ls=ls, lw=lw, label=f"{side} leg, {name}")
            ax_r.plot(t, rate[:, j], color=c, ls=ls, lw=lw, label=f"{side} leg, {name}")
            stance = leg == j  # this leg's ankle acts while it is the stance leg
            ax_ta.plot(t, np.where(stance, un[:, 0], np.nan), color=c, ls=ls, lw=lw, label=f"{side} ankle, {name}")
            ax_th.plot(t, np.where(~stance, un[:, 1], np.nan), color=c, ls=ls, lw=lw,
                       label=f"hip on the {side} (swing) leg, {name}")
    for side in SIDES:
        lim = cfg.optimizer.constraints.side(side)["swing_rate_limit_deg_s"]
        if lim is not None:
            k = sol.stance.index(_other(side))  # the phase in which this leg swings
            t0 = 0.0 if k == 0 else float(sol.step_periods[0])
            t1 = t0 + float(sol.step_periods[k])
            for sgn in (-1, 1):
                ax_r.hlines(sgn * lim, t0, t1, color=C_SIDE[side], ls=":", lw=1.2)
            ax_r.text(t0, lim, f" {side} swing-rate limit {lim:g} deg/s", va="bottom", fontsize=8, color=C_SIDE[side])
    peak = max(float(np.max(np.abs(s_.u))) for s_, *_ in items) / scale
    for ax in (ax_ta, ax_th):
        if peak < 1e-6:
            ax.set_ylim(-0.01, 0.01)
    ax_a.set_ylabel("leg angle [deg]")
    ax_r.set_ylabel("leg rate [deg/s]")
    ax_ta.set_ylabel("ankle torque\n" + r"$\tau_A / M_H L^2$ [rad/s$^2$]")
    ax_th.set_ylabel("hip torque\n" + r"$\tau_H / M_H L^2$ [rad/s$^2$]")
    note = "; dashed line: the unconstrained strike" if len(items) > 1 else ""
    ax_th.set_xlabel(f"time in the stride [s] (shaded: first step{note})", fontsize=9)
    for ax in (ax_a, ax_r, ax_ta, ax_th):
        ax.grid(alpha=0.3)
    ax_a.legend(fontsize=7, ncol=2, loc="best")
    # Per-side bars: step length and period (paper: stride length and period), RMS torques.
    panels = (("step length [m]", lambda z, sd: z.step_length_of(sd)),
              ("step period [s]", lambda z, sd: z.step_period_of(sd)),
              ("RMS ankle torque [N m]\n(stance leg)", lambda z, sd: z.torque_rms_of(sd)["ankle"]),
              ("RMS hip torque [N m]\n(on the swing leg)", lambda z, sd: z.torque_rms_of(sd)["hip"]))
    groups = [(s_, name) for s_, _, _, name in items]
    passive = result.passive.stride if result.passive is not None else None
    for ax, (label, get) in zip(bars, panels):
        rows = list(groups)
        if passive is not None and "torque" not in label:
            rows.insert(0, (passive, "passive"))
        for g, (s_, _name) in enumerate(rows):
            vals = [get(s_, sd) for sd in SIDES]
            for j, sd in enumerate(SIDES):
                ax.bar(g + (j - 0.5) * 0.38, vals[j], width=0.36, color=C_SIDE[sd],
                       alpha=1.0 if s_ is sol else 0.45, label=sd if g == 0 else None)
            ax.text(g, max(vals) * 1.02, _si(*vals), ha="center", va="bottom", fontsize=6)
        ax.set_xticks(range(len(rows)), [name for _, name in rows], rotation=30, fontsize=7, ha="right")
        ax.set_title(label, fontsize=8)
        ax.set_ylim(0, 1.25 * max(ax.get_ylim()[1], 1e-9))
        ax.tick_params(axis="y", labelsize=7)
    bars[0].legend(fontsize=7, loc="lower left")
    bars[0].text(-0.45, 1.28, "numbers above the bars: symmetry index SI", transform=bars[0].transAxes, fontsize=7)
    lld = result.metrics.get("walker/leg_length_discrepancy")
    walker = f"leg-length discrepancy {100 * lld:.3g}%" if lld else "equal legs"
    a = sol.asymmetry()
    fig.suptitle(f"Optimized stride (two steps), {cfg.slope_deg:g} deg slope, {walker}, objective "
                 f"{cfg.optimizer.objective}\nstride period {sol.stride_period:.3f} s, speed {sol.speed:.3f} m/s; "
                 f"step length SI {a['step_length_symmetry_index']:+.3f}, step period SI "
                 f"{a['step_period_symmetry_index']:+.3f} (SI = 2 (L - R) / (L + R); paper: stride length/period)",
                 fontsize=9.5, y=0.985)
    return _save(fig, path)


def stride_phase_portrait(result, path: Path) -> Path | None:
    passive, opt = result.passive, result.optimization
    curves = []
    if passive is not None and passive.stride is not None and passive.cycle_trajectory is not None:
        tr = passive.cycle_trajectory
        ang, rate = leg_angles(tr.x, tr.stance_leg)
        curves.append((np.rad2deg(ang), np.rad2deg(rate), tr.stance_leg, ":", 2.2, "passive stride cycle"))
    if opt is not None:
        for s_, ls, lw, name in ((opt.unconstrained, "--", 1.3, "optimized, unconstrained"),
                                 (opt.solution, "-", 1.6, f"optimized ({result.config.optimizer.objective})")):
            if s_ is not None and s_.success:
                _, ang, rate, _, leg = _per_leg(s_)
                curves.append((ang, rate, leg, ls, lw, name))
    if not curves:
        return None
    fig, ax = plt.subplots(figsize=(6.8, 5.2))
    for ang, rate, stance, ls, lw, name in curves:
        for j, side in enumerate(SIDES):
            _plot_cycle(ax, ang[:, j], rate[:, j], stance, C_SIDE[side], f"{side} leg, {name}", lw=lw, ls=ls)
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("leg angle from slope normal [deg]")
    ax.set_ylabel("leg angular velocity [deg/s]")
    ax.set_title(f"Phase portrait of each leg over one stride ({result.config.slope_deg:g} deg slope)", fontsize=10)
    ax.plot([], [], color="k", lw=1.0, ls=":", label="impact jumps (legs swap)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7, frameon=False)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def homotopy(result, path: Path) -> Path | None:
    h = result.passive.homotopy if result.passive is not None else None
    if h is None or not len(h.cycles):
        return None
    from walker.stride import StrideCycle

    d = 100.0 * h.discrepancies
    target = 100.0 * h.walker.leg_length_discrepancy
    strides = [StrideCycle.of(cy) for cy in h.cycles]  # the per-side views of each two-step gait
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 7.4), sharex=True)
    for side in SIDES:
        c = C_SIDE[side]
        axes[0].plot(d, [cy.step_period_of(side) for cy in strides], "o-", color=c, ms=3, label=f"{side} step")
        axes[1].plot(d, [cy.step_length_of(side) for cy in strides], "o-", color=c, ms=3, label=f"{side} step")
    axes[2].plot(d, h.max_multipliers, "o-", color="k", ms=3)
    axes[2].axhline(1.0, color="k", lw=0.8, ls=":")
    for ax in axes:
        if h.lost_discrepancy is not None:
            lo = 100.0 * h.lost_discrepancy[0]
            ax.axvspan(lo, max(target, lo), color="0.85", zorder=0)
        ax.axvline(target, color="k", lw=0.8, ls="--")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("step period [s]\n(paper: stride period)")
    axes[1].set_ylabel("step length [m]")
    axes[2].set_ylabel("max |multiplier|\n(stride map)")
    axes[2].set_xlabel("leg-length discrepancy (L_left - L_right) / mean L [%] (dashed: this walker)")
    axes[0].legend(fontsize=8)
    if h.lost_discrepancy is None:
        what = "reaches the walker"
    else:
        lo, hi = (100.0 * v for v in h.lost_discrepancy)
        what = f"stops existing between {lo:.4g}% and {hi:.4g}% (shaded: no passive stride cycle)"
    fig.suptitle(f"Passive stride cycle along the leg homotopy from the mean walker, {result.config.slope_deg:g} deg "
                 f"slope:\n{what}", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _reference_leg_angles(ref, n_steps: int):
    """(t, angles (K, 2) [deg]) of a two-step reference (a two-step GaitSolution or StrideReference) over
    n_steps steps, or None for a reference without per-phase samples."""
    if not (hasattr(ref, "step_periods") and hasattr(ref, "stance") and hasattr(ref, "sample")):
        return None
    try:
        t, x, _, _, leg = stride_samples(ref, max((n_steps + 1) // 2, 1))
    except TypeError:
        return None
    return t, np.rad2deg(leg_angles(x, leg)[0])


def stride_mujoco_vs_analytic(result, path: Path) -> Path | None:
    if not result.replays:
        return None
    modes = list(result.replays)
    fig, axes = plt.subplots(len(modes), 1, figsize=(7.8, 2.8 * len(modes) + 0.6), squeeze=False)
    for ax, mode in zip(axes[:, 0], modes):
        res = result.replays[mode]
        t = np.asarray(res.t)
        ang = np.rad2deg(leg_angles(np.asarray(res.x), np.asarray(res.stance_leg))[0])
        ref = _reference_leg_angles(result.replay_references.get(mode), int(res.steps_completed) + 1)
        for j, side in enumerate(SIDES):
            ax.plot(t, ang[:, j], color=C_SIDE[side], lw=2, alpha=0.8, label=f"MuJoCo, {side} leg")
            if ref is not None:
                keep = ref[0] <= t[-1]
                ax.plot(ref[0][keep], ref[1][keep, j], color="k", ls="--", lw=1.0,
                        label="analytic reference" if j == 0 else None)
        for ts in np.asarray(res.strike_times):
            ax.axvline(ts, color="k", lw=0.4, alpha=0.4)
        err = result.metrics.get(f"mujoco/{mode}/rms_error_deg")
        info = f"{res.steps_completed} steps, {res.status}" + (f", RMS error {err:.3g} deg" if err is not None else "")
        ax.set_title(f"{mode}: {info}", fontsize=10)
        ax.set_ylabel("leg angle [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    axes[-1, 0].set_xlabel("time [s] (vertical lines: MuJoCo foot strikes)")
    fig.tight_layout()
    return _save(fig, path)


C_BASIN = {"basin": "#2ca02c", "fell": "#d9d9d9", "diverged": "#9467bd", "other": "#ff7f0e"}
BASIN_GAIT_TITLES = {"optimized": "optimized gait", "passive": "passive gait"}


def basin_figure(result):
    """The basin maps figure (a matplotlib Figure), or None without a basin stage."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from walker.basin import CLASSES, ENGINES

    basins = getattr(result, "basins", None) or {}
    if not basins:
        return None
    cmap = ListedColormap([C_BASIN[c] for c in CLASSES])
    fig, axes = plt.subplots(len(basins), 2, figsize=(10.5, 4.4 * len(basins)), squeeze=False,
                             constrained_layout=True)
    for row, (gait, res) in zip(axes, basins.items()):
        da, dr = np.rad2deg(res.stance_angle_offsets), np.rad2deg(res.stance_rate_offsets)
        x_star = np.rad2deg(res.cycle_state)
        ext = (dr[0], dr[-1], da[0], da[-1]) if len(da) > 1 else (-1, 1, -1, 1)
        half = (0.5 * (dr[1] - dr[0]) if len(dr) > 1 else 1.0, 0.5 * (da[1] - da[0]) if len(da) > 1 else 1.0)
        extent = (ext[0] - half[0], ext[1] + half[0], ext[2] - half[1], ext[3] + half[1])
        disagree = res.disagreements
        for ax, engine in zip(row, ENGINES):
            m = res.maps.get(engine)
            if m is None:
                ax.set_axis_off()
                continue
            ax.imshow(m.outcome, origin="lower", extent=extent, aspect="auto", cmap=cmap, vmin=-0.5,
                      vmax=len(CLASSES) - 0.5, interpolation="nearest")
            ax.plot(0.0, 0.0, marker="*", ms=15, color="black", mec="white", label="cycle point", ls="none")
            ia, ir = np.nonzero(disagree)
            if len(ia):
                ax.plot(dr[ir], da[ia], "o", mfc="none", mec="#d62728", ms=7, mew=1.4, ls="none",
                        label="engines disagree")
            ax.set_title(f"{BASIN_GAIT_TITLES.get(gait, gait)}, {engine}: basin {100 * m.fraction:.1f}% "
                         f"({m.steps_completed.size} points)", fontsize=10)
            ax.set_xlabel(f"stance rate offset [deg/s] (cycle {x_star[2]:.1f} deg/s)")
            ax.set_ylabel(f"stance angle offset [deg] (cycle {x_star[0]:.2f} deg)")
        agreement = res.agreement
        if np.isfinite(agreement):
            row[0].annotate(f"agreement {100 * agreement:.1f}%", xy=(0.02, 0.97), xycoords="axes fraction",
                            va="top", fontsize=9, bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8})
    handles = [Patch(color=C_BASIN[c], label=c if c != "other" else "other attractor") for c in CLASSES]
    handles += axes[0, 0].get_legend_handles_labels()[0]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=9)
    steps = next(iter(basins.values())).options.steps
    fig.suptitle(f"Open-loop basins of attraction: {steps} steps from a perturbed post-impact state "
                 "(feedforward torques only; both feet on the slope)", fontsize=11)
    return fig


def basin_maps(result, path: Path) -> Path | None:
    """basin.png: the analytic and MuJoCo basin maps side by side, one row per gait."""
    fig = basin_figure(result)
    return None if fig is None else _save(fig, path)


def stability_price(result, path: Path) -> Path | None:
    """The price-of-stability figure (experiments.price.figure) of a run with price.enabled."""
    res = getattr(result, "price", None)
    if res is None:
        return None
    from experiments import price

    return price.figure(res, path, title=f"{result.config.name}: the price of open-loop stability")


def feasibility_map(result, path: Path) -> Path | None:
    """feasibility_map.png of a two-axis optimizer sweep (experiments.feasibility)."""
    from experiments import feasibility

    sw = result.sweep
    if sw is None or not feasibility.applies(result.config):
        return None
    return feasibility.figure(sw.metrics, sw.keys, result.config, path)


def write_all(result, out: Path, names: tuple[str, ...] | None = None, skip: tuple[str, ...] = ()) -> list[Path]:
    """Write every figure the run has data for into ``out`` (only ``names`` if given,
    none of ``skip``); returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    if result.two_step:
        figures = (("phase_portrait", stride_phase_portrait), ("convergence", convergence), ("stride", stride_profiles),
                   ("homotopy", homotopy), ("mujoco_vs_analytic", stride_mujoco_vs_analytic),
                   ("multipliers", multipliers), ("basin", basin_maps))
    else:
        figures = (("phase_portrait", phase_portrait), ("convergence", convergence), ("step", step_profiles),
                   ("mujoco_vs_analytic", mujoco_vs_analytic), ("multipliers", multipliers), ("sweep", sweep),
                   ("bifurcation", bifurcation), ("basin", basin_maps), ("stability_price", stability_price),
                   ("feasibility_map", feasibility_map))
    made = []
    for name, fn in figures:
        if (names is not None and name not in names) or name in skip:
            continue
        path = fn(result, out / f"{name}.png")
        if path is not None:
            made.append(path)
    return made
