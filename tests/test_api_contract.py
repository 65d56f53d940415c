"""The public API never returns a silent wrong success (issue 12, item 6).

Every hostile input to an entry point (simulate, find_limit_cycle,
find_stride_cycle, optimize_gait (one step and two), validate,
replay, the params and options classes) either raises a ValueError whose message
names the argument, or returns a result that says it failed (status and reason);
never a raw RuntimeError from CVODES or IPOPT or a LinAlgError, and never a hang.
Each call runs under a deadline (SIGALRM), so a hang fails the test instead of
stalling the suite.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from walker import AsymmetricWalkerParams, LegParams, SimulationOptions, WalkerParams, find_limit_cycle, simulate
from walker.replay import ReplayOptions, replay
from walker.spacetime import GaitOptions, optimize_gait, validate
from walker.stride import find_stride_cycle

DEG = math.pi / 180
P = WalkerParams()
S3 = 3 * DEG
X0 = np.array([0.2, -0.2, -1.0, -0.5])
NAN4 = np.array([math.nan, 0.0, 0.0, 0.0])
# A refusal is a check on the arguments before any work: a few milliseconds. 5 s
# leaves three orders of magnitude for a loaded 2-core machine, and is far below
# the minutes that the hangs of issue 12 ran for.
REFUSAL_SECONDS = 5.0


class HangError(Exception):
    """Raised by the deadline's SIGALRM handler."""


@contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Fail with HangError if the block runs longer than ``seconds`` (Python-level code
    only: every loop of these entry points returns to Python between solver calls)."""

    def on_alarm(_signum, _frame):
        raise HangError(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


UNEQUAL = AsymmetricWalkerParams(left=LegParams(leg_length=1.0), right=LegParams(leg_length=0.97))

# (case id, call, the argument name the ValueError must contain)
REFUSED: list[tuple[str, Callable[[], object], str]] = [
    # params: finite, physically plausible ranges
    ("hip_mass=1e300", lambda: WalkerParams(hip_mass=1e300), "hip_mass"),
    ("gravity=1e-300", lambda: WalkerParams(gravity=1e-300), "gravity"),
    ("leg_length=1e6", lambda: LegParams(leg_length=1e6), "leg_length"),
    ("asym hip_mass=1e300", lambda: AsymmetricWalkerParams(hip_mass=1e300), "hip_mass"),
    ("hip_mass=nan", lambda: WalkerParams(hip_mass=math.nan), "hip_mass"),
    # simulate
    ("simulate nan x0", lambda: simulate(P, S3, NAN4, 1), "x0"),
    ("simulate inf x0", lambda: simulate(P, S3, np.array([0.2, -0.2, math.inf, 0.0]), 1), "x0"),
    ("simulate x0 shape", lambda: simulate(P, S3, np.zeros(3), 1), "x0"),
    ("simulate nan slope", lambda: simulate(P, math.nan, X0, 1), "slope"),
    ("simulate n_steps=0", lambda: simulate(P, S3, X0, 0), "n_steps"),
    ("simulate n_steps=1e9", lambda: simulate(P, S3, X0, 10**9), "n_steps"),
    ("simulate max_step_time=inf", lambda: SimulationOptions(max_step_time=math.inf), "max_step_time"),
    ("simulate rtol=0", lambda: SimulationOptions(rtol=0.0), "rtol"),
    ("simulate max_step_time=1e6", lambda: simulate(P, S3, X0, 1, options=SimulationOptions(max_step_time=1e6)),
     "max_step_time"),
    # passive searches
    ("find_limit_cycle nan slope", lambda: find_limit_cycle(P, math.nan), "slope"),
    ("find_limit_cycle nan guess", lambda: find_limit_cycle(P, S3, guess=NAN4), "guess"),
    ("find_stride_cycle nan slope", lambda: find_stride_cycle(P, math.nan), "slope"),
    ("find_stride_cycle nan guess", lambda: find_stride_cycle(P, S3, guess=NAN4), "guess"),
    # optimizers: IPOPT options and work bounds checked at construction
    ("optimize_gait nan slope", lambda: optimize_gait(P, math.nan), "slope"),
    ("optimize_gait unequal legs", lambda: optimize_gait(UNEQUAL, S3), "steps=2"),
    ("GaitOptions tol=0", lambda: GaitOptions(tol=0), "tol"),
    ("GaitOptions tol=nan", lambda: GaitOptions(tol=math.nan), "tol"),
    ("GaitOptions intervals=2000", lambda: GaitOptions(intervals=2000), "intervals"),
    ("GaitOptions max_iter=-1", lambda: GaitOptions(max_iter=-1), "max_iter"),
    ("GaitOptions max_solve_time=inf", lambda: GaitOptions(max_solve_time=math.inf), "max_solve_time"),
    ("optimize_gait steps=2 nan slope", lambda: optimize_gait(P, math.nan, steps=2), "slope"),
    ("optimize_gait steps=1.5", lambda: optimize_gait(P, S3, steps=1.5), "steps"),
    # replay: work bounds and options that would be ignored
    ("ReplayOptions timestep=1e-8", lambda: ReplayOptions(timestep=1e-8), "timestep"),
    ("ReplayOptions max_step_time=inf", lambda: ReplayOptions(max_step_time=math.inf), "max_step_time"),
    ("ReplayOptions n_steps=1e9", lambda: ReplayOptions(n_steps=10**9), "n_steps"),
    ("ReplayOptions log_interval=inf", lambda: ReplayOptions(log_interval=math.inf), "log_interval"),
    ("ReplayOptions friction=1e-9", lambda: ReplayOptions(friction=1e-9), "friction"),
    ("ReplayOptions friction pinned", lambda: ReplayOptions(friction=0.5, contact="pinned"), "friction"),
    ("replay max_step_time=1e3", lambda: replay(P, 0.0, "passive", x0=np.zeros(4),
                                                options=ReplayOptions(max_step_time=1e3)), "max_step_time"),
    ("replay nan x0", lambda: replay(P, S3, "passive", x0=NAN4), "x0"),
    ("replay nan slope", lambda: replay(P, math.nan, "passive", x0=X0), "slope"),
    # m_L L^2 = 1e-12 kg m^2: MuJoCo's compile error about mjMINVAL before, now named up front
    ("replay light legs", lambda: replay(WalkerParams(mass_ratio=1e-12, hip_mass=1e-6, leg_length=1e3), S3,
                                         "passive", x0=X0), "params"),
]


@pytest.mark.parametrize(("call", "name"), [c[1:] for c in REFUSED], ids=[c[0] for c in REFUSED])
def test_bad_input_is_a_value_error_naming_the_argument(call, name):
    t0 = time.perf_counter()
    with deadline(REFUSAL_SECONDS), pytest.raises(ValueError, match=name):
        call()
    assert time.perf_counter() - t0 < REFUSAL_SECONDS


@pytest.fixture(scope="module")
def small_gait():
    """A converged 12-interval gait (about 1 s with the build)."""
    sol = optimize_gait(P, S3, GaitOptions(intervals=12))
    assert sol.success, sol.reason
    return sol


def _nan_solution(sol):
    return dataclasses.replace(sol, x=np.full_like(sol.x, np.nan))


# (case id, call, check of the result) for inputs that are valid arguments but
# cannot succeed: each must come back as a failure with a reason.
FAILED: list[tuple[str, Callable[[], object], Callable[[object], bool], float]] = [
    # CVODES gives up on the huge rates (CV_FIRST_RHSFUNC_ERR): a status, not a RuntimeError
    ("simulate huge rates", lambda: simulate(P, S3, np.array([0.2, -0.2, 1e200, 1e200]), 1),
     lambda r: r.status == "error" and "CVODES" in r.reason, 10.0),
    # a start that has already fallen returns at once
    ("simulate huge angle", lambda: simulate(P, S3, np.array([1e10, -0.2, 1.0, 1.0]), 1),
     lambda r: r.status == "fell" and r.steps_completed == 0, 10.0),
    ("optimize_gait max_iter=0", lambda: optimize_gait(P, S3, GaitOptions(intervals=12, max_iter=0, staged=False)),
     lambda r: not r.success and "Maximum_Iterations_Exceeded" in r.reason, 30.0),
    # the wall-time bound acts: IPOPT stops after its first iteration
    ("optimize_gait max_solve_time=1e-6",
     lambda: optimize_gait(P, S3, GaitOptions(intervals=12, max_solve_time=1e-6, staged=False)),
     lambda r: not r.success and "WallTime" in r.status, 30.0),
    # the standing walker of issue 12 (it hung with max_step_time=inf): a fall after the default 6 sqrt(L/g)
    ("replay standing still", lambda: replay(P, 0.0, "passive", x0=np.zeros(4)),
     lambda r: r.status == "fell" and "no foot strike" in r.reason, 30.0),
    ("replay huge rates", lambda: replay(P, S3, "passive", x0=np.array([0.2, -0.2, 1e200, 1e200]),
                                         options=ReplayOptions(n_steps=3)),
     lambda r: r.status != "completed" and r.reason, 30.0),
]


@pytest.mark.parametrize(("call", "failed", "seconds"), [c[1:] for c in FAILED], ids=[c[0] for c in FAILED])
def test_hopeless_input_returns_a_failure_with_a_reason(call, failed, seconds):
    # seconds: several times the measured cost (under 1 s each, 1.6 s for the
    # standing replay on a loaded machine), still far below a hang.
    with deadline(seconds):
        result = call()
    assert failed(result), (getattr(result, "status", None), getattr(result, "reason", None))


def test_validate_of_a_non_finite_solution_is_a_failure(small_gait):
    val = validate(_nan_solution(small_gait))
    assert not val.ok and "not finite" in val.reason
    assert not val.stable and math.isinf(val.max_multiplier)


def test_validate_of_a_non_finite_stride_is_a_failure():
    # max_iter=0: the seed itself, no iterations; only the arrays matter here.
    with deadline(60.0):
        sol = optimize_gait(P, S3, GaitOptions(intervals=4, max_iter=0, staged=False), steps=2)
    assert not sol.success and sol.reason
    val = validate(_nan_solution(sol))
    assert not val.ok and "not finite" in val.reason
    assert not any(math.isfinite(v) for v in val.errors.values())  # NaN or inf: nothing was integrated


def test_one_step_optimizer_refuses_unequal_legs_and_converts_equal_ones(small_gait):
    with pytest.raises(ValueError, match="use steps=2 for a stride of two different steps"):
        optimize_gait(UNEQUAL, S3, GaitOptions(intervals=12))
    # Equal legs are the same walker: converted, and the solve is the same one.
    same = AsymmetricWalkerParams.from_symmetric(P)
    sol = optimize_gait(same, S3, GaitOptions(intervals=12))
    assert sol.success and isinstance(sol.params, WalkerParams)
    np.testing.assert_array_equal(sol.x, small_gait.x)


def test_friction_acts(cycle, params, slope):
    """At the start of a passive step (theta_S = 15.5 deg here) the massless stance
    leg carries the walker's weight along itself, so the floor must supply a
    tangential force of about tan(theta_S) = 0.28 of the normal one. Friction 1
    holds it; friction 0.1 cannot, and the stance foot must slip in the first step.
    Before the fix, the floor's friction 1 won by MuJoCo's max rule and both walked."""
    assert math.tan(cycle.state[0]) > 0.2  # the argument above: well above 0.1, well below 1
    walk = replay(params, slope, "passive", x0=cycle.state, options=ReplayOptions(n_steps=2, friction=1.0))
    assert walk.status == "completed", walk.reason
    with deadline(30.0):
        slip = replay(params, slope, "passive", x0=cycle.state, options=ReplayOptions(n_steps=2, friction=0.1))
    assert slip.status == "slipped" and slip.steps_completed == 0, slip.reason
