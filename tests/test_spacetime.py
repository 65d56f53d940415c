"""The space-time optimizer against the passive limit cycle, its own refinement,
forward integration, and the paper's qualitative claims."""

from __future__ import annotations

import numpy as np
import pytest

from walker import WalkerParams, find_limit_cycle
from walker.spacetime import GaitOptions, continue_gait, optimize_gait, recompute_defects, validate

DEG = np.pi / 180


@pytest.fixture(scope="module")
def uphill(params):
    sol = optimize_gait(params, -2 * DEG, GaitOptions(objective="effort_per_length", seed="paper_large"))
    assert sol.success, sol.reason
    return sol


@pytest.mark.parametrize("seed", ["paper_small", "paper_large"])
def test_downhill_rediscovers_passive_walking(params, slope, cycle, seed):
    sol = optimize_gait(params, slope, GaitOptions(seed=seed))
    assert sol.success, sol.reason
    assert np.all(sol.torque_rms_normalized < 1e-3)
    err = np.abs(sol.x[0] - cycle.state)
    assert np.all(err[:2] < 0.01 * DEG) and np.all(err[2:] < 0.05 * DEG)
    assert abs(sol.step_period - cycle.step_period) < 1e-3
    val = validate(sol)
    assert val.ok and not val.early_strike
    assert val.stable
    # Torque-free, so the feedforward multipliers are the passive ones.
    np.testing.assert_allclose(np.sort(np.abs(val.multipliers)), np.sort(np.abs(cycle.multipliers)), atol=1e-3)
    assert val.max_defect < 1e-8


@pytest.mark.parametrize("seed", ["paper_small", "paper_large"])
def test_paper_transcription_downhill(params, slope, cycle, seed):
    """Second order: at 40 intervals it is within 0.2 deg of the cycle (the 0.01 deg
    bar needs about 200 intervals; see the convergence test)."""
    sol = optimize_gait(params, slope, GaitOptions(transcription="paper", seed=seed))
    assert sol.success, sol.reason
    assert np.max(np.abs(sol.x[0] - cycle.state)) < 0.2 * DEG * 10  # rates are the looser part
    assert np.max(np.abs(sol.x[0, :2] - cycle.state[:2])) < 0.2 * DEG
    assert validate(sol, multipliers=False).ok


def test_the_pitfall_orbit_is_never_a_success(params, slope):
    """DESIGN.md: without the early-strike guard and the staged solve, IPOPT goes from
    the +-30 deg seed to the zero-torque orbit with T = 0.5819 s that strikes early."""
    naive = GaitOptions(seed="paper_large", early_strike_guard=False, staged=False)
    sol = optimize_gait(params, slope, naive)
    assert sol.step_period == pytest.approx(0.5819, abs=2e-3)
    assert not sol.success and sol.status == "Invalid_Step"
    assert "before the last node" in sol.reason
    val = validate(sol, multipliers=False)
    assert val.early_strike and not val.ok
    assert 0.30 < val.strike_time < 0.36


@pytest.mark.slow
def test_convergence_order(params, slope, cycle):
    """Error against the passive limit cycle as the intervals double: order 2 for
    paper and trapezoidal, 4 for Hermite-Simpson."""
    expected = {"paper": 2.0, "trapezoidal": 2.0, "hermite_simpson": 4.0}
    for transcription, order in expected.items():
        errors = []
        for N in (10, 20, 40):
            sol = optimize_gait(params, slope, GaitOptions(transcription=transcription, intervals=N))
            assert sol.success
            errors.append(max(np.max(np.abs(sol.x[0] - cycle.state)), abs(sol.step_period - cycle.step_period)))
        rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
        assert np.all(np.abs(rates - order) < 0.35), (transcription, rates)


def test_eq14_downhill_is_passive_walking(params):
    """eq. 14 is non-negative and zero at the passive gait, so downhill it returns the
    passive gait (the paper reports +0.35 deg longer steps; see REPRODUCTION notes)."""
    for slope_deg in (1.0, 5.0):
        lc = find_limit_cycle(params, slope_deg * DEG)
        sol = optimize_gait(params, slope_deg * DEG, GaitOptions(objective="effort_per_length", seed="paper_large"))
        assert sol.success
        assert np.all(sol.torque_rms_normalized < 1e-3)
        assert sol.x[0, 0] == pytest.approx(lc.state[0], abs=0.01 * DEG)


def test_uphill_powered_gait(params, uphill):
    assert uphill.step_length > 0.1 * params.leg_length
    rms = uphill.torque_rms_normalized
    assert np.all(rms > 1e-2)  # both ankle and hip work
    val = validate(uphill)
    assert val.ok
    assert val.state_error < 1e-3
    assert recompute_defects(uphill) < 1e-8


def test_level_ground(params):
    """eq. 14 on level ground: the optimum shrinks to a zero-length step (effort per
    length vanishes with the step), which is reported as a failure, not a gait; with
    a target speed the optimizer finds a powered level gait."""
    bare = optimize_gait(params, 0.0, GaitOptions(objective="effort_per_length", seed="paper_large"))
    assert not bare.success
    paced = optimize_gait(params, 0.0, GaitOptions(objective="effort_per_length", seed="paper_large", speed=0.3))
    assert paced.success, paced.reason
    assert paced.speed == pytest.approx(0.3, abs=1e-6)
    assert paced.step_length > 0.1 * params.leg_length
    assert np.all(paced.torque_rms_normalized > 1e-3)


@pytest.mark.parametrize("slope_deg", [3.0, -2.0])
def test_spasticity_limit_is_active_and_costs_effort(params, slope_deg):
    base = GaitOptions(objective="effort_per_length", seed="paper_large")
    free = optimize_gait(params, slope_deg * DEG, base)
    limited = optimize_gait(params, slope_deg * DEG, GaitOptions(**{**base.__dict__, "swing_rate_limit": 50 * DEG}))
    assert free.success and limited.success, limited.reason
    assert limited.active["swing_rate"]
    assert np.max(np.abs(limited.x[:, 3])) == pytest.approx(50 * DEG, rel=1e-6)
    assert np.max(np.abs(free.x[:, 3])) > 50 * DEG
    assert limited.objective > free.objective
    assert validate(limited, multipliers=False).ok
    if slope_deg > 0:
        assert limited.step_period > free.step_period


def test_infeasible_requests_fail_clearly(params, slope):
    rate = optimize_gait(params, slope, GaitOptions(seed="paper_large", swing_rate_limit=1 * DEG))
    assert not rate.success and rate.status and rate.reason
    torque = optimize_gait(
        params,
        -2 * DEG,
        GaitOptions(objective="effort_per_length", seed="paper_large", ankle_torque_limit=1e-3, hip_torque_limit=1e-3),
    )
    assert not torque.success
    assert "Infeasible" in torque.status or "violation" in torque.reason


def test_end_state_error_shrinks_with_refinement(params, uphill):
    coarse = optimize_gait(
        params, -2 * DEG, GaitOptions(objective="effort_per_length", seed="paper_large", intervals=20)
    )
    assert coarse.success
    assert validate(uphill, multipliers=False).state_error < validate(coarse, multipliers=False).state_error


def test_sample_and_schedule_are_consistent(uphill):
    for k in (0, 7, uphill.intervals):
        x, u = uphill.sample(uphill.t[k])
        np.testing.assert_allclose(x, uphill.x[k], atol=1e-12)
        np.testing.assert_allclose(u, uphill.u[k], atol=1e-12)
    schedule = uphill.torque_schedule()
    for t in np.linspace(0, uphill.step_period, 17):
        np.testing.assert_allclose(schedule(t), uphill.sample(t)[1], atol=1e-10)
    # Hermite-Simpson midpoints: the quadratic torque passes through them.
    t_mid = 0.5 * (uphill.t[3] + uphill.t[4])
    np.testing.assert_allclose(uphill.sample(t_mid)[1], uphill.u_mid[3], atol=1e-10)


def test_warm_started_continuation_reuses_the_solver(params):
    sols = continue_gait(params, [1.0 * DEG, 1.5 * DEG, 2.0 * DEG], GaitOptions())
    assert all(s.success for s in sols)
    assert sols[1].build_time == 0.0 and sols[2].build_time == 0.0
    assert sols[1].iterations < sols[0].iterations


def test_ipopt_is_quiet(params, slope, capfd):
    optimize_gait(params, slope, GaitOptions(intervals=12))
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match=r"intervals must be an integer in \[4, 400\], got 0"):
        GaitOptions(intervals=0)
    with pytest.raises(ValueError, match="transcription must be one of"):
        GaitOptions(transcription="rk4")
    with pytest.raises(ValueError, match="swing_rate_limit must be a positive number"):
        GaitOptions(swing_rate_limit=-1.0)
    with pytest.raises(ValueError, match="seed='passive' needs a passive gait"):
        optimize_gait(WalkerParams(), -2 * DEG, GaitOptions(seed="passive"))
