"""The experiment pipeline: ``run(config, out_dir) -> metrics``, for gaits of n steps.

Stages, each as the config asks (DESIGN.md, "What the system is"), for the run's
n = ``config.n_steps`` (``steps: auto|1|2|4|...``; auto: 2 for unequal legs or a
left/right limit, else 1):

1. passive    the passive n-step gait (walker.gait.find_gait, exact multipliers);
              for unequal legs followed from the mean walker along a homotopy in
              the legs, which says where it stops existing; for equal legs and n a
              power of two, the gait of least period n where the period-doubling
              cascade has reached it; and the paper's 100-step simulation from
              (+15 deg, -15 deg, -60 deg/s, 0) (paper Fig. 2);
2. optimizer  space-time constraints optimization: one step (walker.spacetime) or a
              stride (walker.spacetime with steps=2, per-leg limits); with pathologic
              constraints also the gait without them (the compensation);
3. validation forward integration of the optimized gait in the analytic model;
4. mujoco     replays in MuJoCo (walker.replay): passive, open_loop, tracking;
5. sweep      the one-step stages above at every sweep point;
6. basin      optional (``basin.enabled``): the open-loop basins of attraction
              (walker.basin) of the optimized gait and of the passive gait, in the
              analytic model and in MuJoCo, as ``basin/<gait>/<engine>/fraction``,
              ``basin/<gait>/agreement`` (gait: optimized, passive) and basin.png.

The optimizer handles n <= 2 (experiments.config.MAX_OPTIMIZER_STEPS); the
"optimizer" and "validation" sections below are the only callers of the
optimizers, so that the n-step optimizer replaces just them.

Metrics. n = 1 and n = 2 keep the names of the one-step and the stride runs. For a
stride, "left step" is the step on which the left leg swings and strikes, and names
ending in ``_left``/``_right`` (before the unit) refer to that step or leg; symmetry
indices are 2 (L - R) / (L + R) [-]. For n > 2 (step k = 0 .. n-1 in dynamical
order, step 0 on the left stance): ``run/steps``, ``passive/steps`` n;
``passive/least_period`` the smallest d after which the gait repeats [steps];
``passive/exists``; ``passive/period_s`` [s] and ``passive/speed_m_s`` [m/s] over
the n steps; ``passive/max_multiplier``, ``passive/stable`` and
``passive/multiplier_<i>_re|_im`` of the n-step map; ``passive/newton_iterations``;
per step ``passive/step_<k>/stance`` (left|right), ``step_period_s`` [s],
``step_length_m`` [m] at the strike that ends step k, and ``theta_s_deg``,
``rate_s_deg_s``, ``rate_n_deg_s`` [deg, deg/s] just after the strike that starts
it; with unequal legs the homotopy's ``passive/homotopy_*``, ``passive/lost_*`` and
``passive/last/...`` (as under ``passive/stride/`` for n = 2); ``mujoco/passive/...``
as for one step, and the per-step pattern against the analytic cycle
(``gait_pattern_metrics``; the replay fails with outcome "pattern" outside its bars).

A failing stage records its status, outcome and reason in the metrics and the run
goes on where that makes sense (no replay of a gait that was never found). The run
is ok (``run/status`` = "ok") only when every enabled stage succeeded, or failed
exactly as the config's ``expect`` section declares (a negative result); otherwise
``run/status`` is "failed" (exit code 1) and ``run/failed_stages`` names each stage
that failed, or that did not fail as expected (``outcome``).

``compute(config)`` does the work and returns a ``RunResult`` (no I/O);
``write_run(result, dir)`` writes every output; ``run`` does both, atomically.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import importlib
import json
import logging
import math
import os
import pickle
import signal
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from experiments import feasibility, interrupts, sweeps
from experiments.config import SIDES, ExperimentConfig, dump_yaml, sweep_point
from experiments.metrics import (
    _clean,
    _deg,
    _multiplier_metrics,
    _orbit_metrics,
    multiplier_gap_metrics,
    passive_metrics,
    solution_metrics,
    stability_metrics,
    sweep_solution_metrics,
    validation_metrics,
)
from experiments.options import _spacetime, config_reason, optimizer_options, params_of
from experiments.outcome import Metrics, Stage, failed_stage, outcome_metrics
from experiments.rundir import AtomicRunDir, provenance
from experiments.sweeps import SweepResult
from walker import Gait, LimitCycle, NoLimitCycleError, SimulationResult, WalkerParams, continue_slope, find_limit_cycle
from walker import simulate as simulate_walker
from walker.gait import LegHomotopy, PeriodicOrbit, find_gait, flip_margin, follow_leg_homotopy, section_state
from walker.params import LEGS, AsymmetricWalkerParams, as_asymmetric

log = logging.getLogger("experiments")

HOMOTOPY_MAX_STEP = 0.025  # [-] largest homotopy step, dense enough to see where stability changes (~1 s more)
EFFORT_FLOOR = 1e-9  # [rad^2/s^4] below this on both sides the effort symmetry index is noise (None)
CONVERGED = 1e-4  # "converges within four decimal places" (paper, Results) [rad, rad/s]


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class PassiveResult:
    """The passive stage: the n-step gait (None if not found), n steps from it (or 2n
    for odd n, one leg's full cycle), the forward simulation from
    passive.initial_state, and for unequal legs the leg homotopy."""

    gait: Gait | None
    cycle_trajectory: SimulationResult | None
    simulation: SimulationResult | None
    homotopy: LegHomotopy | None = None

    @property
    def cycle(self) -> LimitCycle | None:
        """The one-step gait (LimitCycle view), None unless n = 1."""
        return LimitCycle.of(self.gait) if self.gait is not None and self.gait.steps == 1 else None

    @property
    def stride(self):
        """The two-step gait (walker.stride.StrideCycle view), None unless n = 2."""
        from walker.stride import StrideCycle

        return StrideCycle.of(self.gait) if self.gait is not None and self.gait.steps == 2 else None


@dataclass(frozen=True)
class OptimizationResult:
    solution: Any  # walker.spacetime.GaitSolution (n steps)
    unconstrained: Any | None  # the same problem without pathologic constraints, or None


@dataclass(frozen=True)
class RunResult:
    config: ExperimentConfig
    params: WalkerParams | AsymmetricWalkerParams
    metrics: Metrics
    stages: dict[str, Stage]
    passive: PassiveResult | None = None
    optimization: OptimizationResult | None = None
    validation: Any | None = None  # walker.spacetime.Validation, or a StrideValidation
    replays: dict[str, Any] = field(default_factory=dict)  # mode -> walker.replay.ReplayResult
    replay_references: dict[str, Any] = field(default_factory=dict)  # mode -> reference (.sample, .step_period)
    sweep: SweepResult | None = None
    cascade: Any | None = None  # experiments.cascade.CascadeResult
    basins: dict[str, Any] = field(default_factory=dict)  # gait (optimized, passive) -> walker.basin.BasinResult
    price: Any | None = None  # experiments.price.PriceResult

    @property
    def ok(self) -> bool:
        return self.metrics.get("run/status") == "ok"

    @property
    def steps(self) -> int:
        """n, the steps after which the run's gait repeats (config.n_steps)."""
        return self.config.n_steps

    @property
    def two_step(self) -> bool:
        """A two-step (stride) run: the per-side views of figures and recording."""
        return self.steps == 2


# ----------------------------------------------------------------------------- passive


def stride_cycle_metrics(cycle, prefix: str) -> Metrics:
    """A two-step gait (walker.stride.StrideCycle): per-side step periods [s] and
    lengths [m], symmetry indices [-], stride period [s], length [m] and speed [m/s],
    the post-impact state at the start of each side's step, multipliers of the stride map."""
    m: Metrics = {f"{prefix}/{k}": v for k, v in cycle.asymmetry().items()}
    m.update({
        f"{prefix}/stride_period_s": cycle.stride_period,
        f"{prefix}/stride_length_m": cycle.stride_length,
        f"{prefix}/speed_m_s": cycle.speed,
        **_orbit_metrics(cycle, prefix),
    })
    for side in SIDES:  # the side's step starts with the other leg in stance
        x = cycle.states[cycle.stance.index(AsymmetricWalkerParams.other(side))]
        m[f"{prefix}/theta_s_{side}_deg"] = _deg(x[0])
        m[f"{prefix}/rate_s_{side}_deg_s"] = _deg(x[2])
        m[f"{prefix}/rate_n_{side}_deg_s"] = _deg(x[3])
    return m


def steps_gait_metrics(gait: Gait, prefix: str) -> Metrics:
    """A gait of n > 2 steps: per-step figures under ``prefix/step_<k>/`` and the
    n-step map's multipliers (names in the module docstring)."""
    m: Metrics = {
        f"{prefix}/steps": gait.steps,
        f"{prefix}/least_period": gait.least_period(),
        f"{prefix}/period_s": gait.period,
        f"{prefix}/speed_m_s": gait.speed,
        **_orbit_metrics(gait, prefix),
    }
    for k in range(gait.steps):
        x, s = gait.states[k], f"{prefix}/step_{k}"
        m.update({
            f"{s}/stance": gait.stance[k],
            f"{s}/step_period_s": float(gait.step_periods[k]),
            f"{s}/step_length_m": float(gait.step_lengths[k]),
            f"{s}/theta_s_deg": _deg(x[0]),
            f"{s}/rate_s_deg_s": _deg(x[2]),
            f"{s}/rate_n_deg_s": _deg(x[3]),
        })
    return m


def gait_prefix(steps: int) -> str:
    """Where the passive gait's metrics go: ``passive/stride`` for a stride, else ``passive``."""
    return "passive/stride" if steps == 2 else "passive"


def gait_metrics(gait: Gait, prefix: str | None = None) -> Metrics:
    """The passive gait's metrics, by its step count (the names of one step, of a
    stride, or per step k for n > 2) under ``prefix`` (default gait_prefix(n))."""
    from walker.stride import StrideCycle

    if gait.steps == 1:
        return passive_metrics(LimitCycle.of(gait))
    if gait.steps == 2:
        return stride_cycle_metrics(StrideCycle.of(gait), prefix or gait_prefix(2))
    return steps_gait_metrics(gait, prefix or gait_prefix(gait.steps))


def _gait_word(steps: int) -> str:
    return {1: "cycle", 2: "stride cycle"}.get(steps, f"{steps}-step gait")


def _pct(x: float) -> str:
    return f"{100.0 * x:.4g}%"


def equal_legs_gait(walker, slope: float, steps: int, gait: str = "long") -> Gait:
    """The passive gait of ``steps`` steps of a walker with equal legs.

    For steps a power of two, once the one-step gait has flipped (a real multiplier
    below -1, walker.gait.flip_margin), the gait of the highest period 2^j <= steps
    that the period-doubling cascade has reached at this slope (``least_period``),
    repeated to ``steps`` steps; otherwise the one-step gait repeated. Raises
    NoLimitCycleError when there is no one-step gait.
    """
    base = find_gait(walker, slope, 1, gait=gait)
    if steps == 1:
        return base
    if steps & (steps - 1) == 0 and flip_margin(base) < 0:
        level = steps
        while level > 1:
            try:
                found = find_gait(walker, slope, level, least_period=True)
            except NoLimitCycleError:  # that level of the cascade is not reached yet here
                level //= 2
                continue
            return found if level == steps else find_gait(walker, slope, steps, guess=found)
    return find_gait(walker, slope, steps, guess=base)


def _homotopy_metrics(homotopy: LegHomotopy, walker: AsymmetricWalkerParams, prefix: str) -> tuple[Metrics, str]:
    """Metrics of the leg homotopy under ``prefix``, and why the gait is lost ("" if not)."""
    m: Metrics = {f"{prefix}/homotopy_points": len(homotopy.fractions),
                  f"{prefix}/homotopy_fraction": float(homotopy.fractions[-1])}
    unstable = np.nonzero(homotopy.max_multipliers >= 1.0)[0]
    if len(unstable):  # where the sampled path first loses stability
        i = int(unstable[0])
        m[f"{prefix}/unstable_from_discrepancy"] = float(homotopy.discrepancies[i])
        if i > 0:
            m[f"{prefix}/stable_below_discrepancy"] = float(homotopy.discrepancies[i - 1])
    if homotopy.complete:
        return m, ""
    lo, hi = homotopy.lost_between
    d_lo, d_hi = homotopy.lost_discrepancy
    m.update({f"{prefix}/lost_fraction_lo": lo, f"{prefix}/lost_fraction_hi": hi,
              f"{prefix}/lost_discrepancy_lo": d_lo, f"{prefix}/lost_discrepancy_hi": d_hi})
    last = homotopy.cycle
    m.update(gait_metrics(last, f"{prefix}/last"))
    m[f"{prefix}/last/leg_length_discrepancy"] = homotopy.discrepancy_at(lo)
    why = (f"no passive {_gait_word(last.steps)} at leg-length discrepancy {_pct(walker.leg_length_discrepancy)}: "
           f"the leg homotopy from the mean walker loses it between {_pct(d_lo)} and {_pct(d_hi)} "
           f"(fraction {lo:.4g}-{hi:.4g})")
    return m, why


def _convergence_metrics(gait: Gait, sim: SimulationResult, symmetric: bool) -> Metrics:
    """How the forward simulation approaches the gait: the error max |x - x*| [rad,
    rad/s] of its last post-impact state, and the first step after which it stays
    below CONVERGED (-1: never). Simulated step j (stance leg LEGS[j % 2]) is
    compared with step (j + s) % n of the gait, for the phase s whose stance legs
    agree (any s for equal legs) that ends nearest."""
    post = sim.post_impact_states
    n, j = gait.steps, np.arange(len(sim.post_impact_states))
    shifts = [s for s in range(n)
              if symmetric or all(gait.stance[(k + s) % n] == LEGS[k % 2] for k in range(n))]
    err = min((np.max(np.abs(post - gait.states[(j + s) % n]), axis=1) for s in shifts), key=lambda e: e[-1])
    far = np.nonzero(err >= CONVERGED)[0]
    converged = int(far[-1] + 1) if len(far) else 0
    return {"passive/sim/final_state_error": float(err[-1]),
            "passive/sim/converged_step": converged if converged < len(err) else -1}


def _simulate_from_initial_state(cfg: ExperimentConfig, params, gait: Gait | None, metrics: Metrics):
    """The paper's forward simulation from passive.initial_state (left stance first),
    and its metrics; None when passive.simulate_steps is 0."""
    if cfg.passive.simulate_steps <= 0:
        return None
    walker = as_asymmetric(params)
    x0 = np.deg2rad(np.asarray(cfg.passive.initial_state, dtype=float))
    if not walker.symmetric:
        # Both feet on the slope at the start, as in the paper's protocol: theta_N on
        # the post-impact section L_S cos(theta_S) = L_N cos(theta_N) of the left stance.
        x0 = section_state(x0[0], x0[2], x0[3], walker.vector(cfg.slope_rad, "left"))[0]
        metrics["passive/sim/initial_theta_n_deg"] = _deg(x0[1])
    sim = simulate_walker(params, cfg.slope_rad, x0, cfg.passive.simulate_steps, first_stance="left")
    metrics["passive/sim/status"] = sim.status
    metrics["passive/sim/steps_completed"] = sim.steps_completed
    if sim.status != "completed":
        metrics["passive/sim/reason"] = sim.reason
    if gait is not None and sim.steps_completed:
        metrics.update(_convergence_metrics(gait, sim, walker.symmetric))
    if sim.steps_completed:
        last = sim.post_impact_states[-1]
        metrics["passive/sim/final_theta_s_deg"] = _deg(last[0])
        metrics["passive/sim/final_rate_s_deg_s"] = _deg(last[2])
        metrics["passive/sim/final_rate_n_deg_s"] = _deg(last[3])
    return sim


def _run_passive(cfg: ExperimentConfig, params, metrics: Metrics) -> tuple[Stage, PassiveResult | None]:
    """The passive n-step gait (find_gait; the leg homotopy for unequal legs) and the
    forward simulation from passive.initial_state."""
    n, slope = cfg.n_steps, cfg.slope_rad
    if slope <= 0.0:
        return Stage("skipped", f"no passive gait at slope {cfg.slope_deg:g} deg (level or uphill)"), None
    walker = as_asymmetric(params)
    prefix = gait_prefix(n)
    homotopy, gait, stage = None, None, Stage("ok")
    try:
        if walker.symmetric:
            # one step keeps WalkerParams (LimitCycle.params); longer gaits are per leg, as strides were
            gait = equal_legs_gait(params if n == 1 else walker, slope, n, cfg.passive.gait)
        else:
            homotopy = follow_leg_homotopy(walker, slope, steps=n, max_step=HOMOTOPY_MAX_STEP)
            gait = homotopy.cycle if homotopy.complete else None
    except NoLimitCycleError as err:
        if n == 1:
            return failed_stage("no_cycle", str(err)), None
        metrics[f"{prefix}/exists"] = False
        return failed_stage("no_cycle", f"no passive {_gait_word(n)}: {err}"), None
    if n > 1:
        metrics[f"{prefix}/exists"] = gait is not None
    if homotopy is not None:
        m, why = _homotopy_metrics(homotopy, walker, prefix)
        metrics.update(m)
        if why:
            stage = failed_stage("no_cycle", why)
    trajectory = None
    if gait is not None:
        metrics.update(gait_metrics(gait))
        # n steps from the fixed point, 2n for odd n: each leg's full cycle.
        trajectory = simulate_walker(params, slope, gait.state, n if n % 2 == 0 else 2 * n,
                                     first_stance=gait.stance[0])
        if cfg.passive.require_stable and not gait.stable:
            stage = failed_stage("unstable", f"passive {_gait_word(n)} is unstable: max |multiplier| = "
                                             f"{gait.max_multiplier:.3f}")
    sim = _simulate_from_initial_state(cfg, params, gait, metrics)
    return stage, PassiveResult(gait=gait, cycle_trajectory=trajectory, simulation=sim, homotopy=homotopy)


def simulation_stage(cfg: ExperimentConfig, sim: SimulationResult | None) -> Stage | None:
    """The "simulation" stage of the forward simulation from passive.initial_state:
    failed (outcome "fell" or "stopped") unless it completed every step; None when
    it did not run."""
    if sim is None:
        return None
    if sim.status == "completed":
        return Stage("ok")
    return failed_stage(sim.status, f"{sim.status} after {sim.steps_completed} of {cfg.passive.simulate_steps} "
                                    f"steps: {sim.reason}")


# ----------------------------------------------------------------------------- optimizer
#
# One optimizer for every n (walker.spacetime): optimizer_options (config ->
# options, experiments.options), optimize (the call), optimizer_metrics (solution ->
# metrics; the one-step ones in experiments.metrics).


def optimize(cfg: ExperimentConfig, params, slope: float, options, initial=None):
    """One call of the optimizer with the run's number of steps; ``initial`` a warm
    start (a solution of the same number of steps)."""
    return _spacetime().optimize_gait(params, slope, options, initial=initial, steps=cfg.n_steps)


def has_constraints(cfg: ExperimentConfig) -> bool:
    """A pathologic limit is set, shared or on one leg."""
    return cfg.optimizer.constraints.any


def stride_solution_metrics(sol, prefix: str = "opt") -> Metrics:
    """A two-step GaitSolution: status, objective and timings under ``prefix``, the stride
    under ``prefix/stride``, constraint violations under ``prefix/violation``."""
    scale = sol.params.torque_scale
    m: Metrics = {
        f"{prefix}/status": sol.status,
        f"{prefix}/success": bool(sol.success),
        f"{prefix}/iterations": int(sol.iterations),
        f"{prefix}/solve_time_s": float(sol.solve_time),
        f"{prefix}/build_time_s": float(sol.build_time),
        f"{prefix}/objective": float(sol.objective),
        f"{prefix}/speed_m_s": sol.speed,
        f"{prefix}/seed": sol.stages[0].removeprefix("seed: ") if sol.stages else "",
        f"{prefix}/max_defect": float(max(sol.violations.get("dynamics", 0.0), sol.violations.get("impact", 0.0))),
    }
    if not sol.success:
        m[f"{prefix}/reason"] = config_reason(sol.reason)
    m.update(stability_metrics(sol, prefix))
    s = f"{prefix}/stride"
    m[f"{s}/stride_period_s"] = sol.stride_period
    m[f"{s}/stride_length_m"] = sol.stride_length
    for k, v in sol.asymmetry().items():
        m[f"{s}/{k.replace('_Nm', '_nm')}"] = v
    if sol.effort_of("left") + sol.effort_of("right") < EFFORT_FLOOR:
        m[f"{s}/effort_symmetry_index"] = None  # both steps passive: the ratio is round-off
    x_all = np.concatenate([sol.x, sol.x_mid], axis=1)  # (2, 2N+1, 4) nodes and midpoints
    u_all = np.concatenate([sol.u, sol.u_mid], axis=1)
    for side in SIDES:
        swing = sol.stance.index(AsymmetricWalkerParams.other(side))  # phase in which this leg swings: its step
        stance = sol.stance.index(side)
        x0 = sol.x[swing, 0]
        m[f"{s}/theta_s_{side}_deg"] = _deg(x0[0])
        m[f"{s}/rate_s_{side}_deg_s"] = _deg(x0[2])
        m[f"{s}/rate_n_{side}_deg_s"] = _deg(x0[3])
        m[f"{s}/torque_rms_ankle_{side}"] = m[f"{s}/torque_rms_ankle_{side}_nm"] / scale
        m[f"{s}/torque_rms_hip_{side}"] = m[f"{s}/torque_rms_hip_{side}_nm"] / scale
        m[f"{s}/max_swing_rate_{side}_deg_s"] = _deg(np.max(np.abs(x_all[swing, :, 3])))
        m[f"{s}/max_abs_torque_ankle_{side}_nm"] = float(np.max(np.abs(u_all[stance, :, 0])))
        m[f"{s}/max_abs_torque_hip_{side}_nm"] = float(np.max(np.abs(u_all[swing, :, 1])))
    # d(swing-foot elevation)/dt at each strike [rad/s]: < 0 descends; the bound
    # -min_strike_rate keeps a tangential (grazing) touchdown out.
    for k, rate in enumerate(sol.strike_rates):
        m[f"{s}/strike_rate_{AsymmetricWalkerParams.other(sol.stance[k])}_rad_s"] = float(rate)
    for name, v in sorted(sol.violations.items()):
        m[f"{prefix}/violation/{name}"] = float(v)
    return m


def optimizer_metrics(cfg: ExperimentConfig, sol, prefix: str = "opt") -> Metrics:
    """The solution's metrics for the run's n steps."""
    return stride_solution_metrics(sol, prefix) if cfg.n_steps == 2 else solution_metrics(sol, prefix)


def _run_optimizer(cfg: ExperimentConfig, params, metrics: Metrics) -> tuple[Stage, OptimizationResult]:
    sol = optimize(cfg, params, cfg.slope_rad, optimizer_options(cfg))
    metrics.update(optimizer_metrics(cfg, sol, "opt"))
    unconstrained = None
    if has_constraints(cfg) and cfg.optimizer.compare_unconstrained:
        # The same NLP rules as the limited problem (GaitOptions.crossing_rules), so
        # that the two differ by the limits alone.
        free_options = dataclasses.replace(optimizer_options(cfg, constrained=False), crossing_rules=True)
        unconstrained = optimize(cfg, params, cfg.slope_rad, free_options)
        if sol.success and not (unconstrained.success and unconstrained.objective <= sol.objective):
            # The constrained gait is feasible without the limits, so the comparison is
            # also solved from it: its own search can end on a costlier branch (2 deg
            # uphill, eq. 14: 45.8 at 0.85 s, against 37.5 at the period bound).
            warm = optimize(cfg, params, cfg.slope_rad, free_options, initial=sol)
            if warm.success and not (unconstrained.success and unconstrained.objective <= warm.objective):
                own = f"{unconstrained.objective:.6g}" if unconstrained.success else unconstrained.status
                strategy = f"warm start from the constrained gait (its own search: {own})"
                unconstrained = dataclasses.replace(warm, strategy=strategy)
        metrics.update(optimizer_metrics(cfg, unconstrained, "opt_unconstrained"))
    return optimizer_stage(sol, unconstrained), OptimizationResult(sol, unconstrained)


def optimizer_stage(sol, unconstrained) -> Stage:
    """Failed with the solver's status as outcome, or "unconstrained_failed" when only
    the comparison without constraints failed (a GaitSolution)."""
    if not sol.success:
        return failed_stage(sol.status, f"{sol.status}: {config_reason(sol.reason)}")
    if unconstrained is not None and not unconstrained.success:
        return failed_stage("unconstrained_failed", f"the comparison without constraints failed: "
                                                    f"{unconstrained.status}: {unconstrained.reason}")
    return Stage("ok")


# ----------------------------------------------------------------------------- validation
#
# walker.spacetime.validate for every n (forward integration and the open-loop
# multipliers by central differences); a stride reports it under its own metric names.


@dataclass(frozen=True)
class StrideValidation(PeriodicOrbit):
    """Forward-integration check of a two-step GaitSolution.

    Attributes:
        ok, reason: walker.spacetime.validate (each step strikes at its last node,
            not early).
        errors: its per-phase errors (strike_time_error_k [s], end_state_error_k
            [rad, rad/s], impact_link).
        multipliers: (4,) complex eigenvalues of the stride map under the
            feedforward torques (central differences of two simulated steps),
            sorted by decreasing modulus; NaN when not computed.
    """

    ok: bool
    reason: str
    errors: dict[str, float]
    multipliers: np.ndarray


def stride_validation_metrics(val: StrideValidation, sol) -> Metrics:
    m: Metrics = {"validate/ok": val.ok}
    if not val.ok:
        m["validate/reason"] = val.reason
    for k, stance in enumerate(sol.stance):
        side = AsymmetricWalkerParams.other(stance)  # phase k is the step of the leg that swings in it
        m[f"validate/stride/strike_time_error_{side}_s"] = val.errors.get(f"strike_time_error_{k}", math.nan)
        m[f"validate/stride/end_state_error_{side}"] = val.errors.get(f"end_state_error_{k}", math.nan)
    m["validate/stride/impact_link"] = val.errors.get("impact_link", math.nan)
    if np.all(np.isfinite(val.multipliers)):
        m["validate/stride/max_multiplier"] = val.max_multiplier
        m["validate/stride/stable"] = val.stable
        m.update(_multiplier_metrics(val.multipliers, "validate/stride"))
    return m


def _validate_stride(cfg: ExperimentConfig, sol, metrics: Metrics) -> tuple[StrideValidation, str]:
    """walker.spacetime.validate, with the open-loop stride multipliers; (validation,
    why they are missing or "")."""
    check = _spacetime().validate(sol, multipliers=cfg.validation.multipliers)
    note = ""
    if check.ok and cfg.validation.multipliers and not np.all(np.isfinite(check.multipliers)):
        note = "stride multipliers not computed: a perturbed step of the central differences does not strike"
        metrics["validate/stride/multipliers_reason"] = note
    val = StrideValidation(ok=check.ok, reason=check.reason, errors=check.errors, multipliers=check.multipliers)
    metrics.update(stride_validation_metrics(val, sol))
    return val, note


def _run_validation(cfg: ExperimentConfig, sol, metrics: Metrics):
    if cfg.n_steps == 2:
        val, note = _validate_stride(cfg, sol, metrics)
    else:
        val, note = _spacetime().validate(sol, multipliers=cfg.validation.multipliers), ""
        metrics.update(validation_metrics(val))
    if np.all(np.isfinite(val.multipliers)):
        metrics.update(multiplier_gap_metrics(sol, val.max_multiplier))
    if not val.ok:
        return failed_stage("rejected", val.reason), val
    what = "stride" if cfg.n_steps == 2 else "cycle"
    if cfg.validation.require_stable and not np.all(np.isfinite(val.multipliers)):
        why = f"optimized {what} is not shown stable: {note or 'multipliers not computed'}"
        return failed_stage("no_multipliers", why), val
    if cfg.validation.require_stable and not val.stable:
        why = f"optimized {what} is unstable: max |multiplier| = {val.max_multiplier:.3f}"
        return failed_stage("unstable", why), val
    return Stage("ok", note), val


# ----------------------------------------------------------------------------- mujoco


def replay_options(cfg: ExperimentConfig):
    """walker.replay.ReplayOptions from the mujoco section."""
    from walker.replay import ReplayOptions

    kwargs: dict[str, Any] = {"timestep": cfg.mujoco.timestep_s, "n_steps": cfg.mujoco.steps,
                              "contact": cfg.mujoco.contact}
    if cfg.mujoco.kp is not None:
        kwargs["kp"] = cfg.mujoco.kp
    if cfg.mujoco.kd is not None:
        kwargs["kd"] = cfg.mujoco.kd
    if cfg.mujoco.perturbation_deg:
        kwargs["initial_offset"] = math.radians(cfg.mujoco.perturbation_deg)
    return ReplayOptions(**kwargs)


# Steps of the analytic counterpart of a perturbed replay: at least MuJoCo's, and
# enough to take a 0.5 deg offset of a 0.58 gait to CVODES's floor with a third of
# the walk there (walker.decay.analytic_decay).
ANALYTIC_DECAY_STEPS = 60


def analytic_decay_metrics(cfg: ExperimentConfig, mode: str, reference) -> Metrics:
    """The analytic model's open-loop walk from the same perturbed start as a
    replay's, fitted as MuJoCo's is (walker.decay.analytic_decay): for the passive
    replay ``passive/decay_rate`` (the passive gait), for the open-loop one
    ``validate/decay_rate`` (the optimized gait under its feedforward torques),
    each with ``decay_rate_stderr`` (ln) and ``decay_fit_steps``; none for tracking,
    whose feedback the analytic walk does not have, or without a perturbation."""
    from walker.decay import analytic_decay

    if not cfg.mujoco.perturbation_deg or mode == "tracking" or reference is None:
        return {}
    prefix = "passive" if mode == "passive" else "validate"
    fit = analytic_decay(reference, math.radians(cfg.mujoco.perturbation_deg),
                         max(ANALYTIC_DECAY_STEPS, cfg.mujoco.steps))
    return {f"{prefix}/decay_rate": fit.rate, f"{prefix}/decay_rate_stderr": fit.log_stderr,
            f"{prefix}/decay_fit_steps": fit.points}


def replay_start(cfg: ExperimentConfig, params, mode: str, passive: PassiveResult | None,
                 opt: OptimizationResult | None) -> tuple[np.ndarray, str, Any] | str:
    """(x0 (4,), first stance leg, reference) of a replay, or why it cannot run.

    The passive replay starts at the passive gait's first post-impact state; its
    reference is the gait integrated (walker.replay.passive_reference, any n). The other modes replay the
    optimized gait, which is its own reference.
    """
    from walker.replay import passive_reference

    if mode == "passive":
        if passive is None or passive.gait is None:
            what = "limit cycle" if cfg.n_steps == 1 else _gait_word(cfg.n_steps)
            return f"no passive {what} to replay"
        gait = passive.gait
        return gait.state, gait.stance[0], passive_reference(params, cfg.slope_rad, gait)
    if opt is None or not opt.solution.success:
        return "no optimized stride to replay" if cfg.n_steps == 2 else "no optimized gait to replay"
    sol = opt.solution
    return np.asarray(sol.x[0, 0]), sol.stance[0], sol


# The bars of a passive n-step replay (n > 2) against the analytic cycle, at every
# step: the issue's, those tests/test_replay.py applies to period-one walks. The
# period-4 gait amplifies MuJoCo's per-step model error (it attracts slowly, 0.74 per
# step, and its short steps are sensitive): at timestep 1e-4 s its worst step is at
# 0.46 %, at 5e-5 s 0.23 % (tests/test_replay_period_four.py), so configs/period4.yaml
# runs at 5e-5 s.
PATTERN_PERIOD_RTOL = 0.005  # [-] each step period
PATTERN_ANGLE_DEG = 0.2  # [deg] each strike angle


def gait_pattern_metrics(passive: PassiveResult, res) -> Metrics:
    """The per-step pattern of a passive n-step replay against the analytic cycle
    (walker.gait.match_pattern: MuJoCo step j against pattern step (first + j) mod n):
    ``mujoco/passive/pattern/{first_step, max_period_error, max_strike_angle_error_deg,
    within_bars}`` and per pattern step k ``mujoco/passive/step_<k>/{period_error,
    strike_angle_error_deg}`` (max over the walk; period errors relative)."""
    match = res.compare_with(passive.gait)
    periods, angles = match.max_period_errors, match.max_strike_angle_errors_deg
    m: Metrics = {"mujoco/passive/pattern/first_step": int(match.first_step)}
    for k in range(match.steps):
        m[f"mujoco/passive/step_{k}/period_error"] = float(periods[k])
        m[f"mujoco/passive/step_{k}/strike_angle_error_deg"] = float(angles[k])
    worst_period, worst_angle = float(np.nanmax(periods)), float(np.nanmax(angles))
    m["mujoco/passive/pattern/max_period_error"] = worst_period
    m["mujoco/passive/pattern/max_strike_angle_error_deg"] = worst_angle
    m["mujoco/passive/pattern/within_bars"] = bool(worst_period <= PATTERN_PERIOD_RTOL
                                                   and worst_angle <= PATTERN_ANGLE_DEG)
    return m


def _run_replay(cfg: ExperimentConfig, params, mode: str, passive: PassiveResult | None,
                opt: OptimizationResult | None, metrics: Metrics, progress: bool = False):
    from walker.replay import replay

    start = replay_start(cfg, params, mode, passive, opt)
    if isinstance(start, str):
        return Stage("skipped", start), None, None
    x0, first, reference = start
    options = replay_options(cfg)
    with tqdm(total=options.n_steps, desc=f"mujoco {mode}", unit="step", disable=not progress, leave=False) as bar:
        res = replay(params, cfg.slope_rad, mode, x0=x0, reference=reference, options=options,
                        on_step=lambda n: bar.update(n - bar.n), first_stance=first)
    m = res.metrics()
    if not m.get(f"mujoco/{mode}/reason"):
        m.pop(f"mujoco/{mode}/reason", None)
    metrics.update(m)
    metrics.update(analytic_decay_metrics(cfg, mode, passive.gait if mode == "passive" else opt.solution))
    stage = replay_stage(cfg, res)
    if mode == "passive" and cfg.n_steps > 2 and res.steps_completed > 0:
        pattern = gait_pattern_metrics(passive, res)
        metrics.update(pattern)
        if not stage.failed and not pattern["mujoco/passive/pattern/within_bars"]:
            stage = failed_stage("pattern", (
                f"walked, but not the {cfg.n_steps}-step pattern: step period off by up to "
                f"{100 * pattern['mujoco/passive/pattern/max_period_error']:.3g} % (bar "
                f"{100 * PATTERN_PERIOD_RTOL:g} %), strike angle by "
                f"{pattern['mujoco/passive/pattern/max_strike_angle_error_deg']:.3g} deg (bar {PATTERN_ANGLE_DEG:g})"))
    return stage, res, reference


def _fork() -> tuple[int, int, int, int]:
    """(read end, write end of a new pipe, the parent's pid, os.fork()'s result), with
    stdout and stderr flushed first so that the child does not print their buffers again."""
    read, write = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    parent = os.getpid()
    return read, write, parent, os.fork()


class _ForkedChild:
    """A forked child process (``pid``) and the parent's end of its pipe (``_fd``)."""

    pid: int | None = None
    _fd: int | None = None

    def stop(self) -> None:
        """Kill and reap the child if it still runs (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if self.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self.pid = None


class ForkedCall(_ForkedChild):
    """``fn()`` run in a forked child process, its (picklable) return value read back
    by ``result()``; the child dies on SIGINT/SIGTERM and with its parent, and
    ``stop()`` kills and reaps it (idempotent)."""

    def __init__(self, fn: Callable[[], Any]) -> None:
        read, write, parent, pid = _fork()
        if pid == 0:  # the child: never returns
            os.close(read)
            code = 1
            try:
                if _child_setup(parent):
                    data = pickle.dumps(fn(), protocol=pickle.HIGHEST_PROTOCOL)
                    view = memoryview(data)
                    while view:
                        view = view[os.write(write, view):]
                    code = 0
            except BaseException:
                traceback.print_exc()
                sys.stderr.flush()
            finally:
                with contextlib.suppress(Exception):  # what the child printed (a solver's log), before os._exit
                    sys.stdout.flush()
                os._exit(code)
        os.close(write)
        self.pid: int | None = pid
        self._fd: int | None = read

    def result(self) -> Any:
        """Block (interruptibly) until the child ends; its return value, or
        RuntimeError if it failed."""
        with os.fdopen(self._fd, "rb") as fh:
            self._fd = None
            data = fh.read()
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        code = os.waitstatus_to_exitcode(status)
        if code != 0 or not data:
            raise RuntimeError(f"the worker process failed (exit status {code}; its traceback is above)")
        return pickle.loads(data)



def _replay_call(cfg: ExperimentConfig, params, mode: str, passive: PassiveResult | None,
                 opt: OptimizationResult | None, metrics: Metrics, progress: bool):
    """One MuJoCo stage as _guarded runs it, on a copy of the metrics: (its _guarded
    output, its stage entry if _guarded set one, the metrics it added or changed)."""
    mine = dict(metrics)
    stages: dict[str, Stage] = {}
    name = f"mujoco/{mode}"
    out = _guarded(name, lambda: _run_replay(cfg, params, mode, passive, opt, mine, progress), stages)
    return out, stages.get(name), {k: v for k, v in mine.items() if k not in metrics or metrics[k] is not v}


def _parallel_replays(cfg: ExperimentConfig, params, passive: PassiveResult | None, opt: OptimizationResult | None,
                      metrics: Metrics, progress: bool) -> list[tuple[str, Any, Stage | None, Metrics]]:
    """Every MuJoCo mode's _replay_call, the last one here and each other one in a
    ForkedCall at the same time (they are independent: each builds its own model;
    a replay is deterministic, so it is the same in a child); in plan order."""
    modes = list(cfg.mujoco.modes)
    jobs: dict[str, ForkedCall] = {}
    try:
        for mode in modes[:-1]:
            interrupts.checkpoint(f"mujoco/{mode}")  # the test hook's point, in this process
            jobs[mode] = ForkedCall(lambda mode=mode: _replay_call(cfg, params, mode, passive, opt, metrics, False))
        last = _replay_call(cfg, params, modes[-1], passive, opt, metrics, progress)
        done = []
        for mode in modes[:-1]:
            try:
                done.append((mode, *jobs[mode].result()))
            except RuntimeError as err:
                interrupts.check()
                done.append((mode, None, failed_stage("exception", f"exception in stage mujoco/{mode}: {err}"), {}))
        interrupts.check()
        return [*done, (modes[-1], *last)]
    finally:
        for job in jobs.values():
            job.stop()


def replay_stage(cfg: ExperimentConfig, res) -> Stage:
    """Ok when the replay walked every mujoco.steps step, else failed with its status
    ("fell", "slipped", "error") as outcome."""
    if res.steps_completed >= cfg.mujoco.steps and res.status == "completed":
        return Stage("ok")
    outcome = res.status if res.status != "completed" else "failed"
    why = f"{res.status} after {res.steps_completed} of {cfg.mujoco.steps} steps" + (f": {res.reason}" if res.reason
                                                                                       else "")
    return failed_stage(outcome, why)


# ----------------------------------------------------------------------------- sweep


def _sweep_point(cfg: ExperimentConfig, stages: tuple[str, ...], previous: LimitCycle | None, warm=None):
    """Metrics of one sweep point (names without prefix), its passive cycle and
    its gait (warm-started from ``warm``, the previous point's, when compatible)."""
    params = params_of(cfg)
    m: Metrics = {}
    cycle = None
    if "passive" in stages:
        if cfg.slope_rad <= 0:
            m["passive/status"] = "skipped"
        else:
            try:
                if previous is not None and previous.params == params:
                    try:
                        cycle = find_limit_cycle(params, cfg.slope_rad, guess=previous)
                    except (NoLimitCycleError, RuntimeError):
                        cycle = None
                cycle = cycle if cycle is not None and cycle.gait == cfg.passive.gait else None
                cycle = cycle or find_limit_cycle(params, cfg.slope_rad, gait=cfg.passive.gait)
                m.update(passive_metrics(cycle))
                m["passive/status"] = "ok"
            except NoLimitCycleError as err:
                m["passive/status"] = "failed"
                m["passive/reason"] = str(err)
    sol = None
    if "optimizer" in stages:
        opts = optimizer_options(cfg)
        if warm is not None and warm.params == params:
            sol = optimize(cfg, params, cfg.slope_rad, opts, initial=warm)
        if sol is None or not sol.success:
            sol = optimize(cfg, params, cfg.slope_rad, opts)
        m.update(sweep_solution_metrics(cfg, sol, "opt"))
        if "validation" in stages and sol.success:
            val = _spacetime().validate(sol, multipliers=cfg.validation.multipliers)
            m.update(validation_metrics(val))
            m.update(multiplier_gap_metrics(sol, val.max_multiplier))
    return m, cycle, (sol if sol is not None and sol.success else warm)


def _sweep_configs(cfg: ExperimentConfig, keys: tuple[str, ...], values: np.ndarray) -> list[ExperimentConfig]:
    """The validated config of every sweep point (with its slope's sweep.by_slope settings)."""
    return [sweep_point(cfg, keys, tuple(row)) for row in values]


def point_status(m: Metrics) -> tuple[str, str]:
    """(status, reason) of an in-process sweep point from its metrics, as
    experiments.sweeps records them: failed when no passive gait exists, the
    optimizer failed or validation rejected the gait."""
    if m.get("passive/status") == "failed":
        return "failed", str(m.get("passive/reason", "no passive gait"))
    if m.get("opt/success") is False:
        return "failed", f"optimizer: {m.get('opt/status')}: {m.get('opt/reason', '')}"
    if m.get("validate/ok") is False:
        return "failed", f"validation: {m.get('validate/reason', '')}"
    return "ok", ""


def _run_sweep_jobs(cfg: ExperimentConfig, progress: bool) -> tuple[Stage, SweepResult]:
    """The sweep as experiments.sweeps computes it (``sweep.backend``): chains along
    ``sweep.chain``, each point warm-started from the chain's previous successful
    one, the chains in parallel. The point records go to a temporary folder (the
    run directory gets sweep.csv); a chain whose job was lost leaves its points
    ``missing``, and the stage then fails with outcome ``failed`` (not a result)."""
    import shutil
    import tempfile

    store = tempfile.mkdtemp(prefix="sweep-points-")
    try:
        res = sweeps.run_sweep(cfg, Path(store) / "sweep", backend=cfg.sweep.backend, workers=cfg.sweep.workers,
                               progress=progress, write_outputs=False)
    finally:
        shutil.rmtree(store, ignore_errors=True)
    keys = tuple(a.key for a in cfg.sweep.axes)
    hidden = {"point", "chain", "seed", "config_hash"}
    rows = tuple({k: v for k, v in r.items() if k not in hidden} for r in res.table)
    values = np.array([[float(r[k]) for k in keys] for r in res.table], dtype=float).reshape(-1, len(keys))
    summary: Metrics = {"points": res.points, "failed_points": res.failed + res.missing, "missing_points": res.missing}
    if sweeps._is_slope_continuation(cfg, keys):
        pd = sweeps.slope_sweep_period_doubling(sweeps.plan(cfg), list(res.table))
        summary["period_doubling_slope_deg"] = _deg(pd)
    if res.errors:
        summary["errors"] = "; ".join(res.errors)
    result = SweepResult(keys=keys, values=values, metrics=rows, summary=summary)
    if res.errors or res.missing:
        why = "; ".join(res.errors) or f"{res.missing} sweep points were not computed"
        return failed_stage("failed", why), result
    return _sweep_stage(cfg, rows), result


def _sweep_stage(cfg: ExperimentConfig, points: tuple[Metrics, ...] | list[Metrics]) -> Stage:
    """ok, or points_failed when a point failed; with sweep.allow_failed_points a point
    without a gait is data, and only a point that raised (status error) fails the
    stage (outcome failed: a bug, not a result)."""
    bad = [m for m in points if m.get("status") != "ok"]
    if not bad:
        return Stage("ok")
    if cfg.sweep.allow_failed_points:
        raised = [m for m in bad if m.get("status") == "error"]
        if not raised:
            return Stage("ok")
        return failed_stage("failed", f"{len(raised)} sweep points raised; the first: {raised[0].get('reason', '')}")
    return failed_stage("points_failed", f"{len(bad)} of {len(points)} sweep points failed")


def _run_sweep(cfg: ExperimentConfig, progress: bool) -> tuple[Stage, SweepResult]:
    if cfg.sweep.backend is not None:
        return _run_sweep_jobs(cfg, progress)
    axes = cfg.sweep.axes
    keys = tuple(a.key for a in axes)
    values = np.array(cfg.sweep.rows(), dtype=float).reshape(-1, len(axes))  # (n, n_axes)
    stages = cfg.sweep.stages
    point_metrics: list[Metrics] = [{key: float(v) for key, v in zip(keys, row)} for row in values]
    extra: Metrics = {}
    rest = stages
    if keys == ("slope_deg",) and "passive" in stages and cfg.passive.gait == "long":
        # Slope continuation, which also locates the period-doubling slope.
        sweep = continue_slope(params_of(cfg), np.deg2rad(values[:, 0]))
        for m, cycle in zip(point_metrics, sweep.cycles):
            if cycle is None:
                m["passive/status"] = "failed"
            else:
                m.update(passive_metrics(cycle))
                m["passive/status"] = "ok"
        extra["period_doubling_slope_deg"] = _deg(sweep.period_doubling_slope)
        rest = tuple(s for s in stages if s != "passive")
    if rest:
        previous = warm = None
        configs = _sweep_configs(cfg, keys, values)
        for m, point in zip(point_metrics, tqdm(configs, desc="sweep", unit="pt", disable=not progress, leave=False)):
            pm, cycle, warm = _sweep_point(point, rest, previous, warm)
            previous = cycle or previous
            m.update(pm)
    for m in point_metrics:
        m["status"], m["reason"] = point_status(m)
    failed = sum(1 for m in point_metrics if m["status"] != "ok")
    summary = {"points": len(values), "failed_points": failed, **extra}
    result = SweepResult(keys=keys, values=values, metrics=tuple(point_metrics), summary=summary)
    return _sweep_stage(cfg, point_metrics), result


def _run_cascade(cfg: ExperimentConfig, params: WalkerParams, metrics: Metrics, progress: bool):
    """The bifurcation diagram over slope (experiments.cascade) and its metrics."""
    from experiments import cascade

    res = cascade.compute(cfg, params, progress)
    metrics.update(cascade.metrics(res))
    bad = cascade.failure(res)
    return (failed_stage(*bad) if bad else Stage("ok")), res


def _run_price(cfg: ExperimentConfig, params: WalkerParams, metrics: Metrics, progress: bool):
    """The price of stability (experiments.price) and its metrics."""
    from experiments import price

    res = price.compute(cfg, params, optimizer_options(cfg), progress)
    metrics.update(price.metrics(res))
    bad = price.failure(res)
    return (failed_stage(*bad) if bad else Stage("ok")), res


# ----------------------------------------------------------------------------- compute


def basin_options(cfg: ExperimentConfig):
    """walker.basin.BasinOptions of the config's basin section (radians inside)."""
    from walker.basin import BasinOptions

    b = cfg.basin
    return BasinOptions(points=b.points, stance_angle=b.stance_angle_rad, stance_rate=b.stance_rate_rad_s,
                        steps=b.steps, tolerance=b.tolerance)


def _run_basin(cfg: ExperimentConfig, passive: PassiveResult | None, opt: OptimizationResult | None,
               metrics: Metrics) -> tuple[Stage, dict[str, Any]]:
    """The basin stage: the open-loop basin maps (walker.basin) of the optimized gait
    and of the passive gait, for whichever of them the run has."""
    from walker.basin import ENGINES, basin_map

    gaits = []
    if opt is not None and opt.solution.success:
        gaits.append(("optimized", opt.solution))
    if passive is not None and passive.gait is not None:
        gaits.append(("passive", passive.gait))
    if not gaits:
        return Stage("skipped", "no optimized or passive gait to map"), {}
    options = basin_options(cfg)
    workers = cfg.basin.workers or 2
    out = {}
    for name, gait in gaits:
        maps = {}
        for engine in ENGINES:  # one engine at a time: a checkpoint each (tests/experiments/test_interrupts.py)
            interrupts.checkpoint(f"basin/{engine}")
            res = basin_map(gait, options, engines=(engine,), workers=workers)
            interrupts.check()
            maps.update(res.maps)
        res = dataclasses.replace(res, maps=maps)
        metrics.update(res.metrics(name))
        out[name] = res
    return Stage("ok"), out


def _guarded(name: str, fn: Callable[[], Any], stages: dict[str, Stage]) -> Any:
    """Run a stage; a missing optional module or an exception becomes a failed stage."""
    t0 = time.perf_counter()
    interrupts.checkpoint(name)
    try:
        out = fn()
    except ModuleNotFoundError as err:
        interrupts.check()
        if err.name in ("walker.spacetime", "walker.replay", "mujoco"):
            stages[name] = Stage("skipped", f"{err.name} not available")
            return None
        raise
    except Exception as err:  # a stage failure is data; the run goes on
        interrupts.check()  # ... unless it is an interrupt that CasADi turned into an error
        log.exception("stage %s raised", name)
        stages[name] = failed_stage("exception", f"exception in stage {name}: {type(err).__name__}: {err}")
        return None
    interrupts.check()  # an interrupt that a library swallowed: the stage's result does not count
    log.info("stage %s: %.2f s", name, time.perf_counter() - t0)
    return out


# The stages that come after the gait is found (slow: MuJoCo, sweeps, basins); before the
# first of them compute() hands the partial result to ``on_gait``.
LATE_STAGES = ("mujoco/", "sweep", "cascade", "basin", "price")


def compute(cfg: ExperimentConfig, progress: bool = False,
            on_gait: Callable[[RunResult], None] | None = None, parallel_replays: bool = False) -> RunResult:
    """Run every configured stage; no files are touched.

    ``on_gait`` (optional) is called once with the partial RunResult (passive,
    optimization and validation done, their metrics, no stage statuses yet) just
    before the first of the LATE_STAGES, so that the figures of the gait can be drawn
    while MuJoCo runs. ``parallel_replays``: with several mujoco.modes, all but the
    last replay run in forked processes beside it (_parallel_replays; POSIX).
    """
    t_start = time.perf_counter()
    params = params_of(cfg)
    metrics: Metrics = {"run/config": cfg.name, "run/slope_deg": cfg.slope_deg}
    if cfg.n_steps > 1:
        metrics["run/steps"] = cfg.n_steps
        metrics["walker/leg_length_discrepancy"] = as_asymmetric(params).leg_length_discrepancy  # (L_l - L_r) / L
    if cfg.two_step:
        metrics["run/two_step"] = True
    stages: dict[str, Stage] = {}
    plan = []
    if cfg.passive.enabled:
        plan.append("passive")
    if cfg.optimizer.enabled:
        plan.append("optimizer")
        if cfg.validation.enabled:
            plan.append("validation")
    plan += [f"mujoco/{mode}" for mode in cfg.mujoco.modes]
    if cfg.sweep.enabled:
        plan.append("sweep")
    if cfg.cascade.enabled:
        plan.append("cascade")
    if cfg.basin.enabled:
        plan.append("basin")
    if cfg.price.enabled:
        plan.append("price")

    passive = opt = val = None
    basins: dict[str, Any] = {}
    replays: dict[str, Any] = {}
    references: dict[str, Any] = {}
    sweep = cascade = price = None
    bar = tqdm(plan, desc=cfg.name, unit="stage", disable=not progress, leave=False)
    for name in bar:
        bar.set_postfix_str(name)
        if on_gait is not None and name.startswith(LATE_STAGES):
            on_gait(RunResult(config=cfg, params=params, metrics={k: _clean(v) for k, v in metrics.items()},
                              stages=dict(stages), passive=passive, optimization=opt, validation=val))
            on_gait = None
        if name == "passive":
            out = _guarded(name, lambda: _run_passive(cfg, params, metrics), stages)
            if out:
                stages[name], passive = out
                sim_stage = simulation_stage(cfg, passive.simulation if passive is not None else None)
                if sim_stage is not None:
                    stages["simulation"] = sim_stage
        elif name == "optimizer":
            out = _guarded(name, lambda: _run_optimizer(cfg, params, metrics), stages)
            if out:
                stages[name], opt = out
        elif name == "validation":
            if opt is None or not opt.solution.success:
                stages[name] = Stage("skipped", "no optimized gait to validate")
                continue
            out = _guarded(name, lambda sol=opt.solution: _run_validation(cfg, sol, metrics), stages)
            if out:
                stages[name], val = out
        elif name.startswith("mujoco/") and parallel_replays and hasattr(os, "fork") and len(cfg.mujoco.modes) > 1:
            if name != f"mujoco/{cfg.mujoco.modes[0]}":
                continue  # done with the first
            for mode, out, stage, added in _parallel_replays(cfg, params, passive, opt, metrics, progress):
                metrics.update(added)
                if stage is not None:
                    stages[f"mujoco/{mode}"] = stage
                if out:
                    stages[f"mujoco/{mode}"], res, ref = out
                    if res is not None:
                        replays[mode], references[mode] = res, ref
        elif name.startswith("mujoco/"):
            mode = name.split("/", 1)[1]
            def run_mode(mode=mode, pa=passive, op=opt):
                return _run_replay(cfg, params, mode, pa, op, metrics, progress)

            out = _guarded(name, run_mode, stages)
            if out:
                stages[name], res, ref = out
                if res is not None:
                    replays[mode], references[mode] = res, ref
        elif name == "sweep":
            out = _guarded(name, lambda: _run_sweep(cfg, progress), stages)
            if out:
                stages[name], sweep = out
                for key, v in sweep.summary.items():
                    metrics[f"sweep/{key}"] = v
                if feasibility.applies(cfg):
                    metrics.update(feasibility.metrics(sweep.metrics, sweep.keys))
                for k, pm in enumerate(sweep.metrics):
                    for key, v in pm.items():
                        metrics[f"sweep/{k:02d}/{key}"] = v
        elif name == "cascade":
            out = _guarded(name, lambda: _run_cascade(cfg, params, metrics, progress), stages)
            if out:
                stages[name], cascade = out
        elif name == "basin":
            out = _guarded(name, lambda pa=passive, op=opt: _run_basin(cfg, pa, op, metrics), stages)
            if out:
                stages[name], basins = out
        elif name == "price":
            out = _guarded(name, lambda: _run_price(cfg, params, metrics, progress), stages)
            if out:
                stages[name], price = out

    for name, stage in stages.items():
        metrics[f"run/stage/{name}"] = stage.status
        if stage.reason:
            metrics[f"run/stage/{name}_reason"] = stage.reason
        if stage.outcome:
            metrics[f"run/stage/{name}_outcome"] = stage.outcome
    metrics.update(outcome_metrics(stages, cfg.expect.entries()))
    metrics["run/wall_time_s"] = metrics["run/compute_time_s"] = time.perf_counter() - t_start
    metrics = {k: _clean(v) for k, v in metrics.items()}
    return RunResult(config=cfg, params=params, metrics=metrics, stages=stages, passive=passive,
                     optimization=opt, validation=val, replays=replays, replay_references=references, sweep=sweep,
                     cascade=cascade, basins=basins, price=price)


# ----------------------------------------------------------------------------- outputs


def _save_trajectories(result: RunResult, out: Path) -> None:
    arrays: dict[str, np.ndarray] = {}
    two_step = result.two_step
    if result.passive and result.passive.cycle is not None:
        c = result.passive.cycle
        arrays["passive_fixed_point"] = c.state
        arrays["passive_multipliers"] = c.multipliers
    if result.passive and result.passive.stride is not None:
        c = result.passive.stride
        arrays["passive_stride_states"] = c.states  # (2, 4) start of each step, stance c.stance[k]
        arrays["passive_stride_step_periods"] = c.step_periods
        arrays["passive_stride_multipliers"] = c.multipliers
    if result.passive and result.passive.gait is not None and result.passive.gait.steps > 2:
        g = result.passive.gait
        arrays["passive_gait_states"] = g.states  # (n, 4) start of each step, stance g.stance[k]
        arrays["passive_gait_step_periods"], arrays["passive_gait_multipliers"] = g.step_periods, g.multipliers
    if result.passive and result.passive.homotopy is not None:
        h = result.passive.homotopy
        arrays["homotopy_fractions"], arrays["homotopy_discrepancies"] = h.fractions, h.discrepancies
        arrays["homotopy_step_periods"] = np.array([c.step_periods for c in h.cycles])
        arrays["homotopy_max_multipliers"] = h.max_multipliers
    if result.passive and result.passive.cycle_trajectory is not None:
        tr = result.passive.cycle_trajectory
        arrays["passive_cycle_t"], arrays["passive_cycle_x"] = tr.t, tr.x
        arrays["passive_cycle_stance_leg"] = tr.stance_leg
    if result.passive and result.passive.simulation is not None:
        s = result.passive.simulation
        arrays["sim_t"], arrays["sim_x"], arrays["sim_post_impact"] = s.t, s.x, s.post_impact_states
    solutions = []
    if result.optimization is not None:
        opt = result.optimization
        solutions = [(tag, sol) for tag, sol in (("opt", opt.solution), ("opt_unconstrained", opt.unconstrained))
                     if sol is not None]
        for tag, sol in solutions:
            one = slice(None) if two_step else 0  # one-step runs keep their (N+1, ...) arrays
            arrays[f"{tag}_t"], arrays[f"{tag}_x"], arrays[f"{tag}_u"] = sol.t[one], sol.x[one], sol.u[one]
            if two_step:  # (2, N+1, ...) per phase; phase k has stance leg sol.stance[k]
                arrays[f"{tag}_u_normalized"] = sol.u / sol.params.torque_scale
                arrays[f"{tag}_x_mid"], arrays[f"{tag}_u_mid"] = sol.x_mid, sol.u_mid
            else:
                arrays[f"{tag}_u_normalized"] = sol.u_normalized[0]
    for mode, res in result.replays.items():
        for name in ("t", "x", "stance_leg", "u_ff", "u_fb", "hip_pos", "foot_pos", "strike_times"):
            if hasattr(res, name):
                arrays[f"mujoco_{mode}_{name}"] = np.asarray(getattr(res, name))
    if result.sweep is not None:
        arrays["sweep_values"] = result.sweep.values
    if arrays:
        np.savez_compressed(out / "trajectories.npz", **arrays)
    if result.cascade is not None:
        from experiments import cascade

        cascade.write_data(result.cascade, out)
    columns = ["t_s", "theta_s_rad", "theta_n_rad", "rate_s_rad_s", "rate_n_rad_s",
               "tau_ankle_nm", "tau_hip_nm", "tau_ankle_normalized_rad_s2", "tau_hip_normalized_rad_s2"]
    for tag, sol in solutions:
        name = "solution" if tag == "opt" else "solution_unconstrained"
        with open(out / f"{name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            if two_step:  # both steps, t from each step's strike, states in that step's roles
                w.writerow(["phase", "stance_leg", "swing_leg", *columns])
                scale = sol.params.torque_scale
                for k, stance in enumerate(sol.stance):
                    swing = "right" if stance == "left" else "left"
                    for t, x, u in zip(sol.t[k], sol.x[k], sol.u[k]):
                        w.writerow([k, stance, swing, f"{t:.9g}", *(f"{v:.12g}" for v in (*x, *u, *(u / scale)))])
                continue
            w.writerow(columns)
            for t, x, u, un in zip(sol.t[0], sol.x[0], sol.u[0], sol.u_normalized[0]):
                w.writerow([f"{t:.9g}", *(f"{v:.12g}" for v in (*x, *u, *un))])
    if result.sweep is not None:
        names = sorted({k for m in result.sweep.metrics for k in m})
        with open(out / "sweep.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            for m in result.sweep.metrics:
                w.writerow([m.get(k, "") for k in names])


# The slow outputs: (name, module, function(result, path), path below the run directory).
# matplotlib's and rerun's imports alone take about 0.3 s each, and drawing and
# encoding about 0.9 and 0.6 s for configs/uphill.yaml (issue 16).
WRITERS = (("figures", "experiments.figures", "write_all", "figures"),
           ("recording", "experiments.recording", "write_recording", "recording.rrd"),
           ("video", "experiments.video", "write_video", "video.mp4"))


# figures.write_all's figures that need no replay (one-step runs): drawn while MuJoCo runs.
EARLY_FIGURES = ("phase_portrait", "convergence", "step", "multipliers")
# Modules of a RunResult's parts (GaitSolution, ReplayResult), imported by the writers
# before the result arrives.
PRELOAD = ("walker.spacetime", "walker.replay")


class OutputWriter(_ForkedChild):
    """A forked child process that writes one slow output (``WRITERS``) of a run.

    Forked when the run starts, it imports its writer module (matplotlib or rerun)
    while the run computes, on the machine's other core; ``send`` then hands it the
    computed RunResult (pickled through a pipe) and it writes its output into the run
    directory while the parent writes the rest, so that the figures and the
    recording are drawn side by side. ``wait`` returns its exit status (0: written).

    Interrupts: the child dies at once on SIGINT and SIGTERM (a terminal's Ctrl-C
    reaches the whole process group) and with its parent (prctl PR_SET_PDEATHSIG,
    and EOF on its pipe), and it never writes to the parent's signal wakeup fd; the
    parent kills and reaps it (``stop``) before its run directory is renamed.
    """

    def __init__(self, name: str, module: str, function: str, target: str) -> None:
        self.name, self.target = name, target
        self.pid: int | None = None
        self._fd: int | None = None
        read, write, parent, pid = _fork()
        if pid == 0:  # the child: never returns
            os.close(write)
            code = 1
            try:
                code = _writer_child(read, parent, module, function)
            finally:
                os._exit(code)
        os.close(read)
        self.pid, self._fd = pid, write

    def send(self, result: RunResult, out: Path, final: bool = True, **kwargs: Any) -> bool:
        """Hand the result to the child, to call its writer(result, out / target,
        **kwargs); ``final``: the last call (the pipe is closed). False when the result
        cannot be pickled: a final one then stops the child, and the caller writes
        the output in-process."""
        try:
            data = pickle.dumps((result, out / self.target, kwargs), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as err:  # an output type that does not pickle: not worth failing the run
            log.info("%s: result not picklable (%s)", self.name, err)
            if final:
                self.stop()
            return False
        try:
            os.write(self._fd, len(data).to_bytes(8, "little"))
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view):]
        except BrokenPipeError:  # the child died (its status says how)
            pass
        if final:
            os.close(self._fd)
            self._fd = None
        return True

    def wait(self) -> int:
        """Block until the child ends (interruptible); its exit status."""
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        return os.waitstatus_to_exitcode(status)



def _child_setup(parent: int) -> bool:
    """In a forked child (OutputWriter, ForkedCall): die at once on SIGINT and SIGTERM
    and with the parent, and keep off the parent's signal wakeup fd (its interrupt
    watchdog must not see this process's signals); False if the parent is gone."""
    signal.set_wakeup_fd(-1)
    signal.setitimer(signal.ITIMER_REAL, 0.0)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM):
        signal.signal(sig, signal.SIG_DFL)
    os.environ.pop(interrupts.TEST_HOOK_ENV, None)  # the test hook signals the parent only
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(interrupts.PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    return os.getppid() == parent  # else the parent died before prctl took effect


def _writer_child(fd: int, parent: int, module: str, function: str) -> int:
    """The body of an OutputWriter's child; returns its exit code."""
    if not _child_setup(parent):
        return 1
    # Low priority while the parent computes: its imports use an idle core, but must not
    # slow the run where there is none (measured: the NLP build 2.6x slower at load 1.5).
    # Back to normal for the writing itself, where the system lets us (root, RLIMIT_NICE).
    base = os.getpriority(os.PRIO_PROCESS, 0)
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, base + 10)
    try:
        writer = getattr(importlib.import_module(module), function)
        for name in PRELOAD:  # what unpickling the result imports, while the parent still computes
            importlib.import_module(name)
        with os.fdopen(fd, "rb") as fh:
            while True:  # frames of (8-byte length, pickled (result, path, kwargs)) until EOF
                head = fh.read(8)
                if len(head) < 8:  # done, or the parent went away, or writes this output itself
                    return 0
                result, path, kwargs = pickle.loads(fh.read(int.from_bytes(head, "little")))
                if "names" not in kwargs:  # the final frame: the run waits for this output now
                    with contextlib.suppress(OSError):
                        os.setpriority(os.PRIO_PROCESS, 0, base)
                writer(result, path, **kwargs)
    except BaseException:  # reported on stderr; the parent fails the write
        traceback.print_exc()
        sys.stderr.flush()
        return 1


def start_writers(cfg: ExperimentConfig) -> dict[str, OutputWriter]:
    """An OutputWriter for each slow output the config writes, on POSIX (fork)."""
    if not hasattr(os, "fork"):
        return {}
    wanted = {"figures": cfg.outputs.figures, "recording": cfg.outputs.recording, "video": cfg.outputs.video}
    return {name: OutputWriter(name, *rest) for name, *rest in WRITERS if wanted[name]}


def write_run(result: RunResult, out: Path, argv: list[str] | None = None,
              writers: dict[str, OutputWriter] | None = None, t_start: float | None = None,
              writer_args: dict[str, dict[str, Any]] | None = None) -> None:
    """Write every output of a computed run into ``out`` (an existing directory).

    ``writers`` (start_writers) write the figures and the recording in child
    processes, side by side; without them they are written here, one after the
    other; ``writer_args`` (name -> keyword arguments of its writer) go with the
    result to a writer (the figures the writer drew before). With ``t_start``
    (time.perf_counter() at the start of the run), run/wall_time_s is set to the
    whole run, outputs included, just before metrics.json is written.
    """
    cfg = result.config
    writers = writers or {}
    t_write = time.perf_counter()
    running: list[OutputWriter] = []
    for name, *_ in WRITERS:  # first, so that the writers work while the rest is written here
        if not getattr(cfg.outputs, name):
            continue
        interrupts.checkpoint(f"write/{name}")
        if name in writers and writers[name].send(result, out, **(writer_args or {}).get(name, {})):
            running.append(writers[name])
    (out / "config.yaml").write_text(dump_yaml(cfg))
    # (provenance runs git twice: about 0.1 s)
    (out / "provenance.json").write_text(json.dumps(provenance(cfg.config_hash(), argv), indent=2) + "\n")
    if cfg.outputs.trajectories:
        interrupts.checkpoint("write/trajectories")
        _save_trajectories(result, out)
    for name, module, function, target in WRITERS:
        if getattr(cfg.outputs, name) and writers.get(name) not in running:
            t0 = time.perf_counter()
            getattr(importlib.import_module(module), function)(result, out / target)
            log.info("write %s: %.2f s (in-process)", name, time.perf_counter() - t0)
    for writer in running:
        code = writer.wait()
        log.info("write %s: done %.2f s after the outputs started", writer.name, time.perf_counter() - t_write)
        interrupts.check()
        if code != 0:
            raise RuntimeError(f"writing the {writer.name} failed in its worker process (exit status {code}; its "
                               "traceback is above)")
    interrupts.check()
    if cfg.outputs.video:
        _video_outcome(result, out)
    interrupts.checkpoint("write/metrics")
    now = time.perf_counter()
    result.metrics["run/write_time_s"] = now - t_write
    if t_start is not None:
        result.metrics["run/wall_time_s"] = now - t_start
    # Last: metrics.json marks the directory as holding a finished run.
    (out / "metrics.json").write_text(json.dumps(result.metrics, indent=1, sort_keys=True) + "\n")


def _video_outcome(result: RunResult, out: Path) -> None:
    """Move the video writer's video/* metrics (experiments.video.status_path) into
    the run's; a video that could not be made is a failed ``video`` stage, so the
    run is not ok (the reason says why: no GL, no encoder)."""
    from experiments.video import status_path

    path = status_path(out / "video.mp4")
    try:
        status = json.loads(path.read_text())
        path.unlink()
    except (OSError, ValueError) as err:
        status = {"video/status": "failed", "video/reason": f"the video writer left no status ({err})"}
    result.metrics.update(status)
    state = str(status.get("video/status"))
    stage = failed_stage("render", str(status.get("video/reason"))) if state == "failed" else \
        Stage(state, str(status.get("video/reason", "")))
    result.stages["video"] = stage
    result.metrics["run/stage/video"] = stage.status
    if stage.reason:
        result.metrics["run/stage/video_reason"] = stage.reason
    if stage.outcome:
        result.metrics["run/stage/video_outcome"] = stage.outcome
    result.metrics.update(outcome_metrics(result.stages, result.config.expect.entries()))


def run(config: ExperimentConfig, out_dir: str | Path, progress: bool = False,
        argv: list[str] | None = None, parallel_outputs: bool = False) -> Metrics:
    """Compute the experiment and write its run directory atomically.

    The run ends at ``out_dir`` if it succeeded, at ``out_dir.failed`` if it
    failed, at ``out_dir.interrupted`` on SIGINT or SIGTERM, which then raises
    ``interrupts.Interrupted`` (see experiments.rundir); returns the metrics, with
    ``run/dir`` the directory it ended in. run/wall_time_s covers the whole run,
    outputs included (run/compute_time_s the stages, run/write_time_s the outputs).
    With ``parallel_outputs`` the figures and the recording are written by
    OutputWriter child processes, and the MuJoCo modes replayed side by side
    (compute's parallel_replays; the CLI's choice).
    """
    t_start = time.perf_counter()
    atomic = AtomicRunDir(out_dir)
    with interrupts.handling(), atomic as tmp:
        # the figure and recording writers import matplotlib and rerun while the run computes
        writers = start_writers(config) if parallel_outputs else {}
        try:
            early = False

            def on_gait(partial: RunResult) -> None:  # the gait's figures, drawn while MuJoCo runs
                nonlocal early
                if "figures" in writers and not partial.two_step:
                    early = writers["figures"].send(partial, tmp, final=False, names=EARLY_FIGURES)

            result = compute(config, progress=progress, on_gait=on_gait if writers else None,
                             parallel_replays=parallel_outputs)
            write_run(result, tmp, argv, writers, t_start, {"figures": {"skip": EARLY_FIGURES}} if early else None)
        finally:
            for writer in writers.values():  # an interrupt or an error: no child outlives the run directory
                writer.stop()
        if not result.ok:
            atomic.mark_failed(str(result.metrics.get("run/reason", "run failed")))
    metrics = dict(result.metrics)
    metrics["run/dir"] = str(atomic.path)
    return metrics
