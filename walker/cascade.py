"""The period-doubling cascade of the passive walker: bifurcation diagram and doublings.

As the slope steepens, the long-period gait of the compass walker (mu = beta = 0.5)
loses stability through a flip: a real multiplier of its one-step map passes -1,
and a gait of period 2 takes over; that one flips in turn to period 4, then 8, ...,
until the attractor is chaotic and, steeper still, the walker falls (Goswami,
Thuilot and Espiau 1996; the paper's discussion: "the period repeats every 4 steps,
8 steps, etc."). Two views of it, both from walker.gait and walker.simulate:

* **The diagram.** ``sample_attractor`` walks the hybrid dynamics for a number of
  transient steps and records the post-impact stance angle theta_S+ of the next
  steps: one value for a period-one gait, 2 for period 2, 4 for period 4, a cloud
  in chaos. ``distinct_count`` counts the distinct values.
* **The doublings.** ``locate_doublings`` finds each flip slope from the n-step
  gaits themselves (walker.gait): the n-step gait is continued up the slope in
  ``scan_step`` until its flip margin changes sign, then bisected
  (``period_doubling_slope``); the 2n-step gait, found just past the flip along
  the flip eigenvector, is the next level's start. Long simulations are not used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from walker.gait import Gait, NoLimitCycleError, find_gait, flip_margin, period_doubling_slope
from walker.model import RATE_N, RATE_S, THETA_S
from walker.params import WalkerParams
from walker.simulate import SimulationOptions, simulate

# Distinct theta_S+ values are more than this apart [rad]. The diagram's engine (RK4,
# 8 substeps) errs by about 1e-9-1e-8 rad a step (walker.simulate, Richardson
# estimate; tests/test_cascade.py bounds it); on an attracting periodic orbit with
# |multiplier| <= 0.9 these errors sum to at most 1 / (1 - 0.9) = 10 times that, 1e-7,
# and the transient left after 100 steps is 0.9^100 ~ 3e-5 of the start's distance,
# so about 1e-7 too from continuation. 1e-6 rad (5.7e-5 deg) is 10x above both, and
# far below the gap between the values of a period-2^k gait away from its doubling.
DISTINCT_TOL = 1e-6

DIAGRAM_OPTIONS = SimulationOptions(engine="rk4")


@dataclass(frozen=True)
class AttractorSample:
    """What the walker does at one slope after a transient.

    Attributes:
        slope: gamma [rad].
        theta_s: (k,) post-impact stance angle theta_S+ of each recorded step [rad]
            (empty when the walker fell before the end).
        final_state: (4,) post-impact state after the last step [rad, rad/s], the
            next slope's start; the start itself when the walker fell.
        status: simulate's status: "completed", or "fell", "stopped", "error".
        reason: why it did not complete ("" when it did).
        steps_completed: foot strikes before the end or the fall, transient included.
    """

    slope: float
    theta_s: np.ndarray
    final_state: np.ndarray
    status: str
    reason: str
    steps_completed: int

    @property
    def fell(self) -> bool:
        """True when the walker did not complete every step (fell, stopped or failed)."""
        return self.status != "completed"

    def distinct(self, tol: float = DISTINCT_TOL) -> int:
        """Number of distinct recorded theta_S+ values (0 when the walker fell)."""
        return distinct_count(self.theta_s, tol)


def distinct_count(values: np.ndarray, tol: float = DISTINCT_TOL) -> int:
    """Number of clusters of ``values`` (k,) whose sorted neighbours are more than
    ``tol`` apart (same unit as the values); 0 for none."""
    v = np.sort(np.asarray(values, dtype=float).ravel())
    return 0 if v.size == 0 else 1 + int(np.count_nonzero(np.diff(v) > tol))


def sample_attractor(
    walker: WalkerParams,
    slope: float,
    x0: np.ndarray,
    transient_steps: int,
    steps: int,
    options: SimulationOptions = DIAGRAM_OPTIONS,
) -> AttractorSample:
    """Simulate transient_steps + steps passive steps from the post-impact state x0
    (4,) [rad, rad/s] at slope [rad] and keep theta_S+ of the last ``steps``.

    Work bound: transient_steps + steps <= walker.simulate.MAX_STEPS swing phases.
    """
    sim = simulate(walker, slope, x0, transient_steps + steps, options=options)
    if not sim.ok:
        return AttractorSample(float(slope), np.zeros(0), np.asarray(x0, dtype=float).copy(), sim.status,
                               sim.reason, sim.steps_completed)
    post = sim.post_impact_states
    return AttractorSample(float(slope), post[-steps:, 0].copy(), post[-1].copy(), sim.status, "",
                           sim.steps_completed)


@dataclass(frozen=True)
class Doubling:
    """One level of the cascade: where the n-step gait gives way to period 2n.

    Attributes:
        steps: n.
        slope: the flip slope [rad], NaN when not found.
        reason: why not ("" when found).
    """

    steps: int
    slope: float
    reason: str = ""


def locate_doublings(
    walker: WalkerParams,
    lo: float,
    hi: float,
    levels: int = 3,
    scan_step: float = math.radians(0.02),
    tol: float = 1e-9,
    on_level=None,
) -> tuple[Doubling, ...]:
    """The first ``levels`` flip slopes of the cascade in [lo, hi] [rad]: n = 1 -> 2,
    2 -> 4, 4 -> 8, ...

    Level n starts at lo (n = 1) or one scan step past the previous flip, with the
    gait of least period n there (``find_gait(..., least_period=True)``), continues
    it up the slope in ``scan_step`` [rad] until its flip margin (min real
    multiplier + 1) is <= 0, and bisects that last interval to ``tol`` [rad]
    (``period_doubling_slope``). A level that fails ends the search; the levels
    after it are returned with NaN and the reason. ``on_level(doubling)`` is
    called after each level (progress, interrupt checks).

    Work bound: per level at most 5 (hi - lo) / scan_step + 5 continuation solves
    (a failed one halves the step, at most 4 times in a row, and a success doubles
    it back) and log2(scan_step / tol) + 1 bisection solves, each a Newton of n
    integrated steps.
    """
    out: list[Doubling] = []
    start = lo
    n = 1
    for _ in range(levels):
        found = _locate_level(walker, start, hi, n, scan_step, tol)
        out.append(found)
        if on_level is not None:
            on_level(found)
        if not math.isfinite(found.slope):
            break
        start = found.slope + scan_step
        n *= 2
    while len(out) < levels:
        failed = out[-1].steps
        out.append(Doubling(2 * failed, math.nan, f"not searched: the {failed} -> {2 * failed} doubling was not found"))
    return tuple(out)


def _locate_level(walker: WalkerParams, start: float, hi: float, n: int, scan_step: float, tol: float) -> Doubling:
    deg = math.degrees
    try:
        gait = find_gait(walker, start, n, least_period=n > 1)
    except NoLimitCycleError as err:
        return Doubling(n, math.nan, f"no period-{n} gait at {deg(start):.6g} deg: {err}")
    if n > 1 and gait.least_period() < n:
        return Doubling(n, math.nan, f"the gait at {deg(start):.6g} deg has period {gait.least_period()}, not {n}")
    if flip_margin(gait) <= 0:
        return Doubling(n, math.nan, f"the period-{n} gait is already flip-unstable at {deg(start):.6g} deg")
    # Just past its birth the gait moves like sqrt(slope - flip slope): start short
    # and double the step after each success up to ``ceiling`` (cut once a flip is
    # bracketed).
    s, ceiling = start, scan_step
    step = scan_step if n == 1 else scan_step / 8
    previous = None  # the gait one continuation step back, for the secant predictor
    while s < hi:
        s_next = min(s + step, hi)
        try:
            nxt = find_gait(walker, s_next, n, guess=_predict(previous, gait, s_next), first_stance=gait.stance[0])
        except NoLimitCycleError as err:
            # A continuation step too long for Newton: shorten it a few times.
            if step > scan_step / 16:
                step *= 0.5
                continue
            return Doubling(n, math.nan, f"period-{n} gait lost at {deg(s_next):.6g} deg without a flip: {err}")
        if n > 1 and nxt.least_period() < n:
            return Doubling(n, math.nan, f"the period-{n} gait collapsed to period {nxt.least_period()} at "
                                         f"{deg(s_next):.6g} deg")
        if flip_margin(nxt) <= 0:
            if step > scan_step / 8:
                # Narrow the bracket first: the bisection restarts Newton from the gait at
                # its lower end without a predictor, which the 4-step gait does not survive
                # over 0.01 deg (measured), but does over a few thousandths.
                step = ceiling = step / 4
                continue
            try:
                return Doubling(n, period_doubling_slope(walker, s, s_next, gait, tol, steps=n))
            except (NoLimitCycleError, ValueError) as err:
                return Doubling(n, math.nan, f"bisection in [{deg(s):.6g}, {deg(s_next):.6g}] deg failed: {err}")
        previous, gait, s, step = gait, nxt, s_next, min(2.0 * step, ceiling)
    return Doubling(n, math.nan, f"no {n} -> {2 * n} doubling up to {deg(hi):.6g} deg")


def _predict(previous: Gait | None, gait: Gait, slope: float) -> Gait | np.ndarray:
    """Newton's start at ``slope`` [rad]: the secant through the last two gaits' z =
    (theta_S, rate_S, rate_N, T_0 .. T_{n-1}) when both are known, else the last gait."""
    if previous is None or previous.slope == gait.slope:
        return gait
    z0, z1 = (np.r_[g.state[[THETA_S, RATE_S, RATE_N]], g.step_periods] for g in (previous, gait))
    return z1 + (z1 - z0) * (slope - gait.slope) / (gait.slope - previous.slope)
