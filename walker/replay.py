"""MuJoCo replay of compass gaits: an independent engine with real contacts.

This is the only module that imports mujoco. It builds the MJCF walker of
``mjcf/compass_walker.xml`` with the masses, lengths, slope and timestep of
``WalkerParams`` and ``ReplayOptions`` (MjSpec editing), checks the compiled model
against them (``verify_model``), and runs three modes:

* ``passive``: no torque, from a post-impact state (usually the analytic fixed point);
* ``open_loop``: the reference's feedforward torques alone;
* ``tracking``: feedforward plus PD feedback on the reference angles and rates.

Frames and signs (checked in tests/test_replay.py against walker.model):

* The MJCF world frame is the slope frame: x down the slope in the walking
  direction, z along the slope normal; gravity g (sin γ, 0, -cos γ).
* Hinge axis (0, -1, 0) on a non-rotating hip (two slide joints): the hinge angle of
  a leg is its absolute angle from the slope normal, positive with the foot ahead,
  i.e. θ of walker.model. The state x = (θ_S, θ_N, θ̇_S, θ̇_N) is read in the roles of
  the current step; the physical legs are 0 (left) and 1 (right) and swap roles at each strike.
* Ankle torque τ_A (ground on stance leg, + increases θ_S): the actuator
  ``ankle_<stance>`` on the stance leg's hinge; the hip cannot rotate, so its
  reaction goes to the world, as a torque against the ground would. Used only while
  that leg is the stance leg; the swing leg's ankle actuator is off.
* Hip torque τ_H (stance leg on swing leg, + increases θ_N): the actuator
  ``hip_motor`` on the fixed tendon hip_angle = q_1 - q_0, internal to the walker.
  Its force is +τ_H when leg 0 is the stance leg and -τ_H otherwise. The generalized
  force is then Q = (τ_A - τ_H, τ_H), as in walker.model.
* Feedback: each actuator is affine, force = ctrl - kp·length - kd·velocity, so the PD
  law τ_A = u_A + kp_A (θ_S,ref - θ_S) + kd_A (θ̇_S,ref - θ̇_S) on the stance angle, and
  τ_H = u_H + kp_H (φ_ref - φ) + kd_H (φ̇_ref - φ̇) on the inter-leg angle φ = θ_N - θ_S,
  is evaluated by MuJoCo inside every integrator stage. The reference (and the
  feedforward torque) is held for one control interval, sampled at its midpoint.

Reference and phase: a ``GaitReference`` is a pattern of n steps (a one-step gait,
a two-step stride, a period-4 gait; an optimized gait or ``passive_reference`` of a
walker.gait.Gait), each indexed by the time since its strike (clamped to
[0, step_periods[k]]: a late step holds the reference's pre-impact sample). Replayed
step j = 0, 1, ... replays pattern step (first_step + j) mod n, with that step's
period; the legs swap roles at each strike. With unequal legs every pattern step
must be replayed on its own stance leg, which ``replay`` checks.
``ReplayResult.compare_with`` lines a replay's steps up with an n-step Gait.

Unequal legs (``AsymmetricWalkerParams``): physical leg 0 (MJCF ``leg_0``) is the
LEFT leg and leg 1 (``leg_1``) the RIGHT one, for a ``WalkerParams`` as well (its two
legs are equal). Each leg gets its own mass, mass position β L, rod, foot and tip
site (``build_model``; ``verify_model`` checks them leg by leg). The first step's
stance leg is ``first_stance``; the analytic checks of a step (impact map, the
back-extrapolation of the post-impact state) use the parameter vector of that step,
``walker.vector(slope, stance=<its stance side>)``. The strike geometry is that of
the MJCF legs: the feet are both on the floor when L_S cos θ_S = L_N cos θ_N.

Contact handling (LIBRARY-NOTES, MuJoCo section):

* Feet are small spheres (radius ``foot_radius``) whose lowest point is the leg tip
  for a vertical leg; stiff plastic contact, solref = (-stiffness, -damping).
* Scuffing: the swing foot's contact is off from the strike until the foot is ahead
  of the stance foot and above the floor (the analytic model likewise ignores the
  mid-swing crossing); a strike is then the armed foot reaching the floor, i.e. a
  downward crossing ahead. A foot that passes below the floor stays off until it
  emerges. For equal legs walker.simulate instead counts that as a strike, which
  matters only for degenerate gaits. For a swing leg LONGER than the stance leg it
  is the normal gait: the foot passes below the floor by about L_N - L_S (3 cm at a
  3% discrepancy) and emerges ahead through an upward crossing, which is not a
  strike, exactly walker.simulate's rule for unequal legs (only a downward crossing
  ahead counts). The foot's contact stays off throughout, so it neither collides
  with the floor nor registers a strike there.
* Impact step: the state is saved (mj_getState, mjSTATE_INTEGRATION) before every
  advance in which the armed swing foot may reach the floor (in torque modes a
  bound with its sink speed and 1000 m/s^2 decides; passive batches always save).
  In torque modes the armed foot's contact is switched on at that first save, not
  at arming: above the floor a contact has no effect (margin 0, none is generated),
  so the steps are bit for bit the same, and the tracking replay is about 2% faster
  without the second foot's collision test. When the armed swing foot shows up in
  the contact list, the state is restored, the old stance foot's contact is switched off, and the step is taken
  again, so the old stance foot takes no share of the impulse (without this, the
  step is about 5% too long). The impact step is found by redoing the advance in
  which the strike showed up, one control interval and then one step at a time.
  The log skips the end of the impact step itself (its actuator force is that of
  the step's start: the new step's PD against the pre-impact rates), taking that
  sample one control interval later.
* Batches (speed): torque modes advance one control interval per mj_step call
  (nstep), since the ctrl changes between them. Passive mode advances to the next
  log time (``log_interval``, 10 ms) in one call, keeping Python out of the step
  loop. A batch after which the armed swing foot is within 1 mm of the floor is
  searched for the impact step as above; one after which the hip is too low, the
  step too long, the slip too large or MuJoCo has reset its data is redone from
  its saved start one control interval at a time, so falls and slips are timed
  and reported as without batches. The swing foot's contact is switched on at
  the end of the batch in which it emerged rather than of the control interval:
  the contact has no effect while the foot is above the floor (margin 0), and
  the result is bit for bit that of per-interval checks (tests/test_replay.py).
  Only the slip maximum is sampled at the batch ends. After a strike, a batch
  ends when the post-impact state is due (``settle_time``).
* Pinned variant (``contact="pinned"``): no contacts at all; the stance foot is held
  by an equality ``connect`` to a mocap anchor, moved to the striking foot and
  switched over at the strike (the strike is when the armed swing foot's tip reaches
  the floor).

Post-impact states are measured ``settle_time`` after the strike, when the stiff
contact has finished the impulse, and moved back to the strike time with one Euler
step of walker.model's dynamics (a 2 ms correction of about 1% in the rates).

Failures are data: a fall (hip below ``min_hip_height`` L, or no strike within
``max_step_time``), a slip above ``max_slip``, a MuJoCo warning (which covers NaN and
diverging states) or a non-finite reference end the run with a status and a reason;
they never raise. Bad arguments (an unknown mode, a missing reference) raise.
MuJoCo's warning texts are captured while a replay runs (mju_user_warning), so
MuJoCo neither prints them nor writes MUJOCO_LOG.TXT; the first one is in the reason.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol, runtime_checkable

# The replays never render. Without this, `import mujoco` loads its GL context, and
# the glfw package's import runs a `python -c` child to read the GLFW version: 0.1 s,
# and an interrupt during it left that child printing a BrokenPipeError traceback
# onto the run's stderr (seen once in CI). A caller that renders can set MUJOCO_GL.
os.environ.setdefault("MUJOCO_GL", "disable")

import mujoco
import numpy as np

import mjcf
from walker.decay import MAX_OFFSET, DecayFit, deviation_weights, onto_section, perturbed_state, walk_decay
from walker.gains import tracking_gains
from walker.gait import Gait, PatternMatch, match_pattern
from walker.model import RATE_N, RATE_S, THETA_N, THETA_S, NumericFunction, numeric
from walker.params import LEGS, AsymmetricWalkerParams, WalkerParams, as_asymmetric
from walker.simulate import check_slope, simulate
from walker.stride import symmetry_index

if TYPE_CHECKING:
    from scipy.interpolate import CubicHermiteSpline

MODES: tuple[str, ...] = ("passive", "open_loop", "tracking")
CONTACTS: tuple[str, ...] = ("contact", "pinned")
HOLDS: tuple[str, ...] = ("linear", "midpoint")  # ReplayOptions.reference_hold
STATUSES: tuple[str, ...] = ("completed", "fell", "slipped", "error")
_INTEGRATORS = {
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
# ReplayOptions.integrator=None: the fastest that meets the passive figures, and
# for torques the one that integrates the PD damping implicitly (see ReplayOptions).
DEFAULT_INTEGRATORS: dict[str, str] = {"passive": "Euler", "open_loop": "implicitfast", "tracking": "implicitfast"}
_STATE_SIG = mujoco.mjtState.mjSTATE_INTEGRATION
_WARNINGS = [name for name in mujoco.mjtWarning.__members__ if name != "mjNWARNING"]
_FOOT_CONTYPE, _FOOT_CONAFFINITY = 2, 1  # feet touch the floor only (see the MJCF)
# Work bounds of a replay (ReplayOptions, replay): at most MAX_STEPS_PER_SECOND
# MuJoCo steps per simulated second (timestep >= 1e-5 s), at most MAX_REPLAY_STEPS
# foot strikes, and at most MAX_STEP_TIME_FACTOR sqrt(L/g) of simulated time per step
# (the default is at most 2 x 2 pi sqrt(L/g), twice the optimizer's longest step).
# A walker that stands still runs for the whole max_step_time: measured here, 1.9 s
# of it (the default at L = 1 m) took 1.6 s of wall time on a loaded machine.
MAX_STEPS_PER_SECOND = 100_000
MAX_REPLAY_STEPS = 10_000
MAX_STEP_TIME_FACTOR = 20.0
# MuJoCo clamps a contact's friction coefficient to at least mjMINMU (1e-5): a
# smaller ReplayOptions.friction would be ignored, so it is refused.
MIN_FRICTION = float(mujoco.mjMINMU)
# Features the walker has none of (no springs, damping, joint limits, friction loss
# or meshes; verify_model checks damping and armature): skipping them is exact.
_UNUSED = (
    mujoco.mjtDisableBit.mjDSBL_SPRING
    | mujoco.mjtDisableBit.mjDSBL_DAMPER
    | mujoco.mjtDisableBit.mjDSBL_LIMIT
    | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    | mujoco.mjtDisableBit.mjDSBL_MIDPHASE
)


@runtime_checkable
class GaitReference(Protocol):
    """An n-step gait to replay (walker.gait's conventions, DESIGN.md): step k of the
    pattern, k = 0 .. n-1, starts at its strike; the pattern repeats after n steps.

    Attributes:
        stance: (n,) stance leg of each pattern step, "left" or "right".
        step_periods: (n,) duration of each pattern step [s].

    ``sample(k, t)`` takes the pattern step k and the time since its strike t [s],
    in [0, step_periods[k]], and returns (x (4,) [rad, rad, rad/s, rad/s] in step
    k's stance/swing roles, u (2,) = (tau_A, tau_H) [N m]).
    """

    stance: tuple[str, ...]
    step_periods: np.ndarray

    def sample(self, k: int, t: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class PassiveStep:
    """One step of a passive gait, sampled by walker.simulate.

    Attributes:
        t: (K,) sample times since the step's strike [s], increasing, from 0 to the step period.
        x: (K, 4) states there [rad, rad, rad/s, rad/s].
        xdot: (K, 4) walker.model dynamics there, for cubic Hermite interpolation.
    """

    t: np.ndarray
    x: np.ndarray
    xdot: np.ndarray
    _spline: CubicHermiteSpline = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicHermiteSpline  # only passive references need it (0.1 s to import)

        object.__setattr__(self, "_spline", CubicHermiteSpline(self.t, self.x, self.xdot, axis=0))

    def sample(self, t: float) -> np.ndarray:
        """x (4,) at time t [s] since the strike, clamped to the step."""
        return self._spline(min(max(t, 0.0), float(self.t[-1])))


@dataclass(frozen=True)
class PassiveReference:
    """A passive n-step gait as a GaitReference (zero torque).

    Attributes:
        stance: (n,) stance leg of each step.
        step_periods: (n,) step periods of the simulated gait [s].
        steps: n PassiveSteps, one per pattern step.
    """

    stance: tuple[str, ...]
    step_periods: np.ndarray
    steps: tuple[PassiveStep, ...]

    def sample(self, k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x (4,), u (2,) = 0) of step k at time t [s] since its strike, clamped to the step."""
        return self.steps[k].sample(t), np.zeros(2)

    def sample_many(self, k: int, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """sample(k, t) for every t of ts (m,): (x (m, 4), u (m, 2) = 0); one spline
        call, the same arithmetic per point as the scalar one."""
        step = self.steps[k]
        ts = np.minimum(np.maximum(np.asarray(ts, dtype=float), 0.0), float(step.t[-1]))
        return step._spline(ts), np.zeros((len(ts), 2))


def passive_reference(params: WalkerParams | AsymmetricWalkerParams, slope: float, gait: Gait) -> PassiveReference:
    """The passive gait of ``gait`` (any n: a LimitCycle, a StrideCycle, a period-4
    Gait) as a GaitReference, from walker.simulate.

    The n steps are integrated from ``gait.states[0]`` with ``first_stance =
    gait.stance[0]`` (CVODES, 1e-12), each with its own stance leg's parameter
    vector, and each step is interpolated by cubic Hermite splines with the
    model's own derivatives (error about 1e-6 rad).
    """
    walker = as_asymmetric(params)
    n = gait.steps
    sim = simulate(walker, slope, gait.states[0], n, first_stance=gait.stance[0])
    if sim.steps_completed != n:
        raise ValueError(f"the gait's state does not complete its {n} step(s): {sim.reason}")
    dyn = numeric("dynamics")
    starts = np.concatenate([[0.0], sim.strike_times])
    steps = []
    for k, side in enumerate(gait.stance):
        rows = sim.step_index == k
        t, keep = np.unique(sim.t[rows] - starts[k], return_index=True)
        x = sim.x[rows][keep]
        p = walker.vector(slope, side)
        steps.append(PassiveStep(t=t, x=x, xdot=np.array([dyn(xi, np.zeros(2), p) for xi in x])))
    return PassiveReference(stance=tuple(gait.stance), step_periods=np.array(sim.step_periods[:n]), steps=tuple(steps))


def _check_reference(reference: object) -> GaitReference:
    """``reference`` itself if it has stance, step_periods and sample(k, t), else TypeError."""
    if isinstance(reference, GaitReference):
        return reference
    raise TypeError(
        "reference must be a GaitReference (stance, step_periods and sample(k, t)), got "
        f"{type(reference).__name__}"
    )


class _Pattern:
    """The reference as the replay's steps see it: step j = 0, 1, ... replays pattern
    step (first_step + j) mod n.

    period(j) [s] and sample(j, t) -> (x (4,), u (2,)) for replayed step j; without
    a reference the period is infinite and the sample NaN.
    """

    def __init__(self, reference: GaitReference | None, first_step: int) -> None:
        self.reference = reference
        self.first_step = first_step
        if reference is None:
            self.n, self.periods = 1, np.array([math.inf])
            return
        self.n = len(reference.stance)
        periods = np.asarray(reference.step_periods, dtype=float).reshape(-1)
        if self.n < 1 or periods.shape != (self.n,):
            raise ValueError(
                f"a GaitReference needs one step period per stance entry, got stance {tuple(reference.stance)!r} "
                f"and step_periods of shape {periods.shape}"
            )
        bad = [side for side in reference.stance if side not in LEGS]
        if bad:
            raise ValueError(f"a GaitReference's stance entries must be 'left' or 'right', got {bad[0]!r}")
        if not (isinstance(first_step, (int, np.integer)) and 0 <= first_step < self.n):
            raise ValueError(
                f"first_step must be an integer in [0, {self.n - 1}] for this reference, got {first_step!r}"
            )
        self.periods = periods

    def pattern_step(self, j: int) -> int:
        """Pattern step replayed by step j."""
        return (self.first_step + j) % self.n

    def period(self, j: int) -> float:
        return float(self.periods[self.pattern_step(j) if self.reference is not None else 0])

    def sample(self, j: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self.reference is None:
            return np.full(4, np.nan), np.zeros(2)
        return self.reference.sample(self.pattern_step(j), t)

    def control_table(self, j: int, t_strike: float, t_now: float, dt: float, chunk: int,
                      kp: tuple[float, float], kd: tuple[float, float]) -> _ControlTable | None:
        """Replayed step j's reference and ctrl on its control grid (``_ControlTable``),
        from time t_now [s] of its strike at t_strike [s]; None when the reference
        has no vectorized ``sample_many`` (the replay then samples it per interval)."""
        many = getattr(self.reference, "sample_many", None)
        if many is None:
            return None
        return _ControlTable.build(lambda ts: many(self.pattern_step(j), ts), self.period(j), t_strike, t_now, dt,
                                   chunk, kp, kd)

    def check_legs(self, first: int) -> None:
        """ValueError unless each pattern step's stance leg is the physical stance leg
        of the steps that replay it (legs alternate from leg ``first``): needed for
        unequal legs, whose steps differ by leg."""
        stance = tuple(self.reference.stance)
        for j in range(2 * self.n):  # one period of both the legs and the pattern
            k, leg = self.pattern_step(j), LEGS[(first + j) % 2]
            if stance[k] != leg:
                raise ValueError(
                    f"the reference's stance legs {stance!r} do not match the walker's alternating steps: replayed "
                    f"step {j} (stance leg {leg!r}, the first on {LEGS[first]!r}) replays pattern step {k}, whose "
                    f"stance leg is {stance[k]!r}; with unequal legs each step must be replayed on its own leg (a "
                    "pattern of an even number of alternating steps, first_stance that of pattern step first_step)"
                )


def _pd_input(x: np.ndarray, u: np.ndarray, kp: tuple[float, float], kd: tuple[float, float]):
    """The affine actuators' input (ankle, hip) in the step's roles [N m]: the
    feedforward torque u (.., 2) plus kp x_ref + kd rate_ref of the reference state x
    (.., 4) (the actuators' bias subtracts kp x + kd rate of the walker's own)."""
    return (u[..., 0] + kp[0] * x[..., THETA_S] + kd[0] * x[..., RATE_S],
            u[..., 1] + kp[1] * (x[..., THETA_N] - x[..., THETA_S]) + kd[1] * (x[..., RATE_N] - x[..., RATE_S]))


@dataclass(frozen=True)
class _ControlTable:
    """One replayed step's reference samples and PD ctrl, precomputed on its control
    grid so that the replay loop looks them up instead of interpolating the reference
    in Python every control interval (half the loop's time before: issue 16).

    Row i is the control interval that starts at the i-th control time after t_now.
    MuJoCo advances d.time by adding the timestep once per step, so those times are
    the running sums ``np.add.accumulate`` forms (sequential additions, the same
    rounding); the sample time of a row is then formed exactly as the loop forms it,
    min(phase + 0.5 chunk dt, period). The loop uses a row only when its own sample
    time equals the row's bit for bit (anything else, e.g. another integrator's time
    stepping, falls back to the per-interval sample), and sample_many equals the
    scalar samples bit for bit, so a replay is the same to the last bit with or
    without the table. Rows stop at the first time clamped to the period: later
    intervals (a late step) all sample that last row.

    Attributes:
        t: (m,) sample times since the strike [s], as Python floats.
        x: (m, 4) reference states; u: (m, 2) feedforward torques [N m].
        c_ankle, c_hip: (m,) ctrl of the affine actuators, u + kp x_ref + kd rate_ref
            in the step's roles [N m], as Python floats.
        a_ankle, a_hip, r_ankle, r_hip: (m,) the linear hold's (ReplayOptions.
            reference_hold) actuator input at the interval's start, c - r spacing / 2
            [N m], and its slope r [N m/s]: the difference of c half an interval
            either side of the sample, clamped to [0, period].
        u_last: (m, 2) the feedforward torque the linear hold applies in the
            interval's last MuJoCo step [N m] (what a log there compares with).
        finite: (m,) whether row i's reference is finite (otherwise the loop's
            per-interval path reports the error).
    """

    t: list[float]
    x: np.ndarray
    u: np.ndarray
    c_ankle: list[float]
    c_hip: list[float]
    finite: list[bool]
    spacing: float
    a_ankle: list[float]
    a_hip: list[float]
    r_ankle: list[float]
    r_hip: list[float]
    u_last: np.ndarray

    @staticmethod
    def build(sample_many: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], period: float, t_strike: float,
              t_now: float, dt: float, chunk: int, kp: tuple[float, float], kd: tuple[float, float]) -> _ControlTable:
        rows = max(1, math.ceil((period - (t_now - t_strike)) / (chunk * dt))) + 2
        times = np.add.accumulate(np.concatenate([[t_now], np.full(rows * chunk, dt)]))[::chunk]
        ts = np.minimum((times - t_strike) + 0.5 * chunk * dt, period)
        clamped = np.flatnonzero(ts >= period)
        if clamped.size:
            ts = ts[: clamped[0] + 1]
        # The linear hold's ramp: its slope from samples half an interval either side
        # (clamped to [0, period]), its input at the interval's start (MuJoCo
        # evaluates a step's force at the step's start), formed as the loop forms them.
        # One call for the three sample sets (sample_many is elementwise).
        half = 0.5 * chunk * dt
        lo, hi = np.maximum(ts - half, 0.0), np.minimum(ts + half, period)
        xs, us = sample_many(np.concatenate([ts, lo, hi]))
        (x, x_lo, x_hi), (u, u_lo, u_hi) = (np.split(np.asarray(v, dtype=float), 3) for v in (xs, us))
        c_ankle, c_hip = _pd_input(x, u, kp, kd)
        finite = np.isfinite(x).all(axis=1) & np.isfinite(u).all(axis=1)
        span = np.where(hi > lo, hi - lo, np.inf)
        (a_lo, h_lo), (a_hi, h_hi) = _pd_input(x_lo, u_lo, kp, kd), _pd_input(x_hi, u_hi, kp, kd)
        r_ankle, r_hip = (a_hi - a_lo) / span, (h_hi - h_lo) / span
        finite &= np.isfinite(r_ankle) & np.isfinite(r_hip)
        return _ControlTable(t=ts.tolist(), x=x, u=u, c_ankle=c_ankle.tolist(), c_hip=c_hip.tolist(),
                             finite=finite.tolist(), spacing=chunk * dt, a_ankle=(c_ankle - half * r_ankle).tolist(),
                             a_hip=(c_hip - half * r_hip).tolist(), r_ankle=r_ankle.tolist(), r_hip=r_hip.tolist(),
                             u_last=u + (half - dt) * (u_hi - u_lo) / span[:, None])

    def row(self, t: float) -> int | None:
        """The row whose sample time is t exactly, or None."""
        i = min(max(0, round((t - self.t[0]) / self.spacing)), len(self.t) - 1)
        return i if self.t[i] == t and self.finite[i] else None


@dataclass(frozen=True)
class ReplayOptions:
    """Options of ``replay`` and ``build_model``.

    Every field is checked at construction (a ValueError naming it); the work
    bounds are timestep >= 1e-5 s (at most MAX_STEPS_PER_SECOND = 100,000 MuJoCo
    steps per simulated second) and n_steps <= MAX_REPLAY_STEPS = 10,000; replay
    also bounds max_step_time by 20 sqrt(L/g).

    Attributes:
        timestep: MuJoCo timestep [s], in [1e-5, 0.01]; the stiff contact is
            unstable at >= 5e-4.
        n_steps: foot strikes to replay, an integer in [1, 10000].
        integrator: "Euler", "implicitfast", "implicit", "RK4", or None (default):
            Euler in passive mode, implicitfast in open_loop and tracking (and Euler
            for build_model and swing_phase). Measured at timestep 1e-4
            (benchmarks/bench_mujoco.py): the passive walks at 1/3/4 deg meet the
            issue's figures with Euler as with RK4 (step period within 0.005%,
            strike angle within 0.04 deg, post-impact rates within 1.7%), Euler is
            ~4x faster than RK4 (four force evaluations a step) and ~7% faster
            than implicitfast, the only one to reach 15x real time here. With
            torques, implicitfast integrates the PD damping implicitly: on the 2 deg
            uphill gait the feedback-torque fraction is 0.02 with implicitfast,
            0.28 with RK4 and 0.57 with Euler (the same RMS angle error). RK4 is the
            accurate choice for the contact-free swing alone (1e-8 against 2.5e-4
            rad for Euler over one step).
        contact: "contact" (feet on the floor; the primary cross-check) or "pinned"
            (stance foot held by an equality constraint, no contact).
        kp: (ankle on θ_S, hip on θ_N - θ_S) PD stiffness [N m/rad], tracking
            only; None (default): scaled with the walker, walker.gains.tracking_gains.
            The rule: each loop of the walker's linearization about the vertical
            gets a closed-loop natural frequency and damping ratio, the ankle loop
            (the walker tipping about the stance foot, inertia I_A, toppling
            stiffness G_A) 1.5 sqrt(g/L) and 0.5, the hip loop (the swing leg about
            the hip, I_H, its gravity stiffness G_H) 3 sqrt(g/L) and 0.4:
            kp_A = G_A + I_A ω_A², kd_A = 2 ζ_A I_A ω_A, kp_H = I_H ω_H² - G_H,
            kd_H = 2 ζ_H I_H ω_H. For equal legs I_A = (M_H + 2 m_L (1-β)²) L²,
            G_A = (M_H + 2 m_L (1-β)) g L, I_H = m_L β² L², G_H = m_L β g L, so kp
            scales with M_H g L and kd with M_H L² sqrt(g/L). The reference walker
            (μ = β = 0.5, M_H = 10 kg, L = 1 m) gets (423, 86) N m/rad and
            (59, 9.4) N m s/rad (the fixed defaults before were (400, 100) and
            (60, 10)). With unequal legs each stance leg gets its own gains.
            ``resolved_gains`` gives the gains a replay uses.
        kd: (ankle, hip) PD damping [N m s/rad], tracking only; None (default):
            scaled with the walker, as kp. kp and kd are resolved separately, so
            either can be given alone.
        control_interval: how long the reference sample and the ctrl are held [s];
            rounded to a multiple of timestep.
        log_interval: spacing of the log [s], rounded up to a multiple of the
            control interval. In passive mode it is also the longest advance between
            Python checks (one ``mj_step(nstep)`` call in C); a batch in which an
            event may have happened is redone per control interval (see replay).
            Set it to control_interval for per-interval checks throughout.
        foot_radius: radius of the foot spheres [m]; the walker rolls on them, so
            the pivot moves by foot_radius per radian (0.05% of L by default).
        friction: sliding friction coefficient of foot-floor contact [-], in
            [1e-5, 1e3] (MuJoCo clamps smaller values to mjMINMU = 1e-5). It is
            written into both the feet and the floor, because MuJoCo combines two
            geoms' friction by taking the larger one. With contact="pinned" there
            is no contact, and a friction other than the default is refused.
        contact_solref: (-stiffness [1/s²], -damping [1/s]) of foot contact and pins.
        settle_time: delay after a strike before the post-impact state is measured [s].
        max_step_time: no strike within this time is a fall [s]; None: the larger of
            6 sqrt(L/g) (mean leg length) and twice the reference's longest step.
            Finite; replay refuses more than 20 sqrt(L/g).
        min_hip_height: the hip below this height, as a fraction of L, is a fall [-].
        max_slip: stance-foot slip above this is "slipped" [m].
        initial_offset: start this far off the cycle [rad], within +-10 deg: the
            first post-impact state (x0, or the reference's) has its stance angle
            theta_S moved by initial_offset and theta_N moved with it so that both
            feet stay on the slope (walker.decay.perturbed_state: theta_N -
            initial_offset for equal legs); the rates are unchanged. 0 (default):
            on the cycle. With an offset, ``metrics`` reports the fitted decay rate.
        reference_hold: how tracking's actuator input (feedforward + kp x_ref + kd
            rate_ref) varies inside a control interval: "linear" (default), a ramp
            through the reference sampled at the interval's midpoint with its
            slope (the actuators get integrator dynamics, act' = ctrl, so MuJoCo
            ramps them step by step), or "midpoint", held at that sample. Held, the
            reference stands still while the walker moves, and the PD law answers
            the sawtooth error rate (t - t_mid) with kp times it: measured on the
            2 deg, 80 deg/s spasticity gait, feedback 0.12 N m RMS at a 1 ms
            interval, 0.055 at 0.5 ms, 0.015 at 0.1 ms, the same with the stance
            foot pinned and with any foot radius, so it is the hold, not MuJoCo's
            contact; ramped, 0.013 N m at any interval. Open loop and
            passive replays hold their feedforward at the midpoint either way.
    """

    timestep: float = 1e-4
    n_steps: int = 50
    integrator: str | None = None
    contact: str = "contact"
    kp: tuple[float, float] | None = None
    kd: tuple[float, float] | None = None
    control_interval: float = 1e-3
    log_interval: float = 1e-2
    foot_radius: float = 5e-4
    friction: float = 1.0
    contact_solref: tuple[float, float] = (-2.5e5, -1e4)
    settle_time: float = 2e-3
    max_step_time: float | None = None
    min_hip_height: float = 0.5
    max_slip: float = 0.01
    initial_offset: float = 0.0
    reference_hold: str = "linear"

    def __post_init__(self) -> None:
        def real(v: object) -> bool:
            return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)

        lo_dt = 1.0 / MAX_STEPS_PER_SECOND
        if not (real(self.timestep) and lo_dt <= self.timestep <= 0.01):
            raise ValueError(
                f"ReplayOptions.timestep must be in [{lo_dt:g}, 0.01] s (at most {MAX_STEPS_PER_SECOND:,} MuJoCo "
                f"steps per simulated second), got {self.timestep!r}"
            )
        if not (real(self.n_steps) and int(self.n_steps) == self.n_steps and 1 <= self.n_steps <= MAX_REPLAY_STEPS):
            raise ValueError(
                f"ReplayOptions.n_steps must be an integer in [1, {MAX_REPLAY_STEPS}], got {self.n_steps!r}"
            )
        for name in ("control_interval", "log_interval", "foot_radius", "friction", "settle_time", "min_hip_height",
                     "max_slip"):
            if not (real(getattr(self, name)) and math.isfinite(getattr(self, name))):
                raise ValueError(f"ReplayOptions.{name} must be a finite number, got {getattr(self, name)!r}")
        if self.integrator is not None and self.integrator not in _INTEGRATORS:
            raise ValueError(f"ReplayOptions.integrator must be one of {sorted(_INTEGRATORS)}, got {self.integrator!r}")
        if self.contact not in CONTACTS:
            raise ValueError(f"ReplayOptions.contact must be one of {CONTACTS}, got {self.contact!r}")
        for name in ("kp", "kd", "contact_solref"):
            value = getattr(self, name)
            if value is None and name != "contact_solref":
                continue  # kp, kd: scaled with the walker (resolved_gains)
            if len(value) != 2 or not all(real(v) and math.isfinite(v) for v in value):
                raise ValueError(f"ReplayOptions.{name} must be two finite numbers, got {value!r}")
        if not self.control_interval >= self.timestep:
            raise ValueError(f"ReplayOptions.control_interval must be >= timestep, got {self.control_interval!r} s")
        for name in ("log_interval", "foot_radius", "friction", "settle_time", "min_hip_height", "max_slip"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"ReplayOptions.{name} must be > 0, got {getattr(self, name)!r}")
        t = self.max_step_time
        if t is not None and not (real(t) and math.isfinite(t) and t > 0.0):
            raise ValueError(f"ReplayOptions.max_step_time must be a finite number > 0 [s] or None, got {t!r}")
        if not MIN_FRICTION <= self.friction <= 1e3:
            raise ValueError(
                f"ReplayOptions.friction must be in [{MIN_FRICTION:g}, 1000] (MuJoCo clamps a smaller coefficient "
                f"to mjMINMU = {MIN_FRICTION:g}), got {self.friction!r}"
            )
        off = self.initial_offset
        if not (real(off) and math.isfinite(off) and abs(off) <= MAX_OFFSET):
            raise ValueError(f"ReplayOptions.initial_offset must be a number within +-{MAX_OFFSET:.4g} rad (10 deg), "
                             f"got {off!r}")
        if self.reference_hold not in HOLDS:
            raise ValueError(f"ReplayOptions.reference_hold must be one of {HOLDS}, got {self.reference_hold!r}")
        if self.contact == "pinned" and self.friction != ReplayOptions.friction:
            raise ValueError(
                f"ReplayOptions.friction = {self.friction!r} has no effect with contact='pinned' (the stance foot "
                "is held by an equality constraint, with no contact): use contact='contact'"
            )


@dataclass(frozen=True)
class ReplayResult:
    """Log of a MuJoCo replay; arrays only. K log samples, n strikes.

    Attributes:
        mode, contact: as requested.
        t: (K,) time [s].
        x: (K, 4) state in stance/swing roles [rad, rad, rad/s, rad/s].
        x_ref: (K, 4) reference state at the same phase (NaN without a reference).
        stance_leg: (K,) int, the physical leg in stance (0 left, 1 right).
        u_ff: (K, 2) feedforward (tau_A, tau_H) [N m].
        u_fb: (K, 2) feedback torque, MuJoCo's actuator force minus u_ff [N m].
        hip_pos: (K, 3) hip position in the slope frame [m].
        foot_pos: (K, 2, 3) tip of physical leg 0 and 1 in the slope frame [m].
        strike_times: (n,) [s], the time of the state just before each impact step.
        pre_impact_states: (n, 4) MuJoCo state there, in the old roles.
        post_impact_states: (n + 1, 4) the initial state, then MuJoCo's state after
            each strike (new roles, moved back to the strike time).
        analytic_post_impact_states: (n, 4) walker.model's impact map applied to
            pre_impact_states.
        step_slip: (n + 1,) largest slip of the stance foot during each step [m].
        status: "completed", "fell", "slipped" or "error".
        reason: why the run ended early ("" when completed).
        fall_time: time the run ended early [s], NaN when completed.
        step_stance_leg: (n + 1,) int, the physical stance leg (0 left, 1 right) of
            each step; step j < n ends with strike j, step n is the unfinished one.
        step_lengths: (n,) lead of the swing foot's ground point over the stance
            foot's, along the slope, in the pre-impact state [m].
        leg_lengths: (2,) L of physical legs 0 (left) and 1 (right) [m].
        asymmetric: the replay was of an AsymmetricWalkerParams or of a reference
            of n >= 2 steps; ``metrics`` then adds the per-side figures.
        section_states: (n + 1, 4) post_impact_states moved along walker.model's
            flow onto the post-impact section (walker.decay.onto_section: the
            strike, resolved to a timestep, leaves them up to one step along the
            flow from it); the initial state first, which is on it.
        cycle_states: (m, 4) the reference's post-impact state of each of its m
            pattern steps (sample(k, 0)); (0, 4) without a reference.
        first_step: the pattern step that step 0 replayed.
        initial_offset: ReplayOptions.initial_offset [rad].
        weights: (4,) walker.decay.deviation_weights of the walker.
        kp: (2, 2) PD stiffness used [N m/rad]: row = physical stance leg (0 left,
            1 right), columns (ankle, hip); zeros in passive and open_loop mode.
        kd: (2, 2) PD damping used [N m s/rad], the same layout.
    """

    mode: str
    contact: str
    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    stance_leg: np.ndarray
    u_ff: np.ndarray
    u_fb: np.ndarray
    hip_pos: np.ndarray
    foot_pos: np.ndarray
    strike_times: np.ndarray
    pre_impact_states: np.ndarray
    post_impact_states: np.ndarray
    analytic_post_impact_states: np.ndarray
    step_slip: np.ndarray
    status: str
    reason: str
    fall_time: float
    step_stance_leg: np.ndarray
    step_lengths: np.ndarray
    leg_lengths: np.ndarray
    asymmetric: bool
    section_states: np.ndarray
    cycle_states: np.ndarray
    first_step: int
    initial_offset: float
    weights: np.ndarray
    kp: np.ndarray
    kd: np.ndarray

    @property
    def steps_completed(self) -> int:
        return len(self.strike_times)

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    @property
    def step_periods(self) -> np.ndarray:
        """(n,) time between consecutive strikes, the first from t = 0 [s]: step j's period."""
        return np.diff(np.concatenate([[self.t[0]], self.strike_times]))

    @property
    def strike_angles(self) -> np.ndarray:
        """(n,) strike angle of step j [rad]: the striking (swing) leg's angle θ_N in
        MuJoCo's pre-impact state, which is the post-impact stance angle θ_S+ of the
        next step (the impact swaps the legs and keeps the angles), as in
        walker.gait.Gait (pre_impact_states[:, THETA_N] = states[k + 1, THETA_S])
        and the bifurcation diagrams. Half the inter-leg angle for equal legs."""
        return self.pre_impact_states[:, THETA_N].copy()

    def compare_with(self, gait: Gait, skip: int = 0) -> PatternMatch:
        """The completed steps against the n-step pattern of ``gait``
        (walker.gait.match_pattern: phase aligned, per-step period and strike-angle
        errors; ``skip`` leading steps left out)."""
        n = self.steps_completed
        return match_pattern(
            gait, self.step_periods, self.strike_angles, stance_legs=self.step_stance_leg[:n], skip=skip
        )

    def _swings(self, side: str) -> np.ndarray:
        """(n,) bool: the completed steps on which leg ``side`` swings and strikes."""
        if side not in LEGS:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        return self.step_stance_leg[: self.steps_completed] == 1 - LEGS.index(side)

    def step_periods_of(self, side: str) -> np.ndarray:
        """(m,) periods [s] of the completed steps on which leg ``side`` ("left" or
        "right") swings, i.e. the other leg is the stance leg (walker.stride's
        ``step_period_of`` convention, as in gait analysis)."""
        return self.step_periods[self._swings(side)]

    def step_lengths_of(self, side: str) -> np.ndarray:
        """(m,) step lengths [m] of the completed steps on which leg ``side`` swings."""
        return self.step_lengths[self._swings(side)]

    @property
    def rate_errors(self) -> np.ndarray:
        """(n, 2) relative error of MuJoCo's post-impact rates against the analytic
        impact map of MuJoCo's pre-impact state [-]."""
        mj = self.post_impact_states[1 : 1 + self.steps_completed, 2:]
        an = self.analytic_post_impact_states[:, 2:]
        return np.abs(mj - an) / np.abs(an)

    def decay(self, cycle: np.ndarray | None = None) -> DecayFit:
        """The fitted per-step decay (walker.decay.fit_decay) of the deviation of the
        section states from a cycle, step j against pattern step (first_step + j)
        mod m.

        Args:
            cycle: (m, 4) post-impact states of the cycle; None: MuJoCo's own cycle
                (walker.decay.own_cycle, the mean of each pattern step over the
                last third of the walk) when the walk completed and has at least
                3 m steps, else the reference's ``cycle_states``
                (walker.decay.walk_decay). Its own cycle
                takes out MuJoCo's model offset from the analytic cycle (its
                contact impact is not the ideal one), which would otherwise
                set the floor: measured at 3 deg passive, 3e-4 at timestep 1e-4 s
                and 7e-4 at 5e-5 s against a noise of 2e-4 and 1e-4.
        """
        if cycle is None and not len(self.cycle_states):
            raise ValueError("a replay without a reference needs a cycle to measure the deviation from")
        reference = self.cycle_states if len(self.cycle_states) else cycle
        return walk_decay(self.section_states, reference, self.weights, self.first_step, self.ok, cycle)

    @property
    def angle_error(self) -> np.ndarray:
        """(K, 2) θ - θ_ref [rad] (NaN without a reference)."""
        return self.x[:, :2] - self.x_ref[:, :2]

    def metrics(self, prefix: str | None = None) -> dict[str, float | int | str]:
        """Flat metrics with DESIGN.md names, under ``mujoco/<mode>/`` by default.

        steps_completed; step_period_s (mean); theta_s_deg (mean post-impact stance
        angle); rms_error_deg (both angles against the reference, NaN without one);
        post_impact_rate_error (max relative, see rate_errors); foot_slip_m (max);
        feedback_torque_fraction (RMS u_fb / RMS u_ff, NaN when RMS u_ff < 1e-6 N m);
        feedback_torque_rms_nm, feedforward_torque_rms_nm [N m];
        fall_time_s (NaN when completed); status; reason. In tracking mode also the
        gains used, kp_ankle_nm_per_rad, kp_hip_nm_per_rad, kd_ankle_nm_s_per_rad,
        kd_hip_nm_s_per_rad (with unequal legs per stance leg, ..._left_stance_...
        and ..._right_stance_...). Started off the cycle
        (initial_offset != 0) with a reference, also decay_rate (``decay()``'s
        per-step ratio [-], NaN without a window), decay_rate_stderr (its ln's
        standard error [-]) and decay_fit_steps (the window's steps). For an asymmetric replay
        also step_period_left_s, step_period_right_s (mean period of the steps on
        which that leg swings, NaN without one) [s], step_length_left_m,
        step_length_right_m [m] and their symmetry indices 2 (L - R) / (L + R)
        (step_period_symmetry_index, step_length_symmetry_index) [-].
        """
        prefix = f"mujoco/{self.mode}/" if prefix is None else prefix
        n = self.steps_completed
        ff = float(np.sqrt(np.mean(self.u_ff**2)))
        fb = float(np.sqrt(np.mean(self.u_fb**2)))
        err = self.angle_error
        values: dict[str, float | int | str] = {
            "steps_completed": n,
            "step_period_s": float(np.mean(self.step_periods)) if n else math.nan,
            "theta_s_deg": float(np.rad2deg(np.mean(self.post_impact_states[1:, THETA_S]))) if n else math.nan,
            "rms_error_deg": float(np.rad2deg(np.sqrt(np.mean(err**2)))) if np.all(np.isfinite(err)) else math.nan,
            "post_impact_rate_error": float(np.max(self.rate_errors)) if n else math.nan,
            "foot_slip_m": float(np.max(self.step_slip)),
            # A torque-free reference (a passive gait, or an optimum with |u| ~ 1e-11)
            # makes the ratio meaningless noise: it is NaN below 1 uN m.
            "feedback_torque_fraction": fb / ff if ff > 1e-6 else math.nan,
            "feedback_torque_rms_nm": fb,
            "feedforward_torque_rms_nm": ff,
            "fall_time_s": self.fall_time,
            "status": self.status,
            "reason": self.reason,
        }
        if self.mode == "tracking":
            values.update(_gain_metrics(self.kp, self.kd))
        if self.initial_offset != 0.0 and len(self.cycle_states):
            fit = self.decay()
            values["decay_rate"] = fit.rate
            values["decay_rate_stderr"] = fit.log_stderr
            values["decay_fit_steps"] = fit.points
        if self.asymmetric:
            per_side = (("step_period", self.step_periods_of, "s"), ("step_length", self.step_lengths_of, "m"))
            for name, of, unit in per_side:
                left, right = (float(np.mean(v)) if len(v) else math.nan for v in (of("left"), of("right")))
                values[f"{name}_left_{unit}"] = left
                values[f"{name}_right_{unit}"] = right
                values[f"{name}_symmetry_index"] = symmetry_index(left, right)
        return {prefix + k: v for k, v in values.items()}


def _gain_metrics(kp: np.ndarray, kd: np.ndarray) -> dict[str, float]:
    """kp_ankle_nm_per_rad, ... of ReplayResult.metrics: one set when both stance
    legs have the same gains, else one per stance leg."""
    legs = [""] if np.array_equal(kp[0], kp[1]) and np.array_equal(kd[0], kd[1]) else ["_left_stance", "_right_stance"]
    values: dict[str, float] = {}
    for row, side in enumerate(legs):
        for col, joint in enumerate(("ankle", "hip")):
            values[f"kp_{joint}{side}_nm_per_rad"] = float(kp[row, col])
            values[f"kd_{joint}{side}_nm_s_per_rad"] = float(kd[row, col])
    return values


def resolved_gains(
    params: WalkerParams | AsymmetricWalkerParams, options: ReplayOptions | None = None, mode: str = "tracking"
) -> tuple[np.ndarray, np.ndarray]:
    """The PD gains a replay in ``mode`` uses: options.kp / options.kd where given,
    else walker.gains.tracking_gains of the walker (each resolved on its own);
    zeros outside tracking mode.

    Returns:
        (kp (2, 2) [N m/rad], kd (2, 2) [N m s/rad]): row = physical stance leg
        (0 left, 1 right), columns (ankle, hip).
    """
    opts = options or ReplayOptions()
    if mode != "tracking":
        return np.zeros((2, 2)), np.zeros((2, 2))
    scaled = [tracking_gains(params, side) for side in LEGS] if opts.kp is None or opts.kd is None else None
    kp = np.array([opts.kp if opts.kp is not None else scaled[leg].kp for leg in range(2)], dtype=float)
    kd = np.array([opts.kd if opts.kd is not None else scaled[leg].kd for leg in range(2)], dtype=float)
    return kp, kd


@dataclass(frozen=True)
class PinnedDynamics:
    """MuJoCo's swing-phase dynamics with the stance foot (leg 0) pinned, in the
    coordinates (θ_S, θ_N) of walker.model.

    Attributes:
        mass_matrix: (2, 2) Tᵀ M T, with M MuJoCo's (4, 4) mass matrix and T the
            map from (θ̇_S, θ̇_N) to qvel that keeps the stance foot still [kg m²].
        generalized_force: (2,) Tᵀ qfrc_actuator [N m].
        accelerations: (2,) hinge accelerations with the pin active [rad/s²].
    """

    mass_matrix: np.ndarray
    generalized_force: np.ndarray
    accelerations: np.ndarray


class ModelMismatchError(ValueError):
    """The compiled MuJoCo model does not match WalkerParams / ReplayOptions."""


def build_model(
    params: WalkerParams | AsymmetricWalkerParams, slope: float, options: ReplayOptions | None = None, *,
    linear_hold: bool = False,
) -> mujoco.MjModel:
    """Compile the bundled MJCF walker for these params, slope [rad] and options.

    Masses, lengths, gravity, timestep, integrator, foot size, friction and contact
    stiffness are written into the MjSpec before compiling, and the compiled model
    is checked with ``verify_model``. Each leg gets its own values: MJCF ``leg_0`` is
    the left leg and ``leg_1`` the right one (a WalkerParams has two equal legs).
    For tests and viewers; ``replay`` builds its own. linear_hold: the actuators get
    integrator dynamics (act' = ctrl, force = act + bias), for tracking's linear
    hold (ReplayOptions.reference_hold).
    """
    opts = options or ReplayOptions()
    walker = as_asymmetric(params)
    _check_replayable(walker)
    spec = mujoco.MjSpec.from_file(mjcf.path())
    r = opts.foot_radius
    g = walker.gravity
    spec.option.timestep = opts.timestep
    spec.option.integrator = _INTEGRATORS[_integrator(opts)]
    spec.option.gravity = [g * math.sin(slope), 0.0, -g * math.cos(slope)]
    spec.body("hip").mass = walker.hip_mass
    for leg, side in enumerate(LEGS):
        L = walker.leg(side).leg_length
        body = spec.body(f"leg_{leg}")
        body.mass = walker.leg_mass(side)
        body.ipos = [0.0, 0.0, -walker.leg(side).mass_distribution * L]
        spec.geom(f"rod_{leg}").fromto = [0.0, 0.0, 0.0, 0.0, 0.0, -L]
        foot = spec.geom(f"foot_{leg}")
        foot.pos = [0.0, 0.0, -(L - r)]
        foot.size = [r, 0.0, 0.0]
        foot.friction = [opts.friction, 0.0, 0.0]
        foot.solref = list(opts.contact_solref)
        spec.site(f"foot_{leg}").pos = [0.0, 0.0, -L]
        spec.equality(f"pin_{leg}").solref = list(opts.contact_solref)
    # MuJoCo's contact friction is the larger of the two geoms' (the "max rule"), so
    # the floor gets the same coefficient: otherwise the floor's 1 would win.
    spec.geom("floor").friction = [opts.friction, 0.0, 0.0]
    if linear_hold:
        for name in ("ankle_0", "ankle_1", "hip_motor"):
            spec.actuator(name).dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
    m = spec.compile()
    # One kinematic tree: island discovery only costs time (about 10% of a step).
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ISLAND
    verify_model(m, walker, slope, opts)
    return m


# The MJCF's point masses carry a rotational inertia of 1e-12 kg m^2 (MuJoCo needs
# one >= mjMINVAL); verify_model requires it below 1e-10 of each leg's m_L L^2.
_PLACEHOLDER_INERTIA = 1e-12  # [kg m^2], compass_walker.xml
MIN_LEG_INERTIA = _PLACEHOLDER_INERTIA / 1e-10  # [kg m^2], least m_L L^2 of a replayable leg


def _check_replayable(walker: AsymmetricWalkerParams) -> None:
    """ValueError naming the params unless MuJoCo can model each leg as a point
    mass: m_L L^2 >= MIN_LEG_INERTIA (1e-2 kg m^2), so that the MJCF's tiny
    rotational inertia is negligible (otherwise compiling or verify_model fails
    with a message about inertia)."""
    for side in LEGS:
        moment = walker.leg_mass(side) * walker.leg(side).leg_length ** 2
        if moment < MIN_LEG_INERTIA:
            raise ValueError(
                f"params: the {side} leg's m_L L^2 = {moment:.3g} kg m^2 is below {MIN_LEG_INERTIA:g} kg m^2, the "
                "lightest leg the MuJoCo replay can model as a point mass (its bodies carry a rotational inertia "
                f"of {_PLACEHOLDER_INERTIA:g} kg m^2)"
            )


def verify_model(
    m: mujoco.MjModel,
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    options: ReplayOptions | None = None,
) -> None:
    """Raise ModelMismatchError naming the first quantity of ``m`` that does not match
    the params, the slope [rad] and the options (rtol 1e-12). Leg quantities are
    checked per leg, ``leg_0`` against the left leg and ``leg_1`` against the right
    one, and the message names the leg ("body leg_1 mass [kg] (right leg) is ...")."""
    opts = options or ReplayOptions()
    walker = as_asymmetric(params)
    g = walker.gravity
    checks: list[tuple[str, object, object]] = [
        ("nq", m.nq, 4),
        ("nv", m.nv, 4),
        ("opt.timestep [s]", m.opt.timestep, opts.timestep),
        ("opt.integrator", int(m.opt.integrator), int(_INTEGRATORS[_integrator(opts)])),
        ("opt.gravity [m/s^2]", m.opt.gravity, [g * math.sin(slope), 0.0, -g * math.cos(slope)]),
        ("body hip mass [kg]", m.body("hip").mass[0], walker.hip_mass),
        # qpos of the slides is then the hip's world position
        ("body hip pos [m]", m.body("hip").pos, [0.0, 0.0, 0.0]),
        ("joint hip_x axis", m.joint("hip_x").axis, [1.0, 0.0, 0.0]),
        ("joint hip_z axis", m.joint("hip_z").axis, [0.0, 0.0, 1.0]),
        # both geoms of the foot-floor contact: MuJoCo uses the larger friction
        ("geom floor sliding friction", m.geom("floor").friction[0], opts.friction),
    ]
    for leg, side in enumerate(LEGS):
        L, beta = walker.leg(side).leg_length, walker.leg(side).mass_distribution
        foot = m.geom(f"foot_{leg}")
        leg_checks: list[tuple[str, object, object]] = [
            (f"body leg_{leg} mass [kg]", m.body(f"leg_{leg}").mass[0], walker.leg_mass(side)),
            (f"body leg_{leg} ipos [m]", m.body(f"leg_{leg}").ipos, [0.0, 0.0, -beta * L]),
            (f"body leg_{leg} pos [m]", m.body(f"leg_{leg}").pos, [0.0, 0.0, 0.0]),
            (f"joint hinge_{leg} axis", m.joint(f"hinge_{leg}").axis, [0.0, -1.0, 0.0]),
            (f"joint hinge_{leg} pos [m]", m.joint(f"hinge_{leg}").pos, [0.0, 0.0, 0.0]),
            (f"site foot_{leg} pos [m]", m.site(f"foot_{leg}").pos, [0.0, 0.0, -L]),
            (f"geom foot_{leg} lowest point [m]", foot.pos[2] - foot.size[0], -L),
            (f"geom foot_{leg} radius [m]", foot.size[0], opts.foot_radius),
            (f"geom foot_{leg} sliding friction", foot.friction[0], opts.friction),
            (f"dof hinge_{leg} armature", m.dof_armature[m.joint(f"hinge_{leg}").dofadr[0]], 0.0),
            (f"dof hinge_{leg} damping", m.dof_damping[m.joint(f"hinge_{leg}").dofadr[0]], 0.0),
        ]
        checks += [(f"{name} ({side} leg)", actual, expected) for name, actual, expected in leg_checks]
    # np.allclose per check, rtol 1e-12 and atol 1e-12 max(1, max |expected|), all
    # checks in one vectorized test (32 allclose calls took 2 ms of every replay);
    # the loop below names the first failing one
    pairs = [(np.asarray(actual, dtype=float).ravel(), np.asarray(expected, dtype=float).ravel())
             for _, actual, expected in checks]
    ok = all(np.shape(actual) == np.shape(expected) for _, actual, expected in checks)
    if ok:
        a, e = np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs])
        atol = np.concatenate([np.full(len(p[1]), 1e-12 * max(1.0, float(np.max(np.abs(p[1]))))) for p in pairs])
        ok = bool(np.all(np.isclose(a, e, rtol=1e-12, atol=atol)))
    if not ok:
        for name, actual, expected in checks:
            a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
            if a.shape != e.shape or not np.allclose(a, e, rtol=1e-12,
                                                     atol=1e-12 * max(1.0, float(np.max(np.abs(e))))):
                raise ModelMismatchError(
                    f"MuJoCo model does not match the walker: {name} is {a.tolist()}, expected {e.tolist()}"
                )
    # Rotational inertia must be negligible: the analytic legs are point masses.
    inertia = float(np.max(m.body_inertia))
    light = min(walker.leg_mass(side) * walker.leg(side).leg_length ** 2 for side in LEGS)
    if inertia > 1e-10 * light:
        raise ModelMismatchError(f"MuJoCo model does not match the walker: body inertia {inertia} is not negligible")


class _Walker:
    """MjModel + MjData with every id resolved by name once; roles in, roles out."""

    def __init__(self, m: mujoco.MjModel, opts: ReplayOptions) -> None:
        self.m, self.d, self.opts = m, mujoco.MjData(m), opts
        self.hinge_q = [int(m.joint(f"hinge_{i}").qposadr[0]) for i in (0, 1)]
        self.hinge_v = [int(m.joint(f"hinge_{i}").dofadr[0]) for i in (0, 1)]
        self.hip_q = [int(m.joint(n).qposadr[0]) for n in ("hip_x", "hip_z")]
        self.hip_v = [int(m.joint(n).dofadr[0]) for n in ("hip_x", "hip_z")]
        self.leg_body = [int(m.body(f"leg_{i}").id) for i in (0, 1)]
        self.foot_geom = [int(m.geom(f"foot_{i}").id) for i in (0, 1)]
        self.foot_site = [int(m.site(f"foot_{i}").id) for i in (0, 1)]
        self.ankle = [int(m.actuator(f"ankle_{i}").id) for i in (0, 1)]
        self.hip_motor = int(m.actuator("hip_motor").id)
        self.pin = [int(m.equality(f"pin_{i}").id) for i in (0, 1)]
        self.anchor = [int(m.body_mocapid[m.body(f"anchor_{i}").id]) for i in (0, 1)]
        self.radius = float(m.geom_size[self.foot_geom[0], 0])
        self.length = [float(-m.site_pos[self.foot_site[i], 2]) for i in (0, 1)]  # L of each leg [m]
        self.pinned = opts.contact == "pinned"
        self.linear = m.na > 0  # the linear hold: each actuator's input is its act (actadr = actuator id)
        self.saved = np.zeros(mujoco.mj_stateSize(m, _STATE_SIG))

    # --- state -----------------------------------------------------------------
    def state(self, stance: int) -> np.ndarray:
        """(4,) (θ_S, θ_N, θ̇_S, θ̇_N) in the roles given by the stance leg."""
        q, v = self.d.qpos, self.d.qvel
        s, n = stance, 1 - stance
        return np.array([q[self.hinge_q[s]], q[self.hinge_q[n]], v[self.hinge_v[s]], v[self.hinge_v[n]]])

    def ground_point(self, leg: int) -> np.ndarray:
        """(3,) the point of leg that touches the floor: the tip (pinned) or the
        sphere's lowest point (contact) [m]. Needs current kinematics."""
        if self.pinned:
            return self.d.site_xpos[self.foot_site[leg]].copy()
        return self.d.geom_xpos[self.foot_geom[leg]] - np.array([0.0, 0.0, self.radius])

    def ground_x(self, leg: int) -> float:
        """Along-slope coordinate of the leg's ground point [m]."""
        if self.pinned:
            return float(self.d.site_xpos[self.foot_site[leg], 0])
        return float(self.d.geom_xpos[self.foot_geom[leg], 0])

    def clearance(self, leg: int) -> float:
        """Height of the leg's ground point above the floor [m]."""
        if self.pinned:
            return float(self.d.site_xpos[self.foot_site[leg], 2])
        return float(self.d.geom_xpos[self.foot_geom[leg], 2]) - self.radius

    def rolling_anchor(self, leg: int, theta: float) -> float:
        """Along-slope coordinate that stays constant while the foot rolls without
        slip: sphere centre x + r θ (the centre moves by -r dθ) [m]."""
        if self.pinned:
            return float(self.d.site_xpos[self.foot_site[leg], 0])
        return float(self.d.geom_xpos[self.foot_geom[leg], 0]) + self.radius * theta

    def place(self, stance: int, x: np.ndarray) -> None:
        """Set the state x (roles) with the stance ground point at the origin and at
        rest (rolling without slip), then mj_forward."""
        m, d = self.m, self.d
        mujoco.mj_resetData(m, d)
        s, n = stance, 1 - stance
        d.qpos[self.hinge_q[s]], d.qpos[self.hinge_q[n]] = x[THETA_S], x[THETA_N]
        d.qvel[self.hinge_v[s]], d.qvel[self.hinge_v[n]] = x[RATE_S], x[RATE_N]
        mujoco.mj_kinematics(m, d)
        point = self.ground_point(s)
        d.qpos[self.hip_q[0]] -= point[0]
        d.qpos[self.hip_q[1]] -= point[2]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # mj_jac needs cdof and subtree_com
        # Hip velocity that makes the stance ground point's material velocity zero;
        # the slide columns of its Jacobian are the x and z unit vectors.
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jacp, None, self.ground_point(s), self.leg_body[s])
        v_point = jacp[:, self.hinge_v] @ d.qvel[self.hinge_v]
        d.qvel[self.hip_v[0]], d.qvel[self.hip_v[1]] = -v_point[0], -v_point[2]
        for leg in (0, 1):
            self.set_contact(leg, False)
            d.eq_active[self.pin[leg]] = 0
        if self.pinned:
            self.pin_to(s)
        else:
            self.set_contact(s, True)
        mujoco.mj_forward(m, d)

    # --- switches --------------------------------------------------------------
    def set_contact(self, leg: int, on: bool) -> None:
        g = self.foot_geom[leg]
        self.m.geom_contype[g] = _FOOT_CONTYPE if on and not self.pinned else 0
        self.m.geom_conaffinity[g] = _FOOT_CONAFFINITY if on and not self.pinned else 0

    def pin_to(self, leg: int) -> None:
        """Pin the leg's tip where it is now (needs current kinematics); unpin the other."""
        self.d.mocap_pos[self.anchor[leg]] = self.d.site_xpos[self.foot_site[leg]]
        self.d.eq_active[self.pin[leg]] = 1
        self.d.eq_active[self.pin[1 - leg]] = 0

    def set_gains(self, stance: int, kp: tuple[float, float], kd: tuple[float, float]) -> None:
        """Affine actuator biases (0, -kp, -kd): the stance ankle and the hip; the
        swing ankle is off."""
        bias = self.m.actuator_biasprm
        bias[self.ankle[stance], :3] = (0.0, -kp[0], -kd[0])
        bias[self.ankle[1 - stance], :3] = 0.0
        bias[self.hip_motor, :3] = (0.0, -kp[1], -kd[1])
        self.d.ctrl[self.ankle[1 - stance]] = 0.0
        if self.linear:
            self.d.act[self.ankle[1 - stance]] = 0.0

    def set_ctrl(self, stance: int, c_ankle: float, c_hip: float, r_ankle: float = 0.0, r_hip: float = 0.0) -> None:
        """Actuator input for the role torques: the hip tendon is q_1 - q_0, so its
        sign flips with the stance leg. With the linear hold, c is the input of the
        next MuJoCo step (act) and r its slope [N m/s] (ctrl); otherwise ctrl = c."""
        sign = 1.0 if stance == 0 else -1.0
        if self.linear:
            self.d.act[self.ankle[stance]] = c_ankle
            self.d.act[self.hip_motor] = sign * c_hip
            self.d.ctrl[self.ankle[stance]] = r_ankle
            self.d.ctrl[self.hip_motor] = sign * r_hip
        else:
            self.d.ctrl[self.ankle[stance]] = c_ankle
            self.d.ctrl[self.hip_motor] = c_hip if stance == 0 else -c_hip

    def role_torques(self, stance: int) -> tuple[float, float]:
        """(τ_A, τ_H) [N m] from MuJoCo's actuator forces of the last evaluation."""
        f = self.d.actuator_force
        hip = f[self.hip_motor]
        return float(f[self.ankle[stance]]), float(hip if stance == 0 else -hip)

    def warning(self) -> str | None:
        numbers = self.d.warning.number
        if numbers.any():
            i = int(np.flatnonzero(numbers)[0])
            return f"MuJoCo warning {_WARNINGS[i]} at t = {self.d.time:.4f} s"
        return None

    def swing_in_contact(self, swing: int) -> bool:
        d = self.d
        ncon = d.ncon
        if ncon == 0:
            return False
        # a Python scan of the (ncon, 2) geom pairs: ncon is 1 or 2 here, and the
        # numpy comparison and any() took 4 us of each call
        geom, foot = d.contact.geom.tolist(), self.foot_geom[swing]
        return any(foot in pair for pair in geom[:ncon])


@contextmanager
def _captured_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's warning texts instead of letting its default handler print
    them and append them to MUJOCO_LOG.TXT in the working directory (no file I/O)."""
    texts: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(texts.append)
    try:
        yield texts
    finally:
        mujoco.set_mju_user_warning(previous)


def _integrator(opts: ReplayOptions, mode: str = "passive") -> str:
    return opts.integrator or DEFAULT_INTEGRATORS[mode]


def _disable_unused(m: mujoco.MjModel, mode: str, contact: str) -> None:
    """Switch off what the walker does not use in this mode (results are bit for bit
    the same, steps ~10% faster): _UNUSED always, the actuators in passive mode
    (zero ctrl and gains), the equality pins with the contact model."""
    m.opt.disableflags |= _UNUSED
    if mode == "passive":
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    if contact != "pinned":
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EQUALITY


def _leg_index(side: str, name: str) -> int:
    """Physical leg of a side: 0 for "left", 1 for "right"."""
    if side not in LEGS:
        raise ValueError(f"{name} must be 'left' or 'right', got {side!r}")
    return LEGS.index(side)


def _check_x(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be 4 finite numbers (θ_S, θ_N, θ̇_S, θ̇_N), got {x!r}")
    return x


def replay(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    mode: str,
    x0: np.ndarray | None = None,
    reference: GaitReference | None = None,
    options: ReplayOptions | None = None,
    on_step: Callable[[int], None] | None = None,
    *,
    first_stance: str | None = None,
    first_step: int = 0,
    allow_failed: bool = False,
) -> ReplayResult:
    """Replay a gait in MuJoCo for up to ``options.n_steps`` foot strikes.

    Args:
        params: the walker; AsymmetricWalkerParams for unequal legs (MJCF leg_0 is
            the left leg, leg_1 the right one).
        slope: γ [rad], > 0 downhill.
        mode: "passive" (no torque), "open_loop" (reference torques) or "tracking"
            (reference torques plus PD on the reference, gains options.kp/kd,
            by default scaled with the walker: resolved_gains).
        x0: (4,) post-impact state (θ_S, θ_N, θ̇_S, θ̇_N) [rad, rad/s] of the first
            step, whose stance leg is ``first_stance``; default: the reference's
            state at t = 0 of pattern step ``first_step``.
        reference: a GaitReference of n steps: replayed step j = 0, 1, ... replays
            pattern step (first_step + j) mod n, with that step's period and
            samples (a walker.spacetime.GaitSolution is one). Required for open_loop and
            tracking, optional for passive (then only the error against it is
            logged). With unequal legs the stance leg of every pattern step must
            be the physical stance leg of the steps that replay it.
        options: ReplayOptions.
        on_step: called with the number of strikes so far after each strike (for a
            progress bar at the I/O edge).
        first_stance: "left" (leg 0) or "right" (leg 1), the stance leg of the first
            step; None: the stance leg of pattern step ``first_step``, else "left"
            without a reference. The legs alternate from it.
        first_step: the pattern step the replay starts at, in [0, n).
        allow_failed: replay a reference whose ``success`` is False (a
            GaitSolution the optimizer or its forward check rejected), e.g. to see
            how a failed gait falls; by default that is a ValueError, since a
            rejected solution is not a gait and its replay says nothing about one.

    Returns:
        ReplayResult. Falls, slips, MuJoCo warnings and NaNs are reported in its
        status and reason; they never raise.

    Raises:
        ValueError: bad input, named in the message: an unknown mode, a missing
            reference, a non-finite x0 or slope, a slope beyond +-90 deg, a
            max_step_time above 20 sqrt(L/g), a leg too light for MuJoCo
            (m_L L^2 < 1e-2 kg m^2), a first_step outside the pattern, a pattern
            whose stance legs do not match the steps of a walker with unequal legs,
            a reference whose ``success`` is False (unless ``allow_failed``).
        TypeError: a reference without the GaitReference interface.

    Work bound: at most n_steps steps of at most max_step_time each, i.e. at most
    n_steps * max_step_time of simulated time and n_steps * max_step_time /
    timestep MuJoCo steps (an advance in which an event may have happened is
    redone once per control interval and once per step, at most three times
    the steps). With the defaults (50 steps, 1e-4 s, 6 sqrt(L/g) = 1.9 s per step
    for L = 1 m) that is at most about 1e6 steps, a few seconds at 150-300k
    steps/s; a walker that stands still ends as "fell" after max_step_time.
    """
    opts = options or ReplayOptions()
    if not isinstance(opts, ReplayOptions):
        raise TypeError(f"options must be a ReplayOptions, got {type(opts).__name__}")
    slope = check_slope(slope)
    walker = as_asymmetric(params)
    bound = MAX_STEP_TIME_FACTOR * walker.time_scale
    if opts.max_step_time is not None and opts.max_step_time > bound:
        raise ValueError(
            f"ReplayOptions.max_step_time {opts.max_step_time:.4g} s is above the bound {MAX_STEP_TIME_FACTOR:g} "
            f"sqrt(L/g) = {bound:.4g} s"
        )
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if mode != "passive" and reference is None:
        raise ValueError(f"mode {mode!r} needs a reference (a GaitReference)")
    if reference is not None and not allow_failed and not getattr(reference, "success", True):
        why = getattr(reference, "reason", "") or getattr(reference, "status", "")
        raise ValueError(
            f"the reference {type(reference).__name__} has success = False ({why or 'no reason given'}): it is not "
            "a gait to replay; pass allow_failed=True to replay it anyway"
        )
    pattern = _Pattern(None if reference is None else _check_reference(reference), first_step)
    if first_stance is None:
        first_stance = pattern.reference.stance[first_step] if reference is not None else "left"
    first = _leg_index(first_stance, "first_stance")
    if reference is not None and not walker.symmetric:
        pattern.check_legs(first)
    if x0 is None:
        if reference is None:
            raise ValueError("give x0 or a reference")
        x0 = pattern.sample(0, 0.0)[0]
    x0 = _check_x(x0, "x0")
    if opts.initial_offset != 0.0:
        x0 = perturbed_state(walker, slope, x0, opts.initial_offset, LEGS[first])
    opts = replace(opts, integrator=_integrator(opts, mode))
    # per-side figures: unequal legs, or a pattern of several steps (its left and right steps may differ)
    asymmetric = isinstance(params, AsymmetricWalkerParams) or pattern.n > 1
    with _captured_warnings() as texts:
        return _run(walker, slope, mode, x0, pattern, first, asymmetric, opts, texts, on_step)


def _run(
    params: AsymmetricWalkerParams,
    slope: float,
    mode: str,
    x0: np.ndarray,
    reference: _Pattern,
    first: int,
    asymmetric: bool,
    opts: ReplayOptions,
    texts: list[str],
    on_step: Callable[[int], None] | None = None,
) -> ReplayResult:
    """The replay loop (see ``replay``), leg ``first`` in stance first; MuJoCo's
    warning texts arrive in ``texts``."""
    linear = mode == "tracking" and opts.reference_hold == "linear"
    w = _Walker(build_model(params, slope, opts, linear_hold=linear), opts)
    m, d = w.m, w.d
    dt = m.opt.timestep
    chunk = max(1, round(opts.control_interval / dt))
    log_every = chunk * max(1, math.ceil(opts.log_interval / (chunk * dt) - 1e-9))  # steps
    # Passive: nothing changes between control intervals, so the walker advances to
    # the next log time in one mj_step call (batch); torque modes update the ctrl
    # every control interval.
    batched = mode == "passive"
    _disable_unused(m, mode, opts.contact)
    kp_of, kd_of = resolved_gains(params, opts, mode)  # per physical stance leg
    use_ff = mode != "passive"
    longest = float(np.max(reference.periods)) if reference.reference is not None else 0.0
    max_step_time = opts.max_step_time or max(6.0 * params.time_scale, 2.0 * longest)
    min_hip = opts.min_hip_height * params.leg_length
    # parameter vector of a step on each physical stance leg (leg 0 left, 1 right)
    p_of = [params.vector(slope, side) for side in LEGS]
    impact, dyn = numeric("impact"), numeric("dynamics")

    stance = first
    step = 0  # replayed step; it replays reference step (first_step + step) mod n
    period = reference.period(step)
    w.place(stance, x0)
    kp, kd = kp_of[stance], kd_of[stance]
    w.set_gains(stance, kp, kd)
    armed = False  # is the swing foot's strike test (and in passive mode its contact) on?
    # is the swing foot's contact on? In torque modes it follows arming lazily (below)
    touching = False
    t_strike = 0.0
    slip_anchor = w.rolling_anchor(stance, x0[THETA_S])
    slip_max = 0.0
    u_ff = np.zeros(2)
    ff_row = -1  # u_ff is row ff_row of the control table (tab_u), or u_ff itself if < 0
    use_ref = reference.reference is not None

    # the reference and ctrl of the current step on its control grid (torque modes)
    table = reference.control_table(step, t_strike, d.time, dt, chunk, kp, kd) if use_ff else None

    rec = _Record(post=[x0.copy()], section=[x0.copy()], step_legs=[stance])
    # MjData's arrays keep their memory for the life of d: views taken once. The loop
    # below runs once per control interval (about 10 us of Python against 50 us of C
    # for 10 mj_steps), so it reads and writes them through memoryviews: an element is
    # a Python float, the same double as the numpy scalar (whose reads and arithmetic
    # take about twice as long), so the replay is the same to the last bit.
    ctrl, qpos, qvel = d.ctrl, d.qpos, d.qvel
    ctrl_m, qpos_m, qvel_m, act_m = memoryview(ctrl), memoryview(qpos), memoryview(qvel), memoryview(d.act)
    hip_motor, hip_z_q, hip_vz, hinge_q = w.hip_motor, w.hip_q[1], w.hip_v[1], w.hinge_q
    # _Walker.clearance, ground_x and rolling_anchor, inlined below for the loop:
    # ground points in `points` rows `foot`, `lift` below the centre, rolling `roll` per
    # rad; pts_m is `points` flattened (row-major, the same memory): x of row k at 3 k, z at 3 k + 2
    points = d.site_xpos if w.pinned else d.geom_xpos
    pts_m = memoryview(points).cast("B").cast("d")
    foot = w.foot_site if w.pinned else w.foot_geom
    lift = roll = 0.0 if w.pinned else w.radius
    warnings_m = memoryview(d.warning.number)  # per-kind warning counts (_Walker.warning reads them)
    force, sites = d.actuator_force, d.site_xpos
    mj_step, mj_kinematics = mujoco.mj_step, mujoco.mj_kinematics
    max_slip, log_span, save_tau = opts.max_slip, log_every * dt, chunk * dt
    pending_post = False
    status, reason, fall_time = "completed", "", math.nan
    advances = 0
    careful_until = -math.inf  # redo a batch per control interval up to this time

    def roles() -> tuple:
        """The current step's indices (they change only at a strike): the stance
        ankle's actuator, x of the stance ground point, x and z of the swing one, the
        stance and swing hinges' qpos and the swing hinge's dof, the swing leg's L."""
        return (w.ankle[stance], 3 * foot[stance], 3 * foot[swing], 3 * foot[swing] + 2, hinge_q[stance],
                hinge_q[swing], w.hinge_v[swing], w.length[swing])

    def rows(table: _ControlTable | None) -> tuple:
        """The table's columns as the loop reads them: times, finite flags, ankle input,
        hip input with the stance leg's sign (a negation: exact), feedforward torques
        (the logged ones), the first time, spacing and last row index, and the
        ankle and hip slopes. Held: the inputs are the ctrl, the slopes None. Linear
        hold: the inputs are each interval's first act, the slopes its ctrl, and the
        torques those of its last MuJoCo step."""
        if table is None:
            return None, None, None, None, None, 0.0, 1.0, 0, None, None
        if linear:  # the ramps' first inputs and slopes, and the torque a log compares with
            hip = table.a_hip if stance == 0 else [-c for c in table.a_hip]
            r_hip = table.r_hip if stance == 0 else [-r for r in table.r_hip]
            return (table.t, table.finite, table.a_ankle, hip, table.u_last, table.t[0], table.spacing,
                    len(table.t) - 1, table.r_ankle, r_hip)
        hip = table.c_hip if stance == 0 else [-c for c in table.c_hip]
        return (table.t, table.finite, table.c_ankle, hip, table.u, table.t[0], table.spacing, len(table.t) - 1,
                None, None)

    swing = 1 - stance
    ankle_s, st_x, sw_x, sw_z, st_hq, sw_hq, sw_hv, len_sw = roles()
    tab_t, tab_fin, tab_ca, tab_ch, tab_u, tab_t0, tab_sp, tab_last, tab_ra, tab_rh = rows(table)

    def log() -> None:
        rec.t.append(d.time)
        rec.q.append(qpos.copy())
        rec.v.append(qvel.copy())
        rec.leg.append(stance)
        rec.ff.append(tab_u[ff_row].copy() if ff_row >= 0 else u_ff.copy())
        rec.force.append(force.copy())
        rec.site.append(sites.copy())  # all sites; the feet are picked in _result
        # the reference state there is evaluated after the run, all at once (_reference_log)
        rec.ref.append((step, min(d.time - t_strike, period)) if use_ref else None)

    def restore(state: np.ndarray) -> None:
        mujoco.mj_setState(m, d, state, _STATE_SIG)
        mujoco.mj_kinematics(m, d)

    def strike_now() -> bool:
        """After an advance: has the armed swing foot struck?"""
        if not armed:
            return False
        if w.pinned:
            return w.clearance(1 - stance) <= 0.0
        # A foot clearly above the floor after the advance has not touched it
        # (plastic contact does not bounce); the contact list is slower to read.
        return w.clearance(1 - stance) < 1e-3 and w.swing_in_contact(1 - stance)

    def find_impact(n: int) -> bool:
        """d has advanced n steps from w.saved and the swing foot may have struck.
        Redo the advance per control interval, then the struck interval one step at
        a time, testing strike_now after each: True with d just before the impact
        step; False (d back at the end of the advance) if there was no strike."""
        for unit in (chunk, 1):
            if unit >= n:
                continue
            restore(w.saved)
            for _ in range(n // unit):
                mujoco.mj_getState(m, d, w.saved, _STATE_SIG)
                mujoco.mj_step(m, d, unit)
                mujoco.mj_kinematics(m, d)
                if strike_now():
                    break
            else:
                return False
            n = unit
        restore(w.saved)
        return True

    log()
    next_log = log_every * dt
    # loop constants, the values of the expressions they replace
    half_chunk, half_dt = 0.5 * chunk * dt, 0.5 * dt
    lead = half_chunk  # the linear hold: from an interval's midpoint back to its start (_ControlTable)
    settle_due = opts.settle_time - 0.5 * dt
    log_due = next_log - half_dt
    now = d.time  # d.time after each advance; nothing moves it again before the next one
    while True:
        t_start = now
        phase = t_start - t_strike
        if batched and t_start >= careful_until - half_dt:
            # to the first control-interval boundary at or after the next log time
            # (or, just after a strike, the time to measure the post-impact state)
            target = min(next_log, t_strike + opts.settle_time) if pending_post else next_log
            n = chunk * max(1, math.ceil((target - t_start - half_dt) / (chunk * dt)))
            if armed and n > chunk:
                # end the batch before the armed swing foot is due on the floor
                # (leg tip speed; a batch that still catches the strike is searched)
                sink = -(qvel[hip_vz] + len_sw * math.sin(qpos[sw_hq]) * qvel[sw_hv])
                if sink > 0.0:
                    n = min(n, chunk * max(1, math.floor(0.8 * w.clearance(swing) / (sink * chunk * dt))))
        else:
            n = chunk
        if use_ff:
            # min(.., period) and min(max(0, ..), last) below as comparisons: the same values
            t_ref = phase + (half_chunk if n == chunk else 0.5 * n * dt)
            if t_ref > period:
                t_ref = period
            # the precomputed row of this sample time (table.row, inlined: this loop
            # runs once per control interval): the same numbers, no interpolation
            i = -1
            if tab_t is not None:
                i = round((t_ref - tab_t0) / tab_sp)
                if i > tab_last:
                    i = tab_last
                elif i < 0:
                    i = 0
                if tab_t[i] != t_ref or not tab_fin[i]:
                    i = -1
            if i >= 0:
                ff_row = i  # u_ff = tab_u[i], formed only where it is logged
                if linear:
                    act_m[ankle_s] = tab_ca[i]
                    act_m[hip_motor] = tab_ch[i]
                    ctrl_m[ankle_s] = tab_ra[i]
                    ctrl_m[hip_motor] = tab_rh[i]
                else:
                    ctrl_m[ankle_s] = tab_ca[i]
                    ctrl_m[hip_motor] = tab_ch[i]
            else:
                x_ref, u = reference.sample(step, t_ref)
                u_ff, ff_row = np.asarray(u, dtype=float), -1
                if not (np.all(np.isfinite(u_ff)) and np.all(np.isfinite(x_ref))):
                    status, reason, fall_time = "error", f"reference is not finite at phase {phase:.4f} s", d.time
                    break
                c_ankle, c_hip = _pd_input(x_ref, u_ff, kp, kd)
                if linear:
                    # the ramp's slope from samples half an interval either side (as the table's rows)
                    lo, hi = max(t_ref - half_chunk, 0.0), min(t_ref + half_chunk, period)
                    (x_lo, u_lo), (x_hi, u_hi) = reference.sample(step, lo), reference.sample(step, hi)
                    span = hi - lo if hi > lo else math.inf
                    (a_lo, h_lo), (a_hi, h_hi) = _pd_input(x_lo, u_lo, kp, kd), _pd_input(x_hi, u_hi, kp, kd)
                    r_a, r_h = (a_hi - a_lo) / span, (h_hi - h_lo) / span
                    if not (math.isfinite(r_a) and math.isfinite(r_h)):
                        status, reason, fall_time = "error", f"reference is not finite near phase {phase:.4f} s", d.time
                        break
                    w.set_ctrl(stance, c_ankle - lead * r_a, c_hip - lead * r_h, r_a, r_h)
                    u_ff = u_ff + (lead - dt) * (np.asarray(u_hi, dtype=float) - np.asarray(u_lo, dtype=float)) / span
                else:
                    w.set_ctrl(stance, c_ankle, c_hip)
        if batched:
            mujoco.mj_getState(m, d, w.saved, _STATE_SIG)
        elif armed:
            # find_impact redoes this advance from the saved state, and runs only if
            # the swing foot ends it within 1 mm of the floor (the test below).
            # Skip the save (4 % of a tracking replay) when it cannot get there: a
            # drop of 2 (sink + a tau) tau with a = 1000 m/s^2, far above any
            # acceleration of these walkers, stays clear of that 1 mm (here n = chunk).
            # The armed foot's contact is switched on here too, once the foot may get
            # within that reach: above the floor it has no effect (margin 0, no
            # contact is generated), so the steps are the same to the last bit, and
            # the second foot's collision test costs about 2 % of the replay.
            sink = -(qvel_m[hip_vz] + len_sw * math.sin(qpos_m[sw_hq]) * qvel_m[sw_hv])
            if pts_m[sw_z] - lift - 1e-3 <= 2.0 * ((0.0 if sink < 0.0 else sink) + 1000.0 * save_tau) * save_tau:
                mujoco.mj_getState(m, d, w.saved, _STATE_SIG)
                if not touching and not w.pinned:
                    w.set_contact(swing, True)
                    touching = True
        mj_step(m, d, n)
        mj_kinematics(m, d)  # mj_step leaves the kinematics of the last stage
        now = d.time
        reset = now < t_start + half_dt  # MuJoCo reset its data after a bad state
        if n > chunk:
            # A batch: anything that the per-interval checks below would have caught
            # inside it (a fall, a late strike, a slip, a MuJoCo reset) sends the
            # walker back to its start, to redo it per control interval.
            if (
                reset
                or qpos[hip_z_q] < min_hip
                or now - t_strike > max_step_time
                or (
                    not pending_post
                    and abs(w.rolling_anchor(stance, qpos[st_hq]) - slip_anchor) > max_slip
                )
            ):
                careful_until = t_start + n * dt
                restore(w.saved)
                now = d.time
                continue
            # A strike inside the batch leaves the foot on the floor (plastic
            # contact); the looser test also catches a foot that is momentarily
            # out of the contact list at the end.
            struck = False
            if armed and (w.clearance(swing) <= 0.0 if w.pinned else w.clearance(swing) < 1e-3):
                struck = find_impact(n)
                now = d.time  # find_impact redid the advance
        else:
            # strike_now, after a clearance pre-test inlined
            # (a necessary condition of both of its tests: the foot is mostly far up)
            struck = False
            if armed and pts_m[sw_z] - lift < 1e-3 and strike_now():
                struck = find_impact(n)
                now = d.time  # find_impact redid the advance
        if struck:
            # d holds the state just before the impact step.
            if pending_post:  # a very short step: measure the last post-impact state now
                _post_impact(rec, w, stance, t_strike, dyn, p_of[stance])
                pending_post = False
            x_minus = w.state(stance)
            rec.strikes.append(d.time)
            if on_step is not None:
                on_step(len(rec.strikes))
            rec.pre.append(x_minus)
            rec.leads.append(w.ground_x(swing) - w.ground_x(stance))
            # the impact map of the step that ends: its stance leg's parameter vector
            rec.analytic.append(impact(x_minus, p_of[stance]))
            rec.slips.append(slip_max)
            t_strike = d.time
            if w.pinned:
                w.pin_to(swing)
            else:
                w.set_contact(stance, False)
            touching = False
            stance, swing = swing, stance
            ankle_s, st_x, sw_x, sw_z, st_hq, sw_hq, sw_hv, len_sw = roles()
            rec.step_legs.append(stance)
            step += 1
            period = reference.period(step)
            armed = False
            kp, kd = kp_of[stance], kd_of[stance]
            w.set_gains(stance, kp, kd)
            if use_ff:
                x_ref, u = reference.sample(step, 0.5 * dt)
                u_ff, ff_row = np.asarray(u, dtype=float), -1
                w.set_ctrl(stance, *_pd_input(x_ref, u_ff, kp, kd))  # one step, held (either hold)
            mujoco.mj_step(m, d, 1)
            mujoco.mj_kinematics(m, d)
            if use_ff:
                table = reference.control_table(step, t_strike, d.time, dt, chunk, kp, kd)
                tab_t, tab_fin, tab_ca, tab_ch, tab_u, tab_t0, tab_sp, tab_last, tab_ra, tab_rh = rows(table)
            pending_post = True
            slip_anchor = w.rolling_anchor(stance, qpos[st_hq])
            slip_max = 0.0
            now = d.time
        # --- bookkeeping after the advance --------------------------------------
        if pending_post and now - t_strike >= settle_due:
            _post_impact(rec, w, stance, t_strike, dyn, p_of[stance])
            pending_post = False
            slip_anchor = w.rolling_anchor(stance, qpos[st_hq])
            if len(rec.strikes) >= opts.n_steps:
                break
        # No log sample right after the impact step: MuJoCo's actuator force of a
        # step is evaluated at the step's start, here the new step's reference
        # against the pre-impact rates, so its D term is kd times the impact's rate
        # jump (measured: 430 N m of feedback at M_H = 60 kg, L = 0.8 m, while the
        # force at the step's end, which implicitfast's implicit damping applies,
        # is 50 N m, back to 1 N m one control interval later), and one sample
        # stands for a whole log interval of the torque RMS. It made the feedback
        # fraction depend on whether a log time fell on a strike (0.60 against
        # 0.02 there, 0.57 against 0.03 for configs/spasticity.yaml's 10 steps).
        # The sample is taken one control interval later.
        if now >= log_due and not struck:
            log()
            next_log = now + log_span
            log_due = next_log - half_dt
        # MuJoCo resets the data (time -> 0) after a bad state; full warning scans
        # cost 20 us, so they run every 16 advances (after a look at the counts) and at the end.
        advances += 1
        if reset or (advances % 16 == 0 and any(warnings_m)):
            warning = w.warning()
            if warning is not None or reset:
                status, fall_time = "error", d.time
                reason = warning or f"MuJoCo reset its data at t = {t_start:.4f} s"
                if texts:
                    reason += f": {texts[0].strip()}"
                break
        if not armed:
            armed = pts_m[sw_x] > pts_m[st_x] and pts_m[sw_z] - lift > 0.0
            if armed and batched and not w.pinned:
                w.set_contact(swing, True)
                touching = True
        hip_z = qpos_m[hip_z_q]
        if hip_z < min_hip:
            status, fall_time = "fell", d.time
            reason = f"hip height {hip_z:.3f} m below {min_hip:.3f} m at t = {d.time:.3f} s"
            break
        if now - t_strike > max_step_time:
            status, fall_time = "fell", d.time
            reason = f"no foot strike within {max_step_time:.3f} s of the last one (t = {d.time:.3f} s)"
            break
        if not pending_post:
            # max(slip_max, slip) as a comparison: the same value
            slip = abs(pts_m[st_x] + roll * qpos_m[st_hq] - slip_anchor)
            if slip > slip_max:
                slip_max = slip
            if slip > max_slip:
                status, fall_time = "slipped", d.time
                reason = f"stance foot slipped {slip * 1e3:.1f} mm at t = {d.time:.3f} s"
                break
    if status == "completed" and (warning := w.warning()) is not None:
        status, reason, fall_time = "error", warning + (f": {texts[0].strip()}" if texts else ""), d.time
    if pending_post:
        _post_impact(rec, w, stance, t_strike, dyn, p_of[stance])
    rec.slips.append(slip_max)
    if rec.t[-1] != d.time:
        log()
    return _result(w, mode, opts, rec, status, reason, fall_time, asymmetric, reference, params, (kp_of, kd_of))


def _post_impact(rec: _Record, w: _Walker, stance: int, t_strike: float, dyn: NumericFunction, p: np.ndarray) -> None:
    """Record the post-impact state (_back_extrapolate) and its section state."""
    x = _back_extrapolate(w, stance, t_strike, dyn, p)
    rec.post.append(x)
    rec.section.append(onto_section(x, np.array(w.role_torques(stance)), p))


def _back_extrapolate(w: _Walker, stance: int, t_strike: float, dyn: NumericFunction, p: np.ndarray) -> np.ndarray:
    """MuJoCo's state in the new roles, moved back to the strike time by one Euler
    step of walker.model's dynamics (with MuJoCo's applied torques) [rad, rad/s]."""
    x = w.state(stance)
    return x - (w.d.time - t_strike) * dyn(x, np.array(w.role_torques(stance)), p)


@dataclass
class _Record:
    """What a replay appends to as it runs: per log sample (t, qpos, qvel, stance
    leg, feedforward, actuator force, site positions, reference state) and per
    strike (times, pre/post-impact and analytic states, slips, stance legs, leads)."""

    t: list = field(default_factory=list)
    q: list = field(default_factory=list)
    v: list = field(default_factory=list)
    leg: list = field(default_factory=list)
    ff: list = field(default_factory=list)
    force: list = field(default_factory=list)
    site: list = field(default_factory=list)
    ref: list = field(default_factory=list)  # (replayed step, time since its strike) per sample, or None
    strikes: list = field(default_factory=list)
    pre: list = field(default_factory=list)
    post: list = field(default_factory=list)
    section: list = field(default_factory=list)
    analytic: list = field(default_factory=list)
    slips: list = field(default_factory=list)
    step_legs: list = field(default_factory=list)
    leads: list = field(default_factory=list)


def _reference_log(pattern: _Pattern, at: list) -> np.ndarray:
    """(K, 4) reference states of the log samples: the pattern's sample at each
    (replayed step, time since its strike) of ``at``, NaN where it is None; one
    ``sample_many`` call per replayed step where the reference has it (the same
    numbers as the scalar samples, bit for bit)."""
    out = np.full((len(at), 4), np.nan)
    many = getattr(pattern.reference, "sample_many", None)
    rows: dict[int, list[int]] = {}
    for i, a in enumerate(at):
        if a is not None:
            rows.setdefault(a[0], []).append(i)
    for j, idx in rows.items():
        ts = np.array([at[i][1] for i in idx])
        if many is not None:
            out[idx] = many(pattern.pattern_step(j), ts)[0]
        else:
            out[idx] = [pattern.sample(j, t)[0] for t in ts.tolist()]
    return out


def _result(
    w: _Walker,
    mode: str,
    opts: ReplayOptions,
    rec: _Record,
    status: str,
    reason: str,
    fall_time: float,
    asymmetric: bool,
    pattern: _Pattern,
    params: AsymmetricWalkerParams,
    gains: tuple[np.ndarray, np.ndarray],
) -> ReplayResult:
    """Turn the raw per-leg logs into role arrays; ``gains`` = (kp, kd) (2, 2) per
    physical stance leg."""
    ref = pattern.reference
    cycle = np.array([ref.sample(k, 0.0)[0] for k in range(pattern.n)]) if ref is not None else np.zeros((0, 4))
    Q, V = np.array(rec.q), np.array(rec.v)
    leg = np.array(rec.leg, dtype=int)
    k = np.arange(len(leg))
    hq, hv = np.array(w.hinge_q), np.array(w.hinge_v)
    x = np.column_stack([Q[k, hq[leg]], Q[k, hq[1 - leg]], V[k, hv[leg]], V[k, hv[1 - leg]]])
    u_ff = np.array(rec.ff)
    F = np.array(rec.force)
    sign = np.where(leg == 0, 1.0, -1.0)  # hip tendon is q_1 - q_0
    u = np.column_stack([F[k, np.array(w.ankle)[leg]], sign * F[:, w.hip_motor]])
    hip = np.column_stack([Q[:, w.hip_q[0]], np.zeros(len(k)), Q[:, w.hip_q[1]]])
    return ReplayResult(
        mode=mode,
        contact=opts.contact,
        t=np.array(rec.t),
        x=x,
        x_ref=_reference_log(pattern, rec.ref),
        stance_leg=leg,
        u_ff=u_ff,
        u_fb=u - u_ff,
        hip_pos=hip,
        foot_pos=np.array(rec.site)[:, w.foot_site],
        strike_times=np.array(rec.strikes),
        pre_impact_states=np.array(rec.pre).reshape(-1, 4),
        post_impact_states=np.array(rec.post).reshape(-1, 4),
        analytic_post_impact_states=np.array(rec.analytic).reshape(-1, 4),
        step_slip=np.array(rec.slips),
        status=status,
        reason=reason,
        fall_time=fall_time,
        step_stance_leg=np.array(rec.step_legs, dtype=int),
        step_lengths=np.array(rec.leads, dtype=float),
        leg_lengths=np.array(w.length),
        asymmetric=bool(asymmetric),
        section_states=np.array(rec.section).reshape(-1, 4),
        cycle_states=np.asarray(cycle, dtype=float).reshape(-1, 4),
        first_step=int(pattern.first_step),
        initial_offset=float(opts.initial_offset),
        weights=deviation_weights(params),
        kp=np.array(gains[0], dtype=float),
        kd=np.array(gains[1], dtype=float),
    )


def pinned_dynamics(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    x: np.ndarray,
    u: np.ndarray = (0.0, 0.0),
    options: ReplayOptions | None = None,
    *,
    stance: str = "left",
) -> PinnedDynamics:
    """MuJoCo's dynamics at state x (4,) with torques u = (τ_A, τ_H) [N m], the
    ``stance`` leg ("left" = leg 0, "right" = leg 1) in stance and pinned, projected on
    (θ_S, θ_N); for checks against walker.model with ``vector(slope, stance)``."""
    opts = replace(options or ReplayOptions(), contact="pinned")
    w = _Walker(build_model(params, slope, opts), opts)
    m, d = w.m, w.d
    s = _leg_index(stance, "stance")
    w.place(s, _check_x(x, "x"))
    w.set_gains(s, (0.0, 0.0), (0.0, 0.0))
    w.set_ctrl(s, float(u[0]), float(u[1]))
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jacp, None, d.site_xpos[w.foot_site[s]], w.leg_body[s])
    roles = [w.hinge_v[s], w.hinge_v[1 - s]]  # the (θ̇_S, θ̇_N) columns of qvel
    T = np.zeros((m.nv, 2))
    T[roles, [0, 1]] = 1.0
    T[w.hip_v[0]] = -jacp[0, roles]
    T[w.hip_v[1]] = -jacp[2, roles]
    return PinnedDynamics(
        mass_matrix=T.T @ M @ T,
        generalized_force=T.T @ d.qfrc_actuator,
        accelerations=d.qacc[roles].copy(),
    )


def swing_phase(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    x0: np.ndarray,
    duration: float,
    options: ReplayOptions | None = None,
    *,
    stance: str = "left",
) -> tuple[np.ndarray, np.ndarray]:
    """Passive MuJoCo swing with the ``stance`` leg ("left" = leg 0, "right" = leg 1)
    pinned, no contact and no impact.

    Returns (t (K,) [s], x (K, 4) [rad, rad, rad/s, rad/s]) at every timestep up to
    ``duration`` [s]; for checks against walker.simulate.
    """
    opts = replace(options or ReplayOptions(), contact="pinned")
    w = _Walker(build_model(params, slope, opts), opts)
    m, d = w.m, w.d
    s = _leg_index(stance, "stance")
    w.place(s, _check_x(x0, "x0"))
    n = round(duration / m.opt.timestep)
    ts, xs = [d.time], [w.state(s)]
    with _captured_warnings() as texts:
        for _ in range(n):
            mujoco.mj_step(m, d, 1)
            if texts:  # a diverging pin: report what was reached
                break
            ts.append(d.time)
            xs.append(w.state(s))
    return np.array(ts), np.array(xs)


# ----------------------------------------------------------------------------- batches of open-loop replays


@dataclass(frozen=True)
class BatchReplay:
    """Open-loop MuJoCo replays of P initial states (``replay_batch``); arrays only.

    Attributes:
        status: (P,) "completed", "fell", "slipped" or "error", as ``replay``.
        reason: (P,) why each replay ended early ("" when completed).
        steps_completed: (P,) int, foot strikes walked.
        post_impact_states: (P, n + 1, 4) the initial state, then MuJoCo's state
            after each strike (new roles, moved back to the strike time, as
            ``ReplayResult.post_impact_states``) [rad, rad, rad/s, rad/s]; NaN
            after the end of each replay.
        strike_times: (P, n) time of each strike [s], NaN after the end.
    """

    status: tuple[str, ...]
    reason: tuple[str, ...]
    steps_completed: np.ndarray
    post_impact_states: np.ndarray
    strike_times: np.ndarray


# Work per mujoco.rollout call of replay_batch: at most BATCH_WINDOW_S of simulated
# time and at most BATCH_STEPS MuJoCo steps over the batch. Between calls Python
# finds the strikes, falls and slips, and a pending Ctrl-C is raised; at the 50-110k
# steps/s per core measured here (2 cores shared with other jobs) a call of 40,000
# steps takes 0.4-0.8 s. Shorter windows waste less after a strike (the rest of the
# window is thrown away) but cost more Python per simulated second.
BATCH_WINDOW_S = 0.1  # [s]
BATCH_STEPS = 40_000


def _control_table(reference: _Pattern, j: int, stance: int, w: _Walker, dt: float, chunk: int,
                   n_steps: int) -> np.ndarray:
    """(n_steps, nu) ctrl of each MuJoCo step s = 0, 1, ... after the strike that
    starts replayed step j (after t = 0 for j = 0), exactly as ``_run`` sets it in
    open_loop mode: the feedforward torque sampled at the midpoint of each control
    interval (the first interval after a strike is the one impact step, sampled at
    0.5 dt), clamped to the step's period; the swing leg's ankle actuator is off."""
    period = reference.period(j)
    s = np.arange(n_steps)
    if j == 0:
        phase = (s // chunk * chunk + 0.5 * chunk) * dt
    else:
        phase = np.where(s == 0, 0.5 * dt, (1 + (s - 1) // chunk * chunk + 0.5 * chunk) * dt)
    phase = np.minimum(phase, period)
    values, index = np.unique(phase, return_inverse=True)  # one sample per control interval
    u = np.array([reference.sample(j, float(t))[1] for t in values], dtype=float)[index]
    ctrl = np.zeros((n_steps, w.m.nu))
    ctrl[:, w.ankle[stance]] = u[:, 0]
    ctrl[:, w.hip_motor] = u[:, 1] if stance == 0 else -u[:, 1]
    return ctrl


def replay_batch(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    x0: np.ndarray,
    reference: GaitReference,
    options: ReplayOptions | None = None,
    *,
    first_stance: str | None = None,
    first_step: int = 0,
    threads: int = 1,
    rock_back_is_fall: bool = False,
) -> BatchReplay:
    """``replay(params, slope, "open_loop", x0[i], reference, options)`` for every
    row i of x0 at once, with ``mujoco.rollout`` stepping the batch in C.

    The walkers advance step by step together: every replay still walking starts
    replayed step j at its own strike, so all of them share the step's
    feedforward (a function of the time since the strike, held after the step's
    period, DESIGN.md) and its contact switches (the stance foot's contact on,
    the swing foot's off). Each ``mujoco.rollout`` call advances them by
    BATCH_WINDOW_S (at most BATCH_STEPS MuJoCo steps in all); the strikes, falls
    and slips are then found in the returned
    states as ``replay`` finds them per control interval:

    * the swing foot is armed once its ground point is ahead of the stance foot's
      and above the floor; it strikes at the first later state in which it is
      below the floor (the first state in which ``replay``'s contact would act).
      That state is the next step's initial state, with the contacts switched, so
      the old stance foot takes no share of the impulse (``replay``'s restore and
      redo). The swing foot's contact stays off until then: a contact with the
      foot above the floor exerts no force (margin 0);
    * a fall is the hip below ``min_hip_height`` L or no strike within
      ``max_step_time``; a slip is the stance foot's rolling anchor moving by more
      than ``max_slip`` after the post-impact state has been measured; a
      non-finite state or a reset of MuJoCo's data is an error;
    * post-impact states are measured at the first control-interval boundary at
      least ``settle_time`` after the strike and moved back to it with one Euler
      step of walker.model's dynamics, as ``replay`` does.

    The difference from ``replay``: arming and the falls are tested at every
    MuJoCo step instead of every control interval, and the constraint solver's
    warm start is not carried over a strike (tests/test_basin.py compares the
    two). Only the contact model with feet (``options.contact == "contact"``).

    Args:
        x0: (P, 4) post-impact states of the first step [rad, rad, rad/s, rad/s].
        reference: the GaitReference whose feedforward torques are replayed.
        options: ReplayOptions (n_steps, timestep, contact and fall settings).
        first_stance, first_step: as ``replay``.
        threads: MuJoCo threads of the rollouts (mujoco.rollout's thread pool).
        rock_back_is_fall: also end a replay as "fell" as soon as its stance leg
            rotates back past its angle at the step's start (rate > 0, angle more
            than 1 mrad beyond it): walker.simulate's "stopped" rule, so that a
            walker falling back is stopped at once instead of when its hip is low
            (walker.basin uses it, for the same classes in both engines; measured
            on 10 x 10 basin grids, 7-20% less MuJoCo time).

    Raises:
        ValueError: as ``replay``, and for contact="pinned".

    Work bound: at most n_steps * max_step_time / timestep MuJoCo steps per replay.
    """
    from mujoco import rollout

    opts = options or ReplayOptions()
    if opts.contact != "contact":
        raise ValueError("replay_batch replays the contact model only (options.contact='contact')")
    slope = check_slope(slope)
    walker = as_asymmetric(params)
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim != 2 or x0.shape[1] != 4 or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be a (P, 4) array of finite post-impact states, got shape {x0.shape}")
    bound = MAX_STEP_TIME_FACTOR * walker.time_scale
    if opts.max_step_time is not None and opts.max_step_time > bound:
        raise ValueError(
            f"ReplayOptions.max_step_time {opts.max_step_time:.4g} s is above the bound {MAX_STEP_TIME_FACTOR:g} "
            f"sqrt(L/g) = {bound:.4g} s"
        )
    pattern = _Pattern(_check_reference(reference), first_step)
    first = _leg_index(first_stance or pattern.reference.stance[first_step], "first_stance")
    if not walker.symmetric:
        pattern.check_legs(first)
    if not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    opts = replace(opts, integrator=_integrator(opts, "open_loop"))
    w = _Walker(build_model(walker, slope, opts), opts)
    m = w.m
    _disable_unused(m, "open_loop", opts.contact)
    w.set_gains(0, (0.0, 0.0), (0.0, 0.0))  # open loop: every actuator force is its ctrl
    w.set_gains(1, (0.0, 0.0), (0.0, 0.0))
    dt = m.opt.timestep
    chunk = max(1, round(opts.control_interval / dt))
    settle = 1 + chunk * max(0, math.ceil((opts.settle_time / dt - 0.5 - 1) / chunk))  # MuJoCo steps
    longest = float(np.max(pattern.periods))
    max_step_time = opts.max_step_time or max(6.0 * walker.time_scale, 2.0 * longest)
    max_steps = math.ceil(max_step_time / dt) + 1
    longest_window = max(settle + 1, round(BATCH_WINDOW_S / dt))
    min_hip = opts.min_hip_height * walker.leg_length
    p_of = [walker.vector(slope, side) for side in LEGS]
    dyn = numeric("dynamics")
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m, spec)
    T, Q, V = 0, 1, 1 + m.nq  # time, qpos and qvel columns of a FULLPHYSICS state
    hq, hv = np.array(w.hinge_q), np.array(w.hinge_v)
    reach = np.array(w.length) - w.radius  # hip to foot-sphere centre [m]

    P, n = len(x0), opts.n_steps
    status, reason = ["completed"] * P, [""] * P
    done = np.zeros(P, dtype=int)
    post = np.full((P, n + 1, 4), np.nan)
    post[:, 0] = x0
    strikes = np.full((P, n), np.nan)
    state = np.zeros((P, nstate))
    for i in range(P):
        w.place(first, x0[i])
        mujoco.mj_getState(m, w.d, state[i], spec)
    datas = [mujoco.MjData(m) for _ in range(threads)]
    alive = np.arange(P)

    def end(i: int, why_status: str, why: str) -> None:
        status[i], reason[i] = why_status, why

    stance = first
    for j in range(n + 1):
        if len(alive) == 0:
            break
        swing = 1 - stance
        w.set_contact(stance, True)
        w.set_contact(swing, False)
        last = j == n  # only the post-impact state of the last strike is still due
        horizon = settle + 1 if last else max_steps
        ctrl = _control_table(pattern, j, stance, w, dt, chunk, horizon)
        armed = np.zeros(len(alive), dtype=bool)
        s0 = 0  # MuJoCo steps since the strike at the start of the window
        x_start = state[alive]
        # the stance foot's rolling anchor: from the start for step 0, else after the settle
        anchor = np.full(len(alive), np.nan)
        if j == 0:
            th0 = x_start[:, Q + hq[stance]]
            anchor = x_start[:, Q + w.hip_q[0]] + reach[stance] * np.sin(th0) + w.radius * th0
        t_strike = x_start[:, T].copy()
        theta_start = x_start[:, Q + hq[stance]].copy()  # the stance angle after the strike
        walking = np.ones(len(alive), dtype=bool)  # still in step j
        while walking.any() and s0 < horizon:
            rows = np.flatnonzero(walking)
            nstep = min(max(settle + 1, min(longest_window, BATCH_STEPS // len(rows))), horizon - s0)
            traj, _ = rollout.rollout(m, datas, x_start[rows], ctrl[None, s0:s0 + nstep], nstep=nstep)
            qs, vs = traj[:, :, Q:Q + m.nq], traj[:, :, V:V + m.nv]
            theta = qs[:, :, hq]  # (R, nstep, 2) hinge angles of legs 0 and 1
            gx = qs[:, :, w.hip_q[0], None] + reach * np.sin(theta)  # foot-sphere centres along the slope
            clear = qs[:, :, w.hip_q[1], None] - reach * np.cos(theta) - w.radius
            steps_after = s0 + 1 + np.arange(nstep)  # MuJoCo steps since the strike of each row of traj
            for r, k in enumerate(rows):
                i = alive[k]
                if j >= 1 and s0 < settle <= s0 + nstep:  # the post-impact state is due in this window
                    c = settle - s0 - 1
                    x = np.array([qs[r, c, hq[stance]], qs[r, c, hq[swing]], vs[r, c, hv[stance]],
                                  vs[r, c, hv[swing]]])
                    u = ctrl[settle - 1]
                    role_u = np.array([u[w.ankle[stance]], u[w.hip_motor] if stance == 0 else -u[w.hip_motor]])
                    post[i, j] = x - (traj[r, c, T] - t_strike[k]) * dyn(x, role_u, p_of[stance])
                    anchor[k] = gx[r, c, stance] + w.radius * theta[r, c, stance]
                    if last:
                        walking[k] = False
                        continue
                # a non-finite state, or time that did not advance (MuJoCo reset its data)
                stalled = np.diff(traj[r, :, T], prepend=x_start[k, T]) < 0.5 * dt
                bad = ~np.all(np.isfinite(traj[r]), axis=1) | stalled
                ahead = gx[r, :, swing] > gx[r, :, stance]
                arm = np.flatnonzero(ahead & (clear[r, :, swing] > 0.0))
                first_arm = 0 if armed[k] else (arm[0] if len(arm) else nstep)
                hit = np.flatnonzero(clear[r, first_arm:, swing] < 0.0) + first_arm if first_arm < nstep else []
                low = np.flatnonzero(qs[r, :, w.hip_q[1]] < min_hip)
                if rock_back_is_fall:  # walker.simulate's rule (its _abnormal): the walker falls back
                    back = (vs[r, :, hv[stance]] > 0.0) & (theta[r, :, stance] > theta_start[k] + 1e-3)
                    low = np.union1d(low, np.flatnonzero(back)).astype(int)
                rolled = gx[r, :, stance] + w.radius * theta[r, :, stance] - anchor[k]  # NaN before the settle
                slip = np.flatnonzero((steps_after > (settle if j else 0)) & (np.abs(rolled) > opts.max_slip))
                events = [(int(a[0]), name) for a, name in ((np.flatnonzero(bad), "error"), (hit, "strike"),
                                                            (low, "fell"), (slip, "slipped")) if len(a)]
                if not events:
                    armed[k] |= len(arm) > 0
                    continue
                c, what = min(events)
                t = float(traj[r, c, T])
                walking[k] = False
                if what == "strike":
                    strikes[i, j] = t
                    done[i] = j + 1
                    state[i] = traj[r, c]
                elif what == "error":
                    end(i, "error", f"MuJoCo state not finite or reset at t = {t:.4f} s")
                elif what == "fell" and qs[r, c, w.hip_q[1]] >= min_hip:
                    end(i, "fell", f"the stance leg rotated back past its starting angle at t = {t:.3f} s")
                elif what == "fell":
                    end(i, "fell", f"hip height {qs[r, c, w.hip_q[1]]:.3f} m below {min_hip:.3f} m at t = {t:.3f} s")
                else:
                    end(i, "slipped", f"stance foot slipped more than {opts.max_slip * 1e3:.1f} mm at t = {t:.3f} s")
            x_start = x_start.copy()
            x_start[rows] = traj[:, -1]
            s0 += nstep
        for k in np.flatnonzero(walking):  # no strike within max_step_time
            i = alive[k]
            if not last:
                end(i, "fell", f"no foot strike within {max_step_time:.3f} s of the last one")
        alive = np.array([i for i in alive if status[i] == "completed" and done[i] >= min(j + 1, n)], dtype=int)
        stance = swing
    return BatchReplay(status=tuple(status), reason=tuple(reason), steps_completed=done,
                       post_impact_states=post, strike_times=strikes)
