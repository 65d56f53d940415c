"""Flat metrics (DESIGN.md names) of the walker's results: the passive cycle, the
optimized gait and its validation, and JSON-safe values (``_clean``).

Shared by the run (experiments.pipeline) and the sweep points
(experiments.sweeps); the n-step and stride metrics stay with the pipeline.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from experiments.config import ExperimentConfig
from experiments.options import config_reason
from experiments.outcome import Metrics
from walker import Gait, LimitCycle


def _deg(x: float) -> float:
    return float(np.rad2deg(x))


def _clean(value: Any) -> Any:
    """JSON-safe scalar: numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    return value if value is None else str(value)


def _multiplier_metrics(z: np.ndarray, prefix: str) -> Metrics:
    """``prefix/multiplier_<i>_re`` and ``_im`` of the multipliers z (4,) complex."""
    m: Metrics = {}
    for i, zi in enumerate(z):
        m[f"{prefix}/multiplier_{i}_re"] = float(zi.real)
        m[f"{prefix}/multiplier_{i}_im"] = float(zi.imag)
    return m


def _orbit_metrics(gait: Gait, prefix: str) -> Metrics:
    """Stability of a passive gait under ``prefix``: max |multiplier|, stable, the
    multipliers [-], and the Newton iterations that found it."""
    return {f"{prefix}/max_multiplier": gait.max_multiplier, f"{prefix}/stable": gait.stable,
            f"{prefix}/newton_iterations": gait.newton_iterations, **_multiplier_metrics(gait.multipliers, prefix)}


def passive_metrics(cycle: LimitCycle) -> Metrics:
    """A one-step gait (n = 1): its figures under ``passive/``."""
    m: Metrics = {
        "passive/step_period_s": cycle.step_period,
        "passive/theta_s_deg": _deg(cycle.state[0]),
        "passive/rate_s_deg_s": _deg(cycle.state[2]),
        "passive/rate_n_deg_s": _deg(cycle.state[3]),
        "passive/step_length_m": cycle.step_length,
        "passive/speed_m_s": cycle.speed,
    }
    return {**m, **_orbit_metrics(cycle, "passive")}


def stability_metrics(sol, prefix: str = "opt") -> Metrics:
    """Metrics of a solve with optimizer.stability under ``prefix/stability`` (none
    without it): StabilityReport.metrics() (DESIGN.md: max_multiplier, the NLP's own
    from its sensitivity variables; bound (NaN when minimizing); effort_ratio, the
    price of stability, effort with the bound over effort without it [-]; rho;
    unconstrained_objective, the effort of the same problem without the bound, and
    unconstrained_max_multiplier; rho_dual, d effort / d rho at a fixed bound), plus
    ``effort`` (eq. 13 or 14, in the units of opt/objective), ``solves`` (the
    warm-started solves in rho that succeeded), the NLP's multipliers
    ``multiplier_<i>_re|_im`` [-], and ``recomputed_max_multiplier``, max |multiplier|
    of the map Jacobian recomputed in numpy from the solution's arrays
    (GaitSolution.max_multiplier; against which the bound is finally checked)."""
    rep = getattr(sol, "stability", None)
    if rep is None:
        return {}
    s = f"{prefix}/stability"
    m: Metrics = dict(rep.metrics(prefix=s))
    m[f"{s}/effort"] = float(rep.effort)
    m[f"{s}/solves"] = len(rep.path)
    m[f"{s}/recomputed_max_multiplier"] = float(sol.max_multiplier)
    m.update(_multiplier_metrics(rep.multipliers, s))
    return m


def multiplier_gap_metrics(sol, validate_max: float, prefix: str = "opt") -> Metrics:
    """``prefix/stability/multiplier_gap``: validate's max |multiplier| (central
    differences of forward-integrated steps) minus the NLP's own [-], when both exist;
    > 0 means the independent check finds the gait less stable than the NLP."""
    rep = getattr(sol, "stability", None)
    if rep is None or not math.isfinite(validate_max):
        return {}
    return {f"{prefix}/stability/multiplier_gap": float(validate_max) - float(rep.max_multiplier)}


def solution_metrics(sol, prefix: str = "opt") -> Metrics:
    """A one-step GaitSolution: GaitSolution.metrics() (DESIGN names) plus the initial
    state, peaks and constraint violations, under ``prefix``."""
    m: Metrics = {f"{prefix}/{k.split('/', 1)[1]}": v for k, v in sol.metrics().items()}
    m[f"{prefix}/build_time_s"] = float(sol.build_time)
    if not sol.success:
        m[f"{prefix}/reason"] = config_reason(sol.reason)
    m.update(stability_metrics(sol, prefix))
    x = np.asarray(sol.x[0])  # (N+1, 4) of the one step
    m.update({
        f"{prefix}/theta_s_deg": _deg(x[0, 0]),
        f"{prefix}/rate_s_deg_s": _deg(x[0, 2]),
        f"{prefix}/rate_n_deg_s": _deg(x[0, 3]),
        f"{prefix}/max_abs_torque_ankle_nm": float(np.max(np.abs(sol.u[..., 0]))),
        f"{prefix}/max_abs_torque_hip_nm": float(np.max(np.abs(sol.u[..., 1]))),
    })
    for name, v in sorted(getattr(sol, "violations", {}).items()):
        m[f"{prefix}/violation/{name}"] = float(v)
    for name, v in sorted(getattr(sol, "active", {}).items()):
        m[f"{prefix}/active/{name}"] = bool(v)
    return m


def sweep_solution_metrics(cfg: ExperimentConfig, sol, prefix: str = "opt") -> Metrics:
    """A sweep point's one-step solution: solution_metrics, the objective it minimized
    (``objective_name``: effort, eq. 13, or effort_per_length, eq. 14; sweep.by_slope
    may change it from point to point) and, for a successful solve, ``max_multiplier``:
    max |multiplier| of the transcription's open-loop step map under the feedforward
    torques (GaitSolution.max_multiplier, a few ms; validate's forward-integration
    multipliers cost 0.2 s more) [-]."""
    m = solution_metrics(sol, prefix)
    m[f"{prefix}/objective_name"] = cfg.optimizer.objective
    if sol.success:
        m[f"{prefix}/max_multiplier"] = float(sol.max_multiplier)
    return m


def validation_metrics(val, prefix: str = "validate") -> Metrics:
    """A one-step walker.spacetime.Validation under ``prefix``."""
    m = {f"{prefix}/{k.split('/', 1)[1]}": v for k, v in val.metrics().items()}
    if not np.all(np.isfinite(val.multipliers)):  # not computed (validation.multipliers: false)
        m.pop(f"{prefix}/max_multiplier", None)
        m.pop(f"{prefix}/stable", None)
    if not val.ok:
        m[f"{prefix}/reason"] = val.reason
    return m

