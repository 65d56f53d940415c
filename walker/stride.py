"""Two-step (stride) passive gaits: the case n = 2 of walker.gait.

A stride is two steps: one on the ``first_stance`` leg (the other leg swings and
strikes), then one on the other leg. The stride map P2 takes the post-impact
state at the start of the first step to the post-impact state two strikes later,

    x2 = Delta_2(Phi_2(Delta_1(Phi_1(x0, T1)), T2)),

where step k uses the parameter vector with its own stance leg in the stance triple
(``AsymmetricWalkerParams.vector(slope, stance)``). For equal legs P2 = P o P. Its
multipliers are the eigenvalues of dP2/dx0 = D2 S2 Y2 D1 S1 Y1 (walker.gait's
product over steps). The Newton on the post-impact section, the exact and FD
multipliers, the homotopy in the legs from the mean walker and the period-2
search are walker.gait's with two steps; this module keeps the stride names and
adds the per-side (left/right) views of a two-step gait used in gait analysis.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from walker import gait as _gait
from walker.gait import Gait, LegHomotopy, _mean_walker, find_gait, section_state
from walker.params import AsymmetricWalkerParams, WalkerParams, as_asymmetric

__all__ = [
    "LegHomotopy",
    "StrideCycle",
    "TwoStepGait",
    "_mean_walker",
    "find_stride_cycle",
    "finite_difference_stride_jacobian",
    "follow_leg_homotopy",
    "section_state",
    "stride_map",
    "symmetry_index",
]


def symmetry_index(left: float, right: float) -> float:
    """Symmetry index 2 (left - right) / (left + right) [-]: 0 for a symmetric gait,
    > 0 when the left value is larger (multiply by 100 for the percent form)."""
    return 2.0 * (left - right) / (left + right)


class TwoStepGait:
    """Per-side views of a two-step gait. Needs ``stance`` (stance leg of step k),
    ``step_periods`` (2,) [s] and ``step_lengths`` (2,) [m]; shared by StrideCycle
    and walker.spacetime.GaitSolution (its per-side views hold for two steps)."""

    stance: tuple[str, ...]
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


class StrideCycle(TwoStepGait, Gait):
    """A two-step (stride) passive gait: a walker.gait.Gait with two steps.
    Index k = 0, 1 is the step number; ``state`` is states[0], the fixed point of
    the stride map, and ``params`` an AsymmetricWalkerParams.

    "Left step" means the step on which the left leg swings and strikes (the right
    leg is the stance leg), as in gait analysis: its step length is the distance
    from the right foot to the left foot at left foot strike.
    """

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


def find_stride_cycle(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    guess: Gait | np.ndarray | None = None,
    *,
    first_stance: str = "left",
    period_two: bool = False,
    homotopy_stages: int = 4,
) -> StrideCycle:
    """Two-step passive gait (``find_gait`` with two steps) on a slope.

    Args:
        params: the walker; WalkerParams is the walker with equal legs.
        slope: gamma [rad], > 0 downhill.
        guess: optional StrideCycle or LimitCycle (continuation), z (5,) =
            (theta_S, rate_S, rate_N, T1, T2) [rad, rad/s, rad/s, s, s], or a
            post-impact state (4,) (step times from a simulated stride).
        first_stance: stance leg of step 0, "left" or "right".
        period_two: without a guess, look for the period-2 gait of a walker
            with equal legs past its period-doubling slope (``least_period``).
        homotopy_stages: initial number of stages of the leg homotopy from the
            mean walker (halved adaptively on failure) for unequal legs.

    Returns:
        StrideCycle with exact multipliers; its params are AsymmetricWalkerParams.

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
    walker = as_asymmetric(params)
    if period_two and guess is None and not walker.symmetric:
        raise ValueError("period_two=True is for a walker with equal legs")
    found = find_gait(
        walker,
        slope,
        2,
        guess,
        first_stance=first_stance,
        least_period=period_two,
        homotopy_stages=homotopy_stages,
    )
    return StrideCycle.of(found)


def follow_leg_homotopy(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    *,
    first_stance: str = "left",
    tol: float = 1e-3,
    initial_stages: int = 4,
    max_step: float = 1.0,
    start: Gait | None = None,
) -> LegHomotopy:
    """walker.gait.follow_leg_homotopy with two steps; the cycles are StrideCycles."""
    path = _gait.follow_leg_homotopy(
        params,
        slope,
        steps=2,
        first_stance=first_stance,
        tol=tol,
        initial_stages=initial_stages,
        max_step=max_step,
        start=start,
    )
    return dataclasses.replace(path, cycles=tuple(StrideCycle.of(c) for c in path.cycles))


def stride_map(
    params: WalkerParams | AsymmetricWalkerParams, slope: float, state: np.ndarray, first_stance: str = "left"
) -> tuple[np.ndarray, np.ndarray]:
    """P2(state) by hybrid simulation: the post-impact state (4,) two strikes later
    and the two step times (2,) [s]. Raises NoLimitCycleError on a fall."""
    return _gait.gait_map(params, slope, state, 2, first_stance)


def finite_difference_stride_jacobian(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    state: np.ndarray,
    step: float = 1e-5,
    first_stance: str = "left",
) -> np.ndarray:
    """(4, 4) Jacobian of the stride map by central differences of simulated
    strides (each perturbed trajectory to its own two foot strikes)."""
    return _gait.finite_difference_gait_jacobian(params, slope, state, 2, step, first_stance)
