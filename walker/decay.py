"""The per-step decay of a deviation from a gait: the measured counterpart of the
multipliers (issue 14, "MuJoCo confirms the stability").

A walk started off an n-step gait has post-impact states x_j, j = 0, 1, ...; step j
replays pattern step k = (first_step + j) mod n, whose post-impact state on the
cycle is x*_k. Near a stable cycle the deviation obeys x_{j+1} - x* ~ J (x_j - x*),
J the Jacobian of the step map, so after the fast modes have died it shrinks like
|lambda_1|^j, lambda_1 the dominant multiplier. This module measures that rate from
any engine's walk (walker.simulate here, MuJoCo in walker.replay), so that a test
can put the fitted rate of each engine beside max |multiplier|.

Norm. d_j = || W (x_j - x*_k) ||_2 with W = diag(1, 1, tau, tau), tau = sqrt(L/g)
(``deviation_weights``): the rates, multiplied by the walker's natural time, become
angles, so neither the angles [rad] nor the rates [rad/s] dominate by the choice of
units (unweighted, the rates, about 4x the angles here, would set d alone). The
asymptotic rate is the same in every norm (all norms on R^4 are equivalent, so the
ratio of their logs over j steps agrees to O(1/j)); the norm sets only the transient
and the floor.

Fit (``fit_decay``). A least-squares line through ln d_j over a window of steps;
the rate is exp(slope). A dominant complex pair lambda = r e^(+-i w) (the passive
3 deg gait's: 0.58 at +-110 deg) makes the deviation rotate, d_j = r^j m_j with a
bounded modulation m_j (the norm of a vector turning on an ellipse), so ln d_j is
the line j ln r plus a bounded term: the line fits its envelope, with a bias of at
most M sum|j - jbar| / sum (j - jbar)^2 (about 3 M / K for K points) on ln r when
|ln m_j - mean| <= M (``DecayFit.envelope_bias``, M taken as the largest residual).

Window rule. The floor is the deviation the engine leaves on the cycle itself: its
noise (MuJoCo: the strike resolved to one timestep, about rate x timestep ~ 1e-4
rad; CVODES: ~1e-11) and, when x* is not the engine's own cycle, its model offset.
Unless given, it is estimated as the RMS of d over the last third of the walk
(which must be long enough to reach it): the noise's own scale, sqrt(E|n|^2). The window ends at the last step before d
first falls below FLOOR_FACTOR = 3 floors (there the noise is at most a third of d,
an error of at most ln(3/2) = 0.4 in ln d, and usually far less), and starts at the
largest deviation before that: a perturbation can first grow (a non-normal J, or a
fast mode: the passive gait's 0.5 deg offset doubles in its first step) before the
dominant mode takes over. A deviation that only grows is fitted over all its steps
(a rate > 1, ``decaying`` False).

The analytic counterpart (``analytic_decay``) walks the same perturbed start in
walker.simulate under the gait's feedforward torque schedule (for a GaitSolution,
``torque_schedule(k)``, held after the planned step period, DESIGN.md's convention;
none for a passive Gait) and applies the same fit, against the exact cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Any

import casadi as ca
import numpy as np

from walker.gait import section_state
from walker.model import NumericFunction, model, numeric
from walker.params import N_PARAMS, AsymmetricWalkerParams, WalkerParams, as_asymmetric
from walker.simulate import SimulationOptions, check_finite, check_state, simulate

FLOOR_FACTOR = 3.0  # the window ends before d < FLOOR_FACTOR x floor
MIN_FIT_POINTS = 3  # a line through fewer points has no residual to judge it by
MAX_OFFSET = math.radians(10.0)  # [rad] largest initial offset: beyond it the walk leaves the linear regime
Walker = WalkerParams | AsymmetricWalkerParams


def deviation_weights(params: Walker) -> np.ndarray:
    """W (4,) = (1, 1, tau, tau) [-, -, s, s], tau = sqrt(L/g) (mean leg length)."""
    tau = as_asymmetric(params).time_scale
    return np.array([1.0, 1.0, tau, tau])


def perturbed_state(params: Walker, slope: float, state: np.ndarray, angle: float, stance: str = "left") -> np.ndarray:
    """A post-impact state (4,) moved off the cycle by ``angle`` [rad] in the stance
    angle: theta_S + angle, theta_N moved with it so that both feet stay on the slope
    (L_S cos theta_S = L_N cos theta_N, theta_N < 0: theta_N - angle for equal legs),
    the rates unchanged. ``stance`` is the step's stance leg (its leg lengths).

    Raises:
        ValueError: a non-finite angle or one beyond MAX_OFFSET (10 deg), or a
            state whose moved posture has no foot on the slope.
    """
    angle = check_finite(angle, "angle")
    if abs(angle) > MAX_OFFSET:
        raise ValueError(f"angle must be within +-{math.degrees(MAX_OFFSET):g} deg, got {math.degrees(angle):.4g} deg")
    x = check_state(state, "state")
    p = as_asymmetric(params).vector(slope, stance)
    moved, _ = section_state(x[0] + angle, x[2], x[3], p)
    return moved


@cache
def _guard_rate() -> NumericFunction:
    """(x (4,), u (2,), p) -> d guard / dt along walker.model's dynamics [m/s]."""
    m = model()
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", N_PARAMS)
    rate = ca.jtimes(m.guard(x, p), x, m.dynamics(x, u, p))
    return NumericFunction(ca.Function("guard_rate", [x, u, p], [rate]))


def onto_section(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """A state (4,) just after a strike moved along walker.model's flow (with torques
    u (2,) [N m], one linearized step) onto the post-impact section, where the
    trailing (new swing) foot is on the slope: guard = 0.

    An engine that resolves the strike to a timestep (MuJoCo) measures its
    post-impact states up to a fraction of a step along the flow from the section;
    that offset, f times up to one timestep, is not a deviation from the cycle,
    and this removes it to first order (what remains is O(f' dt^2)).
    """
    x = np.asarray(x, dtype=float)
    rate = float(_guard_rate()(x, u, p))
    if rate == 0.0:  # the trailing foot moves along the slope: no way onto the section along the flow
        return x.copy()
    return x - numeric("dynamics")(x, u, p) * (float(numeric("guard")(x, p)) / rate)


def deviations(states: np.ndarray, cycle: np.ndarray, weights: np.ndarray, first_step: int = 0) -> np.ndarray:
    """d (m,): d_j = || W (states[j] - cycle[(first_step + j) mod n]) ||_2 [rad].

    Args:
        states: (m, 4) post-impact states of a walk, in dynamical order.
        cycle: (n, 4) post-impact states of the n-step gait, pattern step k at row k.
        weights: W (4,), ``deviation_weights``.
        first_step: the pattern step that the walk's step 0 replays.
    """
    x = np.asarray(states, dtype=float).reshape(-1, 4)
    c = np.asarray(cycle, dtype=float).reshape(-1, 4)
    k = (first_step + np.arange(len(x))) % len(c)
    return np.linalg.norm((x - c[k]) * np.asarray(weights, dtype=float), axis=1)


def own_cycle(states: np.ndarray, steps: int, first_step: int = 0, fraction: float = 1.0 / 3.0) -> np.ndarray:
    """(n, 4) an engine's own cycle, estimated from a converged walk: per pattern step,
    the mean of its post-impact states over the last ``fraction`` of the walk
    (at least one per pattern step). The mean of m states at the engine's noise
    sigma is off by about sigma / sqrt(m), below the floor it helps to measure."""
    x = np.asarray(states, dtype=float).reshape(-1, 4)
    tail = max(steps, math.ceil(fraction * len(x)))
    if len(x) < tail:
        raise ValueError(f"a walk of {len(x)} post-impact states has fewer than one per pattern step ({steps})")
    j = np.arange(len(x) - tail, len(x))
    k = (first_step + j) % steps
    return np.array([x[j[k == i]].mean(axis=0) for i in range(steps)])


@dataclass(frozen=True)
class DecayFit:
    """The fitted per-step decay of a deviation sequence (``fit_decay``).

    Attributes:
        rate: the fitted per-step ratio exp(slope) [-] (NaN without a window).
        log_stderr: standard error of ln(rate) from the residuals [-]: the
            fit-quality number (NaN for fewer than MIN_FIT_POINTS points).
        rms_residual: RMS of ln d about the line [-] (the envelope's modulation and noise).
        envelope_bias: bound on the error of ln(rate) from a bounded modulation
            (a complex pair), max |residual| sum|j - jbar| / sum (j - jbar)^2 [-].
        first, last: the window, steps first .. last inclusive (-1 without one).
        floor: the floor used [rad] (weighted norm).
        deviations: (m,) the sequence d_j [rad].
        decaying: the deviation fell to the floor (False: it only grew, or never
            got below FLOOR_FACTOR floors).
        reason: why there is no rate ("" when there is one).
    """

    rate: float
    log_stderr: float
    rms_residual: float
    envelope_bias: float
    first: int
    last: int
    floor: float
    deviations: np.ndarray
    decaying: bool
    reason: str

    @property
    def points(self) -> int:
        """Steps in the window."""
        return self.last - self.first + 1 if self.first >= 0 else 0

    @property
    def ok(self) -> bool:
        return math.isfinite(self.rate)

    @property
    def relative_error(self) -> float:
        """Bound on |fitted / true - 1| from the fit alone [-]: exp(2 log_stderr +
        envelope_bias) - 1 (two standard errors of the noise, plus the modulation
        bias); NaN without a rate."""
        return math.expm1(2.0 * self.log_stderr + self.envelope_bias) if self.ok else math.nan


def _line(j: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """(slope, standard error of the slope, RMS residual, modulation bias bound) of
    the least-squares line y ~ a + b j."""
    jc = j - j.mean()
    sxx = float(jc @ jc)
    b = float(jc @ (y - y.mean())) / sxx
    res = y - y.mean() - b * jc
    dof = len(j) - 2
    se = math.sqrt(float(res @ res) / dof / sxx) if dof > 0 else math.nan
    bias = float(np.max(np.abs(res))) * float(np.sum(np.abs(jc))) / sxx
    return b, se, float(np.sqrt(np.mean(res**2))), bias


def fit_decay(d: np.ndarray, floor: float | None = None, factor: float = FLOOR_FACTOR) -> DecayFit:
    """Fit the per-step decay rate of deviations d (m,) [rad] (module docstring:
    the window rule and the floor).

    Args:
        d: (m,) deviations d_j >= 0 of steps 0 .. m-1 (``deviations``).
        floor: the engine's noise floor [rad]; None: the RMS of d over the last
            third of the steps (the walk must be long enough to reach it), or 0
            (no floor) when that is not below max(d) / factor: a walk that did
            not decay (it grew, or is too short to reach its floor).
        factor: the window ends before d first falls below factor x floor.

    Returns:
        DecayFit; without MIN_FIT_POINTS steps in the window its rate is NaN and
        its reason says why. Never raises for a short or flat sequence.
    """
    d = np.asarray(d, dtype=float).reshape(-1)
    if not np.all(np.isfinite(d)) or np.any(d < 0.0):
        raise ValueError(f"deviations must be finite and >= 0, got {d!r}")
    m = len(d)
    if floor is None:
        floor = float(np.sqrt(np.mean(d[-max(1, m // 3):] ** 2))) if m else 0.0
        if m and factor * floor >= np.max(d):  # the tail is no lower than the head: no floor reached
            floor = 0.0
    floor = check_finite(floor, "floor")
    nan = math.nan

    def empty(reason: str, decaying: bool = False) -> DecayFit:
        return DecayFit(nan, nan, nan, nan, -1, -1, floor, d, decaying, reason)

    if m < MIN_FIT_POINTS:
        return empty(f"{m} deviation(s): a fit needs at least {MIN_FIT_POINTS}")
    below = np.flatnonzero(d < factor * floor)
    decaying = len(below) > 0 and below[0] > 0
    end = int(below[0]) - 1 if len(below) else m - 1
    if end < 0:
        return empty(f"the first deviation {d[0]:.3g} is already below {factor:g} x the floor {floor:.3g}")
    start = int(np.argmax(d[: end + 1]))
    if start == end:  # it only grew: its growth rate, over every step
        start, decaying = 0, False
    if end - start + 1 < MIN_FIT_POINTS:
        return empty(f"only {end - start + 1} step(s) from the largest deviation to {factor:g} x the floor "
                     f"{floor:.3g}: a fit needs {MIN_FIT_POINTS}", decaying)
    return fit_window(d, start, end, floor, decaying)


def fit_window(d: np.ndarray, first: int, last: int, floor: float = math.nan, decaying: bool = True) -> DecayFit:
    """The least-squares line through ln d_j over the given window, steps first ..
    last inclusive (at least 2, every d_j > 0 there): ``fit_decay`` without its
    window rule, e.g. to fit another engine's sequence over the same steps."""
    d = np.asarray(d, dtype=float).reshape(-1)
    if not (0 <= first < last < len(d)) or np.any(d[first : last + 1] <= 0.0):
        raise ValueError(f"the window {first}..{last} needs two or more positive deviations of the {len(d)} given")
    j = np.arange(first, last + 1, dtype=float)
    slope, se, rms, bias = _line(j, np.log(d[first : last + 1]))
    return DecayFit(math.exp(slope), se, rms, bias, first, last, floor, d, decaying, "")


def walk_decay(states: np.ndarray, reference_cycle: np.ndarray, weights: np.ndarray, first_step: int = 0,
               completed: bool = True, cycle: np.ndarray | None = None) -> DecayFit:
    """The fitted decay of a walk's post-impact states (m, 4) towards a cycle, step j
    against pattern step (first_step + j) mod n (n = len(reference_cycle)).

    The cycle is ``cycle`` if given, else the engine's own cycle (``own_cycle``)
    when the walk completed and has at least 3 n states, else ``reference_cycle``
    (n, 4), the gait the walk replays (a walk that fell never reached a cycle of
    its own). The engine's own cycle is the one its deviation decays to: against
    the reference instead, the floor would include the engine's offset from it
    (MuJoCo's model error; the analytic walk's transcription error for an
    optimized gait, whose nodes solve the discretized problem).
    """
    ref = np.asarray(reference_cycle, dtype=float).reshape(-1, 4)
    if cycle is None:
        own = completed and len(states) >= 3 * len(ref)
        cycle = own_cycle(states, len(ref), first_step) if own else ref
    return fit_decay(deviations(states, cycle, weights, first_step))


# ----------------------------------------------------------------------------- the analytic walk


def cycle_states(gait: Any) -> np.ndarray:
    """(n, 4) post-impact states of an n-step gait: a walker.gait.Gait's ``states``,
    or a walker.spacetime.GaitSolution's first nodes ``x[:, 0]``."""
    if hasattr(gait, "torque_schedule"):
        return np.asarray(gait.x[:, 0], dtype=float)
    return np.asarray(gait.states, dtype=float)


def open_loop_walk(gait: Any, x0: np.ndarray, n_steps: int, first_step: int = 0) -> tuple[np.ndarray, str]:
    """The analytic model's open-loop walk of an n-step gait from x0 (4,):
    (post-impact states (m + 1, 4) [rad, rad/s], the initial one first; why it
    ended early, "" when it walked all n_steps).

    Step j replays pattern step k = (first_step + j) mod n on its stance leg: a
    passive walker.gait.Gait without torque, a GaitSolution under
    ``torque_schedule(k)`` (held after T_k), each step to its own strike (at most
    3 T_k, as walker.spacetime.validate). Work bound: n_steps one-step
    integrations (a passive gait: one simulate call).
    """
    x = check_state(x0, "x0")
    n = len(gait.stance)
    if not 0 <= first_step < n:
        raise ValueError(f"first_step must be in [0, {n}), got {first_step!r}")
    if not hasattr(gait, "torque_schedule"):  # passive: one call; the legs alternate as the pattern's
        sim = simulate(gait.params, gait.slope, x, n_steps, first_stance=gait.stance[first_step])
        return sim.post_impact_states, sim.reason
    states = [x]
    for j in range(n_steps):
        k = (first_step + j) % n
        opts = SimulationOptions(max_step_time=3.0 * float(gait.step_periods[k]))
        sim = simulate(gait.params, gait.slope, states[-1], 1, torque=gait.torque_schedule(k), options=opts,
                       first_stance=gait.stance[k])
        if not sim.ok:
            return np.array(states), f"step {j}: {sim.status}: {sim.reason}"
        states.append(sim.post_impact_states[1])
    return np.array(states), ""


def analytic_decay(gait: Any, angle: float, n_steps: int = 60, first_step: int = 0,
                   cycle: np.ndarray | None = None) -> DecayFit:
    """The fitted decay rate of the analytic model's open-loop walk (``open_loop_walk``)
    started ``angle`` [rad] off the gait (``perturbed_state`` of pattern step
    ``first_step``'s state), by ``walk_decay``: against the walk's own cycle unless
    ``cycle`` (n, 4) is given (or the walk fell: then against ``cycle_states``).
    The default 60 steps take a 0.5 deg offset of a 0.58 gait to CVODES's floor
    (0.58^40 x 1e-2 ~ 1e-11) and leave a third at it; a slower decay needs more
    (0.8: about 150).
    """
    ref = cycle_states(gait)
    x0 = perturbed_state(gait.params, gait.slope, ref[first_step], angle, gait.stance[first_step])
    states, why = open_loop_walk(gait, x0, n_steps, first_step)
    return walk_decay(states, ref, deviation_weights(gait.params), first_step, completed=not why, cycle=cycle)
