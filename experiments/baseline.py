"""Regression baselines: metrics with per-metric tolerances, and the comparison.

A baseline file (tests/baselines/<config>.json) is::

    {"config": "configs/uphill.yaml", "overrides": ["mujoco.steps=4"],
     "metrics": {"opt/step_period_s": {"value": 0.8528, "abs": 1e-6, "rel": 1e-4}, ...}}

A number passes when |run - value| <= abs + rel * |value|; a string or bool must be
equal; ``"ignore": true`` skips a metric (timings). ``write`` picks the tolerances
from ``DEFAULT_RULES`` (first match by name pattern); edit the file by hand to
tighten or loosen one metric, and keep that edit on refresh (existing tolerances
are kept unless ``--reset-tolerances``).
"""

from __future__ import annotations

import fnmatch
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# (pattern, tolerance) in order; the first matching pattern wins.
DEFAULT_RULES: tuple[tuple[str, dict[str, Any]], ...] = (
    ("*_time_s", {"ignore": True}),
    ("run/dir", {"ignore": True}),
    ("*/iterations", {"abs": 10, "rel": 0.5}),  # IPOPT iteration counts vary with BLAS and platform
    ("*/newton_iterations", {"abs": 3, "rel": 0.0}),
    ("passive/sim/converged_step", {"abs": 2, "rel": 0.0}),
    ("*/steps_completed", {"abs": 0, "rel": 0.0}),
    ("*multiplier*", {"abs": 1e-3, "rel": 1e-3}),
    ("*/max_defect", {"abs": 1e-7, "rel": 0.0}),
    ("*/violation/*", {"abs": 1e-6, "rel": 0.0}),
    ("*state_error*", {"abs": 1e-4, "rel": 0.0}),
    ("*/step_period_error_s", {"abs": 1e-4, "rel": 0.0}),
    ("*/objective", {"abs": 1e-6, "rel": 1e-3}),
    ("*/torque_rms_*", {"abs": 1e-5, "rel": 1e-3}),
    ("*_nm", {"abs": 1e-4, "rel": 1e-3}),
    ("mujoco/*", {"abs": 1e-3, "rel": 1e-2}),
    ("*/effort_*", {"abs": 1e-6, "rel": 1e-3}),  # two-step runs: per-step effort, like the objective
    ("*", {"abs": 1e-6, "rel": 1e-5}),
)


def default_tolerance(name: str) -> dict[str, Any]:
    for pattern, tol in DEFAULT_RULES:
        if fnmatch.fnmatchcase(name, pattern):
            return dict(tol)
    return {"abs": 0.0, "rel": 0.0}  # pragma: no cover


@dataclass(frozen=True)
class Mismatch:
    name: str
    expected: Any
    got: Any
    allowed: str
    problem: str  # "out of tolerance", "missing", "differs"


def make(metrics: dict[str, Any], config: str, overrides: list[str], previous: dict | None = None,
         reset_tolerances: bool = False) -> dict:
    """Baseline mapping from a run's metrics (keeping hand-edited tolerances of ``previous``)."""
    old = (previous or {}).get("metrics", {})
    out = {}
    for name in sorted(metrics):
        tol = default_tolerance(name)
        if name in old and not reset_tolerances:
            tol = {k: v for k, v in old[name].items() if k != "value"}
        if tol.get("ignore"):
            continue
        entry = {"value": metrics[name]}
        if isinstance(metrics[name], (int, float)) and not isinstance(metrics[name], bool):
            entry.update(tol)
        out[name] = entry
    return {"config": config, "overrides": list(overrides), "metrics": out}


def load(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())


def write(path: str | Path, baseline: dict) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(baseline, indent=1) + "\n")


def compare(metrics: dict[str, Any], baseline: dict) -> list[Mismatch]:
    """Every baseline metric that the run misses or does not match."""
    bad = []
    for name, entry in baseline["metrics"].items():
        if entry.get("ignore"):
            continue
        expected = entry.get("value")
        if name not in metrics:
            bad.append(Mismatch(name, expected, None, "-", "missing"))
            continue
        got = metrics[name]
        numeric = isinstance(expected, (int, float)) and not isinstance(expected, bool)
        if numeric and isinstance(got, (int, float)) and not isinstance(got, bool):
            a, r = float(entry.get("abs", 0.0)), float(entry.get("rel", 0.0))
            allowed = a + r * abs(float(expected))
            if not (math.isfinite(got) and abs(got - expected) <= allowed):
                bad.append(Mismatch(name, expected, got, f"{allowed:.3g}", "out of tolerance"))
        elif got != expected:
            bad.append(Mismatch(name, expected, got, "equal", "differs"))
    return bad


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def table(mismatches: list[Mismatch]) -> str:
    """Readable table of the mismatches."""
    rows = [("metric", "baseline", "run", "|diff|", "allowed", "problem")]
    for m in mismatches:
        diff = "-"
        if isinstance(m.expected, (int, float)) and isinstance(m.got, (int, float)) and not isinstance(m.got, bool):
            diff = _fmt(abs(float(m.got) - float(m.expected)))
        rows.append((m.name, _fmt(m.expected), _fmt(m.got), diff, m.allowed, m.problem))
    widths = [min(max(len(r[i]) for r in rows), 60) for i in range(len(rows[0]))]
    lines = []
    for k, r in enumerate(rows):
        lines.append("  ".join(c[:60].ljust(w) for c, w in zip(r, widths)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)
