"""Period-one passive gaits: the case n = 1 of walker.gait, and slope continuation.

The stride function P maps a post-impact state x_k to the next post-impact state
x_{k+1} = Delta(Phi(x_k, T(x_k))): the swing flow Phi until the first foot strike at
T(x_k), then the impact map Delta (paper: Forward-Integration Model; the paper calls
the step a "stride"). A gait is a fixed point x* = P(x*); its Floquet multipliers
are the eigenvalues of dP/dx = D Delta (I - f g_x / (g_x f)) dPhi/dx0 at x*.
Newton, the exact (variational flow and saltation) and FD multipliers, and the cold
search for the long- and short-period gaits are walker.gait's, for one step; this
module keeps the one-step names and adds the continuation in slope
(``continue_slope``) and the gait classification of long simulations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from walker import gait as _gait
from walker.gait import (
    Gait,
    NoLimitCycleError,
    PeriodicOrbit,
    _swing_half_period,
    find_gait,
    period_doubling_slope,
)
from walker.model import THETA_S
from walker.params import WalkerParams
from walker.simulate import check_finite, check_state

__all__ = [
    "LimitCycle",
    "NoLimitCycleError",
    "PeriodicOrbit",
    "SlopeSweep",
    "_flip_margin",
    "_swing_half_period",
    "classify_gait",
    "continue_slope",
    "find_limit_cycle",
    "finite_difference_jacobian",
    "period_doubling_slope",
    "stride_jacobian",
    "stride_map",
]


class LimitCycle(Gait):
    """A period-one passive gait: a walker.gait.Gait with one step.

    Besides Gait's attributes (``state`` (4,) post-impact fixed point
    (theta_S, theta_N, rate_S, rate_N) [rad, rad/s]; ``multipliers`` (4,) complex
    eigenvalues of dP/dx, sorted by decreasing modulus; ``jacobian`` (4, 4) dP/dx;
    ``slope`` [rad]; ``params``; ``gait`` "long" or "short"; ``newton_iterations``;
    ``residual`` [rad, rad/s, m]) it names the one step's figures.
    """

    @property
    def step_period(self) -> float:
        """Time between foot strikes [s] (the paper's "stride period")."""
        return float(self.step_periods[0])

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


def find_limit_cycle(
    params: WalkerParams,
    slope: float,
    guess: np.ndarray | Gait | None = None,
    *,
    gait: str = "long",
    step_period_guess: float | None = None,
) -> LimitCycle:
    """Period-one passive gait of the walker on a slope (``find_gait`` with one step).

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
    slope = check_finite(slope, "slope")
    if step_period_guess is not None and not (
        isinstance(step_period_guess, (int, float, np.integer, np.floating))
        and math.isfinite(step_period_guess)
        and step_period_guess > 0.0
    ):
        raise ValueError(f"step_period_guess must be a finite number > 0 [s] or None, got {step_period_guess!r}")
    if guess is not None and not isinstance(guess, Gait):
        # A bare post-impact state (4,); find_gait would read a (4,) array with one
        # step as z = (theta_S, rate_S, rate_N, T), so it is converted here.
        g = check_state(guess, "guess")
        if step_period_guess is None and slope > 0.0:
            _, step_period_guess = stride_map(params, slope, g)
        guess = None if step_period_guess is None else np.array([g[0], g[2], g[3], step_period_guess])
    return LimitCycle.of(find_gait(params, slope, 1, guess, gait=gait))


def _newton(z0: np.ndarray, p: np.ndarray, t_max: float):
    """walker.gait's Newton for one step with parameter vector p: (z, iterations,
    residual norm, dP/dx (4, 4) or None)."""
    z, iters, norm, ev = _gait._newton(z0, (p,), t_max)
    return z, iters, norm, None if ev is None else ev[2]


def stride_jacobian(params: WalkerParams, slope: float, state: np.ndarray, step_period: float) -> np.ndarray:
    """Exact (4, 4) Jacobian dP/dx of the stride map at a post-impact state (4,)
    whose first foot strike is at step_period [s] (walker.gait.gait_jacobian)."""
    return _gait.gait_jacobian(params, slope, state, [step_period])


def stride_map(params: WalkerParams, slope: float, state: np.ndarray) -> tuple[np.ndarray, float]:
    """P(state): next post-impact state (4,) and the step time [s], by hybrid
    simulation with event location. Raises NoLimitCycleError if the walker falls."""
    x, T = _gait.gait_map(params, slope, state, 1)
    return x, float(T[0])


def finite_difference_jacobian(params: WalkerParams, slope: float, state: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """(4, 4) Jacobian of the stride map by central differences (the paper's
    perturbation method): each perturbed state is simulated to its own foot strike."""
    return _gait.finite_difference_gait_jacobian(params, slope, state, 1, step)


def _flip_margin(lc: PeriodicOrbit) -> float:
    """walker.gait.flip_margin: min over real multipliers of (lambda + 1)."""
    return _gait.flip_margin(lc)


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
        cycles: (n,) the LimitCycle at each slope, None where none was found.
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


def continue_slope(params: WalkerParams, slopes: np.ndarray, *, locate_period_doubling: bool = True) -> SlopeSweep:
    """Long-period gait at each slope, each solve warm-started from its
    neighbour. A failed point is retried with the cold search and, failing that,
    recorded with its reason.

    Args:
        params: the walker (equal legs).
        slopes: (n,) slopes gamma [rad], positive downhill, solved in the order
            given (sort them for a smooth path).
        locate_period_doubling: also locate the slope [rad] where a multiplier
            crosses -1 between two neighbouring slopes (SlopeSweep.period_doubling_slope).

    Returns:
        SlopeSweep with arrays of shape (n,) ((n, 4) for the multipliers).
    """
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
