"""Two-step (stride) limit cycles: asymmetric walkers and period-2 gaits.

A stride is two steps: one on the ``first_stance`` leg (the other leg swings and
strikes), then one on the other leg. The stride map P2 takes the post-impact
state at the start of the first step to the post-impact state two strikes later,

    x2 = Delta_2(Phi_2(Delta_1(Phi_1(x0, T1)), T2)),

where step k uses the parameter vector with its own stance leg in the stance triple
(``AsymmetricWalkerParams.vector(slope, stance)``) and its impact map
(``walker.model`` swaps the leg triples for the post-impact momenta). For equal legs
P2 = P o P, the square of walker.limit_cycle's one-step map.

Section. Just after a strike both feet are on the slope, so the hip is at the
same height above both: L_S cos(theta_S) = L_N cos(theta_N), theta_N < 0 (the
trailing leg behind). For equal legs this is theta_N = -theta_S. Newton works on
this section in z = (theta_S, rate_S, rate_N, T1, T2) with the residual

    (strike_1(x1-), strike_2(x2-), x2+ - x0 on (theta_S, rate_S, rate_N)),

and its exact Jacobian from the CVODES variational flow of walker.limit_cycle.
The multipliers are the eigenvalues of dP2/dx0 = D2 S2 Y2 D1 S1 Y1 (Y the
variational flow, S = I - f g_x / (g_x f) the saltation correction for the
state-dependent strike time, D the impact Jacobian), and by central differences of
the simulated stride map for comparison.

Finding a cycle without a guess: the symmetric "mean" walker (both legs the mean
of the two) has the one-step long-period gait of walker.limit_cycle; a homotopy in
the legs from it to the actual walker, each stage warm-started from the last,
follows the gait. If the homotopy fails, the error says how far it got.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from walker.limit_cycle import (
    LimitCycle,
    NoLimitCycleError,
    PeriodicOrbit,
    _sorted_eigenvalues,
    _strike_gradient,
    _swing_half_period,
    _variational_flow,
    find_limit_cycle,
)
from walker.model import RATE_N, RATE_S, THETA_N, THETA_S, numeric
from walker.params import LEGS, AsymmetricWalkerParams, LegParams, WalkerParams, as_asymmetric
from walker.simulate import SimulationOptions, check_finite, simulate

_FREE = [THETA_S, RATE_S, RATE_N]


def symmetry_index(left: float, right: float) -> float:
    """Symmetry index 2 (left - right) / (left + right) [-]: 0 for a symmetric gait,
    > 0 when the left value is larger (multiply by 100 for the percent form)."""
    return 2.0 * (left - right) / (left + right)


class TwoStepGait:
    """Per-side views of a two-step gait. Needs ``stance`` (stance leg of step k),
    ``step_periods`` (2,) [s] and ``step_lengths`` (2,) [m]; shared by StrideCycle
    and walker.spacetime_stride.StrideSolution."""

    stance: tuple[str, str]
    step_periods: np.ndarray
    step_lengths: np.ndarray

    @property
    def stride_period(self) -> float:
        """T1 + T2 [s]."""
        return float(np.sum(self.step_periods))

    @property
    def stride_length(self) -> float:
        """Sum of the two step lengths [m] (distance a foot moves per stride)."""
        return float(np.sum(self.step_lengths))

    @property
    def speed(self) -> float:
        """Mean speed along the slope, stride length / stride period [m/s]."""
        return self.stride_length / self.stride_period

    def _step_of_swing(self, side: str) -> int:
        """Index of the step on which ``side`` swings."""
        return self.stance.index(AsymmetricWalkerParams.other(side))

    def step_length_of(self, side: str) -> float:
        """Step length [m] of the step on which leg ``side`` swings and strikes."""
        return float(self.step_lengths[self._step_of_swing(side)])

    def step_period_of(self, side: str) -> float:
        """Step period [s] of the step on which leg ``side`` swings (it is that
        leg's swing time and the other leg's stance time)."""
        return float(self.step_periods[self._step_of_swing(side)])


@dataclass(frozen=True)
class StrideCycle(TwoStepGait, PeriodicOrbit):
    """A two-step (stride) passive gait. Index k = 0, 1 is the step number.

    "Left step" means the step on which the left leg swings and strikes (the right
    leg is the stance leg), as in gait analysis: its step length is the distance
    from the right foot to the left foot at left foot strike.

    Attributes:
        state: (4,) post-impact fixed point of the stride map at the start of step 0
            (theta_S, theta_N, rate_S, rate_N) [rad, rad/s], stance leg stance[0].
        states: (2, 4) post-impact state at the start of each step [rad, rad/s].
        pre_impact_states: (2, 4) state just before each strike [rad, rad/s].
        step_periods: (2,) time of each step [s] (the paper's "stride period").
        step_lengths: (2,) distance between the feet along the slope at each
            strike [m] (paper eq. 15 "stride length" for equal legs).
        stance: stance leg of each step, ("left", "right") or ("right", "left").
        multipliers: (4,) complex eigenvalues of dP2/dx0, sorted by decreasing modulus.
        jacobian: (4, 4) exact dP2/dx0.
        slope: gamma [rad].
        params: the walker.
        newton_iterations: iterations of the final Newton solve.
        residual: max |residual| at the solution [rad, rad/s].
    """

    state: np.ndarray
    states: np.ndarray
    pre_impact_states: np.ndarray
    step_periods: np.ndarray
    step_lengths: np.ndarray
    stance: tuple[str, str]
    multipliers: np.ndarray
    jacobian: np.ndarray
    slope: float
    params: AsymmetricWalkerParams
    newton_iterations: int
    residual: float

    @property
    def step_length_symmetry_index(self) -> float:
        """symmetry_index(left step length, right step length) [-]."""
        return symmetry_index(self.step_length_of("left"), self.step_length_of("right"))

    @property
    def step_period_symmetry_index(self) -> float:
        """symmetry_index(left step period, right step period) [-]."""
        return symmetry_index(self.step_period_of("left"), self.step_period_of("right"))

    def asymmetry(self) -> dict[str, float]:
        """Flat asymmetry metrics: step lengths [m], step periods [s], symmetry indices [-]."""
        return {
            "step_length_left_m": self.step_length_of("left"),
            "step_length_right_m": self.step_length_of("right"),
            "step_period_left_s": self.step_period_of("left"),
            "step_period_right_s": self.step_period_of("right"),
            "step_length_symmetry_index": self.step_length_symmetry_index,
            "step_period_symmetry_index": self.step_period_symmetry_index,
        }


def section_state(theta_s: float, rate_s: float, rate_n: float, p: np.ndarray) -> tuple[np.ndarray, float]:
    """Post-impact state (4,) on the section L_S cos(theta_S) = L_N cos(theta_N),
    theta_N < 0, for a parameter vector p (PARAM_NAMES layout), and d theta_N /
    d theta_S there. Raises ValueError when the swing foot cannot reach the slope
    (L_S cos(theta_S) > L_N)."""
    L_s, L_n = float(p[4]), float(p[7])
    if L_s == L_n:
        return np.array([theta_s, -theta_s, rate_s, rate_n]), -1.0
    c = L_s * math.cos(theta_s) / L_n
    if not -1.0 < c < 1.0:
        raise ValueError(f"no post-impact posture with theta_S = {theta_s:.4g} rad: L_S cos(theta_S) / L_N = {c:.6g}")
    theta_n = -math.acos(c)
    return np.array([theta_s, theta_n, rate_s, rate_n]), L_s * math.sin(theta_s) / (L_n * math.sin(theta_n))


def _saltation_step(x0: np.ndarray, T: float, p: np.ndarray, tol: float):
    """One passive step from x0 for T [s]: (x_minus, Y, f, strike gradient, D, x_plus)."""
    x_minus, Y = _variational_flow(tol)(x0, T, p)
    f = numeric("dynamics")(x_minus, np.zeros(2), p)
    grad = _strike_gradient()(x_minus, p)
    D = numeric("impact_jacobian")(x_minus, p)
    x_plus = numeric("impact")(x_minus, p)
    return x_minus, Y, f, grad, D, x_plus


def _residual(z: np.ndarray, ps: tuple[np.ndarray, np.ndarray], tol: float):
    """Residual (5,), its Jacobian (5, 5) in z = (theta_S, rate_S, rate_N, T1, T2),
    the stride-map Jacobian dP2/dx0 (4, 4), and the per-step (x_plus, x_minus)."""
    x0, dtn = section_state(z[0], z[1], z[2], ps[0])
    S = np.zeros((4, 3))
    S[THETA_S, 0], S[THETA_N, 0], S[RATE_S, 1], S[RATE_N, 2] = 1.0, dtn, 1.0, 1.0
    x1m, Y1, f1, g1, D1, x1p = _saltation_step(x0, z[3], ps[0], tol)
    x2m, Y2, f2, g2, D2, x2p = _saltation_step(x1p, z[4], ps[1], tol)
    strike = numeric("strike_function")
    r = np.r_[strike(x1m, ps[0]), strike(x2m, ps[1]), x2p[_FREE] - x0[_FREE]]
    # Linearization: dx1- = Y1 S dz + f1 dT1; dx2- = Y2 D1 dx1- + f2 dT2.
    d1 = np.hstack([Y1 @ S, f1[:, None], np.zeros((4, 1))])
    d2 = Y2 @ D1 @ d1
    d2[:, 4] += f2
    J = np.zeros((5, 5))
    J[0] = g1 @ d1
    J[1] = g2 @ d2
    J[2:] = (D2 @ d2)[_FREE]
    J[2:, :3] -= S[_FREE]
    sal1 = np.eye(4) - np.outer(f1, g1) / float(g1 @ f1)
    sal2 = np.eye(4) - np.outer(f2, g2) / float(g2 @ f2)
    dP = D2 @ sal2 @ Y2 @ D1 @ sal1 @ Y1
    return r, J, dP, (x0, x1p), (x1m, x2m)


def _newton(z0: np.ndarray, ps: tuple[np.ndarray, np.ndarray], t_max: float, tol: float = 1e-11, max_iter: int = 30):
    """Damped Newton on the stride residual; loose flow (1e-9) far from the root,
    1e-12 near it. Returns (z, iterations, norm, evaluation at z) or norm inf."""
    z = np.array(z0, dtype=float)
    flow_tol = 1e-9
    rate_cap = 6.0 * math.sqrt(ps[0][1] / min(ps[0][4], ps[0][7]))

    def evaluate(zz: np.ndarray):
        try:
            out = _residual(zz, ps, flow_tol)
        except (RuntimeError, ValueError):  # CVODES gave up, or no posture on the section
            return None, math.inf
        norm = float(np.max(np.abs(out[0])))
        return (out, norm) if np.isfinite(norm) and np.all(np.isfinite(out[1])) else (None, math.inf)

    ev, norm = evaluate(z)
    for it in range(1, max_iter + 1):
        if ev is None:
            return z, it, math.inf, None
        if norm < 1e-7 and flow_tol > 1e-12:
            flow_tol = 1e-12
            ev, norm = evaluate(z)
            if ev is None:
                return z, it, math.inf, None
        if norm < tol and flow_tol == 1e-12:
            return z, it, norm, ev
        try:
            dz = np.linalg.solve(ev[1], -ev[0])
        except np.linalg.LinAlgError:
            return z, it, math.inf, None
        step = 1.0
        while step > 1e-3:
            zn = z + step * dz
            if (
                0.1 * min(z[3], z[4]) < min(zn[3], zn[4])
                and max(zn[3], zn[4]) < t_max
                and abs(zn[0]) < 1.4
                and np.max(np.abs(zn[1:3])) < rate_cap
            ):
                evn, nn = evaluate(zn)
                if evn is not None and (nn < (1.0 - 1e-4 * step) * norm or nn < tol):
                    break
            step *= 0.5
        else:
            return z, it, norm, None
        z, ev, norm = zn, evn, nn
        if it >= 10 and norm > 1e-3:
            return z, it, norm, None
    return z, max_iter, norm, None


def _mean_walker(params: AsymmetricWalkerParams) -> WalkerParams:
    """The symmetric walker whose legs are the mean of the two legs."""
    a, b = params.left, params.right
    return WalkerParams(
        mass_ratio=0.5 * (a.mass_ratio + b.mass_ratio),
        mass_distribution=0.5 * (a.mass_distribution + b.mass_distribution),
        leg_length=0.5 * (a.leg_length + b.leg_length),
        hip_mass=params.hip_mass,
        gravity=params.gravity,
    )


def _blend(params: AsymmetricWalkerParams, s: float) -> AsymmetricWalkerParams:
    """Walker a fraction s in [0, 1] of the way from the mean walker to params."""
    mean = _mean_walker(params)

    def leg(target: LegParams) -> LegParams:
        return LegParams(
            mass_ratio=(1 - s) * mean.mass_ratio + s * target.mass_ratio,
            mass_distribution=(1 - s) * mean.mass_distribution + s * target.mass_distribution,
            leg_length=(1 - s) * mean.leg_length + s * target.leg_length,
        )

    return AsymmetricWalkerParams(leg(params.left), leg(params.right), params.hip_mass, params.gravity)


def _vectors(params: AsymmetricWalkerParams, slope: float, first_stance: str) -> tuple[np.ndarray, np.ndarray]:
    return params.vector(slope, first_stance), params.vector(slope, params.other(first_stance))


def _guess_z(guess, params: AsymmetricWalkerParams, slope: float, first_stance: str) -> np.ndarray:
    """z0 (5,) from a StrideCycle, a LimitCycle, a z array (5,) or a state (4,)."""
    if isinstance(guess, StrideCycle):
        return np.r_[guess.state[_FREE], guess.step_periods]
    if isinstance(guess, LimitCycle):
        return np.r_[guess.state[_FREE], guess.step_period, guess.step_period]
    try:
        g = np.asarray(guess, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"guess must be a StrideCycle, LimitCycle, z (5,) or state (4,), got {guess!r}") from None
    if g.shape in ((4,), (5,)) and not np.all(np.isfinite(g)):
        raise ValueError(f"guess must be finite numbers, got {g!r}")
    if g.shape == (5,):
        if not (g[3] > 0.0 and g[4] > 0.0):
            raise ValueError(f"guess z (5,) must have positive step times T1, T2 [s], got {g!r}")
        return g
    if g.shape == (4,):
        sim = simulate(params, slope, g, 2, first_stance=first_stance)
        if not sim.ok:
            raise NoLimitCycleError(f"the guessed state does not complete a stride: {sim.reason}")
        return np.r_[g[_FREE], sim.step_periods]
    raise ValueError(f"guess must be a StrideCycle, LimitCycle, z (5,) or state (4,), got shape {g.shape}")


def _solve(
    params: AsymmetricWalkerParams, slope: float, z0: np.ndarray, first_stance: str, t_max: float
) -> StrideCycle | None:
    """Newton from z0, then the validity check (the Newton strikes are the first
    strikes of the simulated stride); None if either fails."""
    ps = _vectors(params, slope, first_stance)
    z, iters, norm, ev = _newton(z0, ps, t_max)
    if ev is None or norm >= 1e-9 or not 0.0 < z[0] < math.pi / 2:
        return None
    _, _, dP, posts, pres = ev
    sim = simulate(
        params,
        slope,
        posts[0],
        2,
        options=SimulationOptions(max_step_time=1.5 * max(z[3], z[4])),
        first_stance=first_stance,
    )
    if not (sim.ok and np.all(np.abs(sim.step_periods - z[3:]) < 1e-7 * max(1.0, z[3]))):
        return None
    points = numeric("points")
    lengths = np.array([points(xm[:2], pk)[3][0] for xm, pk in zip(pres, ps)])
    return StrideCycle(
        state=posts[0],
        states=np.array(posts),
        pre_impact_states=np.array(pres),
        step_periods=np.array(z[3:]),
        step_lengths=lengths,
        stance=(first_stance, params.other(first_stance)),
        multipliers=_sorted_eigenvalues(dP),
        jacobian=dP,
        slope=float(slope),
        params=params,
        newton_iterations=iters,
        residual=norm,
    )


def _period_two_guesses(lc: LimitCycle) -> list[np.ndarray]:
    """z0 (5,) off the one-step cycle along its flip eigenvector (multiplier < -1),
    at a few amplitudes, for the period-2 branch past period doubling."""
    ev, vecs = np.linalg.eig(lc.jacobian)
    flips = [i for i in range(4) if abs(ev[i].imag) < 1e-9 and ev[i].real < -1.0]
    if not flips:
        raise NoLimitCycleError(
            f"no period-2 branch: the one-step gait has no multiplier below -1 (multipliers {lc.multipliers})"
        )
    v = vecs[:, flips[0]].real
    v = v / np.max(np.abs(v[_FREE]))
    guesses = []
    for amp in (0.02, -0.02, 0.05, -0.05, 0.01, -0.01, 0.1, -0.1):
        # Half a period-2 oscillation: step 0 long, step 1 short (or vice versa).
        guesses.append(np.r_[lc.state[_FREE] + amp * v[_FREE], lc.step_period, lc.step_period])
    return guesses


def find_stride_cycle(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    guess: StrideCycle | LimitCycle | np.ndarray | None = None,
    *,
    first_stance: str = "left",
    period_two: bool = False,
    homotopy_stages: int = 4,
) -> StrideCycle:
    """Two-step passive gait (fixed point of the stride map) on a slope.

    Args:
        params: the walker; WalkerParams is the walker with equal legs.
        slope: gamma [rad], > 0 downhill.
        guess: optional StrideCycle or LimitCycle (continuation), z (5,) =
            (theta_S, rate_S, rate_N, T1, T2) [rad, rad/s, rad/s, s, s], or a
            post-impact state (4,) (step times from a simulated stride).
        first_stance: stance leg of step 0, "left" or "right".
        period_two: without a guess, look for the period-2 gait of a walker
            with equal legs past its period-doubling slope (Newton from the
            one-step gait displaced along its flip eigenvector; the period-1 gait,
            also a fixed point of the stride map, is rejected).
        homotopy_stages: initial number of stages of the leg homotopy from the
            mean walker (halved adaptively on failure) for unequal legs.

    Returns:
        StrideCycle with exact multipliers.

    Raises:
        NoLimitCycleError: no two-step gait was found; for unequal legs the message
            gives the fraction of the homotopy from the mean walker that was reached.
            CVODES failures on trial states count as trials that found nothing.
        ValueError: bad input, named in the message: a non-finite slope or guess,
            an unknown first_stance.

    Work bound: Newton searches of at most 30 iterations each, one per stage of
    the leg homotopy (a step is halved only until the bracket where the gait is
    lost is narrower than 1e-3 in fraction).
    """
    if first_stance not in LEGS:
        raise ValueError(f"first_stance must be 'left' or 'right', got {first_stance!r}")
    slope = check_finite(slope, "slope")
    if not slope > 0.0:
        raise NoLimitCycleError(f"no passive gait at slope {math.degrees(slope):.3g} deg: it needs a downhill slope")
    walker = as_asymmetric(params)
    mean = _mean_walker(walker)
    t_max = 4.0 * _swing_half_period(mean)
    if guess is not None:
        z0 = _guess_z(guess, walker, slope, first_stance)
        cycle = _solve(walker, slope, z0, first_stance, max(t_max, 2.0 * max(z0[3], z0[4])))
        if cycle is None:
            raise NoLimitCycleError(
                f"Newton from the guess found no valid two-step gait at {math.degrees(slope):.4g} deg"
            )
        return cycle
    lc = find_limit_cycle(mean, slope)
    if period_two:
        if not walker.symmetric:
            raise ValueError("period_two=True is for a walker with equal legs")
        for z0 in _period_two_guesses(lc):
            cycle = _solve(walker, slope, z0, first_stance, t_max)
            if cycle is not None and abs(cycle.step_periods[0] - cycle.step_periods[1]) > 1e-6:
                return cycle
        raise NoLimitCycleError(f"no period-2 gait found at {math.degrees(slope):.4g} deg")
    z = np.r_[lc.state[_FREE], lc.step_period, lc.step_period]
    if walker.symmetric:
        cycle = _solve(walker, slope, z, first_stance, t_max)
        if cycle is None:
            raise NoLimitCycleError(f"the one-step gait at {math.degrees(slope):.4g} deg is not a valid stride")
        return cycle
    path = follow_leg_homotopy(walker, slope, first_stance=first_stance, initial_stages=homotopy_stages, start=lc)
    if not path.complete:
        raise NoLimitCycleError(
            f"two-step gait lost on the leg homotopy from the mean walker at fraction {path.fractions[-1]:.4g} "
            f"of the way to {walker} (slope {math.degrees(slope):.4g} deg)"
        )
    assert path.cycle is not None
    return path.cycle


@dataclass(frozen=True)
class LegHomotopy:
    """The passive stride cycle followed from the mean walker (both legs the mean of
    the two, fraction 0) to the actual walker (fraction 1), legs blended linearly.

    Attributes:
        walker: the target walker. slope: gamma [rad].
        fractions: (K,) fractions reached with a valid cycle, increasing [-].
        cycles: K StrideCycles, one per fraction.
        complete: True when fraction 1 was reached (the walker has the gait).
        lost_between: (last fraction with a cycle, first fraction without one), a
            bracket narrower than ``tol``, or None when complete.
    """

    walker: AsymmetricWalkerParams
    slope: float
    fractions: np.ndarray
    cycles: tuple[StrideCycle, ...]
    complete: bool
    lost_between: tuple[float, float] | None

    @property
    def cycle(self) -> StrideCycle | None:
        """The last cycle found (the walker's own when complete), None if none."""
        return self.cycles[-1] if self.cycles else None

    def walker_at(self, fraction: float) -> AsymmetricWalkerParams:
        """The blended walker at ``fraction`` of the way from the mean walker."""
        return _blend(self.walker, fraction)

    def discrepancy_at(self, fraction: float) -> float:
        """Leg-length discrepancy (L_left - L_right) / mean L of the blended walker [-]."""
        return self.walker_at(fraction).leg_length_discrepancy

    @property
    def max_multipliers(self) -> np.ndarray:
        """(K,) max |multiplier| of each cycle [-] (< 1: stable)."""
        return np.array([c.max_multiplier for c in self.cycles])

    @property
    def discrepancies(self) -> np.ndarray:
        """(K,) leg-length discrepancy at each fraction [-]."""
        return np.array([self.discrepancy_at(f) for f in self.fractions])

    @property
    def lost_discrepancy(self) -> tuple[float, float] | None:
        """lost_between as leg-length discrepancies [-], or None."""
        if self.lost_between is None:
            return None
        return self.discrepancy_at(self.lost_between[0]), self.discrepancy_at(self.lost_between[1])


def follow_leg_homotopy(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    *,
    first_stance: str = "left",
    tol: float = 1e-3,
    initial_stages: int = 4,
    max_step: float = 1.0,
    start: LimitCycle | None = None,
) -> LegHomotopy:
    """Follow the passive stride cycle from the mean walker towards ``params``.

    Adaptive steps in the fraction s (doubling after a success, halving after a
    failure, each Newton warm-started from the last cycle). Where the cycle stops
    existing (Newton fails, or the cycle found is not the first strike of a
    simulated stride) the step shrinks until the bracket is narrower than ``tol``.

    Args:
        params: the walker. slope: gamma [rad], > 0.
        first_stance: stance leg of step 0.
        tol: width of the bracket where the gait is lost, in fraction [-].
        initial_stages: initial step 1 / initial_stages.
        max_step: largest step in fraction (smaller samples the path more densely,
            e.g. to see where the cycle's stability changes) [-].
        start: the mean walker's long-period LimitCycle at this slope, if known
            (else found here).

    Returns:
        LegHomotopy (complete or not; never raises for a lost gait).

    Raises:
        NoLimitCycleError: the mean walker itself has no long-period gait here.
    """
    if first_stance not in LEGS:
        raise ValueError(f"first_stance must be 'left' or 'right', got {first_stance!r}")
    walker = as_asymmetric(params)
    slope = float(slope)
    mean = _mean_walker(walker)
    lc = start if start is not None else find_limit_cycle(mean, slope)
    t_max = 4.0 * _swing_half_period(mean)
    z = np.r_[lc.state[_FREE], lc.step_period, lc.step_period]
    start = _solve(_blend(walker, 0.0), slope, z, first_stance, t_max)
    if start is None:
        raise NoLimitCycleError(f"the mean walker's gait at {math.degrees(slope):.4g} deg is not a valid stride")
    fractions, cycles = [0.0], [start]
    z = np.r_[start.state[_FREE], start.step_periods]
    s, ds = 0.0, min(1.0 / initial_stages, max_step)
    failed_at = None
    while s < 1.0:
        s_next = min(1.0, s + ds)
        trial = _solve(_blend(walker, s_next), slope, z, first_stance, t_max)
        if trial is None:
            failed_at = s_next
            if s_next - s < tol:
                break
            ds *= 0.5
            continue
        s = s_next
        fractions.append(s)
        cycles.append(trial)
        z = np.r_[trial.state[_FREE], trial.step_periods]
        # Grow the step after a success, but bisect towards a known failure.
        ds = min(2.0 * ds, max_step) if failed_at is None else 0.5 * (failed_at - s)
    complete = s >= 1.0
    return LegHomotopy(
        walker=walker,
        slope=slope,
        fractions=np.array(fractions),
        cycles=tuple(cycles),
        complete=complete,
        lost_between=None if complete else (s, float(failed_at)),
    )


def stride_map(
    params: WalkerParams | AsymmetricWalkerParams, slope: float, state: np.ndarray, first_stance: str = "left"
) -> tuple[np.ndarray, np.ndarray]:
    """P2(state) by hybrid simulation: the post-impact state (4,) two strikes later
    and the two step times (2,) [s]. Raises NoLimitCycleError on a fall."""
    sim = simulate(params, slope, state, 2, first_stance=first_stance)
    if not sim.ok:
        raise NoLimitCycleError(f"stride map undefined: {sim.reason}")
    return sim.post_impact_states[2], sim.step_periods


def finite_difference_stride_jacobian(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    state: np.ndarray,
    step: float = 1e-5,
    first_stance: str = "left",
) -> np.ndarray:
    """(4, 4) Jacobian of the stride map by central differences of simulated
    strides (each perturbed trajectory to its own two foot strikes)."""
    J = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = step
        xp, _ = stride_map(params, slope, state + e, first_stance)
        xm, _ = stride_map(params, slope, state - e, first_stance)
        J[:, j] = (xp - xm) / (2.0 * step)
    return J
