"""Basins of attraction of a gait, open loop, in the analytic model and in MuJoCo.

A grid of perturbations of the post-impact state of pattern step 0 of a gait (an
optimized ``walker.spacetime.GaitSolution`` or a passive ``walker.gait.Gait``) is
replayed open loop, every point for ``steps`` foot strikes, and each point is
classified: in the basin, fell, diverged, or caught by another attractor.

What is perturbed. The grid moves the stance angle theta_S by ``stance_angle`` and
the stance rate by ``stance_rate`` about the cycle's post-impact state x* (both
ranges symmetric, ``points`` values each; an odd count includes x* itself). The
swing rate stays at the cycle's value, and the swing angle follows from the
post-impact geometry: both feet on the slope, L_S cos theta_S = L_N cos theta_N
with theta_N < 0 (``walker.gait.section_state``; theta_N = -theta_S for equal
legs). Every grid point is therefore a state just after a foot strike, such as a
strike a little off the cycle leaves.

Feedforward torques only (DESIGN.md): the torque of pattern step k is a function
of the time since the last strike, held at its final value after the planned step
period T_k, with no feedback on the state.

Engines (the same gait, the same grid):

* ``analytic``: walker.simulate (CVODES) one step at a time, with the step's
  ``torque_schedule`` (none for a passive gait) and stance leg, exactly the map
  ``walker.spacetime.validate`` differentiates.
* ``mujoco``: ``walker.replay.replay_batch`` (``mujoco.rollout``; the replay's
  contact model with feet) at ``mujoco_timestep``, with walker.simulate's rule that
  a stance leg rotating back past its starting angle is a fall (``rock_back_is_fall``).

Classification after the walk (``classify``; d is the distance of two states in
the max norm over theta_S, theta_N [rad] and the rates scaled by sqrt(L/g) [-]):

* ``fell``: the walker did not complete ``steps`` strikes (a fall, a stop, a slip
  or an integrator / MuJoCo error);
* ``basin``: it walked every step and its last post-impact state is within
  ``tolerance`` of the cycle's state of the same pattern step;
* ``other``: it walked every step, ended farther than ``tolerance`` from the
  cycle, but its last post-impact state repeats one of the previous
  ``2 n`` (n the gait's steps) to ``tolerance``: it walks another gait;
* ``diverged``: it walked every step, but ended neither near the cycle nor on a
  repeating gait.

Why tolerance = 0.02 (about 1.1 deg and, at L = 1 m, 3.6 deg/s). It must be larger
than the difference between the engines' cycles, else MuJoCo could never be "near"
the analytic cycle: MuJoCo walks its own fixed point, whose post-impact state
differs from the analytic one by about 1e-3 rad and 1e-2 rad/s at the default
timestep (0.004 in this norm; tests/test_basin.py checks the cycle point, which
starts on the analytic cycle, ends within the tolerance in MuJoCo). It must be
smaller than what a walk that does not converge keeps: a point starting at the
grid's farthest corner (0.087 rad, 0.87 rad/s, i.e. 0.28 in this norm) and
contracting by rho per step is within 0.02 after 20 steps when
0.28 rho^20 <= 0.02, rho <= 0.88; every gait of issue #14 converges faster
(the passive 3 deg gait 0.58, the bounded ones rho <= 0.8, 0.28 * 0.8^20 = 0.003),
while a multiplier above 1 amplifies even the grid's smallest offset (0.015 in
this norm, the rate at half a spacing) past it within a few steps.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import signal
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from walker.gait import Gait, section_state
from walker.params import AsymmetricWalkerParams, WalkerParams, as_asymmetric
from walker.simulate import PiecewiseTorque, SimulationOptions, simulate

ENGINES: tuple[str, ...] = ("analytic", "mujoco")
CLASSES: tuple[str, ...] = ("basin", "fell", "diverged", "other")  # codes 0, 1, 2, 3 of BasinResult.outcome
BASIN, FELL, DIVERGED, OTHER = range(4)
DEFAULT_TOLERANCE = 0.02  # [-] near the cycle: see the module docstring
# MuJoCo settings of the map: twice the replay's default timestep halves its cost
# (about 0.25 s of one core per point that walks 20 steps, against 0.5 s). The
# contact damping is halved with it, keeping damping x timestep = 1 (at 2e-4 s the
# default 1e4 1/s is unstable): measured over 10 steps of the passive 3 deg gait, the
# step period stays within 9.5e-4 s of the analytic one (8.5e-4 s at 1e-4 s), the
# post-impact angles within 0.8 mrad (0.5), the stance rate within 0.3% (0.07%) and
# the swing rate within 2.6% (0.7%).
MUJOCO_TIMESTEP = 2e-4  # [s]
MUJOCO_SOLREF = (-2.5e5, -5e3)  # (-stiffness [1/s^2], -damping [1/s])


@dataclass(frozen=True)
class BasinOptions:
    """Options of ``basin_map``; checked at construction (ValueError naming the field).

    Attributes:
        points: grid values per axis, an integer in [1, 200] (1: x* alone).
        stance_angle: half-range of the theta_S offsets [rad], in (0, 0.5].
        stance_rate: half-range of the stance-rate offsets [rad/s], in (0, 10].
        steps: foot strikes each point walks, an integer in [1, 1000].
        tolerance: "near the cycle" in the scaled max norm [-], in (0, 1).
        mujoco_timestep: MuJoCo timestep [s], in [1e-5, 5e-4].
        mujoco_solref: MuJoCo contact (-stiffness [1/s^2], -damping [1/s]).
    """

    points: int = 20
    stance_angle: float = math.radians(5.0)
    stance_rate: float = math.radians(50.0)
    steps: int = 20
    tolerance: float = DEFAULT_TOLERANCE
    mujoco_timestep: float = MUJOCO_TIMESTEP
    mujoco_solref: tuple[float, float] = MUJOCO_SOLREF

    def __post_init__(self) -> None:
        def integer(name: str, lo: int, hi: int) -> None:
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and lo <= v <= hi):
                raise ValueError(f"BasinOptions.{name} must be an integer in [{lo}, {hi}], got {v!r}")

        def real(name: str, lo: float, hi: float, lo_open: bool = True) -> None:
            v = getattr(self, name)
            ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)
            if not (ok and (lo < v if lo_open else lo <= v) and v <= hi):
                raise ValueError(f"BasinOptions.{name} must be in {'(' if lo_open else '['}{lo:g}, {hi:g}], got {v!r}")

        integer("points", 1, 200)
        integer("steps", 1, 1000)
        real("stance_angle", 0.0, 0.5)
        real("stance_rate", 0.0, 10.0)
        real("tolerance", 0.0, 1.0)
        real("mujoco_timestep", 1e-5, 5e-4, lo_open=False)
        if len(self.mujoco_solref) != 2 or not all(math.isfinite(v) for v in self.mujoco_solref):
            raise ValueError(f"BasinOptions.mujoco_solref must be two finite numbers, got {self.mujoco_solref!r}")

    @property
    def stance_angle_offsets(self) -> np.ndarray:
        """(points,) theta_S offsets [rad]."""
        return _offsets(self.stance_angle, self.points)

    @property
    def stance_rate_offsets(self) -> np.ndarray:
        """(points,) stance-rate offsets [rad/s]."""
        return _offsets(self.stance_rate, self.points)


def _offsets(half: float, n: int) -> np.ndarray:
    return np.zeros(1) if n == 1 else np.linspace(-half, half, n)


@dataclass(frozen=True)
class EngineBasin:
    """One engine's map. Arrays (A, R) over (stance angle offset, stance rate offset).

    Attributes:
        engine: "analytic" or "mujoco".
        outcome: (A, R) int, an index into CLASSES.
        steps_completed: (A, R) int, foot strikes walked.
        final_distance: (A, R) scaled distance of the last post-impact state from
            the cycle's [-] (NaN for a point that fell).
        final_states: (A, R, 4) last post-impact state [rad, rad, rad/s, rad/s]
            (NaN for a point that fell).
        wall_time: wall time of the engine's part [s].
    """

    engine: str
    outcome: np.ndarray
    steps_completed: np.ndarray
    final_distance: np.ndarray
    final_states: np.ndarray
    wall_time: float

    @property
    def fraction(self) -> float:
        """Share of the grid in the basin [-]."""
        return float(np.mean(self.outcome == BASIN))

    def counts(self) -> dict[str, int]:
        """Points per class."""
        return {name: int(np.sum(self.outcome == c)) for c, name in enumerate(CLASSES)}


@dataclass(frozen=True)
class BasinResult:
    """Result of ``basin_map``.

    Attributes:
        stance_angle_offsets: (A,) [rad]; stance_rate_offsets: (R,) [rad/s].
        cycle_state: (4,) the gait's post-impact state of step 0, x* [rad, rad/s].
        states: (A, R, 4) the grid's initial states [rad, rad, rad/s, rad/s].
        maps: engine name -> EngineBasin, for the engines run.
        options: the BasinOptions used.
    """

    stance_angle_offsets: np.ndarray
    stance_rate_offsets: np.ndarray
    cycle_state: np.ndarray
    states: np.ndarray
    maps: dict[str, EngineBasin] = field(default_factory=dict)
    options: BasinOptions = field(default_factory=BasinOptions)

    def fraction(self, engine: str) -> float:
        """Share of the grid in the basin for ``engine`` [-]."""
        return self.maps[engine].fraction

    @property
    def agreement(self) -> float:
        """Share of the grid where the two engines agree on in-basin or not [-]
        (NaN unless both ran). Falling and diverging are both "not in the basin"."""
        if not all(e in self.maps for e in ENGINES):
            return math.nan
        a, m = (self.maps[e].outcome == BASIN for e in ENGINES)
        return float(np.mean(a == m))

    @property
    def disagreements(self) -> np.ndarray:
        """(A, R) bool: the engines disagree on in-basin (all False unless both ran)."""
        if not all(e in self.maps for e in ENGINES):
            return np.zeros(self.states.shape[:2], dtype=bool)
        a, m = (self.maps[e].outcome == BASIN for e in ENGINES)
        return a != m

    def metrics(self, gait: str) -> dict[str, float | int]:
        """DESIGN.md names: basin/<gait>/<engine>/fraction, basin/<gait>/agreement,
        and per engine the class counts and wall time [s]."""
        out: dict[str, float | int] = {f"basin/{gait}/points": int(self.states.shape[0] * self.states.shape[1]),
                                       f"basin/{gait}/steps": int(self.options.steps)}
        for name, m in self.maps.items():
            out[f"basin/{gait}/{name}/fraction"] = m.fraction
            for cls, count in m.counts().items():
                out[f"basin/{gait}/{name}/{cls}"] = count
            out[f"basin/{gait}/{name}/wall_time_s"] = m.wall_time
        if len(self.maps) == len(ENGINES):
            out[f"basin/{gait}/agreement"] = self.agreement
        return out


# ----------------------------------------------------------------------------- the gait


@dataclass(frozen=True)
class _Pattern:
    """What the engines need of a gait of n steps (its pattern repeats after n)."""

    params: WalkerParams | AsymmetricWalkerParams
    slope: float
    stance: tuple[str, ...]
    step_periods: np.ndarray  # (n,) [s]
    states: np.ndarray  # (n, 4) post-impact state of each pattern step
    torques: tuple[PiecewiseTorque | None, ...]  # (n,) feedforward of each step (None: passive)
    gait: object  # the GaitSolution or Gait itself

    @property
    def max_step_time(self) -> float:
        """No strike within this time is a fall [s]: walker.replay's default rule
        (the larger of 6 sqrt(L/g) and twice the longest step), for both engines."""
        return max(6.0 * self.params.time_scale, 2.0 * float(np.max(self.step_periods)))


def _pattern(gait: object) -> _Pattern:
    """A GaitSolution (duck-typed: torque_schedule) or a passive Gait as a _Pattern."""
    if hasattr(gait, "torque_schedule"):  # walker.spacetime.GaitSolution
        n = len(gait.stance)
        return _Pattern(gait.params, float(gait.slope), tuple(gait.stance), np.asarray(gait.step_periods, float),
                        np.asarray(gait.x[:, 0], float), tuple(gait.torque_schedule(k) for k in range(n)), gait)
    if isinstance(gait, Gait):
        return _Pattern(gait.params, float(gait.slope), tuple(gait.stance), np.asarray(gait.step_periods, float),
                        np.asarray(gait.states, float), (None,) * gait.steps, gait)
    raise TypeError(f"gait must be a walker.spacetime.GaitSolution or a walker.gait.Gait, got {type(gait).__name__}")


def grid_states(gait: object, options: BasinOptions | None = None) -> np.ndarray:
    """(A, R, 4) the map's initial states: x* of pattern step 0 with theta_S and
    the stance rate offset, the swing rate kept and theta_N on the post-impact
    section (both feet on the slope) [rad, rad, rad/s, rad/s]."""
    opts = options or BasinOptions()
    pat = _pattern(gait)
    x = pat.states[0]
    p = as_asymmetric(pat.params).vector(pat.slope, pat.stance[0])
    return np.array([[section_state(x[0] + da, x[2] + dr, x[3], p)[0] for dr in opts.stance_rate_offsets]
                     for da in opts.stance_angle_offsets])


def distance(a: np.ndarray, b: np.ndarray, time_scale: float) -> np.ndarray:
    """Max norm of a - b over (theta_S, theta_N [rad], rates x sqrt(L/g) [-]); a, b (..., 4)."""
    scale = np.array([1.0, 1.0, time_scale, time_scale])
    return np.max(np.abs((np.asarray(a) - np.asarray(b)) * scale), axis=-1)


def classify(post: np.ndarray, completed: int, pat_states: np.ndarray, time_scale: float, tolerance: float
             ) -> tuple[int, float]:
    """(class code, final distance [-]) of one walk: post (steps + 1, 4) post-impact
    states (the initial one first), ``completed`` strikes walked; pat_states (n, 4)
    the cycle's post-impact states of its n pattern steps (module docstring)."""
    steps = len(post) - 1
    if completed < steps:
        return FELL, math.nan
    n = len(pat_states)
    last = post[steps]
    d = float(distance(last, pat_states[steps % n], time_scale))
    if d <= tolerance:
        return BASIN, d
    back = post[max(0, steps - 2 * n): steps]
    if len(back) and float(np.min(distance(back, last, time_scale))) <= tolerance:
        return OTHER, d
    return DIVERGED, d


# ----------------------------------------------------------------------------- engines


def _walk_analytic(pat: _Pattern, x0: np.ndarray, steps: int) -> tuple[np.ndarray, int]:
    """(post-impact states (steps + 1, 4), NaN after a fall; strikes walked) of one
    point in the analytic model, one walker.simulate step at a time."""
    n = len(pat.stance)
    post = np.full((steps + 1, 4), np.nan)
    post[0] = x = x0
    opts = SimulationOptions(max_step_time=pat.max_step_time)
    for j in range(steps):
        k = j % n
        sim = simulate(pat.params, pat.slope, x, 1, torque=pat.torques[k], options=opts, first_stance=pat.stance[k])
        if not sim.ok:
            return post, j
        post[j + 1] = x = sim.post_impact_states[1]
    return post, steps


def _analytic_chunk(pat: _Pattern, x0: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(post (P, steps + 1, 4), completed (P,)) for the rows of x0 (P, 4)."""
    out = [_walk_analytic(pat, x, steps) for x in x0]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out], dtype=int)


def _worker_init() -> None:
    """Pool workers ignore Ctrl-C (a terminal's reaches the whole process group):
    the driver stops them (basin_map terminates the pool)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _terminate(pool: cf.ProcessPoolExecutor) -> None:
    """End the pool's processes now (SIGTERM, then SIGKILL after 1 s)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(1.0)
        if proc.is_alive():
            proc.kill()


def _run_analytic(pat: _Pattern, x0: np.ndarray, steps: int, workers: int) -> tuple[np.ndarray, np.ndarray]:
    """The analytic walks of x0 (P, 4), on ``workers`` forked processes when > 1
    (interleaved chunks, so that each gets a share of the slow in-basin points)."""
    if workers <= 1 or len(x0) < 2:
        return _analytic_chunk(pat, x0, steps)
    _walk_analytic(pat, pat.states[0], 1)  # build CasADi's functions once, before the fork
    parts = [np.arange(i, len(x0), workers * 4) for i in range(workers * 4)]
    parts = [p for p in parts if len(p)]
    ctx = multiprocessing.get_context("fork")
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
    post = np.full((len(x0), steps + 1, 4), np.nan)
    done = np.zeros(len(x0), dtype=int)
    try:
        futures = {pool.submit(_analytic_chunk, pat, x0[idx], steps): idx for idx in parts}
        pending = set(futures)
        while pending:  # short waits: Ctrl-C reaches the main thread between them
            finished, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                post[futures[fut]], done[futures[fut]] = fut.result()
    except BaseException:
        _terminate(pool)
        raise
    pool.shutdown(wait=True)
    return post, done


def _mujoco_reference(pat: _Pattern):
    """The GaitReference MuJoCo replays: the GaitSolution itself, or the passive
    gait's simulated steps (walker.replay.passive_reference)."""
    from walker.replay import passive_reference

    if hasattr(pat.gait, "torque_schedule"):
        return pat.gait
    return passive_reference(pat.params, pat.slope, pat.gait)


def _run_mujoco(pat: _Pattern, x0: np.ndarray, opts: BasinOptions, workers: int) -> tuple[np.ndarray, np.ndarray]:
    from walker.replay import ReplayOptions, replay_batch

    ropts = ReplayOptions(n_steps=opts.steps, timestep=opts.mujoco_timestep, contact_solref=opts.mujoco_solref,
                          max_step_time=pat.max_step_time)
    res = replay_batch(pat.params, pat.slope, x0, _mujoco_reference(pat), ropts, first_stance=pat.stance[0],
                       threads=max(1, workers), rock_back_is_fall=True)
    return res.post_impact_states, res.steps_completed


def basin_map(
    gait: object,
    options: BasinOptions | None = None,
    engines: Sequence[str] = ENGINES,
    workers: int = 1,
) -> BasinResult:
    """The open-loop basin of attraction of ``gait`` on a grid (module docstring).

    Args:
        gait: a walker.spacetime.GaitSolution (any n; its feedforward torques) or a
            passive walker.gait.Gait (no torque).
        options: BasinOptions (grid, steps, tolerance, MuJoCo settings).
        engines: a subset of ENGINES, in any order.
        workers: processes of the analytic engine (forked) and threads of the
            MuJoCo rollouts; 1 runs everything in this process.

    Returns:
        BasinResult with one EngineBasin per engine.

    Raises:
        ValueError: an unknown engine, workers < 1. TypeError: another kind of gait.
        KeyboardInterrupt: passed on (worker processes are terminated first);
            the analytic engine checks between steps, MuJoCo between rollout
            windows of walker.replay.BATCH_WINDOW_S of simulated time.

    Work bound: points^2 walks of ``steps`` steps per engine, each step at most
    max(6 sqrt(L/g), 2 T_max) of simulated time.
    """
    opts = options or BasinOptions()
    bad = [e for e in engines if e not in ENGINES]
    if bad or not engines:
        raise ValueError(f"engines must be a non-empty subset of {ENGINES}, got {tuple(engines)!r}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    pat = _pattern(gait)
    states = grid_states(gait, opts)
    A, R = states.shape[:2]
    x0 = states.reshape(-1, 4)
    ts = pat.params.time_scale
    maps: dict[str, EngineBasin] = {}
    for engine in ENGINES:  # analytic first: its processes fork before MuJoCo starts threads
        if engine not in engines:
            continue
        t0 = time.perf_counter()
        if engine == "analytic":
            post, done = _run_analytic(pat, x0, opts.steps, workers)
        else:
            post, done = _run_mujoco(pat, x0, opts, workers)
        wall = time.perf_counter() - t0
        cls = [classify(post[i], int(done[i]), pat.states, ts, opts.tolerance) for i in range(len(x0))]
        finals = np.where((done == opts.steps)[:, None], post[:, -1], np.nan)
        maps[engine] = EngineBasin(
            engine=engine,
            outcome=np.array([c for c, _ in cls], dtype=int).reshape(A, R),
            steps_completed=np.asarray(done, dtype=int).reshape(A, R),
            final_distance=np.array([d for _, d in cls]).reshape(A, R),
            final_states=finals.reshape(A, R, 4),
            wall_time=wall,
        )
    return BasinResult(stance_angle_offsets=opts.stance_angle_offsets, stance_rate_offsets=opts.stance_rate_offsets,
                       cycle_state=pat.states[0].copy(), states=states, maps=maps, options=opts)
