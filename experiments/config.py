# ruff: noqa: RUF009  (schema fields are built by _key, a thin wrapper of dataclasses.field)
"""Strict YAML schema of an experiment: a typed, frozen tree of dataclasses.

Every key is a dataclass field whose metadata carries its documentation, unit and
bounds (``_key``). The loader walks the YAML mapping against the tree and rejects,
with the full dotted path:

* an unknown key, with the closest valid name
  (``optimizer.intervls: unknown key; did you mean intervals?``);
* a wrong type (``walker.hip_mass: expected a number [kg], received 'heavy' (str)``);
* an out-of-range value (``walker.hip_mass: expected a number in [1e-06, 1e+06] [kg], received -1.0``).

Degrees appear only here, at the boundary (``slope_deg``, ``*_deg``, ``*_deg_s``);
the ``*_rad`` properties give the radians that the pipeline passes to ``walker``.
``--set key=value`` overrides and sweep values go through the same validation.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import reprlib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import yaml

from walker.params import PLAUSIBLE_RANGES

# (lo, hi) of every walker key: the same physically plausible ranges WalkerParams enforces,
# so that a config outside them is a config error (exit 2) and not a ValueError mid-run.
_PLAUSIBLE = {name: (lo, hi) for name, (lo, hi, _unit) in PLAUSIBLE_RANGES.items()}


class ConfigError(ValueError):
    """Bad experiment input. ``errors`` lists one line per problem, each starting
    with the dotted path of the key."""

    def __init__(self, errors: list[str] | str, source: str | None = None) -> None:
        self.errors = [errors] if isinstance(errors, str) else list(errors)
        self.source = source
        head = f"{source}: " if source else ""
        super().__init__(head + ("\n" if len(self.errors) > 1 and source else "") + "\n".join(self.errors))


def _key(default: Any, doc: str, unit: str = "", lo: float | None = None, hi: float | None = None,
         lo_open: bool = False, hi_open: bool = False, ordered: bool = False) -> Any:
    """A schema field: default, documentation, unit and bounds (closed unless *_open);
    ``ordered``: a (lo, hi) pair that needs lo < hi."""
    meta = {"doc": doc, "unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "ordered": ordered}
    if isinstance(default, list):  # tuples inside the frozen tree
        return field(default_factory=lambda: tuple(default), metadata=meta)
    if dataclasses.is_dataclass(default) and isinstance(default, type):
        return field(default_factory=default, metadata=meta)
    return field(default=default, metadata=meta)


Range = tuple[float, float]
VIDEO_KEYS = ("video", "video_fps", "video_width", "video_height", "gif", "gif_seconds")  # outputs.*
MujocoMode = Literal["passive", "open_loop", "tracking"]


@dataclass(frozen=True)
class LegSection:
    """One leg of the walker; null inherits the symmetric ``walker.*`` value, so a
    walker with every per-leg key null is the symmetric walker."""

    mass_ratio: float | None = _key(
        None, "mu of this leg, its mass over the hip mass (null: walker.mass_ratio)", "-", *_PLAUSIBLE["mass_ratio"]
    )
    mass_distribution: float | None = _key(
        None, "beta of this leg (null: walker.mass_distribution)", "-", 0.0, 1.0, lo_open=True
    )
    leg_length: float | None = _key(None, "L of this leg (null: walker.leg_length)", "m", *_PLAUSIBLE["leg_length"])


LEG_KEYS = ("mass_ratio", "mass_distribution", "leg_length")
SIDES = ("left", "right")


@dataclass(frozen=True)
class WalkerSection:
    """The compass-gait walker (DESIGN.md conventions; point masses, point feet)."""

    mass_ratio: float = _key(0.5, "mu = m_L / M_H, leg mass over hip mass", "-", *_PLAUSIBLE["mass_ratio"])
    mass_distribution: float = _key(
        0.5, "beta = d_CM / L, leg mass distance from the hip over leg length", "-", 0.0, 1.0, lo_open=True
    )
    leg_length: float = _key(1.0, "L, hip-to-foot length", "m", *_PLAUSIBLE["leg_length"])
    hip_mass: float = _key(10.0, "M_H, hip (head-arms-trunk) mass", "kg", *_PLAUSIBLE["hip_mass"])
    gravity: float = _key(9.81, "g, gravitational acceleration", "m/s^2", *_PLAUSIBLE["gravity"])
    left: LegSection = _key(LegSection, "left leg (asymmetric walkers; null keys inherit the walker.* values)")
    right: LegSection = _key(LegSection, "right leg (asymmetric walkers; null keys inherit the walker.* values)")

    def leg(self, side: str) -> dict[str, float]:
        """Resolved (mass_ratio, mass_distribution, leg_length) of leg ``side``."""
        own = getattr(self, side)
        return {k: getattr(self, k) if getattr(own, k) is None else getattr(own, k) for k in LEG_KEYS}

    @property
    def symmetric(self) -> bool:
        """Both legs resolve to the same values."""
        return self.leg("left") == self.leg("right")

    def differences(self) -> list[str]:
        """'walker.left.leg_length 1 != walker.right.leg_length 0.97' lines, one per differing key."""
        left, right = self.leg("left"), self.leg("right")
        return [f"walker.left.{k} {left[k]:g} != walker.right.{k} {right[k]:g}"
                for k in LEG_KEYS if left[k] != right[k]]


@dataclass(frozen=True)
class PassiveSection:
    """Passive analysis: the period-one limit cycle (Newton on the stride map, exact
    multipliers) and the paper's 100-step forward simulation (Fig. 2)."""

    enabled: bool = _key(True, "run the passive analysis (skipped with a note on level or uphill slopes)")
    gait: Literal["long", "short"] = _key("long", "which period-one gait: the stable long-period one (paper) or short")
    simulate_steps: int = _key(100, "steps of the forward simulation from initial_state (0: none)", "steps", 0, 10000)
    initial_state: tuple[float, float, float, float] = _key(
        [15.0, -15.0, -60.0, 0.0],
        "start of the forward simulation (theta_S, theta_N, rate_S, rate_N), the paper's protocol",
        "deg, deg, deg/s, deg/s",
    )
    require_stable: bool = _key(False, "an unstable passive cycle (max |multiplier| >= 1) fails the stage")


# The largest plausible rate of a walking leg [rad/s]: walker.spacetime.MAX_PLAUSIBLE_RATE
# (its reasoning is there), which this layer does not import (casadi); a test holds
# the two equal. The angle keys' bounds (+-90 deg, +-180 deg for the hip) are
# walker.spacetime.PLAUSIBLE_ANGLE_BOUNDS.
MAX_PLAUSIBLE_RATE_RAD_S = 20.0


@dataclass(frozen=True)
class _LimitKeys:
    """The pathologic limits, shared by the whole-walker and the per-leg sections."""

    swing_rate_limit_deg_s: float | None = _key(
        None, "|theta_dot_N| <= limit over the step (hamstring spasticity)", "deg/s", 0.0,
        math.degrees(MAX_PLAUSIBLE_RATE_RAD_S), lo_open=True
    )
    stance_angle_limits_deg: Range | None = _key(
        None, "(lo, hi) range of motion of theta_S", "deg", -90.0, 90.0, ordered=True
    )
    swing_angle_limits_deg: Range | None = _key(
        None, "(lo, hi) range of motion of theta_N", "deg", -90.0, 90.0, ordered=True
    )
    hip_angle_limits_deg: Range | None = _key(
        None, "(lo, hi) range of the inter-leg angle theta_N - theta_S", "deg", -180.0, 180.0, ordered=True
    )
    ankle_torque_limit_nm: float | None = _key(None, "|tau_A| <= limit", "N m", 0.0, None, lo_open=True)
    hip_torque_limit_nm: float | None = _key(None, "|tau_H| <= limit", "N m", 0.0, None, lo_open=True)


LIMIT_KEYS = tuple(f.name for f in dataclasses.fields(_LimitKeys))


@dataclass(frozen=True)
class SideConstraintsSection(_LimitKeys):
    """Pathologic limits of one leg in a two-step run. The swing-rate, swing-angle,
    hip-angle and hip-torque limits act while this leg swings, the stance-angle and
    ankle-torque limits while it is the stance leg. Null: the optimizer.constraints
    value (itself null: no limit)."""


@dataclass(frozen=True)
class ConstraintsSection(_LimitKeys):
    """Pathologic constraints of the optimized gait (null: no constraint); in a
    two-step run they apply to both legs unless ``left`` / ``right`` overrides them."""

    left: SideConstraintsSection = _key(
        SideConstraintsSection, "limits of the left leg only (two-step runs; null keys: the values above)"
    )
    right: SideConstraintsSection = _key(
        SideConstraintsSection, "limits of the right leg only (two-step runs; null keys: the values above)"
    )

    @property
    def per_side(self) -> bool:
        """A left or right limit is set."""
        return any(getattr(getattr(self, s), k) is not None for s in SIDES for k in LIMIT_KEYS)

    def side(self, side: str) -> dict[str, Any]:
        """Resolved limits of leg ``side`` (config units): its own, else the shared value."""
        own = getattr(self, side)
        return {k: getattr(self, k) if getattr(own, k) is None else getattr(own, k) for k in LIMIT_KEYS}

    @property
    def any(self) -> bool:
        """Any limit is set (shared or per side)."""
        return self.per_side or any(getattr(self, k) is not None for k in LIMIT_KEYS)


# Least spectral-radius bound: walker.stability.RHO_MIN (the Jury rows divide by rho^3),
# which this layer does not import (it pulls in casadi); a test holds the two equal.
STABILITY_RHO_MIN = 0.01
STABILITY_RHO_MAX = 10.0  # walker.spacetime.StabilityOptions.max_multiplier's upper end
STABILITY_FORMS = ("jury", "stein")  # walker.stability.FORMS


@dataclass(frozen=True)
class StabilitySection:
    """Open-loop stability of the optimized gait (walker.spacetime.StabilityOptions):
    a bound on, or the minimum of, the spectral radius rho of the n-step map's
    Jacobian under the feedforward torques alone (each step's torque a function of
    the time since its strike, held at its final value after the planned step
    period; the post-impact map's structural zero does not count). Off unless
    ``max_multiplier`` or ``minimize`` is set; then the optimizer solves the gait
    without the bound first (its effort is the denominator of the price of
    stability, ``opt/stability/effort_ratio``) and adds the bound to it."""

    max_multiplier: float | None = _key(
        None, "rho: every multiplier |lambda| <= rho; with minimize, an upper cap on rho (null: 10)", "-",
        STABILITY_RHO_MIN, STABILITY_RHO_MAX,
    )
    minimize: bool = _key(False, "find the smallest feasible rho (warm-started bound solves descending, then a "
                          "bisection to 1 %) instead of the least effort under the bound")
    effort_budget: float | None = _key(
        None, "with minimize: an upper bound on the effort objective (eq. 13 or 14, as opt/objective without "
        "stability); null: none", "objective units", 0.0, None, lo_open=True,
    )
    max_torque_rate_n_m_s: float | None = _key(
        None, "|d tau / dt| <= this for both torques in the stability problem (null: 0.1 M_H g L / sqrt(L/g), "
        "30.7 N m/s for the default walker; without a bound the optimizer buys stability with a torque step at "
        "the strike whose linear range is below 0.5 deg)", "N m/s", 0.0, None, lo_open=True,
    )
    max_gain: float | None = _key(
        None, "bound on the transient gain, the Frobenius norm of the n-step map's Jacobian in the scaled state "
        "(angles, rates x sqrt(L/g)); the rho <= 0.8 LLD stride has 116 without it and falls in MuJoCo (null: none)",
        "-", 1.0, None,
    )
    form: Literal["jury", "stein"] = _key(
        "jury", "the bound's form: Jury (Schur-Cohn) rows on the characteristic cubic, or a Stein certificate"
    )
    steps: int = _key(
        3, "a bound below the unconstrained gait's rho that fails in one solve is approached in this many "
        "warm-started solves, geometric in rho", "solves", 1, 20,
    )

    @property
    def enabled(self) -> bool:
        """A bound or the minimization is asked for."""
        return self.max_multiplier is not None or self.minimize


@dataclass(frozen=True)
class OptimizerSection:
    """Space-time constraints optimizer (paper: Constrained Trajectory Search Model)."""

    enabled: bool = _key(True, "run the optimization")
    transcription: Literal["paper", "trapezoidal", "hermite_simpson"] = _key(
        "hermite_simpson", "collocation: the paper's finite differences (eqs. 11-12), trapezoidal or Hermite-Simpson"
    )
    intervals: int = _key(
        40, "number of time intervals N of the step (more than 400 is refused as too costly)", "intervals", 4, 2000
    )
    objective: Literal["effort", "effort_per_length"] = _key(
        "effort", "effort: sum of squared torques (eq. 13); effort_per_length: divided by step length (eq. 14)"
    )
    objective_form: Literal["sum", "integral"] = _key("sum", "sum over nodes (paper) or time integral")
    seed: Literal["passive", "paper_small", "paper_large"] = _key(
        "passive", "initial guess: the passive gait, or the paper's +-1 deg/+-3 deg/s or +-30 deg/+-90 deg/s seeds"
    )
    max_step_period_s: float | None = _key(
        None, "upper bound on the step period (null: the optimizer's documented default)", "s", 0.0, None, lo_open=True
    )
    strategy: Literal["auto", "single"] = _key(
        "auto", "auto: with a pathologic limit (or after a failure) also continuation in the limits from the "
        "unconstrained gait and the other seeds, the best forward-checked success wins, and a binding default "
        "step-period bound is relaxed once (reported); single: one solve from the seed"
    )
    solver: Literal["ipopt", "fatrop", "auto"] = _key(
        "ipopt", "NLP solver: ipopt; fatrop on the stage-wise form where it exists (one step, no stability rows, "
        "else IPOPT); auto: fatrop with IPOPT as its fallback. The same gaits to 1e-8; fatrop is not faster yet "
        "(benchmarks/bench_solver.py)"
    )
    verbose: bool = _key(
        False, "print the solver's log (IPOPT's banner and iteration table) of every solve to stdout; `run -v` "
        "sets it too. Output only: not part of the config hash"
    )
    step_period_s: float | None = _key(None, "fixed step period (null: free)", "s", 0.0, None, lo_open=True)
    speed_m_s: float | None = _key(None, "target mean speed (null: free)", "m/s", 0.0, None, lo_open=True)
    stride_period_s: float | None = _key(
        None, "fixed stride period, left plus right step (two-step runs, steps: 2; null: free)", "s", 0.0, None,
        lo_open=True
    )
    min_strike_rate_rad_s: float = _key(
        0.1, "two-step runs: the strike function (foot elevation seen from the stance foot) must fall at least this "
        "fast at each strike; a tangential touchdown is what eq. 14 picks for a longer swing leg, and it is the foot "
        "emerging from the mid-swing scuff, not a strike", "rad/s", 0.0, MAX_PLAUSIBLE_RATE_RAD_S,
    )
    constraints: ConstraintsSection = _key(ConstraintsSection, "pathologic constraints")
    stability: StabilitySection = _key(
        StabilitySection, "open-loop stability: a bound on, or the minimum of, the max |multiplier| rho of the gait "
        "under its feedforward torques alone (issue 14)"
    )
    compare_unconstrained: bool = _key(
        True, "with constraints, also solve without them, for the overlay figures (paper Figs. 3-4)"
    )


@dataclass(frozen=True)
class ValidationSection:
    """Analytic validation: forward-integrate the optimized initial state and torques."""

    enabled: bool = _key(True, "validate the optimized gait in the analytic model")
    multipliers: bool = _key(True, "also compute the stride-map multipliers (8 more integrations, about 10 s)")
    require_stable: bool = _key(False, "an unstable optimized cycle fails the run (needs multipliers)")


@dataclass(frozen=True)
class MujocoSection:
    """MuJoCo replay of the gait in an MJCF compass walker with real contacts."""

    modes: tuple[MujocoMode, ...] = _key(
        [], "replays to run: passive (analytic fixed point), open_loop (optimized torques), tracking (ff + PD)"
    )
    timestep_s: float = _key(1e-4, "MuJoCo timestep (contact is unstable at >= 5e-4)", "s", 0.0, 1e-3, lo_open=True)
    steps: int = _key(10, "foot strikes to replay", "steps", 1, 1000)
    kp: Range | None = _key(
        None, "tracking PD stiffness (ankle on theta_S, hip on theta_N - theta_S); null: scaled with the walker "
        "(walker.gains: ankle loop at 1.5 sqrt(g/L) with damping ratio 0.5, hip loop at 3 sqrt(g/L) with 0.4; "
        "(423, 86) for the reference walker)", "N m/rad", 0.0, None,
    )
    kd: Range | None = _key(
        None, "tracking PD damping (ankle, hip); null: scaled with the walker, as kp ((59, 9.4) for the reference "
        "walker)", "N m s/rad", 0.0, None,
    )
    contact: Literal["contact", "pinned"] = _key(
        "contact", "feet on the floor with stiff contact, or the stance foot pinned by an equality constraint"
    )
    perturbation_deg: float = _key(
        0.0, "start the replays this far off the cycle (stance angle of the first post-impact state, both feet on "
        "the slope) and report the fitted per-step decay of the deviation, mujoco/<mode>/decay_rate, beside the "
        "analytic walk's (passive/ or validate/decay_rate); 0: on the cycle, no decay metrics",
        "deg", -10.0, 10.0,
    )


@dataclass(frozen=True)
class OutputsSection:
    """What the run directory gets besides config.yaml, metrics.json and provenance.json."""

    recording: bool = _key(True, "write recording.rrd (Rerun)")
    figures: bool = _key(True, "write figures/*.png")
    trajectories: bool = _key(True, "write trajectories.npz and solution.csv")
    video: bool = _key(False, "write video.mp4 of the MuJoCo replay (tracking, else open_loop, else passive) "
                       "with the analytic walker as a ghost (experiments.video)")
    video_fps: int = _key(30, "frames per second of video.mp4", "1/s", 1, 120)
    video_width: int = _key(640, "width of video.mp4 (rounded down to even)", "px", 64, 3840)
    video_height: int = _key(360, "height of video.mp4 (rounded down to even)", "px", 64, 2160)
    gif: bool = _key(False, "with video: also write video.gif, its first gif_seconds at half size, 15 fps")
    gif_seconds: float = _key(4.0, "length of video.gif", "s", 0.0, 60.0, lo_open=True)


@dataclass(frozen=True)
class RangeSpec:
    """Evenly spaced values start..stop (both included)."""

    start: float = _key(0.0, "first value", "unit of the swept key")
    stop: float = _key(1.0, "last value", "unit of the swept key")
    num: int = _key(2, "number of values", "-", 2, 1000)


@dataclass(frozen=True)
class SweepAxis:
    """One swept key: a dotted path (e.g. slope_deg, walker.mass_ratio,
    optimizer.constraints.swing_rate_limit_deg_s) and its values."""

    key: str = _key("slope_deg", "dotted path of a numeric key of this schema")
    values: tuple[float, ...] | None = _key(None, "explicit list of values (or give range)", "unit of the key")
    range: RangeSpec | None = _key(None, "start, stop, num (or give values)")

    @property
    def n_values(self) -> int:
        """len(points), without building them."""
        if self.values is not None:
            return len(self.values)
        return self.range.num if self.range is not None else 0

    @property
    def points(self) -> tuple[float, ...]:
        if self.values is not None:
            return tuple(self.values)
        assert self.range is not None
        return tuple(float(v) for v in _linspace(self.range.start, self.range.stop, self.range.num))


@dataclass(frozen=True)
class SlopeCaseSection:
    """Optimizer settings of the sweep points on one kind of slope (null: the
    optimizer section's value)."""

    objective: Literal["effort", "effort_per_length"] | None = _key(
        None, "eq. 13 (effort) or eq. 14 (effort_per_length) at these points (null: optimizer.objective)"
    )
    seed: Literal["passive", "paper_small", "paper_large"] | None = _key(
        None, "initial guess at these points; passive only downhill (null: optimizer.seed)"
    )
    speed_m_s: float | None = _key(
        None, "target mean speed at these points (null: optimizer.speed_m_s)", "m/s", 0.0, None, lo_open=True
    )

    def resolve(self, optimizer: OptimizerSection) -> OptimizerSection:
        """``optimizer`` with this case's non-null keys set."""
        changes = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if getattr(self, f.name) is not None}
        return dataclasses.replace(optimizer, **changes) if changes else optimizer


@dataclass(frozen=True)
class BySlopeSection:
    """Optimizer settings chosen per sweep point by the sign of its slope, for sweeps
    that cross level ground: the paper minimizes eq. 13 downhill (Fig. 4) and eq. 14
    uphill (Fig. 3), where no passive gait (and so no passive seed) exists, and eq. 14
    on level ground needs a target speed (without one it shuffles; configs/level.yaml)."""

    downhill: SlopeCaseSection = _key(SlopeCaseSection, "points with slope_deg > 0")
    level: SlopeCaseSection = _key(SlopeCaseSection, "points with slope_deg = 0")
    uphill: SlopeCaseSection = _key(SlopeCaseSection, "points with slope_deg < 0")

    def case(self, slope_deg: float) -> tuple[str, SlopeCaseSection]:
        """(name, settings) of the case a slope [deg] falls in."""
        if slope_deg > 0:
            return "downhill", self.downhill
        return ("level", self.level) if slope_deg == 0 else ("uphill", self.uphill)

    def apply(self, cfg: ExperimentConfig) -> ExperimentConfig:
        """A sweep point's config with its slope's optimizer settings."""
        opt = self.case(cfg.slope_deg)[1].resolve(cfg.optimizer)
        return cfg if opt is cfg.optimizer else dataclasses.replace(cfg, optimizer=opt)


SweepBackend = Literal["serial", "local", "dask"]


@dataclass(frozen=True)
class SweepSection:
    """Vary one or more keys; each point reruns the chosen stages (the passive gait is
    continued from the previous point). Several axes are zipped (equal lengths)."""

    axes: tuple[SweepAxis, ...] = _key([], "swept keys (empty: no sweep)")
    stages: tuple[Literal["passive", "optimizer", "validation"], ...] = _key(
        ["passive"], "stages rerun at each sweep point"
    )
    grid: bool = _key(False, "combine the axes as a grid (every combination, last axis fastest) instead of zipping")
    chain: str | None = _key(
        None, "swept key walked in order inside one job, each point warm-started from the previous one "
        "(points differing only in it form a chain; `experiments sweep`); null: one job per point"
    )
    period_doubling_deg: Range | None = _key(
        None, "per chain, locate the slope where the long gait period-doubles, scanning this (lo, hi) slope range "
        "(`experiments sweep`); null: off", "deg", 0.0, 45.0, lo_open=True, hi_open=True, ordered=True
    )
    period_doubling_step_deg: float = _key(
        0.5, "scan step of that search, then Brent's method to 1e-6 rad", "deg", 0.0, 5.0, lo_open=True
    )
    by_slope: BySlopeSection = _key(
        BySlopeSection, "optimizer objective, seed and speed per point by the sign of its slope (null keys: the "
        "optimizer section's)"
    )
    backend: SweepBackend | None = _key(
        None, "`run` computes the points as chains (sweep.chain) on this backend of `experiments sweep` (serial: in "
        "process, local: a process pool, dask: a LocalCluster); null: in process, each point warm-started from the "
        "one before"
    )
    workers: int | None = _key(None, "processes of the local or dask backend (null: the CPU count)", "processes", 1,
                               256)
    allow_failed_points: bool = _key(
        False, "points without a gait (no passive cycle, a failed solve, a rejected validation) are the sweep's data, "
        "as in a feasibility map: the stage fails only for points that raised or were not computed; false: any "
        "failed point fails the stage (outcome points_failed, which expect.sweep can declare)"
    )

    @property
    def enabled(self) -> bool:
        return len(self.axes) > 0

    def rows(self) -> list[tuple[float, ...]]:
        """Swept values of every point, one tuple per point in axis order: zipped, or
        the grid (itertools.product order, last axis fastest)."""
        if not self.axes:
            return []
        if self.grid:
            return list(itertools.product(*(a.points for a in self.axes)))
        return list(zip(*(a.points for a in self.axes)))

    @property
    def n_points(self) -> int:
        """Number of points, from the axis lengths (the rows are not built, so a huge
        grid costs nothing to count)."""
        sizes = [a.n_values for a in self.axes]
        if not sizes:
            return 0
        return math.prod(sizes) if self.grid else min(sizes)


@dataclass(frozen=True)
class CascadeSection:
    """Bifurcation diagram of the passive gait over slope (experiments.cascade): at
    each slope, theta_S+ of ``steps`` steps after ``transient_steps``, each slope
    started from the last state of the previous one (continuation chains), with the
    period-doubling slopes located from the n-step gaits (walker.cascade)."""

    enabled: bool = _key(False, "draw the bifurcation diagram")
    slope_start_deg: float = _key(4.0, "first slope", "deg", 0.0, 45.0, lo_open=True, hi_open=True)
    slope_stop_deg: float = _key(5.2, "last slope", "deg", 0.0, 45.0, lo_open=True, hi_open=True)
    slopes: int = _key(200, "number of slopes, evenly spaced from slope_start_deg to slope_stop_deg", "slopes", 2,
                       5000)
    transient_steps: int = _key(100, "steps walked at each slope before recording", "steps", 0, 10000)
    steps: int = _key(300, "steps recorded at each slope (one theta_S+ dot each)", "steps", 1, 10000)
    chains: int = _key(
        4, "continuation chains, interleaved: chain c walks slopes c, c + chains, ... in order, each from the last "
        "state of its previous slope (the jobs the backend runs in parallel)", "chains", 1, 256
    )
    backend: Literal["local", "serial", "dask"] = _key(
        "local", "where the chains run: a local process pool, in process, or a Dask LocalCluster (experiments.sweeps)"
    )
    workers: int | None = _key(None, "processes of the local or dask backend (null: the CPU count)", "processes", 1,
                               256)
    doubling_levels: int = _key(3, "doublings to locate and mark: 1 -> 2, 2 -> 4, 4 -> 8, ... (0: none)", "levels",
                                0, 6)
    doubling_scan_deg: float = _key(
        0.02, "continuation step of the n-step gait in the doubling search (then bisection)", "deg", 0.0, 1.0,
        lo_open=True
    )
    doubling_tol_deg: float = _key(
        5e-8, "width of the final bisection bracket of each doubling slope", "deg", 0.0, 0.01, lo_open=True
    )


@dataclass(frozen=True)
class BasinSection:
    """Open-loop basins of attraction (walker.basin): a grid of perturbations of the
    post-impact stance angle and stance rate of the optimized gait (and of the passive
    gait when the passive stage ran), each replayed open loop for ``steps`` strikes
    in the analytic model and in MuJoCo, drawn side by side in basin.png."""

    enabled: bool = _key(False, "draw the basin maps (about a minute for 20 x 20 points on 2 cores)")
    points: int = _key(20, "grid values per axis (stance angle x stance rate; odd counts include the cycle point)",
                       "points", 1, 200)
    stance_angle_deg: float = _key(5.0, "half-range of the stance-angle offsets", "deg", 0.0, 28.0, lo_open=True)
    stance_rate_deg_s: float = _key(50.0, "half-range of the stance-rate offsets", "deg/s", 0.0, 500.0,
                                    lo_open=True)
    steps: int = _key(20, "foot strikes each grid point walks open loop", "steps", 1, 1000)
    tolerance: float = _key(
        0.02, "in the basin: the last post-impact state within this of the cycle's (max norm over the angles [rad] "
        "and the rates x sqrt(L/g))", "-", 0.0, 1.0, lo_open=True, hi_open=True
    )
    workers: int | None = _key(None, "processes of the analytic engine and threads of MuJoCo's (null: 2)",
                               "processes", 1, 64)

    @property
    def stance_angle_rad(self) -> float:
        return math.radians(self.stance_angle_deg)

    @property
    def stance_rate_rad_s(self) -> float:
        return math.radians(self.stance_rate_deg_s)


@dataclass(frozen=True)
class PriceCase:
    """One slope of the price-of-stability sweep: the run's optimizer options with
    this slope, objective and seed."""

    label: str = _key("case", "name of the case in metrics (price/<label>/...) and the figure")
    slope_deg: float = _key(-2.0, "slope gamma, > 0 downhill", "deg", -45.0, 45.0, lo_open=True, hi_open=True)
    objective: Literal["effort", "effort_per_length"] = _key("effort_per_length", "eq. 13 or eq. 14")
    seed: Literal["passive", "paper_small", "paper_large"] = _key("paper_small", "initial guess of the first solve")


@dataclass(frozen=True)
class PriceSection:
    """The price of stability (experiments.price): per case, the gait without a
    stability bound (its rho0 and effort), then bounds on rho walked down a geometric
    path from rho0 to ``rho_floor``, each solve warm-started from the last feasible
    one (continuation in rho); at the first bound that fails, ``bisections`` more
    bounds between it and the last feasible one locate the smallest feasible rho.
    The NLP is built once per process and objective and reused along the path."""

    enabled: bool = _key(False, "run the price-of-stability sweep (figures/stability_price.png)")
    cases: tuple[PriceCase, ...] = _key([], "the slopes, each with its objective and seed")
    points: int = _key(8, "bounds on the geometric path from rho0 (excluded) to rho_floor (included)", "bounds",
                       1, 100)
    rho_floor: float = _key(0.05, "last bound of the path", "-", STABILITY_RHO_MIN, STABILITY_RHO_MAX)
    bisections: int = _key(3, "bisections between the last feasible and the first failed bound", "solves", 0, 20)
    max_iter: int = _key(200, "IPOPT iterations per solve (an infeasible bound otherwise runs to 1000)",
                         "iterations", 10, 3000)
    backend: Literal["serial", "local"] = _key(
        "serial", "where the cases run: in process, or one process per case (experiments.backends)")


# Outcome tokens a stage reports when it fails (Stage.outcome in experiments.pipeline);
# "failed" in an expect entry matches any of them except an exception.
OptimizerOutcome = Literal[
    "failed", "unconstrained_failed", "Invalid_Step", "Infeasible_Problem_Detected",
    "Search_Direction_Becomes_Too_Small", "Diverging_Iterates", "User_Requested_Stop", "Feasible_Point_Found",
    "Maximum_Iterations_Exceeded", "Restoration_Failed", "Error_In_Step_Computation", "Maximum_CpuTime_Exceeded",
    "Maximum_WallTime_Exceeded", "Not_Enough_Degrees_Of_Freedom", "Invalid_Problem_Definition", "Invalid_Option",
    "Invalid_Number_Detected", "Solve_Succeeded", "Solved_To_Acceptable_Level",
    "Unstable_Solution",  # optimizer.stability: the rows hold but the recomputed rho exceeds the bound
    "Stability_Not_Met",  # optimizer.stability: IPOPT converged, every bound tried missed (degenerate or budget)
]
ReplayOutcome = Literal["failed", "fell", "slipped", "error", "pattern"]  # pattern: walked another n-step pattern


@dataclass(frozen=True)
class ExpectMujocoSection:
    """Expected failure of a MuJoCo replay (null: it must walk every mujoco.steps step)."""

    passive: ReplayOutcome | None = _key(None, "expected outcome of the passive replay (pattern: off its n-step gait)")
    open_loop: ReplayOutcome | None = _key(None, "expected outcome of the open-loop replay")
    tracking: ReplayOutcome | None = _key(None, "expected outcome of the tracking replay")


@dataclass(frozen=True)
class ExpectSection:
    """Failures that are the result of the experiment (a negative-result config). Every
    enabled stage must succeed unless its failure is declared here; then the run is ok
    ("ok (expected: optimizer Invalid_Step)"), and if the declared failure does not
    happen the run fails. "failed" matches any failure of the stage except an
    exception. Null: the stage must succeed."""

    passive: Literal["failed", "no_cycle", "unstable"] | None = _key(
        None, "expected failure of the passive analysis: no_cycle (no limit cycle at this slope), unstable "
        "(with passive.require_stable)"
    )
    simulation: Literal["failed", "fell", "stopped"] | None = _key(
        None, "expected outcome of the forward simulation from passive.initial_state (passive.simulate_steps)"
    )
    optimizer: OptimizerOutcome | None = _key(
        None, "expected failure of the optimizer: its status (e.g. Invalid_Step, Infeasible_Problem_Detected), "
        "unconstrained_failed (the comparison without constraints), or failed"
    )
    validation: Literal["failed", "rejected", "unstable", "no_multipliers"] | None = _key(
        None, "expected failure of the validation: rejected (early strike, mismatch), unstable (with "
        "validation.require_stable), no_multipliers (two-step, require_stable, multipliers not computed)"
    )
    mujoco: ExpectMujocoSection = _key(ExpectMujocoSection, "expected failures of the MuJoCo replays")
    sweep: Literal["failed", "points_failed"] | None = _key(
        None, "expected failure of the sweep: points_failed (some sweep points failed)"
    )
    cascade: Literal["failed", "doubling_not_found", "every_slope_fell"] | None = _key(
        None, "expected failure of the bifurcation diagram: doubling_not_found, every_slope_fell"
    )
    price: Literal["failed"] | None = _key(
        None, "expected failure of the price-of-stability sweep (a case whose gait without the bound fails)"
    )

    def entries(self) -> dict[str, str]:
        """{stage name (passive, optimizer, mujoco/open_loop, ...): expected outcome} of the set keys."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "mujoco"}
        out.update({f"mujoco/{f.name}": getattr(self.mujoco, f.name) for f in dataclasses.fields(self.mujoco)})
        return {k: v for k, v in out.items() if v is not None}


# Largest ``steps``: the cascade's levels 1, 2, 4, 8, 16 (period 32 lies in a slope
# window narrower than 1e-3 deg, beyond what a config can aim at) and any stride length
# up to 16; each step is one more integration per Newton iteration.
MAX_STEPS = 16
# Largest ``steps`` the experiments' optimizer stage runs. walker.spacetime.optimize_gait
# takes any n (tests/test_spacetime.py solves n = 4), but the stage's metrics, figures,
# validation and replays are written for one step and a stride; n > 2 from a config
# waits for them (issue 13's note).
MAX_OPTIMIZER_STEPS = 2


def _stride_instead(value: Any) -> str:
    """What to write instead of the removed ``optimizer.stride: value``."""
    steps = {"auto": "auto", "true": "2", "false": "1"}.get(str(value).lower(), "auto, 1 or 2")
    return (f"write the top-level key `steps: {steps}` instead (steps: auto|1|2|4|..., the number of steps after "
            "which the gait repeats; stride: auto -> steps: auto, true -> 2, false -> 1)")


# Keys removed, with what to write instead: issue 12 (every enabled stage is required
# now) and issue 13 (optimizer.stride became the top-level steps; a callable gets the value).
REMOVED_KEYS: dict[str, Any] = {
    "optimizer.stride": _stride_instead,
    "passive.required": "every enabled stage is required now; declare a failure that is the result in "
    "expect.passive (e.g. expect: {passive: no_cycle}), or set passive.enabled: false",
    "optimizer.required": "every enabled stage is required now; declare a failure that is the result in "
    "expect.optimizer (e.g. expect: {optimizer: Invalid_Step})",
    "validation.required": "every enabled stage is required now; declare a failure that is the result in "
    "expect.validation (e.g. expect: {validation: rejected})",
    "mujoco.require_walking": "every replay in mujoco.modes must walk mujoco.steps steps now; declare a fall "
    "that is the result in expect.mujoco (e.g. expect: {mujoco: {open_loop: fell}})",
}


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment. Unknown keys, wrong types and out-of-range values are errors."""

    name: str = _key("", "run name (default: the config file name)")
    description: str = _key("", "one line shown by `python -m experiments list`")
    slope_deg: float = _key(
        3.0, "terrain slope gamma, > 0 downhill, < 0 uphill", "deg", -45.0, 45.0, lo_open=True, hi_open=True
    )
    steps: Literal["auto"] | int = _key(
        "auto", "steps after which the gait repeats, one formulation for every stage: 1 (one symmetric step), 2 (a "
        "stride: a left and a right step), 4, 8, ... (the period-doubling cascade: passive stage and passive replay "
        "only from a config; walker.spacetime.optimize_gait takes any n); auto: 2 when the legs differ or a "
        "left/right limit is set, else 1",
        "steps", 1, MAX_STEPS,
    )
    walker: WalkerSection = _key(WalkerSection, "walker parameters")
    passive: PassiveSection = _key(PassiveSection, "passive analysis")
    optimizer: OptimizerSection = _key(OptimizerSection, "space-time optimizer")
    validation: ValidationSection = _key(ValidationSection, "analytic validation of the optimized gait")
    mujoco: MujocoSection = _key(MujocoSection, "MuJoCo replays")
    outputs: OutputsSection = _key(OutputsSection, "outputs")
    sweep: SweepSection = _key(SweepSection, "parameter sweep")
    cascade: CascadeSection = _key(CascadeSection, "bifurcation diagram over slope (period-doubling cascade)")
    basin: BasinSection = _key(BasinSection, "open-loop basins of attraction, analytic and MuJoCo")
    price: PriceSection = _key(PriceSection, "the price of stability: effort against the bound on rho (issue 14)")
    expect: ExpectSection = _key(ExpectSection, "failures that are the result (null: every enabled stage must succeed)")

    @property
    def slope_rad(self) -> float:
        return math.radians(self.slope_deg)

    @property
    def n_steps(self) -> int:
        """The resolved ``steps``: with auto, 2 for unequal legs or a left/right limit
        (the two sides differ, so the gait repeats after a stride), else 1."""
        if self.steps == "auto":
            return 2 if not self.walker.symmetric or self.optimizer.constraints.per_side else 1
        return int(self.steps)

    @property
    def two_step(self) -> bool:
        """The run uses the two-step (stride) formulation (n_steps == 2)."""
        return self.n_steps == 2

    def steps_why(self) -> str:
        """Why the run has n_steps steps, for error messages."""
        if self.steps != "auto":
            return f"steps is {self.steps}"
        if not self.walker.symmetric:
            return "the legs differ: " + "; ".join(self.walker.differences())
        if self.optimizer.constraints.per_side:
            return "a left/right limit is set in optimizer.constraints"
        return "steps: auto with equal legs and no left/right limit"

    def to_dict(self) -> dict[str, Any]:
        """Plain, fully resolved mapping (lists for tuples), as written to config.yaml."""
        return _to_plain(self)

    def config_hash(self) -> str:
        """sha256 of the canonical JSON of the resolved config (name and description excluded)."""
        data = self.to_dict()
        data.pop("name", None)
        data.pop("description", None)
        data["optimizer"].pop("verbose", None)  # what is printed, not what is computed
        for key in VIDEO_KEYS:  # what is written, not what is computed: turning the video on keeps the hash
            data["outputs"].pop(key, None)
        for path, default in _HASH_REMOVED_KEYS.items():  # as before their removal: old configs keep their hash
            section, key = path.split(".")
            data[section][key] = default
        for path, default in _HASH_OMIT_AT_DEFAULT.items():  # old configs keep their hash
            *parents, last = path.split(".")
            node = data
            for part in parents:
                node = node[part]
            if node.get(last) == default:
                node.pop(last)
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


# Keys removed in issue 12 (REMOVED_KEYS) at their old defaults, hashed as before so that
# sweep directories keep their names (no sweep point depended on them).
_HASH_REMOVED_KEYS: dict[str, Any] = {"passive.required": True, "optimizer.required": True,
                                      "validation.required": True, "mujoco.require_walking": ["tracking"]}


# Keys added after configs and sweep directories were hashed: left out of the hash
# while at their default, so that a config that does not use them keeps its hash.
_HASH_OMIT_AT_DEFAULT: dict[str, Any] = {
    "walker.left": {k: None for k in LEG_KEYS},
    "walker.right": {k: None for k in LEG_KEYS},
    "optimizer.constraints.left": {k: None for k in LIMIT_KEYS},
    "optimizer.constraints.right": {k: None for k in LIMIT_KEYS},
    "steps": "auto",
    "optimizer.strategy": "auto",
    "optimizer.solver": "ipopt",
    "optimizer.stride_period_s": None,
    "optimizer.min_strike_rate_rad_s": 0.1,
    "expect.cascade": None,  # before "expect": a config that sets another expect key keeps its hash
    "expect.price": None,
    "expect": {"passive": None, "simulation": None, "optimizer": None, "validation": None,
               "mujoco": {"passive": None, "open_loop": None, "tracking": None}, "sweep": None},
    "cascade": dataclasses.asdict(CascadeSection()),
    "mujoco.perturbation_deg": 0.0,
    "basin": dataclasses.asdict(BasinSection()),
    "price": {**dataclasses.asdict(PriceSection()), "cases": []},  # to_dict writes lists
    "optimizer.stability": dataclasses.asdict(StabilitySection()),
    "sweep.by_slope": dataclasses.asdict(BySlopeSection()),
    "sweep.backend": None,
    "sweep.workers": None,
    "sweep.allow_failed_points": False,
}


# ----------------------------------------------------------------------------- loading


def _linspace(start: float, stop: float, num: int) -> list[float]:
    # Rounded so that 0.25 + k * step prints as the decimal the user meant.
    return [round(start + (stop - start) * k / (num - 1), 12) for k in range(num)]


def _to_plain(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [_to_plain(v) for v in obj]
    return obj


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 6, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 50, 50, 40


def _truncate(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _describe(value: Any) -> str:
    """Short repr for error messages: reprlib stops at a few items and levels, so a
    huge value (an expanded alias bomb) costs nothing to describe."""
    return f"{_truncate(_REPR.repr(value))} ({type(value).__name__})"


def _bounds_text(meta: dict) -> str:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and hi is not None:
        return f" in {'(' if meta['lo_open'] else '['}{lo:g}, {hi:g}{')' if meta['hi_open'] else ']'}"
    if lo is not None:
        return f" {'>' if meta['lo_open'] else '>='} {lo:g}"
    if hi is not None:
        return f" {'<' if meta['hi_open'] else '<='} {hi:g}"
    return ""


def _in_bounds(x: float, meta: dict) -> bool:
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (x < lo or (meta["lo_open"] and x == lo)):
        return False
    return not (hi is not None and (x > hi or (meta["hi_open"] and x == hi)))


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) if a is not type(None) else "null" for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of ({_type_name(args[0])})"
        return f"a list of {len(args)} numbers"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    return str(tp)


class _Loader:
    def __init__(self) -> None:
        self.errors: list[str] = []

    def fail(self, path: str, expected: str, value: Any) -> None:
        self.errors.append(f"{path}: expected {expected}, received {_describe(value)}")

    def section(self, cls: type, data: Any, path: str) -> Any:
        if data is None:
            data = {}
        if not isinstance(data, dict):
            self.fail(path or "<top level>", "a mapping of keys", data)
            return None
        hints = typing.get_type_hints(cls)
        names = [f.name for f in dataclasses.fields(cls)]
        for key in data:
            if key not in names:
                where = f"{path}.{key}" if path else str(key)
                if where in REMOVED_KEYS:  # issues 12 and 13
                    self.errors.append(removed_key_error(where, data[key]))
                    continue
                close = difflib.get_close_matches(str(key), names, n=1, cutoff=0.6)
                hint = f"; did you mean {close[0]}?" if close else f"; valid keys: {', '.join(names)}"
                self.errors.append(f"{where}: unknown key{hint}")
        kwargs = {}
        for f in dataclasses.fields(cls):
            where = f"{path}.{f.name}" if path else f.name
            if f.name in data:
                kwargs[f.name] = self.value(hints[f.name], data[f.name], where, dict(f.metadata))
        if any(v is _BAD for v in kwargs.values()):
            return _BAD
        try:
            return cls(**{k: v for k, v in kwargs.items()})
        except (TypeError, ValueError) as err:  # pragma: no cover - schema bug
            self.errors.append(f"{path or '<top level>'}: {err}")
            return _BAD

    def value(self, tp: Any, value: Any, path: str, meta: dict) -> Any:
        unit = f" [{meta['unit']}]" if meta.get("unit") and meta["unit"] not in ("-",) else ""
        origin = get_origin(tp)
        if origin in (Union, types.UnionType):
            args = [a for a in get_args(tp) if a is not type(None)]
            if value is None and type(None) in get_args(tp):
                return None
            for a in args:  # pick the branch whose shape matches
                sub = _Loader()
                out = sub.value(a, value, path, meta)
                if not sub.errors:
                    return out
            if len(args) == 1:
                return self.value(args[0], value, path, meta)
            if isinstance(value, (list, tuple)):  # report against the list branch of matching length
                for a in args:
                    if get_origin(a) is tuple and len(get_args(a)) == len(value):
                        return self.value(a, value, path, meta)
            numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
            bounds = _bounds_text(meta) if numeric and any(a in (int, float) for a in args) else ""
            self.fail(path, _type_name(tp) + bounds + unit, value)
            return _BAD
        if dataclasses.is_dataclass(tp):
            return self.section(tp, value, path)
        if origin is Literal:
            choices = get_args(tp)
            if value not in choices:
                close = difflib.get_close_matches(str(value), [str(c) for c in choices], n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]}?)" if close else ""
                self.fail(path, _type_name(tp) + hint, value)
                return _BAD
            return value
        if origin is tuple:
            args = get_args(tp)
            if not isinstance(value, (list, tuple)):
                self.fail(path, _type_name(tp) + unit, value)
                return _BAD
            if len(args) == 2 and args[1] is Ellipsis:
                items = [self.value(args[0], v, f"{path}[{i}]", meta) for i, v in enumerate(value)]
                return _BAD if _BAD in items else tuple(items)
            if len(value) != len(args):
                self.fail(path, _type_name(tp) + unit, value)
                return _BAD
            items = [self.value(a, v, f"{path}[{i}]", meta) for i, (a, v) in enumerate(zip(args, value))]
            if _BAD in items:
                return _BAD
            if meta.get("ordered") and not items[0] < items[1]:
                self.fail(path, f"(lo, hi) with lo < hi{unit}", value)
                return _BAD
            return tuple(items)
        if tp is bool:
            if not isinstance(value, bool):
                self.fail(path, "true or false", value)
                return _BAD
            return value
        if tp is str:
            if not isinstance(value, str):
                self.fail(path, "a string", value)
                return _BAD
            return value
        if tp in (float, int):
            if isinstance(value, str) and tp is float:
                with contextlib.suppress(ValueError):  # PyYAML reads 1e-4 (no dot) as a string
                    value = float(value)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if tp is int and ok and not float(value).is_integer():
                ok = False
            if not ok or not math.isfinite(float(value)):
                self.fail(path, _type_name(tp) + unit, value)
                return _BAD
            value = int(value) if tp is int else float(value)
            if not _in_bounds(value, meta):
                self.fail(path, f"{_type_name(tp)}{_bounds_text(meta)}{unit}", value)
                return _BAD
            return value
        raise TypeError(f"unsupported schema type {tp} at {path}")  # pragma: no cover


_BAD = object()


def _numeric_leaf(path: str) -> tuple[Any, dict] | None:
    """(type, metadata) of a numeric leaf of the schema at a dotted path, else None."""
    cls: Any = ExperimentConfig
    parts = path.split(".")
    for i, part in enumerate(parts):
        if not dataclasses.is_dataclass(cls):
            return None
        fmap = {f.name: f for f in dataclasses.fields(cls)}
        if part not in fmap:
            return None
        tp = typing.get_type_hints(cls)[part]
        if i == len(parts) - 1:
            union = get_origin(tp) in (Union, types.UnionType)
            base = [a for a in get_args(tp) if a is not type(None)] if union else [tp]
            return (tp, dict(fmap[part].metadata)) if base and base[0] in (float, int) else None
        cls = tp
    return None


def removed_key_error(path: str, value: Any) -> str:
    """The error line of a key in REMOVED_KEYS, set to ``value``."""
    instead = REMOVED_KEYS[path]
    return f"{path}: removed; {instead(value) if callable(instead) else instead}"


def _check_unknown_path(path: str, value: Any = None) -> str | None:
    """An error line if the dotted path does not name a key of the schema (``value``:
    what --set gives it, for the message of a removed key)."""
    if path in REMOVED_KEYS:
        return removed_key_error(path, value)
    cls: Any = ExperimentConfig
    walked = []
    for part in path.split("."):
        if not dataclasses.is_dataclass(cls):
            return f"{'.'.join(walked)}: is not a section, so {path} does not exist"
        names = [f.name for f in dataclasses.fields(cls)]
        if part not in names:
            where = ".".join([*walked, part])
            close = difflib.get_close_matches(part, names, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]}?" if close else f"; valid keys: {', '.join(names)}"
            return f"{where}: unknown key{hint}"
        cls = typing.get_type_hints(cls)[part]
        walked.append(part)
    return None


def set_dotted(data: dict, path: str, value: Any) -> dict:
    """Copy of the raw mapping with ``path`` (a.b.c) set to value."""
    out = copy.deepcopy(data)
    node = out
    parts = path.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            child = {}
            node[part] = child
        node = child
    node[parts[-1]] = value
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """'optimizer.intervals=20' -> ('optimizer.intervals', 20); the value is YAML."""
    if "=" not in text:
        raise ConfigError(f"--set {text}: expected key=value")
    key, raw = text.split("=", 1)
    key = key.strip()
    try:
        value = parse_yaml(raw) if raw.strip() else None
    except ConfigError as err:
        raise ConfigError(f"--set {key}: the value is not valid YAML ({err})") from None
    return key, value


def from_dict(data: Any, overrides: list[str] | tuple[str, ...] = (), source: str | None = None,
              default_name: str = "experiment") -> ExperimentConfig:
    """Validate a raw mapping (plus ``key=value`` overrides) into an ExperimentConfig."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"<top level>: expected a mapping of keys, received {_describe(data)}", source)
    errors = []
    for text in overrides:
        key, value = parse_override(text)
        bad = _check_unknown_path(key, value)
        if bad:
            errors.append(f"--set {bad}")
            continue
        data = set_dotted(data, key, value)
    if errors:
        raise ConfigError(errors, source)
    loader = _Loader()
    cfg = loader.section(ExperimentConfig, data, "")
    if not loader.errors:
        loader.errors.extend(_check_semantics(cfg, data))
    if loader.errors:
        raise ConfigError(loader.errors, source)
    if not cfg.name:
        cfg = dataclasses.replace(cfg, name=default_name)
    return cfg


def _check_semantics(cfg: ExperimentConfig, data: dict) -> list[str]:
    """Cross-key rules, and each sweep value validated as if set with --set."""
    errors = []
    for name in ("name",):
        value = getattr(cfg, name)
        if value and (not all(c.isalnum() or c in "-_." for c in value) or value.startswith(".")):
            errors.append(f"name: expected letters, digits, '-', '_' or '.', received {value!r}")
    if cfg.optimizer.enabled and cfg.optimizer.seed == "passive" and cfg.slope_deg <= 0:
        errors.append(
            f"optimizer.seed: 'passive' needs a downhill slope (slope_deg > 0), received slope_deg {cfg.slope_deg:g}; "
            "use paper_small or paper_large"
        )
    errors.extend(_check_steps(cfg))
    lengths = set()
    for i, axis in enumerate(cfg.sweep.axes):
        where = f"sweep.axes[{i}]"
        if (axis.values is None) == (axis.range is None):
            errors.append(f"{where}: expected exactly one of values or range")
            continue
        if axis.key.startswith("sweep") or axis.key in ("name", "description"):
            errors.append(f"{where}.key: cannot sweep {axis.key!r}")
            continue
        unknown = _check_unknown_path(axis.key)
        if unknown:
            errors.append(f"{where}.key: {unknown}")
            continue
        if _numeric_leaf(axis.key) is None:
            errors.append(f"{where}.key: expected the path of a numeric key, received {axis.key!r}")
            continue
        if axis.key.startswith(("walker.left.", "walker.right.", "optimizer.constraints.left.",
                                "optimizer.constraints.right.")):
            errors.append(f"{where}.key: per-leg keys cannot be swept yet (sweeps run the one-step stages), "
                          f"received {axis.key!r}")
            continue
        points = axis.points
        lengths.add(len(points))
        if not points:
            errors.append(f"{where}.values: expected at least one value")
        tp, meta = _numeric_leaf(axis.key)  # once per axis: get_type_hints costs 2 ms
        for j, v in enumerate(points):
            sub = _Loader()
            sub.value(tp, v, axis.key, meta)
            errors.extend(f"{where}.values[{j}] -> {e}" for e in sub.errors)
    if len(lengths) > 1 and not cfg.sweep.grid:
        errors.append(f"sweep.axes: zipped axes need equal lengths, received {sorted(lengths)}")
    keys = [a.key for a in cfg.sweep.axes]
    if cfg.sweep.chain is not None and cfg.sweep.chain not in keys:
        errors.append(f"sweep.chain: expected one of the swept keys {keys}, received {cfg.sweep.chain!r}")
    if cfg.sweep.period_doubling_deg is not None and cfg.sweep.chain != "slope_deg":
        errors.append("sweep.period_doubling_deg: needs sweep.chain: slope_deg (one search per walker)")
    if len(set(keys)) < len(keys):
        errors.append(f"sweep.axes: a key is swept twice: {keys}")
    errors.extend(_check_periods(cfg))
    v = cfg.validation
    if v.enabled and v.require_stable and not v.multipliers:
        errors.append("validation.require_stable: true needs the multipliers, but validation.multipliers is false; "
                      "set validation.multipliers: true or validation.require_stable: false")
    m = cfg.mujoco
    if m.perturbation_deg != 0.0 and m.modes and m.steps < MIN_DECAY_STEPS:
        errors.append(f"mujoco.steps: a perturbed replay (mujoco.perturbation_deg: {m.perturbation_deg:g}) needs at "
                      f"least {MIN_DECAY_STEPS} steps to fit its decay (the deviation must reach MuJoCo's floor and "
                      f"stay there for the last third of the walk), received {m.steps}")
    errors.extend(_check_by_slope(cfg))
    errors.extend(_check_cascade(cfg))
    errors.extend(_check_stability(cfg))
    errors.extend(_check_price(cfg))
    errors.extend(_check_cost(cfg))
    return errors


# A 0.5 deg offset (1e-2 in walker.decay's weighted norm) reaches MuJoCo's floor of
# about 1e-4 in ln(1e-2) / ln(rho) steps: 9 at rho = 0.58, 21 at 0.8; the floor and
# MuJoCo's own cycle are then estimated over the last third of the walk.
MIN_DECAY_STEPS = 30


def _check_by_slope(cfg: ExperimentConfig) -> list[str]:
    """sweep.by_slope and sweep.workers: used only by a sweep (with the optimizer, for
    by_slope); no passive seed at a level or uphill point, whether it comes from the
    point's case or from optimizer.seed."""
    sw = cfg.sweep
    errors = []
    if sw.workers is not None and sw.backend not in ("local", "dask"):
        errors.append(f"sweep.workers: needs sweep.backend local or dask, received sweep.backend {sw.backend}")
    if sw.by_slope == BySlopeSection():
        return errors
    if not sw.enabled or "optimizer" not in sw.stages:
        errors.append("sweep.by_slope: sets optimizer options per sweep point, so it needs sweep.axes and the "
                      f"optimizer in sweep.stages, received {len(sw.axes)} axes and stages {list(sw.stages)}")
        return errors
    slopes = next((a.points for a in sw.axes if a.key == "slope_deg"), (cfg.slope_deg,))
    seen = set()
    for slope in slopes:
        name, case = sw.by_slope.case(slope)
        seed = case.seed or cfg.optimizer.seed
        if seed == "passive" and slope <= 0 and name not in seen:
            seen.add(name)
            source = f"sweep.by_slope.{name}.seed" if case.seed else "optimizer.seed"
            errors.append(f"sweep.by_slope.{name}.seed: 'passive' needs a downhill slope, but the {name} sweep point "
                          f"at slope_deg {slope:g} gets it from {source}; set sweep.by_slope.{name}.seed: "
                          "paper_small or paper_large")
    return errors


def _check_price(cfg: ExperimentConfig) -> list[str]:
    """The price sweep needs cases with distinct labels, a passive seed only downhill,
    a one-step run and a transcription with flow sensitivities."""
    pr = cfg.price
    if not pr.enabled:
        return []
    errors = []
    if not pr.cases:
        errors.append("price.cases: expected at least one case ({label, slope_deg, objective, seed}), received none")
    labels = [c.label for c in pr.cases]
    if len(set(labels)) < len(labels):
        errors.append(f"price.cases: labels must differ, received {labels}")
    for i, c in enumerate(pr.cases):
        if not c.label or not all(ch.isalnum() or ch in "-_" for ch in c.label):
            errors.append(f"price.cases[{i}].label: expected letters, digits, '-' or '_', received {c.label!r}")
        if c.seed == "passive" and c.slope_deg <= 0:
            errors.append(f"price.cases[{i}].seed: 'passive' needs a downhill slope (slope_deg > 0), received "
                          f"slope_deg {c.slope_deg:g}; use paper_small or paper_large")
    if cfg.n_steps != 1:
        errors.append(f"price.enabled: the price sweep runs one-step gaits, received steps {cfg.n_steps} "
                      f"({cfg.steps_why()})")
    if cfg.optimizer.transcription == "paper":
        errors.append("optimizer.transcription: price.enabled needs hermite_simpson or trapezoidal (the map Jacobian "
                      "differentiates the transcription's own equations), received 'paper'")
    if cfg.sweep.enabled or cfg.cascade.enabled:
        errors.append("price.enabled: a config runs either the price sweep, a sweep or a cascade")
    return errors


def _check_stability(cfg: ExperimentConfig) -> list[str]:
    """optimizer.stability: its options need a bound or the minimization, the effort
    budget needs the minimization, and the map Jacobian needs a transcription with
    flow sensitivities. A sweep of optimizer.stability.max_multiplier sets the bound
    at every point, so the base config may leave it null."""
    s = cfg.optimizer.stability
    swept = any(a.key == "optimizer.stability.max_multiplier" for a in cfg.sweep.axes)
    errors = []
    default = StabilitySection()
    extra = [f"{f.name} {getattr(s, f.name)!r}" for f in dataclasses.fields(s)
             if f.name not in ("max_multiplier", "minimize") and getattr(s, f.name) != getattr(default, f.name)]
    if not s.enabled and not swept and extra:
        errors.append(f"optimizer.stability: expected max_multiplier (a bound on rho) or minimize: true, received "
                      f"only {', '.join(extra)}; set optimizer.stability.max_multiplier: 0.8 or "
                      "optimizer.stability.minimize: true")
    if s.effort_budget is not None and not s.minimize:
        errors.append(f"optimizer.stability.effort_budget: needs optimizer.stability.minimize: true (with a bound on "
                      f"rho the effort is the objective), received effort_budget {s.effort_budget:g} and minimize "
                      "false")
    if (s.enabled or swept) and cfg.optimizer.transcription == "paper":
        errors.append("optimizer.transcription: optimizer.stability needs hermite_simpson or trapezoidal (the map "
                      "Jacobian differentiates the transcription's own equations), received 'paper'")
    return errors


MAX_CASCADE_STEPS = 2_000_000  # slopes x (transient + recorded) steps: ~1-2 ms a step, so 35-70 core-minutes


def _check_cascade(cfg: ExperimentConfig) -> list[str]:
    """The cascade's slope range, step count and cost, and what it cannot be combined with."""
    c = cfg.cascade
    if not c.enabled:
        return []
    errors = []
    if not c.slope_start_deg < c.slope_stop_deg:
        errors.append(f"cascade.slope_stop_deg: expected a slope above cascade.slope_start_deg "
                      f"({c.slope_start_deg:g} deg), received {c.slope_stop_deg:g}")
    if c.transient_steps + c.steps > 10_000:
        errors.append(f"cascade.steps: transient_steps + steps = {c.transient_steps + c.steps:,} is more than the "
                      "10,000 steps of one simulation (walker.simulate.MAX_STEPS)")
    total = c.slopes * (c.transient_steps + c.steps)
    if total > MAX_CASCADE_STEPS:
        errors.append(f"cascade.slopes: {c.slopes:,} slopes x {c.transient_steps + c.steps:,} steps = {total:,} "
                      f"passive steps, more than the limit of {MAX_CASCADE_STEPS:,} (about 1-2 ms each on one core)")
    if c.chains > c.slopes:
        errors.append(f"cascade.chains: expected at most cascade.slopes ({c.slopes}) chains, received {c.chains}")
    if not cfg.walker.symmetric:
        errors.append("cascade.enabled: the cascade is drawn for equal legs, received "
                      + "; ".join(cfg.walker.differences()))
    if cfg.sweep.enabled:
        errors.append("cascade.enabled: a config draws either a cascade or a sweep; move the sweep to its own config")
    return errors


# Options whose cost is absurd are refused before any work, with the estimate. Each
# limit is far above the configs in configs/ and below where a run stops being one.
MAX_SWEEP_POINTS = 100_000  # a point is one passive solve at least: 0.1-1 s, so 3-30 h on 1 core
MAX_SCAN_POINTS = 1000  # period-doubling scan per chain (stability_atlas.yaml: 20)
MAX_INTERVALS = 400  # optimizer.intervals: 40 solves in 0.1 s; 2000 took 84 s and 3.4 GB (issue 12)
MAX_MUJOCO_RATE = 100_000  # MuJoCo steps per simulated second (timestep_s >= 1e-5 s)
# 120-240k MuJoCo steps/s from Python (LIBRARY-NOTES), so 1e8 steps is 7-14 minutes.
MAX_MUJOCO_STEPS = 100_000_000
# The optimizer's default minimum step period is 0.05 sqrt(L/g) (walker.spacetime
# step_period_bounds, which this layer does not import: it pulls in casadi); a
# tests/experiments/test_config.py test holds the two equal.
MIN_STEP_PERIOD_SCALE = 0.05


def _time_scale(cfg: ExperimentConfig) -> float:
    """sqrt(L/g) [s] with the mean leg length, as WalkerParams.time_scale and
    AsymmetricWalkerParams.time_scale."""
    legs = [cfg.walker.leg(s)["leg_length"] for s in SIDES]
    return math.sqrt(sum(legs) / len(legs) / cfg.walker.gravity)


def _check_periods(cfg: ExperimentConfig) -> list[str]:
    """The step-period bound is used only with a free period and must exceed the
    optimizer's minimum step period."""
    o = cfg.optimizer
    errors = []
    if o.max_step_period_s is not None and o.step_period_s is not None:
        errors.append(f"optimizer.max_step_period_s: is ignored with a fixed period, received max_step_period_s "
                      f"{o.max_step_period_s:g} and optimizer.step_period_s {o.step_period_s:g}; set only one")
    floor = MIN_STEP_PERIOD_SCALE * _time_scale(cfg)
    if o.max_step_period_s is not None and not o.max_step_period_s > floor:
        errors.append(f"optimizer.max_step_period_s: expected a number > {floor:.4g} [s], the optimizer's minimum "
                      f"step period 0.05 sqrt(L/g) for L = {_time_scale(cfg) ** 2 * cfg.walker.gravity:g} m, "
                      f"received {o.max_step_period_s:g}")
    return errors


def _intervals_error(where: str, n: int) -> str | None:
    if n <= MAX_INTERVALS:
        return None
    return (f"{where}: {n} intervals is too costly, the limit is {MAX_INTERVALS} (the NLP grows as N: about "
            f"{12 * n:,} variables; 40 intervals solve in about 0.1 s, 2000 took 84 s and 3.4 GB)")


def _check_cost(cfg: ExperimentConfig) -> list[str]:
    """Refuse, with the estimate, a sweep, an NLP or a MuJoCo replay too large to run."""
    errors = []
    sw = cfg.sweep
    if sw.axes and all(a.n_values for a in sw.axes) and sw.n_points > MAX_SWEEP_POINTS:
        sizes = " x ".join(str(a.n_values) for a in sw.axes)
        errors.append(f"sweep.axes: a grid of {sizes} = {sw.n_points:,} points, more than the limit of "
                      f"{MAX_SWEEP_POINTS:,} (each point is at least a passive solve, 0.1-1 s)")
    if sw.period_doubling_deg is not None:
        lo, hi = sw.period_doubling_deg
        scan = math.floor((hi - lo) / sw.period_doubling_step_deg) + 1
        if scan > MAX_SCAN_POINTS:
            errors.append(f"sweep.period_doubling_step_deg: {sw.period_doubling_step_deg:g} deg over {lo:g}..{hi:g} "
                          f"deg is {scan:,} passive solves per chain, more than the limit of {MAX_SCAN_POINTS:,}; "
                          "the flip is located to 1e-6 rad after the scan, so a coarse step loses nothing")
    bad = _intervals_error("optimizer.intervals", cfg.optimizer.intervals) if cfg.optimizer.enabled else None
    errors.extend([bad] if bad else [])
    for i, axis in enumerate(sw.axes):
        if axis.key == "optimizer.intervals" and axis.n_values:
            bad = _intervals_error(f"sweep.axes[{i}] (optimizer.intervals)", int(max(axis.points)))
            errors.extend([bad] if bad else [])
    m = cfg.mujoco
    if m.modes:
        rate = 1.0 / m.timestep_s
        if rate > MAX_MUJOCO_RATE:
            errors.append(f"mujoco.timestep_s: {m.timestep_s:g} s is {rate:.3g} MuJoCo steps per simulated second, "
                          f"more than the limit of {MAX_MUJOCO_RATE:,} (timestep_s >= {1 / MAX_MUJOCO_RATE:g} s; "
                          f"MuJoCo runs 120-240k steps per wall-clock second)")
        else:
            # Each foot strike lasts at most the optimizer's default maximum step
            # period 2 pi sqrt(L/g) (step_period_bounds), or the configured one.
            period = cfg.optimizer.step_period_s or cfg.optimizer.max_step_period_s or 2 * math.pi * _time_scale(cfg)
            total = len(m.modes) * m.steps * period / m.timestep_s
            if total > MAX_MUJOCO_STEPS:
                errors.append(f"mujoco: {len(m.modes)} replays x {m.steps} steps x up to {period:.3g} s / "
                              f"timestep_s {m.timestep_s:g} s = {total:.3g} MuJoCo steps, more than the limit of "
                              f"{MAX_MUJOCO_STEPS:.0e} (about 7-14 minutes); lower mujoco.steps or raise "
                              "mujoco.timestep_s")
    return errors


def _check_steps(cfg: ExperimentConfig) -> list[str]:
    """Options of one gait length used with another (``steps``): the stages each
    length has, and the keys that belong to one formulation only."""
    o = cfg.optimizer
    n = cfg.n_steps
    if n == 1:
        errors = []
        if not cfg.walker.symmetric:
            errors.append("steps: 1 (one symmetric step) needs equal legs, received "
                          + "; ".join(cfg.walker.differences()) + "; use auto or an even number of steps")
        if o.constraints.per_side:
            sides = [f"optimizer.constraints.{s}.{k}" for s in SIDES for k in LIMIT_KEYS
                     if getattr(getattr(o.constraints, s), k) is not None]
            errors.append(f"steps: 1 (one symmetric step) cannot apply per-leg limits, received "
                          f"{', '.join(sides)}; use auto or 2, or the shared optimizer.constraints keys")
        if errors:
            return errors
        if o.stride_period_s is not None:
            return [f"optimizer.stride_period_s: is for two-step runs (steps: 2, unequal legs or per-leg "
                    f"limits), received {o.stride_period_s:g} in a one-step run; use optimizer.step_period_s"]
        if o.min_strike_rate_rad_s != 0.1:
            return [f"optimizer.min_strike_rate_rad_s: is for two-step runs (steps: 2, unequal legs or "
                    f"per-leg limits), received {o.min_strike_rate_rad_s:g} in a one-step run"]
        return []
    why = cfg.steps_why()
    label = "two-step" if n == 2 else f"{n}-step"
    errors = []
    if n % 2 and not cfg.walker.symmetric:
        errors.append(f"steps: a walker with unequal legs repeats after an even number of steps, received {n} ("
                      + "; ".join(cfg.walker.differences()) + ")")
    if n > MAX_OPTIMIZER_STEPS and o.enabled:
        errors.append(f"optimizer.enabled: the optimizer handles gaits of at most {MAX_OPTIMIZER_STEPS} steps "
                      f"(one step or a stride), received steps {n}; set optimizer.enabled: false (the passive "
                      "stage and the passive MuJoCo replay run any number of steps)")
    if n > MAX_OPTIMIZER_STEPS and set(cfg.mujoco.modes) - {"passive"}:
        bad = ", ".join(m for m in cfg.mujoco.modes if m != "passive")
        errors.append(f"mujoco.modes: {bad} replays an optimized gait, which needs at most {MAX_OPTIMIZER_STEPS} "
                      f"steps, received steps {n}; use [passive]")
    if o.transcription != "hermite_simpson":
        errors.append(f"optimizer.transcription: the two-step (stride) optimizer is Hermite-Simpson only, received "
                      f"{o.transcription!r} (two-step because {why}); use hermite_simpson")
    if o.step_period_s is not None:
        errors.append(f"optimizer.step_period_s: fixes the one-step period; a two-step run (because {why}) has two "
                      f"step periods, received {o.step_period_s:g}; use optimizer.stride_period_s")
    if cfg.passive.gait != "long":
        errors.append(f"passive.gait: the {label} passive analysis follows the long-period gait, received "
                      f"{cfg.passive.gait!r} ({label} because {why})")
    if cfg.sweep.enabled:
        errors.append(f"sweep: {label} runs cannot be swept yet (sweeps run the one-step stages; {label} because "
                      f"{why})")
    return errors


# ----------------------------------------------------------------------------- YAML

# Limits of a config document, far above any real config (configs/ nests at most 6
# levels and the largest, stability_atlas.yaml, has under 200 nodes) and far below
# what hurts: the composer recurses once per level (Python's limit of 1000 frames is
# hit at a few hundred levels), and aliases let 1 KB of text expand to 10^9 nodes,
# which the schema walk and its error messages would then visit.
# Pure-Python PyYAML composes only about 4,000 nodes a second on a loaded 2-core
# machine (measured: 10,000 list items in 2.5-4.9 s), so the node and byte limits
# keep a refusal within the 5 s of issue 12 (interpreter start included).
MAX_YAML_DEPTH = 64  # nested mappings and lists
MAX_YAML_NODES = 5_000  # scalars, lists and mappings after expanding every alias (configs/: at most 62)
MAX_CONFIG_BYTES = 100_000  # configs/ holds files of 1-5 kB


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses documents nested deeper than MAX_YAML_DEPTH while it
    scans flow collections and composes nodes (before Python's recursion limit)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        self._nodes += 1  # distinct nodes (an alias counts once): at most the expanded count
        try:
            if self._nodes > MAX_YAML_NODES:
                raise yaml.composer.ComposerError(
                    None, None, f"more than {MAX_YAML_NODES:,} nodes (the limit of a config)",
                    self.peek_event().start_mark)
            if self._depth > MAX_YAML_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f"nested deeper than {MAX_YAML_DEPTH} levels (the limit of a config)",
                    self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def fetch_flow_collection_start(self, token_class: Any) -> None:
        # The scanner looks ahead over every open '[' / '{' (a possible simple key),
        # quadratically: 1000 of them cost 2 s before the composer sees any depth.
        if self.flow_level >= MAX_YAML_DEPTH:
            raise yaml.scanner.ScannerError(None, None, f"nested deeper than {MAX_YAML_DEPTH} levels (the limit of "
                                            "a config)", self.get_mark())
        super().fetch_flow_collection_start(token_class)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_expansion(root: yaml.Node) -> None:
    """Raise a ComposerError when the document, with every alias expanded, has more
    than MAX_YAML_NODES nodes or an alias inside its own anchor. Each distinct node
    is visited once (sizes memoized), so an anchor bomb costs its text size, not
    its expansion."""
    size: dict[int, int] = {}
    active: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, finished = stack.pop()
        key = id(node)
        if finished:
            active.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in _children(node))
            if size[key] > MAX_YAML_NODES:
                raise yaml.composer.ComposerError(
                    None, None, f"aliases expand this node to {size[key]:.3g} nodes, more than the "
                    f"{MAX_YAML_NODES:,} of a config (an alias bomb?)", node.start_mark)
            continue
        if key in size:
            continue
        if key in active:  # reached again from inside its own subtree
            raise yaml.composer.ComposerError(None, None, "an alias refers to its own anchor (a recursive "
                                              "structure), which a config cannot hold", node.start_mark)
        active.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)


def _check_duplicate_keys(root: yaml.Node) -> list[str]:
    """'walker.hip_mass: duplicate key, on lines 3 and 7' for each key given twice in
    one mapping (YAML itself would keep the last one silently); merge keys (<<) are
    not duplicates."""
    errors = []
    seen: set[int] = set()
    stack: list[tuple[yaml.Node, str]] = [(root, "")]
    while stack:
        node, path = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.SequenceNode):
            stack.extend((c, f"{path}[{i}]") for i, c in enumerate(node.value))
        elif isinstance(node, yaml.MappingNode):
            first: dict[str, int] = {}
            for k, v in node.value:
                if k.tag == "tag:yaml.org,2002:merge" or not isinstance(k, yaml.ScalarNode):
                    continue
                where = f"{path}.{k.value}" if path else str(k.value)
                line = k.start_mark.line + 1
                if k.value in first:
                    errors.append(f"{where}: duplicate key, on lines {first[k.value]} and {line}")
                else:
                    first[k.value] = line
                stack.append((v, where))
    return sorted(errors)


def parse_yaml(text: str, source: str | None = None) -> Any:
    """The YAML document in ``text`` as plain Python (safe types only), or None when
    it is empty. Raises ConfigError for invalid YAML, nesting deeper than
    MAX_YAML_DEPTH, more than MAX_YAML_NODES nodes once aliases are expanded, and
    duplicate keys, each with its line."""
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expansion(node)
        dup = _check_duplicate_keys(node)
        if dup:
            raise ConfigError(dup, source)
        return loader.construct_document(node)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(err, "problem", None) or _truncate(str(err))
        raise ConfigError(f"invalid YAML{where}: {problem}", source) from None
    finally:
        loader.dispose()


def load(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> ExperimentConfig:
    """Read and validate a YAML config file. Raises ConfigError (a bad-input error).

    The file is parsed by ``parse_yaml`` (nesting, alias and duplicate-key limits) and
    must be a non-empty mapping: an empty file, or one of only comments, is an error
    rather than a run of every default (every config in configs/ sets at least a
    ``description``, which ``python -m experiments list`` shows)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"config file not found: {path}")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a YAML config file")
    try:
        size = path.stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(f"the file has {size:,} bytes, more than the {MAX_CONFIG_BYTES:,} of a config",
                              str(path))
        text = path.read_text()
    except UnicodeDecodeError as err:
        raise ConfigError(f"not a text file: {err}", str(path)) from None
    except OSError as err:
        raise ConfigError(f"cannot read the config file: {err.strerror or err}", str(path)) from None
    data = parse_yaml(text, str(path))
    if data is None or data == {}:
        raise ConfigError("empty config: a config file must be a mapping with at least one key, e.g. "
                          "`description: what this experiment does` (keys and defaults: python -m experiments keys)",
                          str(path))
    return from_dict(data, overrides, source=str(path), default_name=path.stem)


def with_value(cfg: ExperimentConfig, path: str, value: Any) -> ExperimentConfig:
    """The config with one dotted key replaced (validated), e.g. for a sweep point."""
    data = set_dotted(cfg.to_dict(), path, value)
    data["sweep"] = {}
    return from_dict(data, default_name=cfg.name)


def sweep_point(cfg: ExperimentConfig, keys: tuple[str, ...], row: tuple[float, ...]) -> ExperimentConfig:
    """The validated config of one sweep point: each swept key set (an integer key
    gets an integer), then its slope's sweep.by_slope settings, without the sweep."""
    data = cfg.to_dict()
    for key, v in zip(keys, row):
        leaf = data
        for part in key.split("."):
            leaf = leaf[part]
        data = set_dotted(data, key, int(v) if isinstance(leaf, int) and float(v).is_integer() else float(v))
    case = cfg.sweep.by_slope.case(float(data["slope_deg"]))[1]
    data["optimizer"].update({k: v for k, v in dataclasses.asdict(case).items() if v is not None})
    data["sweep"] = {}
    return from_dict(data, default_name=cfg.name)


def dump_yaml(cfg: ExperimentConfig) -> str:
    """The resolved config as YAML (every key, defaults filled in)."""
    header = f"# Resolved config of run {cfg.name!r} (every key, defaults filled in); sha256 {cfg.config_hash()[:16]}\n"
    return header + yaml.dump(cfg.to_dict(), Dumper=_FlowListDumper, sort_keys=False)


class _FlowListDumper(yaml.SafeDumper):
    """Block mappings, flow lists of scalars ([15.0, -15.0, -60.0, 0.0])."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(not isinstance(v, (dict, list)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowListDumper.add_representer(list, _represent_list)


def reference(cls: type = ExperimentConfig, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """(dotted key, default, unit, doc) rows of the whole schema, for docs and --help."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        path = f"{prefix}{f.name}"
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            rows.append((path, "", "", f.metadata.get("doc", "")))
            rows.extend(reference(tp, path + "."))
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        meta = dict(f.metadata)
        doc = meta.get("doc", "") + (f"; {_type_name(tp).strip()}{_bounds_text(meta)}" if meta else "")
        rows.append((path, json.dumps(_to_plain(default)), meta.get("unit", ""), doc))
    return rows
