"""Limit cycles against published numbers, an independent implementation, and
between the two ways of computing multipliers."""

from __future__ import annotations

import numpy as np
import pytest

from tests.fd_bounds import assert_fd_jacobian_agrees, integrator_error
from tests.reference_walker import ReferenceWalker
from walker import NoLimitCycleError, WalkerParams, continue_slope, find_limit_cycle, simulate
from walker.limit_cycle import classify_gait, finite_difference_jacobian, stride_map
from walker.simulate import SimulationOptions


def test_garcia_simplest_walking_model():
    """Garcia et al. 1998: beta = 1 (leg mass at the foot), mu -> 0, g = L = 1,
    gamma = 0.009. Their theta is our stance angle theta_S (same sign: positive at
    heel strike, foot ahead) and their swing angle is theta_S - phi = theta_N; time is
    in units of sqrt(L/g) = 1 s. mu = 1e-9 stands in for the limit: at mu = 1e-6 the
    multipliers still differ from the limit by 1.3e-5."""
    p = WalkerParams(mass_ratio=1e-9, mass_distribution=1.0, leg_length=1.0, hip_mass=1.0, gravity=1.0)
    lc = find_limit_cycle(p, 0.009)
    assert lc.state[0] == pytest.approx(0.2003109, abs=1e-5)
    assert lc.state[2] == pytest.approx(-0.1998325, abs=1e-5)
    assert lc.step_period == pytest.approx(3.88246, abs=1e-5)
    lead = lc.multipliers[np.argsort(-np.abs(lc.multipliers))[:2]]
    lead = lead[np.argsort(lead.imag)]
    np.testing.assert_allclose(lead, [-0.19010 - 0.55760j, -0.19010 + 0.55760j], atol=1e-5)
    # In this limit the post-impact swing rate is theta_dot cos(2 theta) (Garcia eq. 5).
    assert lc.state[3] == pytest.approx(lc.state[2] * np.cos(2 * lc.state[0]), abs=1e-7)


def test_exact_and_finite_difference_multipliers_agree(params, slope, cycle):
    """The paper's perturbation method agrees with the exact multipliers to within
    the FD error, bounded at run time (tests/fd_bounds.py): truncation by Richardson
    from steps h and 2h, and the integrator's error eps / h, with eps measured
    against the map integrated 100x more tightly (CVODES at 1e-14 instead of 1e-12)."""
    h = 1e-5  # near the optimum h ~ (eps / |C|)^(1/3) for eps ~ 1e-11, |C| ~ 1e3
    J_h = finite_difference_jacobian(params, slope, cycle.state, step=h)
    J_2h = finite_difference_jacobian(params, slope, cycle.state, step=2 * h)
    tight = SimulationOptions(rtol=1e-14, atol=1e-14)
    eps = integrator_error(lambda x: stride_map(params, slope, x)[0],
                           lambda x: simulate(params, slope, x, 1, options=tight).post_impact_states[1], cycle.state, h,
                           ratio=100.0)
    # A CVODES global error larger than 1e-9 would mean the default 1e-12 tolerances are not in force.
    assert eps < 1e-9
    ev_exact = assert_fd_jacobian_agrees(cycle.jacobian, J_h, J_2h, h, eps, cycle.multipliers)
    np.testing.assert_allclose(np.sort_complex(ev_exact), np.sort_complex(cycle.multipliers), atol=1e-12)


REFERENCE_CASES = [
    (0.5, 0.5, 1.0, 9.81, 3.0),
    (1.0, 0.4, 1.2, 9.81, 2.0),
    (0.2, 0.7, 0.9, 9.81, 1.5),
]


@pytest.mark.parametrize("mu,beta,L,g,slope_deg", REFERENCE_CASES[:1])
def test_against_independent_hybrid_simulator(mu, beta, L, g, slope_deg):
    _compare_with_reference(mu, beta, L, g, slope_deg)


@pytest.mark.slow
@pytest.mark.parametrize("mu,beta,L,g,slope_deg", REFERENCE_CASES[1:])
def test_against_independent_hybrid_simulator_more_walkers(mu, beta, L, g, slope_deg):
    _compare_with_reference(mu, beta, L, g, slope_deg)


def _compare_with_reference(mu, beta, L, g, slope_deg):
    slope = np.deg2rad(slope_deg)
    lc = find_limit_cycle(WalkerParams(mass_ratio=mu, mass_distribution=beta, leg_length=L, gravity=g), slope)
    ref = ReferenceWalker(mu, beta, L, 10.0, g, slope)
    x, T = ref.fixed_point(lc.state + 1e-4 * np.array([1.0, -1.0, 1.0, 1.0]), lc.step_period)
    # Fixed points of two maps integrated to ~1e-11 (DOP853 at 1e-13, CVODES at 1e-12):
    # they differ by about that error times |(I - J)^-1| (~ 1 / (1 - max|multiplier|)
    # ~ 3), plus fsolve's xtol 1e-13: ~1e-10. 1e-7 is generous but far below any
    # modelling error (a wrong impact or mass term moves the cycle by > 1e-3).
    assert np.max(np.abs(x - lc.state)) < 1e-7
    assert abs(T - lc.step_period) < 1e-7
    # FD multipliers of the reference (DOP853 at 1e-13) within a run-time bound of
    # their error (tests/fd_bounds.py), eps measured against DOP853 at 2.5e-14
    # (scipy's floor, 100 machine epsilons): ratio 4. Taken at lc.state, so that the
    # fixed-point difference (< 1e-7) does not enter.
    h = 1e-5
    J_h, J_2h = ref.jacobian(lc.state, T, h), ref.jacobian(lc.state, T, 2 * h)
    tight = ReferenceWalker(mu, beta, L, 10.0, g, slope, rtol=2.5e-14)
    eps = integrator_error(lambda z: ref.step(z, 1.5 * T)[0], lambda z: tight.step(z, 1.5 * T)[0], lc.state, h,
                           ratio=1e-13 / 2.5e-14)
    assert eps < 1e-9  # far above DOP853's global error at 1e-13: the tolerances are not in force
    assert_fd_jacobian_agrees(lc.jacobian, J_h, J_2h, h, eps, lc.multipliers)


def test_default_search_finds_the_long_gait_for_many_walkers():
    """No hand-fed guess: the long-period gait is found across parameters, and it is
    a valid long step (checked by simulation, swing leg swinging back at strike)."""
    for mu, beta, slope_deg in [(0.5, 0.5, 0.25), (0.5, 0.5, 8.0), (0.1, 0.9, 2.0), (2.0, 0.3, 1.0), (1.0, 1.0, 3.0)]:
        p = WalkerParams(mass_ratio=mu, mass_distribution=beta)
        lc = find_limit_cycle(p, np.deg2rad(slope_deg))
        assert lc.gait == "long"
        sim = simulate(p, np.deg2rad(slope_deg), lc.state, 1)
        # One step integrated to 1e-12 (global error ~2e-11) against the Newton
        # solution (residual < 1e-11): ~3e-11, and 1e-9 / 1e-8 leave 30x or more.
        assert sim.strike_times[0] == pytest.approx(lc.step_period, abs=1e-8)
        assert sim.pre_impact_states[0, 3] < 0
        np.testing.assert_allclose(sim.post_impact_states[1], lc.state, atol=1e-9)


def test_cold_search_falls_back_to_slope_continuation():
    """mu = 1, beta = 0.5 at 4 deg: no linearized trial converges to the long gait
    directly; the fallback continues it from a shallow slope, and agrees with an
    explicit slope continuation."""
    p = WalkerParams(mass_ratio=1.0, mass_distribution=0.5)
    lc = find_limit_cycle(p, np.deg2rad(4.0))
    sweep = continue_slope(p, np.deg2rad(np.linspace(1.0, 4.0, 7)), locate_period_doubling=False)
    assert lc.gait == "long"
    # The same fixed point reached by two Newton paths, each to a residual < 1e-11
    # with flow tolerance 1e-12: ~1e-10 apart at most.
    assert lc.step_period == pytest.approx(sweep.step_period[-1], abs=1e-9)
    np.testing.assert_allclose(
        lc.state[[0, 2, 3]], [sweep.step_angle[-1], sweep.rate_stance[-1], sweep.rate_swing[-1]], atol=1e-9
    )


def test_continuation_guess_and_clear_errors(params, slope, cycle):
    nxt = find_limit_cycle(params, slope + np.deg2rad(0.1), guess=cycle)
    assert nxt.newton_iterations <= 5
    assert nxt.step_angle > cycle.step_angle
    with pytest.raises(NoLimitCycleError, match="downhill slope"):
        find_limit_cycle(params, np.deg2rad(-2.0))
    with pytest.raises(NoLimitCycleError, match="short-period"):
        # Under the DESIGN.md strike rule, this walker's short-period orbit strikes
        # early (the swing foot emerges from the ground ahead), so there is none.
        find_limit_cycle(params, slope, gait="short")


def test_slope_sweep_trends_and_period_doubling(params):
    slopes = np.deg2rad(np.linspace(0.25, 8.0, 32))
    sweep = continue_slope(params, slopes)
    assert sweep.found.all()
    assert np.all(np.diff(sweep.step_angle) > 0)
    assert np.all(np.diff(sweep.step_length) > 0)
    assert np.all(np.diff(sweep.speed) > 0)
    assert np.all(np.diff(-sweep.rate_stance) > 0)  # stance rate magnitude grows
    assert sweep.rate_swing[0] < 0 < sweep.rate_swing[-1]
    change = (sweep.step_period.max() - sweep.step_period.min()) / sweep.step_period.min()
    assert 0.0 < change < 0.2
    # Period doubling: a multiplier goes through -1 between the bracketing slopes.
    pd = sweep.period_doubling_slope
    assert np.deg2rad(3.0) < pd < np.deg2rad(6.0)
    below = find_limit_cycle(params, pd - 1e-4)
    above = find_limit_cycle(params, pd + 1e-4, guess=below)
    assert below.stable and not above.stable
    assert np.min(below.multipliers.real) > -1.0 > np.min(above.multipliers.real)
    # 100-step simulations on either side: period-1 below, period-2 above.
    gamma = pd + np.deg2rad(0.2)
    sim = simulate(params, gamma, find_limit_cycle(params, gamma).state + 1e-4, 100)
    assert sim.ok and classify_gait(sim.post_impact_states) == "period-2"
    gamma = pd - np.deg2rad(0.5)
    sim = simulate(params, gamma, find_limit_cycle(params, gamma).state + 1e-4, 100)
    assert sim.ok and classify_gait(sim.post_impact_states) == "period-1"


def test_strike_search_round_off_regression():
    """mu = 1.03, beta = 0.2 at 3.5 deg once raised a brentq ValueError from the
    strike search (re-integration round-off at a bracket end). The search must end
    cleanly: a valid first strike, or NoLimitCycleError. (Until issue 15 it found a
    "long" gait of 0.4288 s whose strike was the swing foot emerging ahead of the
    stance foot from 0.33 um below the slope just after the feet passed: by the graze
    rule, walker.simulate.GRAZE_DEPTH = 0.01 mm, that is not a strike, and no such
    gait exists.)"""
    p = WalkerParams(mass_ratio=1.03, mass_distribution=0.2)
    try:
        lc = find_limit_cycle(p, np.deg2rad(3.5))
    except NoLimitCycleError as err:
        assert "long-period" in str(err)
        return
    sim = simulate(p, np.deg2rad(3.5), lc.state, 1)
    assert sim.ok
    assert sim.strike_times[0] == pytest.approx(lc.step_period, abs=1e-8)  # as in the default-search test
