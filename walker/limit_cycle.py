"""Period-one limit cycles of the passive compass gait and their stability.

The stride function P maps a post-impact state x_k to the next post-impact state
x_{k+1} = Delta(Phi(x_k, T(x_k))): the swing flow Phi until the first foot strike at
T(x_k), then the impact map Delta (paper: Forward-Integration Model; the paper calls
the step a "stride"). A gait is a fixed point x* = P(x*); its Floquet multipliers
are the eigenvalues of dP/dx at x*.

* Newton's method on the section theta_N = -theta_S solves, in the unknowns
  z = (theta_S, rate_S, rate_N, T), guard(Phi(x0, T)) = 0 together with
  Delta(Phi(x0, T)) = x0 on the three free coordinates. The Jacobian comes from
  CVODES forward sensitivities through CasADi, so it is exact up to the
  integration tolerance.
* Exact multipliers use the same sensitivities with the saltation (time-to-impact)
  correction: dP/dx = D Delta (I - f g_x / (g_x f)) dPhi/dx0, evaluated at the
  pre-impact state (f the vector field, g the guard).
* The paper's perturbation method (central differences of P, each perturbed
  trajectory integrated to its own first foot strike) is offered for comparison.

Initial guesses come from the passive dynamics linearized about the upright
posture: for a trial step angle alpha and step time T the linear two-point problem
q(0) = (alpha, -alpha), q(T) = (-alpha, alpha) gives the rates. A few trials around
the swing leg's pendulum half period are polished by Newton; the long-period gait
(the one the paper studies) is the converged cycle with the longest step period,
the short-period gait the one with the shortest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
import scipy.linalg

from walker.model import THETA_S, NumericFunction, model, numeric
from walker.params import N_PARAMS, WalkerParams
from walker.simulate import SimulationOptions, check_finite, check_state, simulate

_FREE = [0, 2, 3]  # theta_S, rate_S, rate_N: the coordinates of the section


class NoLimitCycleError(RuntimeError):
    """Raised when no period-one passive gait is found for the given walker and slope."""


class PeriodicOrbit:
    """Stability of a fixed point of a return map; needs ``multipliers`` (complex
    eigenvalues of the map's Jacobian). Shared by LimitCycle and walker.stride.StrideCycle."""

    multipliers: np.ndarray

    @property
    def max_multiplier(self) -> float:
        """max |multiplier| [-]."""
        return float(np.max(np.abs(self.multipliers)))

    @property
    def stable(self) -> bool:
        """True when every |multiplier| < 1."""
        return self.max_multiplier < 1.0


@dataclass(frozen=True)
class LimitCycle(PeriodicOrbit):
    """A period-one passive gait.

    Attributes:
        state: (4,) post-impact fixed point (theta_S, theta_N, rate_S, rate_N) [rad, rad/s].
        step_period: time between foot strikes [s] (the paper's "stride period").
        multipliers: (4,) complex eigenvalues of dP/dx, sorted by decreasing modulus.
        jacobian: (4, 4) dP/dx at the fixed point.
        slope: gamma [rad].
        params: the walker.
        gait: "long" or "short" period gait.
        newton_iterations: iterations of the final Newton solve.
        residual: max |P(x*) - x*| on the free coordinates and |guard| [rad, rad/s, m].
    """

    state: np.ndarray
    step_period: float
    multipliers: np.ndarray
    jacobian: np.ndarray
    slope: float
    params: WalkerParams
    gait: str
    newton_iterations: int
    residual: float

    @property
    def step_angle(self) -> float:
        """theta_S+ [rad], half the inter-leg angle at foot strike."""
        return float(self.state[THETA_S])

    @property
    def step_length(self) -> float:
        """2 L sin(theta_S+) [m] (paper eq. 15, its "stride length")."""
        return 2.0 * self.params.leg_length * math.sin(self.step_angle)

    @property
    def speed(self) -> float:
        """Mean forward speed along the slope, step_length / step_period [m/s]."""
        return self.step_length / self.step_period


@cache
def _variational_flow(tol: float = 1e-12) -> NumericFunction:
    """(x0 (4,), T [s], p) -> (x(T) (4,), dx(T)/dx0 (4, 4)), built once.

    One CVODES integration of the swing ODE together with its variational
    equations Y' = A(x) Y, Y(0) = I, on time scaled to [0, 1]: exact first
    derivatives (to the integration tolerance) for one integration's cost.
    """
    m = model()
    x, Y = ca.SX.sym("x", 4), ca.SX.sym("Y", 4, 4)
    T, p = ca.SX.sym("T"), ca.SX.sym("p", N_PARAMS)
    zero = ca.DM.zeros(2)
    ode = ca.vertcat(T * m.dynamics(x, zero, p), ca.vec(T * (m.dynamics_jacobian(x, zero, p) @ Y)))
    dae = {"x": ca.vertcat(x, ca.vec(Y)), "p": ca.vertcat(T, p), "ode": ode}
    opts = {"abstol": tol, "reltol": tol, "linear_multistep_method": "adams", "disable_internal_warnings": True}
    F = ca.integrator("variational_flow", "cvodes", dae, 0.0, 1.0, opts)
    x0, Tm, pm = ca.MX.sym("x0", 4), ca.MX.sym("T"), ca.MX.sym("p", N_PARAMS)
    xf = F(x0=ca.vertcat(x0, ca.vec(ca.DM.eye(4))), p=ca.vertcat(Tm, pm))["xf"]
    return NumericFunction(ca.Function("variational", [x0, Tm, pm], [xf[:4], ca.reshape(xf[4:], 4, 4)]))


_SECTION = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # dx0/dz[:3]


def _stride_residual(z: np.ndarray, p: np.ndarray, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fixed-point problem in z = (theta_S, rate_S, rate_N, T).

    Returns the residual (4,) (strike_function(x-), Delta(x-) - x0 on the free
    coordinates, with x- = Phi(x0(z), T)), its Jacobian (4, 4) in z, and the
    stride map's Jacobian dP/dx0 (4, 4) at x0(z), with the saltation correction
    D (I - f g_x / (g_x f)) Y for the state-dependent strike time.
    """
    x0 = np.array([z[0], -z[0], z[1], z[2]])
    x_minus, Y = _variational_flow(tol)(x0, z[3], p)
    f = numeric("dynamics")(x_minus, np.zeros(2), p)
    grad = _strike_gradient()(x_minus, p)
    D = numeric("impact_jacobian")(x_minus, p)
    x_plus = numeric("impact")(x_minus, p)
    r = np.r_[numeric("strike_function")(x_minus, p), x_plus[_FREE] - x0[_FREE]]
    J = np.zeros((4, 4))
    J[0, :3] = grad @ Y @ _SECTION
    J[0, 3] = grad @ f
    J[1:, :3] = (D @ Y @ _SECTION)[_FREE] - _SECTION[_FREE]
    J[1:, 3] = (D @ f)[_FREE]
    dP = D @ (np.eye(4) - np.outer(f, grad) / float(grad @ f)) @ Y
    return r, J, dP


def _newton(
    z0: np.ndarray, p: np.ndarray, t_max: float, tol: float = 1e-11, max_iter: int = 25
) -> tuple[np.ndarray, int, float, np.ndarray | None]:
    """Damped Newton on the stride residual, with the step time kept in (0, t_max).

    Early iterations integrate at 1e-9, the last ones at 1e-12 (the loose flow
    costs about half as much and is accurate enough far from the root).
    Returns (z, iterations, residual norm, dP/dx at z); the norm is inf on failure.
    """
    z = np.array(z0, dtype=float)
    flow_tol = 1e-9
    rate_cap = 6.0 * math.sqrt(p[1] / p[4])  # passive gaits stay below about 1 sqrt(g/L)
    if np.max(np.abs(z[1:3])) >= rate_cap:
        return z, 0, math.inf, None

    def evaluate(zz: np.ndarray):
        try:
            return _stride_residual(zz, p, flow_tol)
        except RuntimeError:  # CVODES gave up on a wild trial state
            return np.full(4, math.inf), None, None

    r, J, dP = evaluate(z)
    norm = float(np.max(np.abs(r)))
    for it in range(1, max_iter + 1):
        if not np.isfinite(norm) or not np.all(np.isfinite(J)):
            return z, it, math.inf, None
        if norm < 1e-7 and flow_tol > 1e-12:
            flow_tol = 1e-12
            r, J, dP = evaluate(z)
            norm = float(np.max(np.abs(r)))
        if norm < tol and flow_tol == 1e-12:
            return z, it, norm, dP
        try:
            dz = np.linalg.solve(J, -r)
        except np.linalg.LinAlgError:
            return z, it, math.inf, None
        step = 1.0
        while step > 1e-3:
            zn = z + step * dz
            # Keep trial points physical: step time positive and bounded, angles below
            # 80 deg, rates below 6 sqrt(g/L). Wild trials only waste integrations, and
            # CVODES prints its inputs to stderr when one gives up.
            if 0.1 * z[3] < zn[3] < t_max and abs(zn[0]) < 1.4 and np.max(np.abs(zn[1:3])) < rate_cap:
                rn, Jn, dPn = evaluate(zn)
                nn = float(np.max(np.abs(rn)))
                if np.isfinite(nn) and (nn < (1.0 - 1e-4 * step) * norm or nn < tol):
                    break
            step *= 0.5
        else:
            return z, it, norm, None
        z, r, J, dP, norm = zn, rn, Jn, dPn, nn
        if it >= 8 and norm > 1e-3:  # not converging: give up on this trial early
            return z, it, norm, None
    return z, max_iter, norm, None


def _swing_half_period(params: WalkerParams) -> float:
    """Half period [s] of the swing leg's small oscillation with the stance leg
    upright on level ground, from the linearized dynamics."""
    m = model()
    A = np.array(m.dynamics_jacobian(np.zeros(4), np.zeros(2), params.vector(0.0)))
    omega = float(np.max(np.abs(np.linalg.eigvals(A).imag)))
    return math.pi / omega


def _linear_guesses(params: WalkerParams, slope: float, t_factors: tuple[float, ...]) -> list[np.ndarray]:
    """Trial z = (alpha, rate_S, rate_N, T) from the dynamics linearized about the
    upright posture on the slope: for each step time T = factor * half period and
    step angle alpha, the rates solve q(0) = (alpha, -alpha), q(T) = (-alpha, alpha)."""
    m = model()
    p = params.vector(slope)
    A = np.array(m.dynamics_jacobian(np.zeros(4), np.zeros(2), p))
    b = np.array(m.dynamics(np.zeros(4), np.zeros(2), p)).ravel()
    half_period = _swing_half_period(params)
    aug = np.zeros((5, 5))
    aug[:4, :4] = A
    aug[:4, 4] = b
    guesses = []
    # Step angles scale like slope^(1/3) at small slopes (Garcia et al. 1998).
    scale = abs(slope) ** (1.0 / 3.0)
    for t_factor in t_factors:
        T = t_factor * half_period
        E = scipy.linalg.expm(aug * T)
        Phi, c = E[:4, :4], E[:4, 4]
        for a_factor in (1.0, 0.6, 1.6):
            alpha = min(a_factor * scale, 1.0)
            q0 = np.array([alpha, -alpha])
            # q(T) = Phi_qq q0 + Phi_qv v0 + c_q = -q0, solved for v0.
            try:
                v0 = np.linalg.solve(Phi[:2, 2:], -q0 - Phi[:2, :2] @ q0 - c[:2])
            except np.linalg.LinAlgError:
                continue
            guesses.append(np.array([alpha, v0[0], v0[1], T]))
    return guesses


def stride_jacobian(params: WalkerParams, slope: float, state: np.ndarray, step_period: float) -> np.ndarray:
    """Exact (4, 4) Jacobian dP/dx of the stride map at a post-impact state (4,)
    whose first foot strike is at step_period [s] (CVODES variational equations
    and the saltation correction for the state-dependent strike time)."""
    x0 = np.asarray(state, dtype=float)
    p = params.vector(slope)
    x_minus, Y = _variational_flow()(x0, float(step_period), p)
    f = numeric("dynamics")(x_minus, np.zeros(2), p)
    grad = _strike_gradient()(x_minus, p)
    D = numeric("impact_jacobian")(x_minus, p)
    return D @ (np.eye(4) - np.outer(f, grad) / float(grad @ f)) @ Y


@cache
def _strike_gradient() -> NumericFunction:
    x, p = ca.SX.sym("x", 4), ca.SX.sym("p", N_PARAMS)
    return NumericFunction(ca.Function("strike_gradient", [x, p], [ca.gradient(model().strike_function(x, p), x)]))


def stride_map(params: WalkerParams, slope: float, state: np.ndarray) -> tuple[np.ndarray, float]:
    """P(state): next post-impact state (4,) and the step time [s], by hybrid
    simulation with event location. Raises NoLimitCycleError if the walker falls."""
    sim = simulate(params, slope, state, 1)
    if not sim.ok:
        raise NoLimitCycleError(f"stride map undefined: {sim.reason}")
    return sim.post_impact_states[1], float(sim.strike_times[0])


def finite_difference_jacobian(params: WalkerParams, slope: float, state: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """(4, 4) Jacobian of the stride map by central differences (the paper's
    perturbation method): each perturbed state is simulated to its own foot strike."""
    J = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = step
        xp, _ = stride_map(params, slope, state + e)
        xm, _ = stride_map(params, slope, state - e)
        J[:, j] = (xp - xm) / (2.0 * step)
    return J


def _sorted_eigenvalues(J: np.ndarray) -> np.ndarray:
    ev = np.linalg.eigvals(J)
    return ev[np.lexsort((ev.imag, -np.abs(ev).round(12)))]


def find_limit_cycle(
    params: WalkerParams,
    slope: float,
    guess: np.ndarray | LimitCycle | None = None,
    *,
    gait: str = "long",
    step_period_guess: float | None = None,
) -> LimitCycle:
    """Period-one passive gait of the walker on a slope.

    Args:
        params: walker parameters.
        slope: gamma [rad], > 0 downhill. A passive gait needs a downhill slope.
        guess: optional post-impact state (4,) or a neighbouring LimitCycle, for
            continuation. Without it, trial states from the linearized dynamics
            are polished and the requested gait is picked among the cycles found.
        gait: "long" (default; the stable gait at small slopes that the paper
            studies) or "short" (the short-period gait). Used without a guess.
        step_period_guess: step time [s] that goes with ``guess`` (needed when the
            guess is a bare state; a LimitCycle carries its own).

    Returns:
        LimitCycle with exact multipliers.

    Raises:
        NoLimitCycleError: no period-one gait was found (for example on a level or
            uphill slope, where a passive walker has no energy source); CVODES
            failures on trial states count as trials that found nothing.
        ValueError: bad input, named in the message: a non-finite slope or guess,
            a non-positive step_period_guess, an unknown gait.

    Work bound: at most 8 cold trials plus one slope continuation, each a
    Newton search of at most 25 iterations of one integrated step.
    """
    if gait not in ("long", "short"):
        raise ValueError(f"gait must be 'long' or 'short', got {gait!r}")
    check_finite(slope, "slope")
    if step_period_guess is not None and not (math.isfinite(step_period_guess) and step_period_guess > 0.0):
        raise ValueError(f"step_period_guess must be a finite number > 0 [s] or None, got {step_period_guess!r}")
    if guess is not None and not isinstance(guess, LimitCycle):
        guess = check_state(guess, "guess")
    slope = float(slope)
    if not slope > 0.0:
        raise NoLimitCycleError(
            f"no passive gait at slope {math.degrees(slope):.3g} deg: a passive walker needs a "
            "downhill slope (slope > 0) to replace the energy lost at foot strike"
        )
    if slope >= math.pi / 2:
        raise ValueError(f"slope must be below 90 deg, got {math.degrees(slope):.3g} deg")
    p = params.vector(slope)
    half_period = _swing_half_period(params)
    t_max = 4.0 * half_period
    if guess is not None:
        if isinstance(guess, LimitCycle):
            z0 = np.r_[guess.state[_FREE], guess.step_period]
        else:
            g = np.asarray(guess, dtype=float).reshape(4)
            T0 = step_period_guess
            if T0 is None:
                _, T0 = stride_map(params, slope, g)
            z0 = np.r_[g[_FREE], T0]
        candidates = [z0]
        t_max = max(t_max, 2.0 * z0[3])
    else:
        # Long steps end after the swing leg has peaked, so try step times above
        # its pendulum half period first; short steps below it.
        factors = (1.2, 1.1, 1.3, 1.45, 1.6, 0.9, 0.8, 0.7) if gait == "long" else (0.9, 0.8, 0.7, 1.1, 1.2, 1.3)
        candidates = _linear_guesses(params, slope, factors)
    seen: list[str] = []
    # The most plausible trials first (6 of them: step times 1.2 and 1.1 half
    # periods); then, for the long gait, the slope continuation; then the rest.
    head, tail = (candidates[:6], candidates[6:]) if guess is None and gait == "long" else (candidates, [])
    hit = _first_gait(params, slope, head, p, t_max, gait, guess is not None, seen)
    if hit is None and guess is None and gait == "long":
        hit = _continuation_search(params, slope, t_max, seen)
    if hit is None and tail:
        hit = _first_gait(params, slope, tail, p, t_max, gait, False, seen)
    if hit is None:
        found = ", ".join(sorted(set(seen))) or "none"
        raise NoLimitCycleError(
            f"no {gait}-period passive gait found for {params} at slope {math.degrees(slope):.4g} deg "
            f"(cycles found: {found})"
        )
    z, iters, norm, J, gait = hit
    state = np.array([z[0], -z[0], z[1], z[2]])
    return LimitCycle(
        state=state,
        step_period=float(z[3]),
        multipliers=_sorted_eigenvalues(J),
        jacobian=J,
        slope=slope,
        params=params,
        gait=gait,
        newton_iterations=iters,
        residual=norm,
    )


def _first_gait(params, slope, candidates, p, t_max, gait, any_gait, seen):
    """Newton from each candidate in turn; (z, iterations, residual, dP/dx, kind) of
    the first valid gait of the requested kind (any valid kind if any_gait), else None."""
    for z0 in candidates:
        z, iters, norm, J = _newton(z0, p, t_max)
        if norm >= 1e-9 or J is None:
            continue
        kind = _classify(params, slope, z)
        seen.append(kind)
        if kind == gait or (any_gait and kind in ("long", "short")):
            return z, iters, norm, J, kind
    return None


def _continuation_search(params: WalkerParams, slope: float, t_max: float, seen: list[str]):
    """Fallback of the cold search: the long gait at a shallow slope, where the
    linearized guesses are good, continued in slope up to the target (the
    long-period gait branch grows out of the upright posture as the slope
    goes to zero, Garcia et al. 1998)."""
    factors = (1.2, 1.1, 1.3, 1.45, 1.6, 0.9, 0.8, 0.7)
    previous = None
    for s in np.linspace(slope / 8.0, slope, 8):
        p = params.vector(s)
        if previous is None:
            hit = _first_gait(params, s, _linear_guesses(params, s, factors), p, t_max, "long", False, [])
        else:
            hit = _first_gait(params, s, [previous], p, t_max, "long", False, [])
        if hit is None:
            if previous is not None:
                seen.append("lost in slope continuation")
                return None
            continue
        previous = hit[0]
    return hit


def _classify(params: WalkerParams, slope: float, z: np.ndarray) -> str:
    """ "long" or "short" if z is a valid gait, else "invalid".

    Valid: the Newton strike is the first foot strike of the simulated trajectory
    (no earlier strike, no fall on the way). A long step ends with the swing leg
    swinging back after its peak (rate_N < 0 at strike), a short step while it
    still swings forward: the paper's long-step and short-step behaviours.
    """
    if not (0.0 < z[0] < math.pi / 2 and z[3] > 0):
        return "invalid"
    state = np.array([z[0], -z[0], z[1], z[2]])
    sim = simulate(params, slope, state, 1, options=SimulationOptions(max_step_time=1.5 * z[3]))
    if not (sim.ok and abs(sim.strike_times[0] - z[3]) < 1e-7 * max(1.0, z[3])):
        return "invalid"
    return "long" if sim.pre_impact_states[0, 3] < 0.0 else "short"


@dataclass(frozen=True)
class SlopeSweep:
    """Period-one passive gaits along a list of slopes (slope continuation).

    All arrays have shape (n,) (multipliers (n, 4)); entries where no gait was
    found are NaN with ``found`` False.

    Attributes:
        slopes: gamma [rad].
        found: a gait was found at the slope.
        step_angle: theta_S+ [rad].
        step_length: 2 L sin(theta_S+) [m] (paper eq. 15, "stride length").
        step_period: [s] (paper: "stride period").
        rate_stance, rate_swing: post-impact rates [rad/s].
        speed: step_length / step_period [m/s].
        max_multiplier: max |multiplier| [-].
        multipliers: (n, 4) complex.
        period_doubling_slope: slope [rad] where a multiplier passes through -1
            (the period-one gait loses stability to a period-two gait), NaN if
            none in the range.
        failures: (slope [rad], reason) for every slope without a gait.
    """

    slopes: np.ndarray
    found: np.ndarray
    step_angle: np.ndarray
    step_length: np.ndarray
    step_period: np.ndarray
    rate_stance: np.ndarray
    rate_swing: np.ndarray
    speed: np.ndarray
    max_multiplier: np.ndarray
    multipliers: np.ndarray
    period_doubling_slope: float
    failures: tuple[tuple[float, str], ...]
    cycles: tuple[LimitCycle | None, ...]


def _flip_margin(lc: LimitCycle) -> float:
    """min over real multipliers of (lambda + 1): negative once one is below -1."""
    real = lc.multipliers[np.abs(lc.multipliers.imag) < 1e-9].real
    return float(np.min(real) + 1.0) if len(real) else math.inf


def continue_slope(params: WalkerParams, slopes: np.ndarray, *, locate_period_doubling: bool = True) -> SlopeSweep:
    """Long-period gait at each slope [rad], each solve warm-started from its
    neighbour (ordered as given; sort them for a smooth path). A failed point is
    retried with the cold search and, failing that, recorded with its reason."""
    slopes = np.asarray(slopes, dtype=float)
    cycles: list[LimitCycle | None] = []
    failures: list[tuple[float, str]] = []
    previous: LimitCycle | None = None
    for slope in slopes:
        lc = None
        if previous is not None:
            try:
                lc = find_limit_cycle(params, slope, guess=previous)
                if lc.gait != "long":
                    lc = None
            except (NoLimitCycleError, RuntimeError):
                lc = None
        if lc is None:
            try:
                lc = find_limit_cycle(params, slope)
            except NoLimitCycleError as err:
                failures.append((float(slope), str(err)))
        cycles.append(lc)
        previous = lc or previous

    def column(fn) -> np.ndarray:
        return np.array([fn(c) if c is not None else math.nan for c in cycles])

    multipliers = np.array([c.multipliers if c is not None else np.full(4, np.nan + 0j) for c in cycles])
    pd_slope = math.nan
    if locate_period_doubling:
        for a, b, ca_, cb in zip(slopes[:-1], slopes[1:], cycles[:-1], cycles[1:]):
            if ca_ is not None and cb is not None and _flip_margin(ca_) > 0 >= _flip_margin(cb):
                pd_slope = period_doubling_slope(params, a, b, ca_)
                break
    return SlopeSweep(
        slopes=slopes,
        found=np.array([c is not None for c in cycles]),
        step_angle=column(lambda c: c.step_angle),
        step_length=column(lambda c: c.step_length),
        step_period=column(lambda c: c.step_period),
        rate_stance=column(lambda c: c.state[2]),
        rate_swing=column(lambda c: c.state[3]),
        speed=column(lambda c: c.speed),
        max_multiplier=column(lambda c: c.max_multiplier),
        multipliers=multipliers,
        period_doubling_slope=pd_slope,
        failures=tuple(failures),
        cycles=tuple(cycles),
    )


def period_doubling_slope(
    params: WalkerParams, lo: float, hi: float, cycle_lo: LimitCycle | None = None, tol: float = 1e-7
) -> float:
    """Slope [rad] in [lo, hi] where a multiplier of the long-period gait passes
    through -1 (bisection with continuation; the flip margin must change sign)."""
    lc_lo = cycle_lo or find_limit_cycle(params, lo)
    if _flip_margin(lc_lo) <= 0:
        raise ValueError(f"the gait is already past period doubling at {math.degrees(lo):.4g} deg")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lc = find_limit_cycle(params, mid, guess=lc_lo)
        if _flip_margin(lc) > 0:
            lo, lc_lo = mid, lc
        else:
            hi = mid
    return 0.5 * (lo + hi)


def classify_gait(post_impact_states: np.ndarray, tol: float = 1e-6, window: int = 8) -> str:
    """ "period-1", "period-2", "period-4" or "other" from the last post-impact
    states (n, 4) of a long simulation (the paper's remark on bifurcation).

    A gait is period-k when x_{j+k} = x_j to ``tol`` over the last ``window``
    steps while no shorter period fits.
    """
    x = np.asarray(post_impact_states)
    for k in (1, 2, 4):
        if len(x) < window + k:
            break
        tail = x[-(window + k) :]
        if np.max(np.abs(tail[k:] - tail[:-k])) < tol:
            return f"period-{k}"
    return "other"
