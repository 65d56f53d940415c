"""``python -m experiments compare RUN_A RUN_B [RUN_C ...]``: what changed between runs.

Every run after the first is compared with the first (the reference):

* **Metrics.** ``metrics.json`` of each run (``summary.json`` of a ``sweep``
  directory), name by name. A numeric change is ranked by its relative size
  ``|b - a| / |a|`` (infinite when ``a = 0``); a change of a string, a bool or a
  null (``opt/status``, ``mujoco/open_loop/status``) and a metric that only one run
  has are listed first, as the largest changes of all. Timings (``*_time_s``;
  not the simulated ``fall_time_s``) and ``run/dir`` are left out, as ``check``
  leaves them out. A change beyond the
  default tolerance ``check`` gives its name (``experiments.baseline.DEFAULT_RULES``)
  is marked ``*``. A change at round-off level (both values within that tolerance's
  absolute part of zero: a defect of 3e-16 against 4e-16, whose relative change
  means nothing) is counted but not listed unless ``--all``.
* **Sweeps.** A directory with ``sweep.csv`` (a ``run`` of a config with a sweep
  section, or a ``sweep`` directory) is compared point by point: points are matched
  by their swept values (the columns without a ``/``, such as ``slope_deg``), and
  each (point, metric) pair is one row, ``[slope_deg=1] passive/step_period_s``.
* **Figure** (``--out``, default ``compare.png``): the optimized step of every run
  overlaid (angles, rates and normalized torques against the percent of the step
  period, from ``trajectories.npz``), and the phase portrait of one leg through
  stance then swing, with both impact jumps drawn dotted. A run without an
  optimized gait draws its passive limit cycle instead; a run with neither is left
  out of the figure, and no figure is written when no run has one.

A run against itself reports "no differences". Bad input (fewer than two runs, a
missing directory, a directory that holds no run, a run cut short before its
metrics were written) exits 2 with a message and no traceback. A failed run
(``<dir>.failed``, whose ``metrics.json`` is complete) is compared, with a note:
what changed in it is usually the question.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from experiments import baseline as bl

EXIT_OK, EXIT_BAD_INPUT = 0, 2
# sweep.csv bookkeeping columns that are neither swept values nor metrics.
_SWEEP_META = ("point", "chain", "status", "reason", "seed", "config_hash")
# Bookkeeping of a sweep row that is not a result (the seed follows from the config hash).
_SWEEP_SKIP = ("seed", "config_hash", "chain", "point")


class CompareError(ValueError):
    """Input that cannot be compared (exit code 2)."""


@dataclass(frozen=True)
class Run:
    """One run or sweep directory, as read from disk."""

    path: Path
    metrics: dict[str, Any]
    points: dict[str, dict[str, Any]] = field(default_factory=dict)  # point label -> its sweep.csv row
    note: str = ""  # why the run deserves a caveat (failed, missing sweep points)


@dataclass(frozen=True)
class Change:
    """One metric (or sweep point and metric) that differs between the reference and a run."""

    name: str
    a: Any  # reference value (None: missing or null)
    b: Any
    rel: float  # |b - a| / |a|; inf for a change from 0, a non-numeric change or a missing metric
    beyond_tolerance: bool  # outside the default tolerance `check` gives this name
    missing: str = ""  # "only in A" / "only in B"
    round_off: bool = False  # both values within the name's absolute tolerance of zero (defects, violations)


@dataclass(frozen=True)
class Comparison:
    """Every change of one run against the reference, largest first."""

    changes: tuple[Change, ...]  # all of them, round-off ones included
    compared: int  # number of names compared (timings excluded)

    @property
    def significant(self) -> tuple[Change, ...]:
        """The changes above round-off level (the table's rows without --all)."""
        return tuple(c for c in self.changes if not c.round_off)


# ----------------------------------------------------------------------------- reading


def _read_json_object(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise CompareError(f"{path}: cannot read: {err}") from None
    except ValueError as err:
        raise CompareError(f"{path}: not valid JSON (truncated or corrupt?): {err}") from None
    if not isinstance(data, dict):
        raise CompareError(f"{path}: expected a JSON object of metrics, got a {type(data).__name__}")
    return data


def _cell(text: str) -> Any:
    """A sweep.csv cell as the value it was written from: '' -> None, bools, ints, floats, text."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_sweep(path: Path) -> dict[str, dict[str, Any]]:
    """Rows of a sweep.csv by point label, e.g. ``slope_deg=1``: the swept values are
    the columns whose name has no ``/`` (metric names always have one) and is not
    bookkeeping; with none, the row number labels the point."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise CompareError(f"{path}: cannot read: {err}") from None
    points: dict[str, dict[str, Any]] = {}
    for k, raw in enumerate(rows):
        row = {name: _cell(v or "") for name, v in raw.items() if name is not None}
        axes = [n for n in row if "/" not in n and n not in _SWEEP_META and not bl.default_tolerance(n).get("ignore")]
        label = ", ".join(f"{n}={row[n]:g}" if isinstance(row[n], float) else f"{n}={row[n]}" for n in axes)
        label = label or f"point {k}"
        if label in points:  # two points with the same swept values (should not happen): keep both
            label = f"{label} #{k}"
        points[label] = {n: v for n, v in row.items() if n not in axes and n not in _SWEEP_SKIP}
    return points


def _parent_hint(path: Path) -> str:
    """'; it holds runs: a, b' when ``path`` is a folder of run directories."""
    try:
        kids = sorted(p.name for p in path.iterdir() if p.is_dir() and (p / "metrics.json").is_file())
    except OSError:
        return ""
    if not kids:
        return ""
    more = f" and {len(kids) - 3} more" if len(kids) > 3 else ""
    return f"; it holds run directories ({', '.join(kids[:3])}{more}): give one of them"


def load_run(path: str | Path) -> Run:
    """A run (metrics.json) or sweep (sweep.csv, summary.json) directory; CompareError
    saying what is wrong with any other path."""
    p = Path(path)
    if not p.exists():
        raise CompareError(f"{p}: no such run directory")
    if not p.is_dir():
        raise CompareError(f"{p}: not a directory (give a run directory, the one holding metrics.json)")
    name = p.resolve().name
    mfile, sfile, csv_file = p / "metrics.json", p / "summary.json", p / "sweep.csv"
    if not mfile.is_file() and not sfile.is_file():
        if name.endswith(".interrupted"):
            raise CompareError(f"{p}: an interrupted run (see interrupted.txt): it stopped before its metrics were "
                               "written, so there is nothing to compare")
        if name.startswith(".") and ".partial-" in name:
            raise CompareError(f"{p}: a partial run (killed, or still running): it has no metrics.json yet")
        if name.endswith(".failed"):
            raise CompareError(f"{p}: a failed run that wrote no metrics.json (see error.txt)")
        raise CompareError(f"{p}: not a run directory (no metrics.json, nor sweep.csv and summary.json)"
                           + _parent_hint(p))
    metrics = _read_json_object(mfile if mfile.is_file() else sfile)
    points = read_sweep(csv_file) if csv_file.is_file() else {}
    notes = []
    if name.endswith(".failed") or metrics.get("run/status") not in (None, "ok"):
        reason = metrics.get("run/reason") or metrics.get("run/failed_stages") or "see error.txt"
        notes.append(f"a failed run ({reason})")
    if metrics.get("sweep/missing_points"):
        notes.append(f"{metrics['sweep/missing_points']} sweep points missing")
    return Run(p, metrics, points, "; ".join(notes))


# ----------------------------------------------------------------------------- comparing


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _change(name: str, a: Any, b: Any, tol_name: str) -> Change | None:
    """The change from a to b, or None when they are equal (NaN equals NaN here)."""
    if _number(a) and _number(b):
        if a == b:
            return None
        diff = abs(float(b) - float(a))
        rel = diff / abs(float(a)) if a != 0 else math.inf
        tol = bl.default_tolerance(tol_name)
        floor = float(tol.get("abs", 0.0))
        allowed = floor + float(tol.get("rel", 0.0)) * abs(float(a))
        # A quantity that is noise in both runs (a defect of 3e-16 against 4e-16)
        # changes by large relative amounts that mean nothing.
        return Change(name, a, b, rel, diff > allowed, round_off=max(abs(a), abs(b)) <= floor)
    if a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
        return None
    return Change(name, a, b, math.inf, True)


def compare_metrics(a: dict[str, Any], b: dict[str, Any], prefix: str = "",
                    tol_names: dict[str, str] | None = None) -> tuple[list[Change], int]:
    """Changes from ``a`` to ``b`` (metric maps), timings excluded, and the number of
    names compared. ``prefix`` goes before each name in the rows."""
    changes, compared = [], 0
    for name in sorted(set(a) | set(b)):
        if bl.default_tolerance(name).get("ignore"):
            continue
        compared += 1
        row = f"{prefix}{name}"
        if name not in b:
            changes.append(Change(row, a[name], None, math.inf, True, "only in A"))
        elif name not in a:
            changes.append(Change(row, None, b[name], math.inf, True, "only in B"))
        else:
            c = _change(row, a[name], b[name], name)
            if c is not None:
                changes.append(c)
    return changes, compared


def _rank(c: Change) -> tuple:
    """Sort key, largest change first: missing and non-numeric changes, then by
    relative change, then by absolute difference."""
    numeric = _number(c.a) and _number(c.b)
    diff = abs(float(c.b) - float(c.a)) if numeric else math.inf
    return (numeric, -c.rel, -diff, c.name)


def compare(ref: Run, run: Run) -> Comparison:
    """Every change of ``run`` against ``ref``: metrics, then each sweep point's."""
    changes, compared = compare_metrics(ref.metrics, run.metrics)
    for label in sorted(set(ref.points) | set(run.points)):
        if label not in run.points:
            changes.append(Change(f"[{label}]", "point", None, math.inf, True, "only in A"))
            compared += 1
        elif label not in ref.points:
            changes.append(Change(f"[{label}]", None, "point", math.inf, True, "only in B"))
            compared += 1
        else:
            more, n = compare_metrics(ref.points[label], run.points[label], prefix=f"[{label}] ")
            changes += more
            compared += n
    return Comparison(tuple(sorted(changes, key=_rank)), compared)


# ----------------------------------------------------------------------------- the table


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _fmt_rel(c: Change, ref_tag: str = "A", tag: str = "B") -> str:
    if c.missing:  # "only in A" / "only in B", in the tags of the table
        return f"only in {ref_tag}" if c.missing == "only in A" else f"only in {tag}"
    if not (_number(c.a) and _number(c.b)):
        return "changed"
    if math.isinf(c.rel):
        return "from 0"
    return f"{100.0 * c.rel:+.3g}%" if c.b >= c.a else f"{-100.0 * c.rel:.3g}%"


def table(comp: Comparison, ref_tag: str = "A", tag: str = "B", show_all: bool = False, top: int | None = None,
          width: int = 48) -> str:
    """The comparison as text: one row per change, largest first, ``*`` marking a
    change beyond `check`'s default tolerance; changes at round-off level are only
    counted, unless ``show_all``."""
    if not comp.changes:
        return f"no differences ({comp.compared} metrics compared; timings ignored)"
    shown = list(comp.changes if show_all else comp.significant)
    hidden = len(comp.changes) - len(comp.significant)
    beyond = sum(c.beyond_tolerance for c in comp.changes)
    lines = []
    if shown:
        cut = shown[:top] if top else shown
        rows = [("metric", ref_tag, tag, f"{tag} - {ref_tag}", "change", "")]
        for c in cut:
            diff = _fmt(float(c.b) - float(c.a)) if _number(c.a) and _number(c.b) else ""
            star = "*" if c.beyond_tolerance else ""
            rows.append((c.name, _fmt(c.a), _fmt(c.b), diff, _fmt_rel(c, ref_tag, tag), star))
        widths = [min(max(len(r[i]) for r in rows), width if i == 0 else 24) for i in range(len(rows[0]))]
        for k, r in enumerate(rows):
            cells = [r[0][: widths[0]].ljust(widths[0])] + [s[:24].rjust(w) for s, w in zip(r[1:], widths[1:])]
            lines.append("  ".join(cells).rstrip())
            if k == 0:
                lines.append("  ".join("-" * w for w in widths))
        if top and len(shown) > top:
            lines.append(f"... {len(shown) - top} more (--top 0 lists all)")
    summary = (f"{len(comp.changes) - hidden} of {comp.compared} metrics differ, {beyond} of them beyond check's "
               "default tolerances (*)")
    if hidden:
        verb = "differs" if hidden == 1 else "differ"
        summary += (f"; {hidden} more {verb} at round-off level (both values within their absolute tolerance of "
                    f"zero{'' if show_all else ': --all lists them'})")
    lines.append(summary)
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the figure


@dataclass(frozen=True)
class Profile:
    """One gait of a run for the overlay: samples over one step, or over n steps
    in sequence for an n-step gait.

    pct: (M,) percent of the gait's period; x: (M, 4) [rad, rad, rad/s, rad/s] in
    the roles of each step (stance, swing); u: (M, 2) normalized torques
    (tau_A, tau_H) / (M_H L^2) [rad/s^2]; leg: (K, 2) angle and rate of the leg that is
    the stance leg of the first step, through stance then swing [rad, rad/s];
    jumps: indices into ``leg`` after which an impact jump comes (the last one
    closes the cycle)."""

    what: str
    pct: np.ndarray
    x: np.ndarray
    u: np.ndarray
    leg: np.ndarray
    jumps: tuple[int, ...]


def _steps_of(t: np.ndarray, x: np.ndarray, u: np.ndarray):
    """Per-step arrays of an optimized gait: (N+1,) one step or (n, N+1) n steps."""
    if x.ndim == 2:
        return [t], [x], [u]
    return list(t), list(x), list(u)


def profile(npz: Any) -> Profile | None:
    """The optimized gait of a run's trajectories.npz, or its passive cycle, or None."""
    if "opt_x" in npz and np.all(np.isfinite(npz["opt_x"])):
        ts, xs, us = _steps_of(np.asarray(npz["opt_t"]), np.asarray(npz["opt_x"]),
                               np.asarray(npz["opt_u_normalized"]))
        what = "optimized"
    elif "passive_cycle_x" in npz:
        # The passive cycle, split at its strikes (where the stance leg changes).
        t, x, stance = (np.asarray(npz[k]) for k in ("passive_cycle_t", "passive_cycle_x",
                                                      "passive_cycle_stance_leg"))
        cuts = np.nonzero(np.diff(stance) != 0)[0] + 1
        ts, xs = np.split(t, cuts), np.split(x, cuts)
        us = [np.zeros((len(a), 2)) for a in ts]
        what = "passive cycle"
        # It holds 2n steps for an odd n (one leg's full cycle): the profile shows the gait's n.
        n = len(npz["passive_gait_states"]) if "passive_gait_states" in npz else (
            2 if "passive_stride_states" in npz else 1)
        return _assemble(what, ts[:n], xs[:n], us[:n], xs)
    else:
        return None
    return _assemble(what, ts, xs, us, xs)


def _assemble(what: str, ts: list, xs: list, us: list, cycle: list) -> Profile:
    """A Profile of steps (ts, xs, us) and the leg path over the steps ``cycle``."""
    offset, pcts = 0.0, []
    for t in ts:
        pcts.append(offset + (t - t[0]))
        offset += t[-1] - t[0]
    pct = 100.0 * np.concatenate(pcts) / offset
    # Legs alternate roles at each strike: the first step's stance leg is the swing
    # leg of the second. A one-step (symmetric) gait's second step is its first with
    # the legs exchanged, so its swing columns are that leg's swing.
    legs, jumps, n = [], [], 0
    seq = [(cycle[k], k % 2) for k in range(len(cycle))] if len(cycle) > 1 else [(cycle[0], 0), (cycle[0], 1)]
    for xk, swing in seq:
        legs.append(xk[:, [1, 3]] if swing else xk[:, [0, 2]])
        n += len(xk)
        jumps.append(n - 1)
    return Profile(what, pct, np.concatenate(xs), np.concatenate(us), np.concatenate(legs), tuple(jumps))


def _load_profile(run: Run) -> Profile | None:
    path = run.path / "trajectories.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path) as npz:
            return profile(npz)
    except (OSError, ValueError, KeyError):
        return None  # an unreadable file only costs the run its curves


def figure(runs: list[Run], tags: list[str], path: Path) -> list[str] | None:
    """Overlay of the runs' step profiles and phase portraits in ``path`` (PNG);
    returns the tags of the runs drawn, or None (nothing written) when none has a gait."""
    profiles = [(tag, run, _load_profile(run)) for tag, run in zip(tags, runs)]
    profiles = [(tag, run, p) for tag, run, p in profiles if p is not None]
    if not profiles:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12.0, 7.6))
    grid = fig.add_gridspec(3, 2, width_ratios=[1.25, 1.0])
    ax_ang, ax_rate, ax_tau = (fig.add_subplot(grid[k, 0]) for k in range(3))
    ax_phase = fig.add_subplot(grid[:, 1])
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (tag, run, p) in enumerate(profiles):
        c = colors[k % len(colors)]
        lw = max(2.8 - 0.6 * k, 1.0)  # the reference widest, so that identical curves stay visible
        period = run.metrics.get("opt/step_period_s" if p.what == "optimized" else "passive/step_period_s")
        when = f", T = {period:.4g} s" if _number(period) else ""
        name = f"{tag}: {run.path.name} ({p.what}{when}, {len(p.x)} samples)"
        deg = np.rad2deg(p.x)
        ax_ang.plot(p.pct, deg[:, 0], color=c, lw=lw, label=rf"{tag} $\theta_S$")
        ax_ang.plot(p.pct, deg[:, 1], color=c, lw=lw, ls="--", label=rf"{tag} $\theta_N$")
        ax_rate.plot(p.pct, deg[:, 2], color=c, lw=lw, label=rf"{tag} $\dot\theta_S$")
        ax_rate.plot(p.pct, deg[:, 3], color=c, lw=lw, ls="--", label=rf"{tag} $\dot\theta_N$")
        ax_tau.plot(p.pct, p.u[:, 0], color=c, lw=lw, label=rf"{tag} ankle $\tau_A$")
        ax_tau.plot(p.pct, p.u[:, 1], color=c, lw=lw, ls="--", label=rf"{tag} hip $\tau_H$")
        leg = np.rad2deg(p.leg)
        start = 0
        for j, end in enumerate(p.jumps):
            ax_phase.plot(leg[start : end + 1, 0], leg[start : end + 1, 1], color=c, lw=lw, marker=".", ms=4,
                          label=name if j == 0 else None)
            nxt = leg[(end + 1) % len(leg)]  # the impact: same angle, the rate jumps
            ax_phase.plot([leg[end, 0], nxt[0]], [leg[end, 1], nxt[1]], color=c, lw=0.9, ls=":")
            start = end + 1
    ax_ang.set_ylabel("angle [deg]")
    ax_rate.set_ylabel("rate [deg/s]")
    ax_tau.set_ylabel(r"torque / $M_H L^2$ [rad/s$^2$]")
    ax_tau.set_xlabel("percent of the step (paper: stride) period")
    ax_ang.set_title("Step profiles (solid: stance leg, dashed: swing leg / hip)", fontsize=10)
    for a in (ax_ang, ax_rate, ax_tau):
        a.grid(alpha=0.3)
        a.legend(fontsize=7, ncol=len(profiles), loc="best")
    ax_phase.axhline(0, color="k", lw=0.5)
    ax_phase.axvline(0, color="k", lw=0.5)
    ax_phase.set_xlabel("leg angle from slope normal [deg]")
    ax_phase.set_ylabel("leg angular velocity [deg/s]")
    ax_phase.set_title("Phase portrait of one leg, stance then swing\n(dotted: the two impact jumps)", fontsize=10)
    ax_phase.grid(alpha=0.3)
    ax_phase.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, -0.22), ncol=1, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return [tag for tag, _, _ in profiles]


# ----------------------------------------------------------------------------- the command


def add_parser(sub) -> None:
    """The ``compare`` subcommand (hooked into experiments.cli)."""
    c = sub.add_parser("compare", help="table of metric differences between runs, and an overlay figure",
                       description="Compare every run with the first: the metrics that changed, largest relative "
                       "change first (* beyond check's default tolerance; timings left out; round-off-level changes "
                       "only counted unless --all), sweep directories point by point, and a figure overlaying the "
                       "runs' optimized steps and phase portraits. Exit 2 on bad input.")
    c.add_argument("runs", nargs="*", metavar="RUN_DIR", help="two or more run or sweep directories; each is "
                   "compared with the first")
    c.add_argument("--out", default="compare.png", metavar="FILE", help="overlay figure (default compare.png)")
    c.add_argument("--no-figure", action="store_true", help="only the table")
    c.add_argument("--all", action="store_true", help="list the changes at round-off level too")
    c.add_argument("--top", type=int, default=0, metavar="N", help="list at most N changes per run (0: all)")


def _tags(n: int) -> list[str]:
    return [chr(ord("A") + k) if k < 26 else f"R{k}" for k in range(n)]


def run_compare(paths: list[str], out: str | None, show_all: bool = False, top: int = 0) -> str:
    """The report of ``compare`` as text (and the figure at ``out`` unless None);
    CompareError for bad input, before anything is written."""
    if len(paths) < 2:
        got = "none" if not paths else f"only {paths[0]}"
        raise CompareError(f"compare needs at least two run directories (got {got})")
    if top < 0:
        raise CompareError(f"--top {top}: expected 0 (all) or a positive count")
    out_path = Path(out) if out is not None else None
    if out_path is not None:
        if out_path.suffix.lower() != ".png":
            raise CompareError(f"--out {out}: expected a .png file name")
        if out_path.is_dir() or not out_path.parent.is_dir():
            raise CompareError(f"--out {out}: " + ("is a directory" if out_path.is_dir() else
                                                   f"directory {out_path.parent} does not exist"))
    runs = [load_run(p) for p in paths]
    tags = _tags(len(runs))
    lines = [f"{tag}: {run.path}" + (" (reference)" if k == 0 else "") + (f"  [note: {run.note}]" if run.note else "")
             for k, (tag, run) in enumerate(zip(tags, runs))]
    for tag, run in zip(tags[1:], runs[1:]):
        lines += ["", f"{tag} against {tags[0]}:", table(compare(runs[0], run), tags[0], tag, show_all, top or None)]
    if out_path is not None:
        drawn = figure(runs, tags, out_path)
        lines.append("")
        if drawn is None:
            lines.append("no figure: no run has an optimized gait or a passive cycle in trajectories.npz")
        else:
            left = [t for t in tags if t not in drawn]
            lines.append(f"figure: {out_path}" + (f" (without {', '.join(left)}: no gait)" if left else ""))
    return "\n".join(lines)


def cmd_compare(args) -> int:
    """Print the comparison; exit 2 with a message on bad input."""
    import sys

    try:
        print(run_compare(args.runs, None if args.no_figure else args.out, args.all, args.top))
    except CompareError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK
