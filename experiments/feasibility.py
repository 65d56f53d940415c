"""The feasibility map of a two-axis optimizer sweep (issue 15): where a pathologic
constraint makes the optimized gait expensive, and where it makes it unstable.

``configs/spasticity_map.yaml`` sweeps the slope against the swing-rate limit of
hamstring spasticity (paper Fig. 4 is one cell of it). The map reads the sweep's
points as rows, whichever way they were computed (experiments.sweeps records or
the run's in-process points): the swept values, ``status`` (``ok``; ``failed``;
``error``; ``missing``) and the point's metrics. A point counts as a success only
with status ``ok``: the optimizer converged to a valid step (walker.spacetime
rejects a step whose forward integration strikes early, ``Invalid_Step``) and,
with the validation stage, its forward integration agrees. Every other point is
drawn as a failure, hatched, in every panel, and counted in the metrics; no value
of a failed solve (its last iterate's objective, say) is ever coloured.

Panels of ``feasibility_map.png`` (x: the first swept key, y: the second):

* **success**: ok cells green (dark where the swept limit is active at the
  optimum, light where the optimum does not reach it: a gait of the problem
  without the limit too), failed cells by their reason (the optimizer's status, a
  validation rejection, an exception, not computed), hatched;
* **effort**: the objective at the optimum, one colour bar per objective (eq. 13
  effort and eq. 14 effort per step length are different quantities;
  sweep.by_slope picks one per slope), with a dashed line where it changes;
* **step period** [s] (the paper's "stride period");
* **open-loop max |multiplier|** of the step map under the feedforward torques
  alone (GaitSolution.max_multiplier, ``opt/max_multiplier``), log colour scale
  centred on 1: blue is open-loop stable, red unstable.

Metrics (DESIGN.md naming, counts are numbers of grid points): ``map/points``,
``map/succeeded``, ``map/failed``, ``map/success_fraction`` [-],
``map/status/<token>`` (the failed points by reason: an optimizer status such as
``Invalid_Step``, ``validation_rejected``, ``no_passive_gait``, ``error``,
``missing``), per slope case ``map/<downhill|level|uphill>/points`` and
``.../succeeded`` (when slope_deg is swept), ``map/limit_active`` (successes where
the swept limit binds), ``map/at_max_step_period`` (successes whose step period
is the optimizer's upper bound 2 pi sqrt(L/g): the slowest step allowed, outlined
in the figure), ``map/open_loop_stable`` and ``map/open_loop_unstable`` (successes
with max |multiplier| below / at least 1).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.config import BySlopeSection, ExperimentConfig

Row = dict[str, Any]

# Swept constraint key -> the optimizer's name of its path constraint (opt/active/<name>).
ACTIVE_FLAG = {
    "optimizer.constraints.swing_rate_limit_deg_s": "swing_rate",
    "optimizer.constraints.ankle_torque_limit_nm": "ankle_torque",
    "optimizer.constraints.hip_torque_limit_nm": "hip_torque",
}
LABELS = {
    "slope_deg": "slope γ [deg] (> 0 downhill, < 0 uphill)",
    "optimizer.constraints.swing_rate_limit_deg_s": "swing-rate limit on |θ̇_N| [deg/s]",
    "optimizer.constraints.ankle_torque_limit_nm": "ankle torque limit on |τ_A| [N m]",
    "optimizer.constraints.hip_torque_limit_nm": "hip torque limit on |τ_H| [N m]",
    "walker.mass_ratio": "mass ratio μ = m_L / M_H [-]",
    "walker.mass_distribution": "mass distribution β = d_CM / L [-]",
}
OBJECTIVES = {  # opt/objective_name -> (short name, colour-bar label, colour map)
    "effort": ("eq. 13", "eq. 13 effort: Σ (τ / M_H L²)² [rad²/s⁴]", "viridis"),
    "effort_per_length": ("eq. 14", "eq. 14 effort per step length [rad²/s⁴ per m]", "magma"),
}
C_OK_ACTIVE, C_OK_FREE = "#1a9850", "#b8e186"
C_FAILED = "#d9d9d9"  # value panels: a failed cell, hatched
FAILURE_COLOURS = {"Invalid_Step": "#d73027", "validation_rejected": "#762a83", "no_passive_gait": "#8c510a",
                   "error": "#252525", "missing": "#ffffff"}
OTHER_FAILURES = ("#fc8d59", "#fdae61", "#f46d43", "#e08214", "#c51b7d")  # other optimizer statuses, in turn
HATCH = "///"


def applies(cfg: ExperimentConfig) -> bool:
    """A two-axis grid sweep that runs the optimizer: the sweeps this map is for."""
    sw = cfg.sweep
    return len(sw.axes) == 2 and sw.grid and "optimizer" in sw.stages


def failure_token(row: Row) -> str:
    """"ok", or why a point failed: the optimizer's status (e.g. Invalid_Step),
    validation_rejected, no_passive_gait, error (an exception), missing (not
    computed), failed (anything else)."""
    status = row.get("status")
    if status == "ok":
        return "ok"
    if status in ("error", "missing"):
        return str(status)
    if row.get("passive/status") == "failed":
        return "no_passive_gait"
    if row.get("opt/success") is False:
        return str(row.get("opt/status") or "optimizer_failed")
    if row.get("validate/ok") is False:
        return "validation_rejected"
    return "failed"


def _number(row: Row, name: str) -> float:
    v = row.get(name)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None else math.nan


def _limit_active(row: Row, keys: Sequence[str]) -> bool | None:
    """The swept constraint binds at this (successful) point's optimum; None when no
    swept key is a constraint with an activity flag."""
    flag = next((ACTIVE_FLAG[k] for k in keys if k in ACTIVE_FLAG), None)
    return None if flag is None else bool(row.get(f"opt/active/{flag}", False))


def metrics(rows: Sequence[Row], keys: Sequence[str]) -> dict[str, Any]:
    """map/* metrics of the points (module docstring)."""
    tokens = [failure_token(r) for r in rows]
    ok = [r for r, t in zip(rows, tokens) if t == "ok"]
    n = len(rows)
    m: dict[str, Any] = {"map/points": n, "map/succeeded": len(ok), "map/failed": n - len(ok),
                         "map/success_fraction": len(ok) / n if n else math.nan}
    for token, count in sorted(Counter(t for t in tokens if t != "ok").items()):
        m[f"map/status/{token}"] = count
    if "slope_deg" in keys:
        cases = BySlopeSection()  # only its slope -> case rule
        for case in ("downhill", "level", "uphill"):
            inside = [t for r, t in zip(rows, tokens) if cases.case(float(r["slope_deg"]))[0] == case]
            if inside:
                m[f"map/{case}/points"] = len(inside)
                m[f"map/{case}/succeeded"] = sum(t == "ok" for t in inside)
    if any(k in ACTIVE_FLAG for k in keys):
        m["map/limit_active"] = sum(bool(_limit_active(r, keys)) for r in ok)
    m["map/at_max_step_period"] = sum(bool(r.get("opt/active/max_step_period")) for r in ok)
    rho = np.array([_number(r, "opt/max_multiplier") for r in ok])
    m["map/open_loop_stable"] = int(np.sum(rho < 1.0))
    m["map/open_loop_unstable"] = int(np.sum(rho >= 1.0))
    return m


def _edges(v: Sequence[float]) -> np.ndarray:
    """Cell edges around sorted centres v (half-way between neighbours)."""
    v = np.asarray(v, float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.r_[v[0] - (mid[0] - v[0]), mid, v[-1] + (v[-1] - mid[-1])]


def grid(rows: Sequence[Row], keys: Sequence[str]) -> dict[str, Any]:
    """The rows on the (y, x) grid: ``xs``, ``ys`` (sorted swept values of keys[0]
    and keys[1]), ``token`` (ny, nx) object array (None where no point), and float
    arrays (NaN where the point failed or has no value) ``objective``,
    ``step_period``, ``max_multiplier``, with ``objective_name`` (ny, nx),
    ``limit_active`` (ny, nx, None without a swept constraint) and
    ``at_period_bound`` (ny, nx) bool, the step period at the optimizer's upper
    bound (``opt/active/max_step_period``: the slowest step allowed, a gait that
    would rather not step)."""
    xs = sorted({float(r[keys[0]]) for r in rows})
    ys = sorted({float(r[keys[1]]) for r in rows})
    shape = (len(ys), len(xs))
    out: dict[str, Any] = {"xs": xs, "ys": ys, "token": np.full(shape, None, dtype=object),
                           "objective_name": np.full(shape, None, dtype=object),
                           "limit_active": np.full(shape, None, dtype=object),
                           "at_period_bound": np.zeros(shape, dtype=bool)}
    for name in ("objective", "step_period", "max_multiplier"):
        out[name] = np.full(shape, np.nan)
    for r in rows:
        iy, ix = ys.index(float(r[keys[1]])), xs.index(float(r[keys[0]]))
        token = failure_token(r)
        out["token"][iy, ix] = token
        out["objective_name"][iy, ix] = r.get("opt/objective_name")
        if token != "ok":  # a failed solve's numbers are its last iterate's: never drawn
            continue
        out["objective"][iy, ix] = _number(r, "opt/objective")
        out["step_period"][iy, ix] = _number(r, "opt/step_period_s")
        out["max_multiplier"][iy, ix] = _number(r, "opt/max_multiplier")
        out["limit_active"][iy, ix] = _limit_active(r, keys)
        out["at_period_bound"][iy, ix] = bool(r.get("opt/active/max_step_period", False))
    return out


def _case_note(cfg: ExperimentConfig, names: set[str]) -> str:
    """Which objective each slope case minimizes, for the effort panel's title."""
    if "slope_deg" not in [a.key for a in cfg.sweep.axes] or len(names) < 2:
        return " / ".join(OBJECTIVES.get(n, (n,))[0] for n in sorted(names))
    groups: list[tuple[list[str], str]] = []  # neighbouring cases with the same setting share one entry
    for case in ("uphill", "level", "downhill"):
        c = getattr(cfg.sweep.by_slope, case)
        obj = OBJECTIVES.get(c.objective or cfg.optimizer.objective, ("?",))[0]
        speed = c.speed_m_s if c.speed_m_s is not None else cfg.optimizer.speed_m_s
        what = obj + (f" at {speed:g} m/s" if speed is not None else "")
        if groups and groups[-1][1] == what:
            groups[-1][0].append(case)
        else:
            groups.append(([case], what))
    return ", ".join(f"{' and '.join(cases)} {what}" for cases, what in groups)


def figure(rows: Sequence[Row], keys: Sequence[str], cfg: ExperimentConfig, path: Path) -> Path | None:
    """Write feasibility_map.png (module docstring) to ``path``; None without points."""
    import matplotlib.pyplot as plt

    fig = make_figure(rows, keys, cfg)
    if fig is None:
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


DPI = 110


def _log_ticks(lo: float, hi: float, norm) -> list[float]:
    """Round |multiplier| ticks in [lo, hi], 1 always, none closer than 7 % of the
    colour bar to the last one kept (the bar is split at 1, so the ticks crowd)."""
    candidates = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1, 1.5, 2, 3, 5, 10, 20, 50, 100, 200, 500, 1000]
    kept: list[float] = []
    for t in [1.0] + [t for t in candidates if lo <= t <= hi and t != 1]:
        if all(abs(float(norm(math.log10(t))) - float(norm(math.log10(k)))) >= 0.07 for k in kept):
            kept.append(t)
    return sorted(kept)


def _fmt_effort(v: float) -> str:
    # below 1e-6 the optimum is torque-free (the passive gait): its 1e-20 is round-off
    return "0" if abs(v) < 1e-6 else f"{v:.2g}" if abs(v) < 0.1 else f"{v:.3g}"


def make_figure(rows: Sequence[Row], keys: Sequence[str], cfg: ExperimentConfig):
    """The map's matplotlib Figure (module docstring), or None without points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.colors as mcolors
    import matplotlib.lines as mlines
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt

    if not rows or len(keys) != 2:
        return None
    g = grid(rows, keys)
    xs, ys = g["xs"], g["ys"]
    X, Y = _edges(xs), _edges(ys)
    tokens = g["token"]
    present = tokens != None  # noqa: E711 (elementwise on an object array)
    n_ok, n_all = int(np.sum(tokens == "ok")), int(np.sum(present))
    failures = sorted({t for t in tokens.ravel() if t not in (None, "ok")})
    others = iter(OTHER_FAILURES * 4)
    fail_colour = {t: FAILURE_COLOURS.get(t) or next(others) for t in failures}
    names_by_column = [next((n for n in g["objective_name"][:, ix] if n), None) for ix in range(len(xs))]
    switches = [X[ix] for ix in range(1, len(xs)) if names_by_column[ix] and names_by_column[ix - 1]
                and names_by_column[ix] != names_by_column[ix - 1]]
    bound_cells = list(zip(*np.nonzero(g["at_period_bound"])))

    fig, axes = plt.subplots(2, 2, figsize=(14.5, 10.8), constrained_layout=True)
    ax_ok, ax_eff, ax_T, ax_rho = axes.ravel()

    def cell(ax, ix, iy, face, hatch=None, edge="#8c8c8c"):
        ax.add_patch(mpatches.Rectangle((X[ix], Y[iy]), X[ix + 1] - X[ix], Y[iy + 1] - Y[iy], facecolor=face,
                                        edgecolor=edge, hatch=hatch, linewidth=0.0))

    def failed_cells(ax):
        for iy, ix in zip(*np.nonzero(present & (tokens != "ok"))):
            cell(ax, ix, iy, C_FAILED, HATCH)

    def annotate(ax, Z, fmt, mesh, transform=lambda v: v):
        """Each value in its cell, white on a dark cell colour, else black; ``transform``
        maps a value to the mesh's colour coordinate."""
        for iy, ix in zip(*np.nonzero(np.isfinite(Z))):
            rgba = mesh.cmap(mesh.norm(transform(Z[iy, ix])))
            dark = 0.299 * rgba[0] + 0.587 * rgba[1] + 0.114 * rgba[2] < 0.5
            ax.text(xs[ix], ys[iy], fmt(Z[iy, ix]), ha="center", va="center", fontsize=7,
                    color="white" if dark else "black")

    def outline_bound(ax):
        for iy, ix in bound_cells:
            ax.add_patch(mpatches.Rectangle((X[ix], Y[iy]), X[ix + 1] - X[ix], Y[iy + 1] - Y[iy], fill=False,
                                            edgecolor="k", linewidth=1.6, linestyle=":"))

    def linear_map(ax, Z, cmap: str, label: str, fmt) -> None:
        """Z's finite cells coloured on a linear scale over their range, with a colour
        bar and the values written in the cells."""
        finite = Z[np.isfinite(Z)]
        norm = mcolors.Normalize(vmin=float(finite.min()), vmax=max(float(finite.max()), float(finite.min()) + 1e-9))
        mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(Z), cmap=plt.get_cmap(cmap), norm=norm, shading="flat")
        fig.colorbar(mesh, ax=ax, pad=0.01, fraction=0.05).set_label(label, fontsize=8.5)
        annotate(ax, Z, fmt, mesh)

    def frame(ax, title, handles):
        ax.set_xlim(X[0], X[-1])
        ax.set_ylim(Y[0], Y[-1])
        ax.set_xticks(xs, [f"{v:g}" for v in xs])
        ax.set_yticks(ys, [f"{v:g}" for v in ys])
        ax.set_xlabel(LABELS.get(keys[0], keys[0]))
        ax.set_ylabel(LABELS.get(keys[1], keys[1]))
        ax.set_title(title, fontsize=10.5)
        for x in switches:  # the objective changes between these columns (sweep.by_slope)
            ax.axvline(x, color="k", lw=1.4, ls="--")
        if handles:
            ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=2, fontsize=8,
                      frameon=False)

    names = {n for n in g["objective_name"].ravel() if n}
    switch_line = mlines.Line2D([], [], color="k", lw=1.4, ls="--",
                                label=f"objective changes here ({_case_note(cfg, names)})")
    period_hi = 2 * math.pi * math.sqrt(cfg.walker.leg_length / cfg.walker.gravity)
    bound_patch = mpatches.Patch(fill=False, edgecolor="k", linestyle=":", linewidth=1.6,
                                 label=f"step period at the optimizer's upper bound ({period_hi:.2f} s)")
    fail_patch = mpatches.Patch(facecolor=C_FAILED, hatch=HATCH, edgecolor="#8c8c8c",
                                label="failed: no valid gait (why: success map)")

    # --- success
    active_known = any(v is not None for v in g["limit_active"].ravel())
    for iy, ix in zip(*np.nonzero(present)):
        t = tokens[iy, ix]
        if t == "ok":
            cell(ax_ok, ix, iy, C_OK_ACTIVE if (g["limit_active"][iy, ix] or not active_known) else C_OK_FREE)
        else:
            cell(ax_ok, ix, iy, fail_colour[t], "xx", edge="#404040")
    handles = []
    if active_known:
        limit = LABELS.get(keys[1], keys[1]).split(" on ")[0].split(" [")[0]
        handles += [mpatches.Patch(color=C_OK_ACTIVE, label=f"valid gait, {limit} active"),
                    mpatches.Patch(color=C_OK_FREE, label=f"valid gait, {limit} not reached")]
    else:
        handles.append(mpatches.Patch(color=C_OK_ACTIVE, label="valid gait"))
    counts = Counter(t for t in tokens.ravel() if t not in (None, "ok"))
    handles += [mpatches.Patch(facecolor=fail_colour[t], hatch="xx", edgecolor="#404040",
                               label=f"failed: {t.replace('_', ' ')} ({counts[t]})") for t in failures]
    frame(ax_ok, "success: does the optimizer find a valid step?", handles)

    # --- effort, one colour bar per objective
    failed_cells(ax_eff)
    for name in sorted(names, key=lambda n: list(OBJECTIVES).index(n) if n in OBJECTIVES else 9):
        Z = np.where(g["objective_name"] == name, g["objective"], np.nan).astype(float)
        if not np.any(np.isfinite(Z)):
            continue
        _, clabel, cmap = OBJECTIVES.get(name, (name, name, "viridis"))
        linear_map(ax_eff, Z, cmap, clabel, _fmt_effort)
    outline_bound(ax_eff)
    frame(ax_eff, "where the compensation gets expensive: effort at the optimum (0: torque-free)", [])

    # --- step period
    failed_cells(ax_T)
    Z = g["step_period"]
    if np.any(np.isfinite(Z)):
        linear_map(ax_T, Z, "cividis", "step period [s]", lambda v: f"{v:.2f}")
    outline_bound(ax_T)
    frame(ax_T, "step period (paper: stride period) of the optimized gait", [])

    # --- open-loop max |multiplier|, log scale centred on 1
    failed_cells(ax_rho)
    Z = g["max_multiplier"]
    if np.any(np.isfinite(Z)):
        finite = Z[np.isfinite(Z)]
        lo, hi = min(float(finite.min()), 0.99), max(float(finite.max()), 1.01)
        norm = mcolors.TwoSlopeNorm(vmin=math.log10(max(lo, 1e-3)), vcenter=0.0, vmax=math.log10(hi))
        with np.errstate(invalid="ignore", divide="ignore"):
            mesh = ax_rho.pcolormesh(X, Y, np.ma.masked_invalid(np.log10(Z)), cmap=plt.get_cmap("RdBu_r"), norm=norm,
                                     shading="flat")
        cb = fig.colorbar(mesh, ax=ax_rho, pad=0.01, fraction=0.05)
        ticks = _log_ticks(lo, hi, norm)
        cb.set_ticks([math.log10(t) for t in ticks], labels=[f"{t:g}" for t in ticks])
        cb.set_label("max |multiplier| of the step map [-], log scale", fontsize=8.5)
        annotate(ax_rho, Z, lambda v: f"{v:.2g}" if v < 10 else f"{v:.0f}", mesh, math.log10)
    outline_bound(ax_rho)
    frame(ax_rho, "where it gets unstable: open-loop max |multiplier| (feedforward torques alone)",
          [mpatches.Patch(color=plt.get_cmap("RdBu_r")(0.15), label="open-loop stable (< 1)"),
           mpatches.Patch(color=plt.get_cmap("RdBu_r")(0.85), label="open-loop unstable (> 1)")])
    shared = ([fail_patch] if failures else []) + ([switch_line] if switches else []) + (
        [bound_patch] if bound_cells else [])
    if shared:
        fig.legend(handles=shared, loc="outside lower center", ncol=len(shared), fontsize=8.5, frameon=False)

    what = " against ".join(LABELS.get(k, k).split(" [")[0] for k in reversed(keys))
    fig.suptitle(f"{cfg.name}: {what}, one optimized step per cell; {n_ok} of {n_all} points give a valid gait",
                 fontsize=12)
    return fig
