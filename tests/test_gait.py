"""Gaits of n steps (walker.gait): n = 1 and n = 2 against the former one-step and
stride finders, and the period-doubling cascade 1 -> 2 -> 4 of the paper's walker
(mu = beta = 0.5, L = 1 m) against an independent Newton on the n-step map of
tests/reference_walker.py and a long simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from tests.reference_walker import ReferenceWalker
from walker import AsymmetricWalkerParams, LegParams, NoLimitCycleError, simulate
from walker.gait import (
    Gait,
    find_gait,
    finite_difference_gait_jacobian,
    flip_margin,
    gait_jacobian,
    period_doubling_slope,
)
from walker.limit_cycle import classify_gait
from walker.stride import find_stride_cycle

UNEQUAL = AsymmetricWalkerParams(left=LegParams(0.5, 0.5, 1.0), right=LegParams(0.45, 0.55, 0.99))
# The located flips [deg] (bisection to 1e-9 rad on the n-step multipliers).
FLIP_1_2 = 4.390898251533509
FLIP_2_4 = 4.914056754112243
PERIOD_4_SLOPE = math.radians(4.95)  # inside the period-4 window (4.9141, 5.0125) deg

# Results of the former finders (walker/limit_cycle.py and walker/stride.py at commit
# a8dc0bc), 17 digits. Newton stops at a residual below 1e-11 with a 1e-12 flow, so
# another CPU's round-off moves a state by about 1e-11: 1e-10 is round-off here.
OLD_ONE_STEP_3DEG = (
    [0.2710286804993681, -0.2710286804993681, -1.0923835898854155, -0.3773739489070938],
    0.7343463911576424,
    [-1.997261268195528e-01 - 0.5444760620963597j, -1.997261268195528e-01 + 0.5444760620963597j, 0.1315726240796634],
)
OLD_UNEQUAL_STRIDE_3DEG = (
    [
        [0.30019605910064434, -0.26562808429995804, -1.1445582808378492, -0.5931239500835445],
        [0.24018148057054167, -0.2780887324081148, -1.1124294134667871, -0.42035154783793005],
    ],
    [0.8298363580399202, 0.6124971781072598],
    [-5.3982350207504579, 2.7432163622763513e-02, -1.9348134495253935e-02],
)
OLD_PERIOD_TWO_4_6DEG = (
    [
        [0.2999267475906869, -0.2999267475906869, -1.1504012099325986, -0.15950516107521787],
        [0.32557230758818767, -0.3255723075881431, -1.1734013832147576, -0.09159194837673623],
    ],
    [0.7226709558232713, 0.7814604839702963],
)


def _close_multipliers(found: np.ndarray, expected, atol: float) -> None:
    for lam in expected:
        assert np.min(np.abs(found - lam)) < atol, (lam, found)


def test_one_step_gait_is_the_former_limit_cycle(params, slope, cycle):
    g = find_gait(params, slope)
    state, period, multipliers = OLD_ONE_STEP_3DEG
    assert isinstance(g, Gait) and g.steps == 1 and g.gait == "long" and g.stance == ("left",)
    np.testing.assert_allclose(g.state, state, atol=1e-10)
    assert g.step_periods[0] == pytest.approx(period, abs=1e-10)
    _close_multipliers(g.multipliers, multipliers, 1e-9)
    assert np.min(np.abs(g.multipliers)) < 1e-12  # the structural zero of the section
    # find_limit_cycle is the same gait, with the one-step names.
    np.testing.assert_array_equal(cycle.state, g.state)
    assert cycle.step_period == g.step_periods[0] and cycle.newton_iterations == g.newton_iterations
    assert cycle.step_length == pytest.approx(g.step_lengths[0], abs=1e-14)  # 2 L sin(theta_S+), eq. 15


def test_two_step_gaits_are_the_former_stride_cycles(params):
    g = find_gait(UNEQUAL, math.radians(3.0), 2)
    states, periods, multipliers = OLD_UNEQUAL_STRIDE_3DEG
    assert g.stance == ("left", "right")
    np.testing.assert_allclose(g.states, states, atol=1e-10)
    np.testing.assert_allclose(g.step_periods, periods, atol=1e-10)
    _close_multipliers(g.multipliers, multipliers, 1e-8)
    np.testing.assert_array_equal(find_stride_cycle(UNEQUAL, math.radians(3.0)).states, g.states)
    # The period-2 gait of equal legs past the first flip: the cascade's first level.
    p2 = find_gait(params, math.radians(4.6), 2, least_period=True)
    states, periods = OLD_PERIOD_TWO_4_6DEG
    np.testing.assert_allclose(p2.states, states, atol=1e-10)
    np.testing.assert_allclose(p2.step_periods, periods, atol=1e-10)
    assert p2.least_period() == 2 and p2.stable


def test_n_steps_of_the_one_step_gait(params, slope, cycle):
    """Below the first flip, the 4-step fixed point from the one-step gait is that gait
    four times: least period 1, multipliers the one-step multipliers to the 4th power,
    and the exact Jacobian is the one-step Jacobian to the 4th power."""
    g = find_gait(params, slope, 4)
    assert g.steps == 4 and g.least_period() == 1 and g.stance == ("left", "right", "left", "right")
    np.testing.assert_allclose(g.states, np.tile(cycle.state, (4, 1)), atol=1e-9)
    _close_multipliers(g.multipliers, cycle.multipliers**4, 1e-9)
    np.testing.assert_allclose(g.jacobian, np.linalg.matrix_power(cycle.jacobian, 4), atol=1e-9)
    np.testing.assert_allclose(gait_jacobian(params, slope, g.state, g.step_periods), g.jacobian, atol=1e-12)


def test_errors_name_what_to_change(params, slope, cycle):
    with pytest.raises(ValueError, match="even number of steps"):
        find_gait(UNEQUAL, slope, 1)
    with pytest.raises(ValueError, match="steps must be 2\\^k"):
        find_gait(params, slope, 3, least_period=True)
    with pytest.raises(ValueError, match="does not repeat into 3 steps"):
        find_gait(params, slope, 3, guess=find_gait(params, slope, 2))
    with pytest.raises(ValueError, match="steps must be an integer >= 1"):
        find_gait(params, slope, 0)
    # Below the first flip there is no period-2 gait to branch to.
    with pytest.raises(NoLimitCycleError, match="no multiplier below -1"):
        find_gait(params, slope, 2, least_period=True)


@pytest.fixture(scope="module")
def period_four(params) -> Gait:
    return find_gait(params, PERIOD_4_SLOPE, 4, least_period=True)


def _fd_error_bound(params, slope: float, gait: Gait, h: float = 1e-5, eps: float = 1e-10):
    """(J_h, entry bound, (4,) eigenvalue bounds) for the FD Jacobian J_h of the n-step map.

    A central difference with step h of a map integrated to tolerance eps errs by
    E = h^2 |P'''| / 6 + eps / h per entry. The truncation part is estimated from the
    map itself: J_2h - J_h = 3 h^2 P''' / 6 to leading order, so it is
    |J_2h - J_h| / 3. eps: the simulated map carries one CVODES run at 1e-12 and one
    located strike per step; 1e-10 covers their global error over 4 steps with room.
    A simple eigenvalue lambda_i then moves by at most kappa_i ||E||_2 to first order,
    kappa_i = 1 / |y_i^H x_i| with unit left and right eigenvectors of the exact
    Jacobian (its condition number); the factor 3 covers the O(h^4) terms.
    """
    J_h = finite_difference_gait_jacobian(params, slope, gait.state, gait.steps, h)
    J_2h = finite_difference_gait_jacobian(params, slope, gait.state, gait.steps, 2 * h)
    bound = 3.0 * float(np.linalg.norm(np.abs(J_2h - J_h) / 3.0 + eps / h, 2))
    lam, left, right = scipy.linalg.eig(gait.jacobian, left=True, right=True)
    kappa = 1.0 / np.abs(np.sum(left.conj() * right, axis=0))
    order = [int(np.argmin(np.abs(lam - m))) for m in gait.multipliers]  # in gait.multipliers' order
    return J_h, bound, kappa[order] * bound


@pytest.mark.slow
def test_period_doubling_slopes_of_the_cascade(params):
    """1 -> 2 and 2 -> 4 by bisection on the n-step multipliers; the 2 -> 4 slope
    against the reference walker's own period-2 gaits and FD multipliers."""
    s12 = period_doubling_slope(params, math.radians(4.3), math.radians(4.5), tol=1e-9)
    assert math.degrees(s12) == pytest.approx(FLIP_1_2, abs=1e-6)
    s24 = period_doubling_slope(params, math.radians(4.8), math.radians(5.0), tol=1e-9, steps=2)
    assert math.degrees(s24) == pytest.approx(FLIP_2_4, abs=1e-6)
    # Reference: its period-2 gait at 1e-4 deg either side of the flip, the real
    # multiplier near -1 of its FD 2-step map, and the zero of (lambda + 1)
    # interpolated linearly between them (curvature error ~ (1e-4 deg)^2, negligible).
    # The FD multiplier is Richardson-extrapolated from h and 2h: lambda_R =
    # (4 lambda_h - lambda_2h) / 3 cancels the h^2 |P'''| term, so its error is below
    # that of lambda_h, |lambda_R - lambda_h|, plus the noise 5/3 eps / h (eps = 2e-12:
    # two DOP853 steps at 1e-13, with room).
    h, eps = 1e-5, 2e-12
    margins, errors, slopes = [], [], [s24 - math.radians(1e-4), s24 + math.radians(1e-4)]
    g = find_gait(params, slopes[0], 2, least_period=True)
    for s in slopes:
        g = find_gait(params, s, 2, guess=g)
        ref = ReferenceWalker(0.5, 0.5, 1.0, 10.0, 9.81, s)
        x, T = ref.n_step_fixed_point(g.state + 1e-6 * np.array([1.0, -1.0, 1.0, 1.0]), g.step_periods.max(), 2)
        np.testing.assert_allclose(x, g.state, atol=1e-8)
        lam = []
        for step in (h, 2 * h):
            ev = ref.n_step_multipliers(x, T.max(), 2, h=step)
            lam.append(ev.real[np.argmin(np.abs(ev + 1.0))])
        lam_r = (4.0 * lam[0] - lam[1]) / 3.0
        margins.append(lam_r + 1.0)
        errors.append(abs(lam_r - lam[0]) + 5.0 / 3.0 * eps / h)
    assert margins[0] > 0 > margins[1]
    s_ref = slopes[0] + (slopes[1] - slopes[0]) * margins[0] / (margins[0] - margins[1])
    # Error budget of s_ref: the multiplier error over d lambda / d gamma; the budget
    # must itself be below the 1e-6 deg claimed for the 2 -> 4 slope.
    slope_err = max(errors) / abs((margins[1] - margins[0]) / (slopes[1] - slopes[0]))
    assert math.degrees(slope_err) < 1e-6
    assert abs(s_ref - s24) < slope_err


@pytest.mark.slow
def test_period_four_gait_against_the_reference_walker(period_four):
    """The period-4 gait at 4.95 deg: four distinct steps in dynamical order, and an
    independent Newton on the reference walker's 4-step map finds the same states and
    step periods to 1e-8 (the multipliers are checked against FD ones below)."""
    g = period_four
    assert g.steps == 4 and g.least_period() == 4 and g.stable and flip_margin(g) > 0
    assert np.min(np.abs(np.diff(g.step_periods))) > 1e-2  # four unequal steps
    ref = ReferenceWalker(0.5, 0.5, 1.0, 10.0, 9.81, PERIOD_4_SLOPE)
    x, T = ref.n_step_fixed_point(g.state + 1e-6 * np.array([1.0, -1.0, 1.0, 1.0]), g.step_periods.max(), 4)
    np.testing.assert_allclose(x, g.state, atol=1e-8)
    np.testing.assert_allclose(T, g.step_periods, atol=1e-8)


@pytest.mark.slow
def test_period_four_gait_attracts(params, period_four):
    """From 1e-4 off the (flip-unstable) one-step gait, 120 simulated steps settle on
    the period-4 gait: the last 4 post-impact states and step periods are its own, in
    some phase, to 1e-8."""
    lc = find_gait(params, PERIOD_4_SLOPE)
    sim = simulate(params, PERIOD_4_SLOPE, lc.state + 1e-4, 120)
    assert sim.ok
    x, T = sim.post_impact_states[-5:-1], sim.step_periods[-4:]
    assert classify_gait(sim.post_impact_states, tol=1e-8) == "period-4"
    k = int(np.argmin(np.max(np.abs(period_four.states - x[0]), axis=1)))
    np.testing.assert_allclose(x, np.roll(period_four.states, -k, axis=0), atol=1e-8)
    np.testing.assert_allclose(T, np.roll(period_four.step_periods, -k), atol=1e-8)


@pytest.mark.slow
def test_exact_and_finite_difference_multipliers_of_the_four_step_map(params, period_four):
    """Exact (variational flow and saltation) against FD multipliers of the 4-step
    map, within the bound from the FD error estimate (``_fd_error_bound``), never one
    set from the value seen on one machine."""
    J_h, entry_bound, eig_bounds = _fd_error_bound(params, PERIOD_4_SLOPE, period_four)
    assert np.max(np.abs(J_h - period_four.jacobian)) < entry_bound
    fd = np.linalg.eigvals(J_h)
    for lam, bound in zip(period_four.multipliers, eig_bounds):
        assert np.min(np.abs(fd - lam)) < bound, (lam, fd, bound)
