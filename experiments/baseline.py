"""Regression baselines: metrics with per-metric tolerances, and the comparison.

A baseline file (tests/baselines/<config>.json) is::

    {"config": "configs/uphill.yaml", "overrides": ["mujoco.steps=4"],
     "metrics": {"opt/step_period_s": {"value": 0.8528, "abs": 1e-6, "rel": 1e-4},
                 "opt/max_defect": {"value": 3e-16, "max": 1e-7, "why": "IPOPT tol ..."}, ...}}

Entry kinds:

* ``{"value": v, "abs": a, "rel": r}``: a number passes when |run - v| <= a + r |v|
  (a, r finite and >= 0, both optional, default 0);
* ``{"value": v}`` with a string or bool v: must be equal;
* ``{"max": m, "why": "..."}``: an upper bound, for round-off-level quantities
  (defects, violations, finite-difference errors): a number passes when it is
  finite and |run| <= m. ``value`` (optional) only records the value seen when
  the file was written; ``why`` (required) gives the error estimate behind m;
* ``{"ignore": true}``: skipped (timings).

Files are validated on ``load``: an entry that is not an object, an unknown key,
or a tolerance that is negative, NaN, infinite, null or not a number raises
BaselineError naming the file, the metric and the field.

``write`` picks the tolerances from ``DEFAULT_RULES`` (first match by name
pattern); a metric of a round-off family whose value is negligible against its
tolerance (``ROUND_OFF``) becomes a bound. Edit the file by hand to tighten or
loosen one metric, and keep that edit on refresh (existing tolerances are kept
unless ``--reset-tolerances``).
"""

from __future__ import annotations

import fnmatch
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class BaselineError(ValueError):
    """A baseline file that cannot be used (unreadable, malformed, bad tolerance)."""


# (pattern, tolerance) in order; the first matching pattern wins.
DEFAULT_RULES: tuple[tuple[str, dict[str, Any]], ...] = (
    # The simulated time of a MuJoCo fall is physics, not a timing: a fall is seen at
    # a timestep, and round-off can move each of the <= 10 strikes before it by one
    # step h = 1e-4 s (see rms_error_deg below), so it moves by <= 10 h = 1e-3 s.
    ("mujoco/*/fall_time_s", {"abs": 2e-3, "rel": 0.0}),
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
    # A MuJoCo strike lands on a timestep, and round-off (another CPU's SIMD path) can
    # move it by one step h = 1e-4 s; every later angle then moves by about h |rate|
    # <= 1e-4 s x 2 rad/s = 0.0115 deg, which is the size of these rms errors
    # themselves (measured: 0.0212 deg on one machine, 0.0182 on an AMD EPYC).
    ("mujoco/*/rms_error_deg", {"abs": 0.012, "rel": 1e-2}),
    ("mujoco/*", {"abs": 1e-3, "rel": 1e-2}),
    ("*/effort_*", {"abs": 1e-6, "rel": 1e-3}),  # two-step runs: per-step effort, like the objective
    ("*", {"abs": 1e-6, "rel": 1e-5}),
)

_IPOPT_WHY = ("IPOPT stops at tol = 1e-10 (scaled NLP error) and relaxes bounds by bound_relax_factor = 1e-8 "
              "x max(1, |bound|); the default tolerance of this family is far above both")
_PASSIVE_WHY = "zero-torque (passive) optimum: what is left is IPOPT's tol = 1e-10 on a quadratic effort"
# Families of round-off-level metrics: (pattern, why, always). A metric of one of them
# is written as {"max": its tolerance} when ``always`` (a violation or a residual is a
# bound by nature), or when its value is below ROUND_OFF_FRACTION of that tolerance
# ("value +- tol" would then only mean |run| <= tol, so say so).
ROUND_OFF: tuple[tuple[str, str, bool], ...] = (
    ("*/max_defect", "dynamics and impact residuals of a converged NLP: round-off plus " + _IPOPT_WHY, True),
    ("*/violation/*", "constraint violation of a converged NLP: " + _IPOPT_WHY, True),
    ("*/impact_link", "impact residual of a converged NLP: round-off plus " + _IPOPT_WHY, True),
    ("*multiplier_3_*", "the structural zero multiplier of the post-impact map: its computed value is the "
     "Jacobian's error (integration tolerance 1e-12) times the eigenvalue condition number (~10)", False),
    ("*torque*", _PASSIVE_WHY, False),
    ("*/objective", _PASSIVE_WHY, False),
    ("*/effort_*", _PASSIVE_WHY, False),
    ("passive/*state_error*", "a converged passive limit cycle: Newton tolerance 1e-11 and integration "
     "tolerance 1e-12", False),
    ("*symmetry_index", "a symmetric gait: the index is round-off of the two steps' equal quantities", False),
)
ROUND_OFF_FRACTION = 1e-3
# Torques a replay mode never applies: exactly zero by construction, so the bound is 0.
_NOT_APPLIED_WHY = "this replay mode applies no such torque: exactly zero by construction"
EXACT_ZERO = ("mujoco/passive/feed*_torque_*", "mujoco/open_loop/feedback_*")
_KEYS = {"value", "abs", "rel", "max", "why", "ignore"}


def is_timing(name: str) -> bool:
    """A wall-clock timing (``*_time_s`` but not the simulated ``*/fall_time_s``):
    it differs between identical runs, so checks and comparisons leave it out."""
    return bool(default_tolerance(name).get("ignore")) and name.endswith("_time_s")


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


def round_off_bound(name: str, value: Any, tol: dict[str, Any]) -> dict[str, Any] | None:
    """The bound entry {"max", "why"} for a round-off-level metric, or None."""
    if "abs" not in tol or not isinstance(value, (int, float)) or isinstance(value, bool):
        return None
    if value == 0 and any(fnmatch.fnmatchcase(name, pattern) for pattern in EXACT_ZERO):
        return {"max": 0.0, "why": _NOT_APPLIED_WHY}
    allowed = float(tol.get("abs", 0.0)) + float(tol.get("rel", 0.0)) * abs(float(value))
    for pattern, why, always in ROUND_OFF:
        if fnmatch.fnmatchcase(name, pattern) and (always or abs(float(value)) <= ROUND_OFF_FRACTION * allowed):
            return {"max": allowed, "why": why}
    return None


def make(metrics: dict[str, Any], config: str, overrides: list[str], previous: dict | None = None,
         reset_tolerances: bool = False) -> dict:
    """Baseline mapping from a run's metrics (keeping hand-edited tolerances of ``previous``)."""
    old = (previous or {}).get("metrics", {})
    out = {}
    for name in sorted(metrics):
        value = metrics[name]
        tol = default_tolerance(name)
        if name in old and not reset_tolerances:
            tol = {k: v for k, v in old[name].items() if k != "value"}
            if tol.get("ignore"):  # a hand-written "not compared", kept with its reason
                out[name] = {"value": value, **tol}
                continue
        else:
            tol = round_off_bound(name, value, tol) or tol
        if tol.get("ignore"):  # a default one (wall-clock timings): left out
            continue
        entry = {"value": value}
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            entry.update(tol)
        out[name] = entry
    return {"config": config, "overrides": list(overrides), "metrics": out}


def _tolerance(where: str, field: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise BaselineError(f"{where}: {field!r} must be a number, got {json.dumps(v)}")
    if not math.isfinite(v) or v < 0:
        raise BaselineError(f"{where}: {field!r} must be finite and >= 0, got {v}")
    return float(v)


def validate(baseline: Any, source: str = "baseline") -> dict:
    """Check a baseline mapping (see the module docstring); returns it, or raises
    BaselineError naming ``source``, the metric and the field."""
    if not isinstance(baseline, dict):
        raise BaselineError(f"{source}: a baseline is a JSON object with a 'metrics' object, "
                            f"got {type(baseline).__name__}")
    if "metrics" not in baseline:
        if any(isinstance(k, str) and k.startswith("run/") for k in baseline):
            raise BaselineError(f"{source}: this is a run's metrics.json, not a baseline (write one with "
                                "`python -m experiments baseline RUN_DIR -o FILE`)")
        raise BaselineError(f"{source}: no 'metrics' object, so not a baseline")
    metrics = baseline["metrics"]
    if not isinstance(metrics, dict):
        raise BaselineError(f"{source}: 'metrics' must be an object, got {type(metrics).__name__}")
    for name, entry in metrics.items():
        where = f"{source}: metric {name!r}"
        if not isinstance(entry, dict):
            raise BaselineError(f"{where}: expected an object such as {{\"value\": ..., \"abs\": ..., \"rel\": ...}}, "
                                f"got {json.dumps(entry)[:60]}")
        unknown = sorted(set(entry) - _KEYS)
        if unknown:
            raise BaselineError(f"{where}: unknown field {unknown[0]!r} (known: {', '.join(sorted(_KEYS))})")
        if "ignore" in entry:
            if not isinstance(entry["ignore"], bool):
                raise BaselineError(f"{where}: 'ignore' must be true or false, got {json.dumps(entry['ignore'])}")
            if entry["ignore"]:
                continue
        for field in ("abs", "rel", "max"):
            if field in entry:
                _tolerance(where, field, entry[field])
        if "max" in entry:
            if "abs" in entry or "rel" in entry:
                raise BaselineError(f"{where}: 'max' (a bound) cannot be combined with 'abs'/'rel' (a tolerance)")
            if not isinstance(entry.get("why"), str) or not entry["why"].strip():
                raise BaselineError(f"{where}: a 'max' bound needs a 'why' (the error estimate behind it)")
            continue
        if "why" in entry and not isinstance(entry["why"], str):
            raise BaselineError(f"{where}: 'why' must be a string")
        if "value" not in entry:
            raise BaselineError(f"{where}: no 'value' (nor 'max' or 'ignore')")
        v = entry["value"]
        numeric = isinstance(v, (int, float)) and not isinstance(v, bool)
        if numeric and not math.isfinite(v):
            raise BaselineError(f"{where}: 'value' must be finite, got {v}")
        if not numeric and ("abs" in entry or "rel" in entry):
            raise BaselineError(f"{where}: 'abs'/'rel' given for a non-numeric value {json.dumps(v)[:40]}")
    return baseline


def load(path: str | Path) -> dict:
    """Read and validate a baseline file; BaselineError (naming the file) if it is
    missing, unreadable, not JSON or malformed."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise BaselineError(f"{path}: cannot read: {err}") from None
    try:
        data = json.loads(text)
    except ValueError as err:  # JSONDecodeError, and RecursionError-free for flat files
        raise BaselineError(f"{path}: not valid JSON ({err})") from None
    return validate(data, str(path))


def write(path: str | Path, baseline: dict) -> None:
    """Write a baseline file whole or not at all (a temporary file, then a rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(validate(baseline, str(path)), indent=1) + "\n"
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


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
        got_numeric = isinstance(got, (int, float)) and not isinstance(got, bool)
        if "max" in entry:
            bound = float(entry["max"])
            if not (got_numeric and math.isfinite(got) and abs(got) <= bound):
                bad.append(Mismatch(name, expected, got, f"|x| <= {bound:.3g}", "above bound"))
            continue
        numeric = isinstance(expected, (int, float)) and not isinstance(expected, bool)
        if numeric and got_numeric:
            a, r = float(entry.get("abs", 0.0)), float(entry.get("rel", 0.0))
            allowed = a + r * abs(float(expected))
            if math.isnan(float(expected)) and math.isnan(float(got)):
                continue  # "no value" on both sides (fall_time_s of a walk that did not fall)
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
