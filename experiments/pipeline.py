"""The experiment pipeline: ``run(config, out_dir) -> metrics``.

Stages, each as the config asks (DESIGN.md, "What the system is"):

1. passive    limit cycle of the passive walker (Newton on the stride map, exact
              multipliers) and the paper's 100-step simulation from
              (+15 deg, -15 deg, -60 deg/s, 0) (paper Fig. 2);
2. optimizer  space-time constraints optimization (walker.spacetime), and with
              pathologic constraints also the unconstrained gait for comparison;
3. validation forward integration of the optimized gait in the analytic model;
4. mujoco     replays in MuJoCo (walker.replay): passive, open_loop, tracking;
5. sweep      the stages above at every sweep point.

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

import csv
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from experiments import interrupts
from experiments.config import LIMIT_KEYS, ExperimentConfig, dump_yaml, with_value
from experiments.rundir import AtomicRunDir, provenance
from walker import LimitCycle, NoLimitCycleError, SimulationResult, WalkerParams, continue_slope, find_limit_cycle
from walker import simulate as simulate_walker
from walker.params import AsymmetricWalkerParams, LegParams, as_asymmetric

log = logging.getLogger("experiments")

Metrics = dict[str, Any]
TIMING_SUFFIX = "_time_s"  # metrics that differ between identical runs


def is_timing(name: str) -> bool:
    return name.endswith(TIMING_SUFFIX)


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Stage:
    """Outcome of one stage: status "ok" | "failed" | "skipped", and why.

    ``outcome`` is the token of a failure that a config's ``expect`` section can
    name (an IPOPT status, "fell", "unstable", ...; experiments.config.ExpectSection);
    "exception" (a stage that raised) can never be expected.
    """

    status: str
    reason: str = ""
    outcome: str = ""

    @property
    def failed(self) -> bool:
        return self.status == "failed"


def failed_stage(outcome: str, reason: str) -> Stage:
    """A failed stage; ``outcome`` is the token ``expect`` names, ``reason`` the text."""
    return Stage("failed", reason, outcome)


@dataclass(frozen=True)
class PassiveResult:
    cycle: LimitCycle | None  # the one-step cycle (None in two-step runs)
    cycle_trajectory: SimulationResult | None  # two steps from the fixed point (one leg's full cycle)
    simulation: SimulationResult | None  # simulate_steps from the paper's initial state
    stride: Any | None = None  # two-step runs: walker.stride.StrideCycle, None if it does not exist
    homotopy: Any | None = None  # two-step runs with unequal legs: walker.stride.LegHomotopy


@dataclass(frozen=True)
class OptimizationResult:
    solution: Any  # walker.spacetime.GaitSolution (two steps in two-step runs)
    unconstrained: Any | None  # the same problem without pathologic constraints, or None


@dataclass(frozen=True)
class SweepResult:
    keys: tuple[str, ...]
    values: np.ndarray  # (n, n_axes) swept values in config units
    metrics: tuple[Metrics, ...]  # per point, names without the sweep/<k>/ prefix
    summary: Metrics  # points, failed_points, period_doubling_slope_deg (slope sweeps)


@dataclass(frozen=True)
class RunResult:
    config: ExperimentConfig
    params: WalkerParams | AsymmetricWalkerParams
    metrics: Metrics
    stages: dict[str, Stage]
    passive: PassiveResult | None = None
    optimization: OptimizationResult | None = None
    validation: Any | None = None  # walker.spacetime.Validation, or experiments.two_step.StrideValidation
    replays: dict[str, Any] = field(default_factory=dict)  # mode -> walker.replay.ReplayResult
    replay_references: dict[str, Any] = field(default_factory=dict)  # mode -> reference (.sample, .step_period)
    sweep: SweepResult | None = None

    @property
    def ok(self) -> bool:
        return self.metrics.get("run/status") == "ok"

    @property
    def two_step(self) -> bool:
        """A two-step (stride) run (experiments.two_step)."""
        return self.config.two_step


def params_of(cfg: ExperimentConfig) -> WalkerParams | AsymmetricWalkerParams:
    """WalkerParams for equal legs (every per-leg key null or equal), else
    AsymmetricWalkerParams with the per-leg values resolved."""
    w = cfg.walker
    if not w.symmetric:
        return AsymmetricWalkerParams(left=LegParams(**w.leg("left")), right=LegParams(**w.leg("right")),
                                      hip_mass=w.hip_mass, gravity=w.gravity)
    return WalkerParams(
        mass_ratio=w.mass_ratio,
        mass_distribution=w.mass_distribution,
        leg_length=w.leg_length,
        hip_mass=w.hip_mass,
        gravity=w.gravity,
    )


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


# ----------------------------------------------------------------------------- passive


def passive_metrics(cycle: LimitCycle) -> Metrics:
    m: Metrics = {
        "passive/step_period_s": cycle.step_period,
        "passive/theta_s_deg": _deg(cycle.state[0]),
        "passive/rate_s_deg_s": _deg(cycle.state[2]),
        "passive/rate_n_deg_s": _deg(cycle.state[3]),
        "passive/step_length_m": cycle.step_length,
        "passive/speed_m_s": cycle.speed,
        "passive/max_multiplier": cycle.max_multiplier,
        "passive/stable": cycle.stable,
        "passive/newton_iterations": cycle.newton_iterations,
    }
    for i, z in enumerate(cycle.multipliers):
        m[f"passive/multiplier_{i}_re"] = float(z.real)
        m[f"passive/multiplier_{i}_im"] = float(z.imag)
    return m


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


def _run_passive(cfg: ExperimentConfig, params: WalkerParams, metrics: Metrics) -> tuple[Stage, PassiveResult | None]:
    slope = cfg.slope_rad
    if slope <= 0.0:
        return Stage("skipped", f"no passive gait at slope {cfg.slope_deg:g} deg (level or uphill)"), None
    try:
        cycle = find_limit_cycle(params, slope, gait=cfg.passive.gait)
    except NoLimitCycleError as err:
        return failed_stage("no_cycle", str(err)), None
    metrics.update(passive_metrics(cycle))
    two_steps = simulate_walker(params, slope, cycle.state, 2)
    sim = None
    if cfg.passive.simulate_steps > 0:
        x0 = np.deg2rad(np.asarray(cfg.passive.initial_state, dtype=float))
        sim = simulate_walker(params, slope, x0, cfg.passive.simulate_steps)
        metrics["passive/sim/status"] = sim.status
        metrics["passive/sim/steps_completed"] = sim.steps_completed
        err = np.max(np.abs(sim.post_impact_states - cycle.state), axis=1)
        metrics["passive/sim/final_state_error"] = float(err[-1])
        # First step after which the post-impact state stays within 1e-4 of the
        # fixed point ("converges within four decimal places", paper Results).
        far = np.nonzero(err >= 1e-4)[0]
        converged = int(far[-1] + 1) if len(far) else 0
        metrics["passive/sim/converged_step"] = converged if converged < len(err) else -1
        if sim.steps_completed:
            last = sim.post_impact_states[-1]
            metrics["passive/sim/final_theta_s_deg"] = _deg(last[0])
            metrics["passive/sim/final_rate_s_deg_s"] = _deg(last[2])
            metrics["passive/sim/final_rate_n_deg_s"] = _deg(last[3])
    stage = Stage("ok")
    if cfg.passive.require_stable and not cycle.stable:
        stage = failed_stage("unstable", f"passive cycle is unstable: max |multiplier| = {cycle.max_multiplier:.3f}")
    return stage, PassiveResult(cycle=cycle, cycle_trajectory=two_steps, simulation=sim)


# ----------------------------------------------------------------------------- optimizer


def _spacetime():
    from walker import spacetime

    return spacetime


def gait_options(cfg: ExperimentConfig, constrained: bool = True):
    """walker.spacetime.GaitOptions from the config (degrees -> radians here)."""
    st = _spacetime()
    o, c = cfg.optimizer, cfg.optimizer.constraints
    kwargs = dict(
        transcription=o.transcription,
        intervals=o.intervals,
        objective=o.objective,
        objective_form=o.objective_form,
        seed=o.seed,
        max_step_period=o.max_step_period_s,
        step_period=o.step_period_s,
        speed=o.speed_m_s,
    )
    if constrained:
        kwargs.update(limits_si({k: getattr(c, k) for k in LIMIT_KEYS}))
    return st.GaitOptions(**kwargs)


def limits_si(values: dict[str, Any]) -> dict[str, Any]:
    """Pathologic limits of the config (the LIMIT_KEYS, in deg, deg/s and N m) as the
    keyword arguments of GaitOptions and SideLimits (rad, rad/s, N m; None stays None)."""

    def rad(pair):
        return None if pair is None else (math.radians(pair[0]), math.radians(pair[1]))

    rate = values["swing_rate_limit_deg_s"]
    return {
        "swing_rate_limit": None if rate is None else math.radians(rate),
        "stance_angle_limits": rad(values["stance_angle_limits_deg"]),
        "swing_angle_limits": rad(values["swing_angle_limits_deg"]),
        "hip_angle_limits": rad(values["hip_angle_limits_deg"]),
        "ankle_torque_limit": values["ankle_torque_limit_nm"],
        "hip_torque_limit": values["hip_torque_limit_nm"],
    }


def has_constraints(cfg: ExperimentConfig) -> bool:
    """A shared pathologic limit is set (per-leg limits make the run two-step)."""
    return any(getattr(cfg.optimizer.constraints, k) is not None for k in LIMIT_KEYS)


def solution_metrics(sol, prefix: str = "opt") -> Metrics:
    """GaitSolution.metrics() (DESIGN names) plus the initial state, peaks and
    constraint violations, under ``prefix``."""
    m: Metrics = {f"{prefix}/{k.split('/', 1)[1]}": v for k, v in sol.metrics().items()}
    m[f"{prefix}/build_time_s"] = float(sol.build_time)
    if not sol.success:
        m[f"{prefix}/reason"] = sol.reason
    x = np.asarray(sol.x[0])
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


def _run_optimizer(cfg: ExperimentConfig, params: WalkerParams, metrics: Metrics):
    st = _spacetime()
    sol = st.optimize_gait(params, cfg.slope_rad, gait_options(cfg))
    metrics.update(solution_metrics(sol, "opt"))
    unconstrained = None
    if has_constraints(cfg) and cfg.optimizer.compare_unconstrained:
        unconstrained = st.optimize_gait(params, cfg.slope_rad, gait_options(cfg, constrained=False))
        metrics.update(solution_metrics(unconstrained, "opt_unconstrained"))
    return optimizer_stage(sol, unconstrained), OptimizationResult(sol, unconstrained)


def optimizer_stage(sol, unconstrained) -> Stage:
    """Failed with the solver's status as outcome, or "unconstrained_failed" when only
    the comparison without constraints failed (GaitSolution or StrideSolution)."""
    if not sol.success:
        return failed_stage(sol.status, f"{sol.status}: {sol.reason}")
    if unconstrained is not None and not unconstrained.success:
        return failed_stage("unconstrained_failed", f"the comparison without constraints failed: "
                                                    f"{unconstrained.status}: {unconstrained.reason}")
    return Stage("ok")


def validation_metrics(val, prefix: str = "validate") -> Metrics:
    m = {f"{prefix}/{k.split('/', 1)[1]}": v for k, v in val.metrics().items()}
    if not np.all(np.isfinite(val.multipliers)):  # not computed (validation.multipliers: false)
        m.pop(f"{prefix}/max_multiplier", None)
        m.pop(f"{prefix}/stable", None)
    if not val.ok:
        m[f"{prefix}/reason"] = val.reason
    return m


def _run_validation(cfg: ExperimentConfig, sol, metrics: Metrics):
    val = _spacetime().validate(sol, multipliers=cfg.validation.multipliers)
    metrics.update(validation_metrics(val))
    if not val.ok:
        return failed_stage("rejected", val.reason), val
    if cfg.validation.require_stable and not val.stable:
        why = f"optimized cycle is unstable: max |multiplier| = {val.max_multiplier:.3f}"
        return failed_stage("unstable", why), val
    return Stage("ok"), val


# ----------------------------------------------------------------------------- mujoco


def replay_options(cfg: ExperimentConfig):
    """walker.replay.ReplayOptions from the mujoco section."""
    from walker import replay as rp

    kwargs: dict[str, Any] = {"timestep": cfg.mujoco.timestep_s, "n_steps": cfg.mujoco.steps,
                              "contact": cfg.mujoco.contact}
    if cfg.mujoco.kp is not None:
        kwargs["kp"] = cfg.mujoco.kp
    if cfg.mujoco.kd is not None:
        kwargs["kd"] = cfg.mujoco.kd
    return rp.ReplayOptions(**kwargs)


def _run_replay(cfg: ExperimentConfig, params: WalkerParams, mode: str, passive: PassiveResult | None,
                opt: OptimizationResult | None, metrics: Metrics, progress: bool = False):
    from walker import replay as rp

    options = replay_options(cfg)
    if mode == "passive":
        if passive is None or passive.cycle is None:
            return Stage("skipped", "no passive limit cycle to replay"), None, None
        reference = rp.passive_reference(params, cfg.slope_rad, passive.cycle)
        x0 = passive.cycle.state
    else:
        if opt is None or not opt.solution.success:
            return Stage("skipped", "no optimized gait to replay"), None, None
        reference = opt.solution
        x0 = np.asarray(opt.solution.x[0, 0])
    with tqdm(total=options.n_steps, desc=f"mujoco {mode}", unit="step", disable=not progress, leave=False) as bar:
        res = rp.replay(params, cfg.slope_rad, mode, x0=x0, reference=reference, options=options,
                        on_step=lambda n: bar.update(n - bar.n))
    m = res.metrics()
    if not m.get(f"mujoco/{mode}/reason"):
        m.pop(f"mujoco/{mode}/reason", None)
    metrics.update(m)
    return replay_stage(cfg, res), res, reference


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
        st = _spacetime()
        opts = gait_options(cfg)
        if warm is not None and warm.params == params:
            sol = st.optimize_gait(params, cfg.slope_rad, opts, initial=warm)
        if sol is None or not sol.success:
            sol = st.optimize_gait(params, cfg.slope_rad, opts)
        m.update(solution_metrics(sol, "opt"))
        if "validation" in stages and sol.success:
            m.update(validation_metrics(st.validate(sol, multipliers=cfg.validation.multipliers)))
    return m, cycle, (sol if sol is not None and sol.success else warm)


def _sweep_configs(cfg: ExperimentConfig, keys: tuple[str, ...], values: np.ndarray) -> list[ExperimentConfig]:
    """The validated config of every sweep point."""
    points = []
    for row in values:
        point = cfg
        for key, v in zip(keys, row):
            leaf = point.to_dict()
            for part in key.split("."):
                leaf = leaf[part]
            point = with_value(point, key, int(v) if isinstance(leaf, int) and float(v).is_integer() else float(v))
        points.append(point)
    return points


def _run_sweep(cfg: ExperimentConfig, progress: bool) -> tuple[Stage, SweepResult]:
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
    failed = sum(1 for m in point_metrics if m.get("passive/status") == "failed" or m.get("opt/success") is False)
    summary = {"points": len(values), "failed_points": failed, **extra}
    result = SweepResult(keys=keys, values=values, metrics=tuple(point_metrics), summary=summary)
    why = f"{failed} of {len(values)} sweep points failed"
    stage = failed_stage("points_failed", why) if failed else Stage("ok")
    return stage, result


# ----------------------------------------------------------------------------- outcome


def outcome_metrics(stages: dict[str, Stage], expected: dict[str, str]) -> Metrics:
    """The run's verdict from its stages and the config's expected failures.

    Args:
        stages: stage name (passive, simulation, optimizer, validation, mujoco/<mode>,
            sweep) -> Stage, of the stages that ran or were skipped.
        expected: stage name -> expected outcome token (ExpectSection.entries()).

    Returns:
        ``run/status`` ("ok" or "failed"); ``run/failed_stages``, the comma-separated
        names of the stages that failed unexpectedly or did not fail as expected
        ("" when none); ``run/expected``, the expected failures that happened
        ("optimizer Invalid_Step", comma-separated, "" when none); ``run/reason``,
        the line printed after the status ("optimizer (Invalid_Step: ...), ...").
    """
    failures: list[tuple[str, str]] = []
    met: list[str] = []
    for name, stage in stages.items():
        want = expected.get(name)
        if stage.failed:
            if want is not None and stage.outcome != "exception" and want in ("failed", stage.outcome):
                met.append(f"{name} {stage.outcome}")
            else:
                why = stage.reason
                if stage.outcome not in ("", "exception") and not why.startswith(stage.outcome):
                    why = f"{stage.outcome}: {why}"  # the token an expect entry would name
                if want is not None:
                    why += f"; expected {want}"
                failures.append((name, why))
        elif want is not None:
            how = "succeeded" if stage.status == "ok" else f"was skipped: {stage.reason}"
            failures.append((name, f"expected {want}, but the stage {how}"))
    for name, want in expected.items():
        if name not in stages:
            failures.append((name, f"expected {want}, but the stage is not enabled"))
    m: Metrics = {
        "run/status": "failed" if failures else "ok",
        "run/failed_stages": ",".join(name for name, _ in failures),
        "run/expected": ", ".join(met),
    }
    if failures:
        m["run/reason"] = ", ".join(f"{name} ({why})" for name, why in failures)
    return m


def verdict(metrics: Metrics) -> str:
    """The first word(s) of a run's summary line: "ok", "ok (expected: optimizer
    Invalid_Step)", or "failed: optimizer (Invalid_Step: ...), mujoco/open_loop (...)"."""
    status = str(metrics.get("run/status"))
    if status == "ok":
        expected = metrics.get("run/expected")
        return f"ok (expected: {expected})" if expected else "ok"
    reason = metrics.get("run/reason")
    return f"{status}: {reason}" if reason else status


# ----------------------------------------------------------------------------- compute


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


def compute(cfg: ExperimentConfig, progress: bool = False) -> RunResult:
    """Run every configured stage; no files are touched."""
    t_start = time.perf_counter()
    params = params_of(cfg)
    metrics: Metrics = {"run/config": cfg.name, "run/slope_deg": cfg.slope_deg}
    if cfg.two_step:
        metrics["run/two_step"] = True
        walker = as_asymmetric(params)
        metrics["walker/leg_length_discrepancy"] = walker.leg_length_discrepancy  # (L_left - L_right) / mean L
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

    passive = opt = val = None
    replays: dict[str, Any] = {}
    references: dict[str, Any] = {}
    sweep = None
    if cfg.two_step:
        from experiments import two_step as ts

        run_passive, run_optimizer, run_validation, run_replay = (ts.run_passive, ts.run_optimizer,
                                                                  ts.run_validation, ts.run_replay)
    else:
        run_passive, run_optimizer, run_validation, run_replay = (_run_passive, _run_optimizer, _run_validation,
                                                                  _run_replay)
    bar = tqdm(plan, desc=cfg.name, unit="stage", disable=not progress, leave=False)
    for name in bar:
        bar.set_postfix_str(name)
        if name == "passive":
            out = _guarded(name, lambda: run_passive(cfg, params, metrics), stages)
            if out:
                stages[name], passive = out
                sim_stage = simulation_stage(cfg, passive.simulation if passive is not None else None)
                if sim_stage is not None:
                    stages["simulation"] = sim_stage
        elif name == "optimizer":
            out = _guarded(name, lambda: run_optimizer(cfg, params, metrics), stages)
            if out:
                stages[name], opt = out
        elif name == "validation":
            if opt is None or not opt.solution.success:
                stages[name] = Stage("skipped", "no optimized gait to validate")
                continue
            out = _guarded(name, lambda sol=opt.solution: run_validation(cfg, sol, metrics), stages)
            if out:
                stages[name], val = out
        elif name.startswith("mujoco/"):
            mode = name.split("/", 1)[1]
            def run_mode(mode=mode, pa=passive, op=opt):
                return run_replay(cfg, params, mode, pa, op, metrics, progress)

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
                for k, pm in enumerate(sweep.metrics):
                    for key, v in pm.items():
                        metrics[f"sweep/{k:02d}/{key}"] = v

    for name, stage in stages.items():
        metrics[f"run/stage/{name}"] = stage.status
        if stage.reason:
            metrics[f"run/stage/{name}_reason"] = stage.reason
        if stage.outcome:
            metrics[f"run/stage/{name}_outcome"] = stage.outcome
    metrics.update(outcome_metrics(stages, cfg.expect.entries()))
    metrics["run/wall_time_s"] = time.perf_counter() - t_start
    metrics = {k: _clean(v) for k, v in metrics.items()}
    return RunResult(config=cfg, params=params, metrics=metrics, stages=stages, passive=passive,
                     optimization=opt, validation=val, replays=replays, replay_references=references, sweep=sweep)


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


def write_run(result: RunResult, out: Path, argv: list[str] | None = None) -> None:
    """Write every output of a computed run into ``out`` (an existing directory)."""
    cfg = result.config
    (out / "config.yaml").write_text(dump_yaml(cfg))
    (out / "provenance.json").write_text(json.dumps(provenance(cfg.config_hash(), argv), indent=2) + "\n")
    if cfg.outputs.trajectories:
        interrupts.checkpoint("write/trajectories")
        _save_trajectories(result, out)
    if cfg.outputs.figures:
        from experiments import figures

        interrupts.checkpoint("write/figures")
        figures.write_all(result, out / "figures")
    if cfg.outputs.recording:
        from experiments import recording

        interrupts.checkpoint("write/recording")
        recording.write_recording(result, out / "recording.rrd")
    interrupts.check()
    interrupts.checkpoint("write/metrics")
    # Last: metrics.json marks the directory as holding a finished run.
    (out / "metrics.json").write_text(json.dumps(result.metrics, indent=1, sort_keys=True) + "\n")


def run(config: ExperimentConfig, out_dir: str | Path, progress: bool = False,
        argv: list[str] | None = None) -> Metrics:
    """Compute the experiment and write its run directory atomically.

    The run ends at ``out_dir`` if it succeeded, at ``out_dir.failed`` if it
    failed, at ``out_dir.interrupted`` on SIGINT or SIGTERM, which then raises
    ``interrupts.Interrupted`` (see experiments.rundir); returns the metrics, with
    ``run/dir`` the directory it ended in.
    """
    atomic = AtomicRunDir(out_dir)
    with interrupts.handling(), atomic as tmp:
        result = compute(config, progress=progress)
        write_run(result, tmp, argv)
        if not result.ok:
            atomic.mark_failed(str(result.metrics.get("run/reason", "run failed")))
    metrics = dict(result.metrics)
    metrics["run/dir"] = str(atomic.path)
    return metrics
