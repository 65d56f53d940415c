"""Two-step (stride) stages of the pipeline: asymmetric walkers and per-leg limits.

A run is two-step when ``ExperimentConfig.two_step`` (``optimizer.stride``, unequal
legs or a left/right limit). Its stages replace the one-step ones of
experiments.pipeline:

1. passive    the passive stride cycle (walker.stride): for unequal legs the leg
              homotopy from the mean walker (``follow_leg_homotopy``), which also
              says where the cycle stops existing; the forward simulation from
              ``passive.initial_state``;
2. optimizer  ``walker.spacetime.optimize_gait(steps=2)`` (per-leg SideLimits), and
              with limits also the same stride without them (the compensation);
3. validation ``walker.spacetime.validate`` (forward integration of each step) and the
              open-loop stride multipliers by central differences;
4. mujoco     the replay of the stride (walker.replay), through ``replay_stride``.

Naming. "Left step" is the step on which the left leg swings and strikes (the right
leg is the stance leg), as in gait analysis and walker.stride; metric names ending
in ``_left``/``_right`` (before the unit) refer to that step or to that leg, as
documented per metric in the README. Symmetry indices are 2 (L - R) / (L + R) [-].
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from experiments.config import SIDES, ExperimentConfig
from experiments.pipeline import (
    Metrics,
    OptimizationResult,
    PassiveResult,
    Stage,
    _deg,
    failed_stage,
    limits_si,
    optimizer_stage,
    replay_stage,
)
from walker import NoLimitCycleError
from walker import simulate as simulate_walker
from walker.gait import PeriodicOrbit
from walker.params import AsymmetricWalkerParams, as_asymmetric
from walker.simulate import SimulationOptions

HOMOTOPY_MAX_STEP = 0.025  # [-] largest homotopy step, dense enough to see where stability changes (~1 s more)
EFFORT_FLOOR = 1e-9  # [rad^2/s^4] below this on both sides the effort symmetry index is noise (None)


# ----------------------------------------------------------------------------- parameters and options


def side_limits(cfg: ExperimentConfig, side: str):
    """walker.spacetime.SideLimits of leg ``side`` (degrees -> radians here)."""
    from walker.spacetime import SideLimits

    return SideLimits(**limits_si(cfg.optimizer.constraints.side(side)))


def stride_options(cfg: ExperimentConfig, constrained: bool = True):
    """walker.spacetime.GaitOptions of a two-step run from the config: the one mapping
    from config keys to the two-step optimizer (extend it here when GaitOptions grows)."""
    from walker.spacetime import GaitOptions, SideLimits

    o = cfg.optimizer
    kwargs: dict[str, Any] = dict(
        intervals=o.intervals,
        objective=o.objective,
        objective_form=o.objective_form,
        seed=o.seed,
        max_step_period=o.max_step_period_s,
        speed=o.speed_m_s,
        period=o.stride_period_s,
        min_strike_rate=o.min_strike_rate_rad_s,
    )
    if constrained:
        kwargs.update(left=side_limits(cfg, "left"), right=side_limits(cfg, "right"))
    else:
        kwargs.update(left=SideLimits(), right=SideLimits())
    return GaitOptions(**kwargs)


def has_limits(cfg: ExperimentConfig) -> bool:
    """Any pathologic limit on either leg."""
    return any(v is not None for side in SIDES for v in cfg.optimizer.constraints.side(side).values())


# ----------------------------------------------------------------------------- passive


def stride_cycle_metrics(cycle, prefix: str) -> Metrics:
    """A walker.stride.StrideCycle: per-side step periods [s] and lengths [m],
    symmetry indices [-], stride period [s], length [m] and speed [m/s], the
    post-impact state at the start of each side's step, multipliers of the stride map."""
    m: Metrics = {f"{prefix}/{k}": v for k, v in cycle.asymmetry().items()}
    m.update({
        f"{prefix}/stride_period_s": cycle.stride_period,
        f"{prefix}/stride_length_m": cycle.stride_length,
        f"{prefix}/speed_m_s": cycle.speed,
        f"{prefix}/max_multiplier": cycle.max_multiplier,
        f"{prefix}/stable": cycle.stable,
        f"{prefix}/newton_iterations": cycle.newton_iterations,
    })
    for side in SIDES:  # the side's step starts with the other leg in stance
        x = cycle.states[cycle.stance.index(AsymmetricWalkerParams.other(side))]
        m[f"{prefix}/theta_s_{side}_deg"] = _deg(x[0])
        m[f"{prefix}/rate_s_{side}_deg_s"] = _deg(x[2])
        m[f"{prefix}/rate_n_{side}_deg_s"] = _deg(x[3])
    for i, z in enumerate(cycle.multipliers):
        m[f"{prefix}/multiplier_{i}_re"] = float(z.real)
        m[f"{prefix}/multiplier_{i}_im"] = float(z.imag)
    return m


def _pct(x: float) -> str:
    return f"{100.0 * x:.4g}%"


def run_passive(cfg: ExperimentConfig, params, metrics: Metrics) -> tuple[Stage, PassiveResult | None]:
    """The passive stride cycle (homotopy for unequal legs) and the forward simulation."""
    from walker.stride import find_stride_cycle, follow_leg_homotopy, section_state

    walker = as_asymmetric(params)
    slope = cfg.slope_rad
    if slope <= 0.0:
        return Stage("skipped", f"no passive gait at slope {cfg.slope_deg:g} deg (level or uphill)"), None
    homotopy, cycle, stage = None, None, Stage("ok")
    try:
        if walker.symmetric:
            cycle = find_stride_cycle(params, slope)
        else:
            homotopy = follow_leg_homotopy(walker, slope, max_step=HOMOTOPY_MAX_STEP)
            cycle = homotopy.cycle if homotopy.complete else None
    except NoLimitCycleError as err:
        metrics["passive/stride/exists"] = False
        return failed_stage("no_cycle", f"no passive stride cycle: {err}"), PassiveResult(None, None, None)
    metrics["passive/stride/exists"] = cycle is not None
    if homotopy is not None:
        metrics["passive/stride/homotopy_points"] = len(homotopy.fractions)
        metrics["passive/stride/homotopy_fraction"] = float(homotopy.fractions[-1])
        unstable = np.nonzero(homotopy.max_multipliers >= 1.0)[0]
        if len(unstable):  # where the sampled path first loses stability
            i = int(unstable[0])
            metrics["passive/stride/unstable_from_discrepancy"] = float(homotopy.discrepancies[i])
            if i > 0:
                metrics["passive/stride/stable_below_discrepancy"] = float(homotopy.discrepancies[i - 1])
        if not homotopy.complete:
            lo, hi = homotopy.lost_between
            d_lo, d_hi = homotopy.lost_discrepancy
            metrics.update({
                "passive/stride/lost_fraction_lo": lo, "passive/stride/lost_fraction_hi": hi,
                "passive/stride/lost_discrepancy_lo": d_lo, "passive/stride/lost_discrepancy_hi": d_hi,
            })
            last = homotopy.cycle
            metrics.update(stride_cycle_metrics(last, "passive/stride/last"))
            metrics["passive/stride/last/leg_length_discrepancy"] = homotopy.discrepancy_at(lo)
            stage = failed_stage("no_cycle", f"no passive stride cycle at leg-length discrepancy "
                                    f"{_pct(walker.leg_length_discrepancy)}: the leg homotopy from the mean walker "
                                    f"loses it between {_pct(d_lo)} and {_pct(d_hi)} (fraction {lo:.4g}-{hi:.4g})")
    two_steps = None
    if cycle is not None:
        metrics.update(stride_cycle_metrics(cycle, "passive/stride"))
        two_steps = simulate_walker(params, slope, cycle.state, 2, first_stance=cycle.stance[0])
        if cfg.passive.require_stable and not cycle.stable:
            stage = failed_stage("unstable",
                                 f"passive stride cycle is unstable: max |multiplier| = {cycle.max_multiplier:.3f}")
    sim = None
    if cfg.passive.simulate_steps > 0:
        x0 = np.deg2rad(np.asarray(cfg.passive.initial_state, dtype=float))
        if not walker.symmetric:
            # Both feet on the slope at the start, as in the paper's protocol: theta_N on
            # the post-impact section L_S cos(theta_S) = L_N cos(theta_N) of the left stance.
            x0 = section_state(x0[0], x0[2], x0[3], walker.vector(slope, "left"))[0]
            metrics["passive/sim/initial_theta_n_deg"] = _deg(x0[1])
        sim = simulate_walker(params, slope, x0, cfg.passive.simulate_steps, first_stance="left")
        metrics["passive/sim/status"] = sim.status
        metrics["passive/sim/steps_completed"] = sim.steps_completed
        if sim.status != "completed":
            metrics["passive/sim/reason"] = sim.reason
        if cycle is not None and sim.steps_completed:
            # Post-impact state k starts a step with leg (k % 2 == 0: left) in stance.
            fixed = np.array([cycle.states[cycle.stance.index(side)] for side in SIDES])
            post = sim.post_impact_states
            err = np.max(np.abs(post - fixed[np.arange(len(post)) % 2]), axis=1)
            metrics["passive/sim/final_state_error"] = float(err[-1])
            far = np.nonzero(err >= 1e-4)[0]
            converged = int(far[-1] + 1) if len(far) else 0
            metrics["passive/sim/converged_step"] = converged if converged < len(err) else -1
    return stage, PassiveResult(cycle=None, cycle_trajectory=two_steps, simulation=sim, stride=cycle,
                                homotopy=homotopy)


# ----------------------------------------------------------------------------- optimizer


def stride_solution_metrics(sol, prefix: str = "opt") -> Metrics:
    """A StrideSolution: status, objective and timings under ``prefix``, the stride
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
        m[f"{prefix}/reason"] = sol.reason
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


def run_optimizer(cfg: ExperimentConfig, params, metrics: Metrics) -> tuple[Stage, OptimizationResult]:
    from walker.spacetime import optimize_gait

    sol = optimize_gait(params, cfg.slope_rad, stride_options(cfg), steps=2)
    metrics.update(stride_solution_metrics(sol, "opt"))
    unconstrained = None
    if has_limits(cfg) and cfg.optimizer.compare_unconstrained:
        unconstrained = optimize_gait(params, cfg.slope_rad, stride_options(cfg, constrained=False), steps=2)
        metrics.update(stride_solution_metrics(unconstrained, "opt_unconstrained"))
    return optimizer_stage(sol, unconstrained), OptimizationResult(sol, unconstrained)


# ----------------------------------------------------------------------------- validation


@dataclass(frozen=True)
class StrideValidation(PeriodicOrbit):
    """Forward-integration check of a StrideSolution.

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


def _open_loop_stride(sol, x0: np.ndarray) -> np.ndarray:
    """Post-impact state (4,) after the two steps of ``sol`` from x0, each step under
    its own feedforward torque schedule (walker.simulate)."""
    x = np.asarray(x0, float)
    for k, stance in enumerate(sol.stance):
        sim = simulate_walker(sol.params, sol.slope, x, 1, torque=sol.torque_schedule(k),
                              options=SimulationOptions(max_step_time=3.0 * float(sol.step_periods[k])),
                              first_stance=stance)
        if not sim.ok:
            raise NoLimitCycleError(f"perturbed phase {k} ({stance} stance) does not strike: {sim.reason}")
        x = sim.post_impact_states[1]
    return x


def open_loop_stride_multipliers(sol, fd_step: float = 1e-5) -> np.ndarray:
    """(4,) eigenvalues of the open-loop stride map dP2/dx0 (central differences
    about the optimized x[0, 0]), sorted by decreasing modulus."""
    J = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = fd_step
        J[:, j] = (_open_loop_stride(sol, sol.x[0, 0] + e) - _open_loop_stride(sol, sol.x[0, 0] - e)) / (2 * fd_step)
    z = np.linalg.eigvals(J)
    return z[np.argsort(-np.abs(z), kind="stable")]


def validation_metrics(val: StrideValidation, sol) -> Metrics:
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
        for i, z in enumerate(val.multipliers):
            m[f"validate/stride/multiplier_{i}_re"] = float(z.real)
            m[f"validate/stride/multiplier_{i}_im"] = float(z.imag)
    return m


def run_validation(cfg: ExperimentConfig, sol, metrics: Metrics) -> tuple[Stage, StrideValidation]:
    from walker.spacetime import validate

    check = validate(sol, multipliers=False)
    ok, errors, reason = check.ok, check.errors, check.reason
    mults = np.full(4, np.nan + 0j)
    note = ""
    if ok and cfg.validation.multipliers:
        try:
            mults = open_loop_stride_multipliers(sol)
        except NoLimitCycleError as err:
            note = f"stride multipliers not computed: {err}"
            metrics["validate/stride/multipliers_reason"] = note
    val = StrideValidation(ok=ok, reason=reason, errors=errors, multipliers=mults)
    metrics.update(validation_metrics(val, sol))
    if not ok:
        return failed_stage("rejected", reason), val
    if cfg.validation.require_stable and not (np.all(np.isfinite(mults)) and val.stable):
        if not np.all(np.isfinite(mults)):
            why = f"optimized stride is not shown stable: {note or 'multipliers not computed'}"
            return failed_stage("no_multipliers", why), val
        why = f"optimized stride is unstable: max |multiplier| = {val.max_multiplier:.3f}"
        return failed_stage("unstable", why), val
    return Stage("ok", note), val


# ----------------------------------------------------------------------------- mujoco


def replay_stride(params, slope: float, mode: str, x0, reference, options, first_stance: str, on_step=None):
    """The one call into walker.replay for a two-step gait: an asymmetric walker and a
    StrideReference (a two-step GaitSolution, or ``passive_stride_reference`` of a StrideCycle)."""
    from walker import replay as rp

    return rp.replay(params, slope, mode, x0=x0, reference=reference, options=options, on_step=on_step,
                     first_stance=first_stance)


def run_replay(cfg: ExperimentConfig, params, mode: str, passive: PassiveResult | None,
               opt: OptimizationResult | None, metrics: Metrics, progress: bool = False):
    from experiments.pipeline import replay_options
    from walker.replay import passive_stride_reference

    options = replay_options(cfg)
    if mode == "passive":
        if passive is None or passive.stride is None:
            return Stage("skipped", "no passive stride cycle to replay"), None, None
        reference = passive_stride_reference(params, cfg.slope_rad, passive.stride)
        x0, first = passive.stride.state, passive.stride.stance[0]
    else:
        if opt is None or not opt.solution.success:
            return Stage("skipped", "no optimized stride to replay"), None, None
        reference = opt.solution
        x0, first = np.asarray(opt.solution.x[0, 0]), opt.solution.stance[0]
    with tqdm(total=options.n_steps, desc=f"mujoco {mode}", unit="step", disable=not progress, leave=False) as bar:
        res = replay_stride(params, cfg.slope_rad, mode, x0, reference, options, first,
                            on_step=lambda n: bar.update(n - bar.n))
    m = res.metrics()
    if not m.get(f"mujoco/{mode}/reason"):
        m.pop(f"mujoco/{mode}/reason", None)
    metrics.update(m)
    return replay_stage(cfg, res), res, reference
