"""The n-step space-time optimizer: one step against the passive limit cycle, its
own refinement, forward integration and the paper's qualitative claims; two steps
(the stride): symmetric reduction, the unequal-leg guard against the passive stride
cycle, per-side limits and a powered level gait with a 3 % shorter right leg checked
by forward integration; four steps: the period-4 gait of the cascade."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from walker import WalkerParams, find_limit_cycle
from walker.gait import find_gait, section_state
from walker.params import AsymmetricWalkerParams, LegParams
from walker.simulate import SimulationOptions, flow, simulate
from walker.spacetime import GaitOptions, SideLimits, continue_gait, optimize_gait, recompute_defects, validate
from walker.stride import find_stride_cycle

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
    err = np.abs(sol.x[0, 0] - cycle.state)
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
    assert np.max(np.abs(sol.x[0, 0] - cycle.state)) < 0.2 * DEG * 10  # rates are the looser part
    assert np.max(np.abs(sol.x[0, 0, :2] - cycle.state[:2])) < 0.2 * DEG
    assert validate(sol, multipliers=False).ok


def test_the_pitfall_orbit_is_never_a_success(params, slope):
    """DESIGN.md: without the early-strike guard and the staged solve, IPOPT goes from
    the +-30 deg seed to the zero-torque orbit with T = 0.5819 s that strikes early
    (strategy "single": the "auto" strategy goes on to the passive seed and finds the
    valid gait even without the guard)."""
    naive = GaitOptions(seed="paper_large", early_strike_guard=False, staged=False, strategy="single")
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
            errors.append(max(np.max(np.abs(sol.x[0, 0] - cycle.state)), abs(sol.step_period - cycle.step_period)))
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
        assert sol.x[0, 0, 0] == pytest.approx(lc.state[0], abs=0.01 * DEG)


def test_uphill_powered_gait(params, uphill):
    assert uphill.step_length > 0.1 * params.leg_length
    rms = uphill.torque_rms_normalized
    assert np.all(rms > 1e-2)  # both ankle and hip work
    val = validate(uphill)
    assert val.ok
    assert val.state_error < 1e-3
    assert recompute_defects(uphill) < 1e-8


def test_level_ground(params):
    """eq. 14 on level ground: the optimum shrinks to the minimum step (effort per
    length vanishes with the step): a 1 cm shuffle at GaitOptions.min_step_lead (a
    valid step by the graze rule, or a failure); with a target speed the optimizer
    finds a powered level gait."""
    bare = optimize_gait(params, 0.0, GaitOptions(objective="effort_per_length", seed="paper_large"))
    assert not bare.success or bare.step_length <= 0.0101 * params.leg_length
    paced = optimize_gait(params, 0.0, GaitOptions(objective="effort_per_length", seed="paper_large", speed=0.3))
    assert paced.success, paced.reason
    assert paced.speed == pytest.approx(0.3, abs=1e-6)
    assert paced.step_length > 0.1 * params.leg_length
    assert np.all(paced.torque_rms_normalized > 1e-3)


@pytest.mark.parametrize("slope_deg,limit_deg_s", [(3.0, 50.0), (-2.0, 40.0)])
def test_spasticity_limit_is_active_and_costs_effort(params, slope_deg, limit_deg_s):
    """The limit binds at the samples, and it costs effort: the same problem without
    it (and with the same NLP rules, GaitOptions.crossing_rules), started from the
    limited gait, moves to a cheaper gait that breaks the limit. (Uphill the
    unconstrained search from the seed ends on a costlier branch than the limited
    gait, 45.8 at 0.85 s against 37.6 at the period bound; 50 deg/s does not bind
    on the latter, so the uphill case is 40 deg/s.)"""
    base = GaitOptions(objective="effort_per_length", seed="paper_large")
    limit = limit_deg_s * DEG
    free = optimize_gait(params, slope_deg * DEG, base)
    limited = optimize_gait(params, slope_deg * DEG, dataclasses.replace(base, swing_rate_limit=limit))
    assert free.success and limited.success, limited.reason
    assert limited.active["swing_rate"]
    assert np.max(np.abs(limited.x[0, :, 3])) == pytest.approx(limit, rel=1e-6)
    assert np.max(np.abs(free.x[0, :, 3])) > limit
    released = optimize_gait(params, slope_deg * DEG, dataclasses.replace(base, crossing_rules=True), initial=limited)
    assert released.success, released.reason
    assert limited.objective > released.objective and np.max(np.abs(released.x[0, :, 3])) > limit
    assert validate(limited, multipliers=False).ok
    if slope_deg > 0:
        assert limited.step_period > free.step_period


def test_infeasible_requests_fail_clearly(params, slope):
    """One solve each (strategy "single"; the "auto" routes of an impossible limit are
    tests/test_pathologic.py's)."""
    rate = optimize_gait(params, slope, GaitOptions(seed="paper_large", swing_rate_limit=1 * DEG, strategy="single"))
    assert not rate.success and rate.status and rate.reason
    torque = optimize_gait(
        params,
        -2 * DEG,
        GaitOptions(objective="effort_per_length", seed="paper_large", ankle_torque_limit=1e-3, hip_torque_limit=1e-3,
                    strategy="single"),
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
        x, u = uphill.sample(0, uphill.t[0, k])
        np.testing.assert_allclose(x, uphill.x[0, k], atol=1e-12)
        np.testing.assert_allclose(u, uphill.u[0, k], atol=1e-12)
    schedule = uphill.torque_schedule(0)
    for t in np.linspace(0, uphill.step_period, 17):
        np.testing.assert_allclose(schedule(t), uphill.sample(0, t)[1], atol=1e-10)
    # Hermite-Simpson midpoints: the quadratic torque passes through them.
    t_mid = 0.5 * (uphill.t[0, 3] + uphill.t[0, 4])
    np.testing.assert_allclose(uphill.sample(0, t_mid)[1], uphill.u_mid[0, 3], atol=1e-10)


def test_warm_started_continuation_reuses_the_solver(params):
    sols = continue_gait(params, [1.0 * DEG, 1.5 * DEG, 2.0 * DEG, 2.5 * DEG], GaitOptions())
    assert all(s.success for s in sols)
    assert all(s.build_time == 0.0 for s in sols[1:])
    assert sols[1].iterations < sols[0].iterations
    # The third starts on the secant through the first two, the fourth on the
    # parabola through the first three (continue_gait's predictor): each must end
    # at the gait a cold solve finds. Both stop at IPOPT's tol 1e-10 on a
    # torque-free optimum, whose nodes are fixed to far better than 1e-6 rad (the
    # transcription's own error, 1e-5 at N = 40, is the same in both).
    for sol, slope in ((sols[2], 2.0 * DEG), (sols[3], 2.5 * DEG)):
        cold = optimize_gait(params, slope, GaitOptions())
        np.testing.assert_allclose(sol.x, cold.x, atol=1e-6)
        assert abs(sol.step_period - cold.step_period) < 1e-7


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
    with pytest.raises(ValueError, match="min_strike_rate must be >= 0"):
        GaitOptions(min_strike_rate=-0.1)
    with pytest.raises(ValueError, match="guard_margin must be in"):
        GaitOptions(guard_margin=1.0)
    with pytest.raises(ValueError, match=r"steps must be an integer in \[1, 16\]"):
        optimize_gait(WalkerParams(), 3 * DEG, steps=0)
    # A one-step gait is every step of both legs: per-side limits need two steps.
    with pytest.raises(ValueError, match="use an even number of steps"):
        optimize_gait(WalkerParams(), 3 * DEG, GaitOptions(right=SideLimits(swing_rate_limit=1.0)))
    with pytest.raises(ValueError, match="even number of steps, got steps=1"):
        optimize_gait(AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.97)), 3 * DEG)


def test_side_limits_fall_back_to_the_flat_ones():
    """A side's limit is its SideLimits value where set, else the flat limit of the
    same name; equal sides with an odd number of steps are allowed."""
    opts = GaitOptions(swing_rate_limit=1.0, hip_torque_limit=2.0, right=SideLimits(swing_rate_limit=0.5))
    assert opts.side("right") == SideLimits(swing_rate_limit=0.5, hip_torque_limit=2.0)
    assert opts.side("left") == SideLimits(swing_rate_limit=1.0, hip_torque_limit=2.0)
    same = GaitOptions(swing_rate_limit=1.0, left=SideLimits(swing_rate_limit=1.0))
    assert same.side("left") == same.side("right")


# ----------------------------------------------------------------------------- two steps (a stride)


def test_symmetric_reduction(params: WalkerParams) -> None:
    """Equal legs at 3 deg: both steps of the two-step optimum equal the one-step
    optimum (zero torque). N = 30, the NLP of the other two-step tests (one build)."""
    gait = optimize_gait(params, 3 * DEG, GaitOptions(intervals=30))
    stride = optimize_gait(params, 3 * DEG, GaitOptions(intervals=30), steps=2)
    assert gait.success and stride.success, stride.reason
    assert stride.stance == ("left", "right")
    for k in range(2):
        assert np.max(np.abs(stride.x[k] - gait.x[0])) < 1e-6
        assert abs(stride.step_periods[k] - gait.step_period) < 1e-6
    assert np.max(np.abs(stride.u)) < 1e-6 * params.torque_scale
    asym = stride.asymmetry()
    assert abs(asym["step_length_symmetry_index"]) < 1e-8
    assert abs(asym["step_period_symmetry_index"]) < 1e-8


def test_the_paper_transcription_serves_two_steps(params: WalkerParams) -> None:
    """The paper's scheme (angles only, finite-difference rates) with two steps: for
    equal legs at 3 deg both steps are the one-step optimum of the same scheme and N
    (the same discrete problem twice over), to the solver tolerance (IPOPT tol
    1e-10; 1e-6 leaves room for the conditioning of the 1 / dt^2 differences). The
    trapezoid shares the collocation code of Hermite-Simpson, tested with two steps
    below."""
    opts = GaitOptions(transcription="paper", intervals=12)
    gait = optimize_gait(params, 3 * DEG, opts)
    stride = optimize_gait(params, 3 * DEG, opts, steps=2)
    assert gait.success and stride.success, stride.reason
    for k in range(2):
        assert np.max(np.abs(stride.x[k] - gait.x[0])) < 1e-6
        assert abs(stride.step_periods[k] - gait.step_period) < 1e-6
    assert validate(stride, multipliers=False).ok


def test_guard_keeps_the_passive_stride_cycle() -> None:
    """1 % shorter right leg at 3 deg (a passive stride cycle exists; the 3 % walker
    has none there): with the unequal-leg guard on, the optimum is that cycle."""
    walker = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.99))
    cycle = find_stride_cycle(walker, 3 * DEG, first_stance="left")
    sol = optimize_gait(walker, 3 * DEG, GaitOptions(intervals=30), steps=2)
    assert sol.success, sol.reason
    assert sol.violations["early_strike"] == 0.0
    assert np.max(np.abs(sol.u)) < 1e-6 * walker.torque_scale
    assert np.allclose(sol.step_periods, cycle.step_periods, atol=1e-5)
    assert np.allclose(sol.step_lengths, cycle.step_lengths, atol=1e-5)


def test_symmetric_reduction_on_level_ground(params: WalkerParams) -> None:
    """Equal legs, level ground, eq. 14 at 0.3 m/s: both steps are the one-step
    powered gait (same torques, same period), within the solver tolerance."""
    opts = GaitOptions(intervals=30, objective="effort_per_length", seed="paper_small", speed=0.3)
    gait = optimize_gait(params, 0.0, opts)
    stride = optimize_gait(params, 0.0, opts, steps=2)
    assert gait.success and stride.success, stride.reason
    # The bars of the 3 deg test; measured 5e-11 s, 3e-10 rad(/s), 3e-11 M_H L^2.
    for k in range(2):
        assert abs(stride.step_periods[k] - gait.step_period) < 1e-6
        assert np.max(np.abs(stride.x[k] - gait.x[0])) < 1e-6
        assert np.max(np.abs(stride.u[k] - gait.u[0])) < 1e-6 * params.torque_scale
    assert stride.objective == pytest.approx(gait.objective, rel=1e-6)


@pytest.fixture(scope="module")
def level_llD():
    """3 % shorter right leg on level ground at 0.7 m/s (about the 3 deg passive
    walker's speed). At 0.3 m/s the long-stance step sits on the 2 pi sqrt(L/g)
    period bound (an ill-posed optimum: the short swing foot reaches the floor only
    with the long stance leg >= 14 deg from the normal, so that stride is long)."""
    walker = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.97))
    # N = 60: at N = 40 the end-state discretization error is 1.1e-4 rad/s (HS, 4th order).
    opts = GaitOptions(intervals=60, objective="effort_per_length", seed="paper_small", speed=0.7)
    return walker, optimize_gait(walker, 0.0, opts, steps=2)


def test_leg_length_discrepancy_level_ground(level_llD) -> None:
    walker, sol = level_llD
    assert sol.success, sol.reason
    assert sol.speed == pytest.approx(0.7, abs=1e-6)
    # A well-posed optimum: no step period on its bound.
    lo, hi = 0.05 * walker.time_scale, 2 * math.pi * walker.time_scale
    assert np.all((sol.step_periods > 1.01 * lo) & (sol.step_periods < 0.99 * hi)), sol.step_periods
    asym = sol.asymmetry()
    for name in ("step_length_symmetry_index", "step_period_symmetry_index", "effort_symmetry_index"):
        assert math.isfinite(asym[name]) and abs(asym[name]) > 1e-3, (name, asym[name])
    assert np.all(sol.torque_rms > 1e-3)
    assert min(sol.step_lengths) > 0.1 * walker.leg_length


def test_leg_length_discrepancy_forward_integration(level_llD) -> None:
    """Two steps with walker.simulate, step by step (each step's own torque profile
    and stance leg): from each step's first node the strike is at the last node and
    the post-impact state is the next step's first node; chained from the simulated
    post-impact state the stride still closes (the powered gait is open-loop
    unstable, so the chained errors are larger)."""
    walker, sol = level_llD
    opts = [SimulationOptions(max_step_time=3 * float(T)) for T in sol.step_periods]

    def step(k: int, x0: np.ndarray):
        sim = simulate(walker, 0.0, x0, 1, torque=sol.torque_schedule(k), options=opts[k], first_stance=sol.stance[k])
        assert sim.ok, sim.reason
        return float(sim.strike_times[0]), float(sim.step_lengths[0]), sim.post_impact_states[1]

    for k in range(2):
        t_strike, length, x_plus = step(k, sol.x[k, 0])
        assert abs(t_strike - sol.step_periods[k]) < 1e-4
        assert abs(length - sol.step_lengths[k]) < 1e-4
        assert np.max(np.abs(x_plus - sol.x[1 - k, 0])) < 1e-4
    x = sol.x[0, 0].copy()
    for k in range(2):
        t_strike, _, x = step(k, x)
        assert abs(t_strike - sol.step_periods[k]) < 1e-2 * sol.step_periods[k]
    assert np.max(np.abs(x - sol.x[0, 0])) < 1e-2
    # validate() integrates the same steps: each strike at its node, the links closed.
    val = validate(sol, multipliers=False)
    assert val.ok and np.all(np.abs(val.step_period_errors) < 1e-4) and np.all(val.end_state_errors < 1e-4)


def test_one_sided_swing_rate_limit() -> None:
    """A swing-rate limit on the right leg binds only in step 0 (the right leg swings)."""
    walker = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.99))
    limit = 50 * DEG
    sol = optimize_gait(walker, 3 * DEG, GaitOptions(intervals=30, right=SideLimits(swing_rate_limit=limit)), steps=2)
    assert sol.success, sol.reason
    assert np.max(np.abs(sol.x[0, :, 3])) == pytest.approx(limit, rel=1e-6)
    assert np.max(np.abs(sol.x[1, :, 3])) > 1.5 * limit


def test_hemiplegic_spasticity_nests_between_free_and_bilateral(params: WalkerParams) -> None:
    """Equal legs at 3 deg, |theta_dot_N| <= 50 deg/s while the right leg swings:
    the limit binds in step 0 only, the gait is asymmetric, and the optimum nests
    (each problem is the previous one with more constraints): free <= one-sided <=
    both-sided objective. The flat limit is the both-sided one."""
    limit = 50 * DEG
    base = {"intervals": 30, "objective": "effort"}
    free = optimize_gait(params, 3 * DEG, GaitOptions(**base), steps=2)
    hemi = optimize_gait(params, 3 * DEG, GaitOptions(**base, right=SideLimits(swing_rate_limit=limit)), steps=2)
    both = optimize_gait(params, 3 * DEG, GaitOptions(**base, swing_rate_limit=limit), steps=2)
    assert free.success and hemi.success and both.success, (hemi.reason, both.reason)
    assert np.max(np.abs(hemi.x[0, :, 3])) == pytest.approx(limit, rel=1e-6)
    assert np.max(np.abs(hemi.x[1, :, 3])) > 1.5 * limit
    assert free.objective <= hemi.objective <= both.objective
    asym = hemi.asymmetry()
    assert abs(asym["step_period_symmetry_index"]) > 0.01 and abs(asym["step_length_symmetry_index"]) > 0.01
    # The bilateral limit is the symmetric problem: both steps alike.
    assert abs(both.asymmetry()["step_period_symmetry_index"]) < 1e-6


# ----------------------------------------------------------------------------- four steps: the period-4 gait

PERIOD_4_SLOPE = 4.95 * DEG  # inside the period-4 window (4.9141, 5.0125) deg (tests/test_gait.py)


@pytest.mark.slow
def test_four_steps_from_the_period_one_gait_reach_the_period_four_gait(params: WalkerParams) -> None:
    """Eq. 13 with steps=4 at 4.95 deg, where the period-1 gait (multiplier -1.50)
    and the period-2 gait (-1.17) are flip-unstable and the period-4 gait is stable.
    All three are torque-free, so all three are global minima of eq. 13 (effort 0).

    * Seeded with the period-1 gait repeated 4 times, the optimizer returns the
      period-1 gait: the seed and the NLP are invariant under the shift of the steps
      by one (equal legs), so IPOPT's iterates stay in the shift-invariant subspace,
      which holds only the period-1 gait; and its optimum is a strict local minimum,
      whatever the orbit's dynamic stability (eq. 13 does not see it).
    * Seeded with four passive steps of the walk that starts from the period-1
      state displaced by 0.05 along its flip eigenvector (scaled to a largest
      component of 1: 0.74 deg in theta_S, 0.05 rad/s in rate_N), taken after
      60 walked steps, it returns the period-4 gait: torques below 1e-6 rad/s^2
      RMS, and node states within 0.01 deg of the passive period-4 gait integrated
      by walker.simulate at the optimizer's node times. The walk has left the
      unstable period-1 and period-2 gaits and is attracted to the period-4 gait
      (its distance falls by the multiplier 0.294 every 4 steps), so the seed is
      inside that gait's basin for IPOPT. Seeds taken earlier in the walk lie where
      the basins of the three gaits interleave, and there round-off decides:
      measured at N = 20, the steps right after the displacement (0 walked) give
      the period-4 gait with OpenBLAS's SkylakeX kernel and the period-2 gait with
      its Haswell kernel, and 20 walked steps the reverse; 40 or 60 walked steps
      give the period-4 gait with the SkylakeX, Haswell and Prescott kernels, for
      displacements of -0.03, +0.05 and +0.1.
    """
    g1 = find_gait(params, PERIOD_4_SLOPE, 1)
    g4 = find_gait(params, PERIOD_4_SLOPE, 4, least_period=True)
    opts = GaitOptions(intervals=20)  # Hermite-Simpson at N = 20: node errors ~1e-3 deg (4th order)
    one = optimize_gait(params, PERIOD_4_SLOPE, opts, initial=g1, steps=4)
    assert one.success, one.reason
    # Shift-invariant up to round-off (MUMPS' pivoting is not), which the strict
    # minimum damps: 1e-8 is far above round-off and far below a period-2 split.
    assert np.max(np.abs(one.x - one.x[0])) < 1e-8 and np.ptp(one.step_periods) < 1e-8
    assert abs(one.step_periods[0] - g1.step_periods[0]) < 1e-5  # the period-1 gait (HS N = 20: ~1e-6 s)

    ev, vecs = np.linalg.eig(g1.jacobian)
    flip = vecs[:, np.argmin(ev.real)].real
    flip /= np.max(np.abs(flip))
    x0, _ = section_state(*(g1.state + 0.05 * flip)[[0, 2, 3]], params.vector(PERIOD_4_SLOPE))
    walked = 60
    sim = simulate(params, PERIOD_4_SLOPE, x0, walked + 4)
    assert sim.ok, sim.reason
    seed = dataclasses.replace(g4, states=sim.post_impact_states[walked:walked + 4],
                               step_periods=np.asarray(sim.step_periods[walked:walked + 4]))
    sol = optimize_gait(params, PERIOD_4_SLOPE, opts, initial=seed, steps=4)
    assert sol.success, sol.reason
    # IPOPT tol 1e-10 on a quadratic effort leaves ~1e-10; 1e-6 is the bar of issue 13.
    assert np.all(sol.torque_rms_normalized < 1e-6)
    # The optimizer's step 0 is one of the four steps of the cycle: match by the periods.
    shift = min(range(4), key=lambda r: np.max(np.abs(sol.step_periods - np.roll(g4.step_periods, -r))))
    for k in range(4):
        cycle_state = g4.states[(k + shift) % 4]
        exact = np.array([flow(params, PERIOD_4_SLOPE, cycle_state, float(t)) for t in sol.t[k]])
        # 0.01 deg (and deg/s), issue 13; measured 9e-4 at N = 20, the HS discretization error.
        assert np.max(np.abs(exact - sol.x[k])) < 0.01 * DEG, k


def test_the_skipped_final_solve_is_the_final_problems_optimum(params, slope, monkeypatch) -> None:
    """The homotopy skips its final solve when the last stage's lower step-period
    bounds do not bind (walker.spacetime._released_optimum). Run anyway, IPOPT must
    accept that point: it takes at most a few iterations and moves the gait by no
    more than the two KKT tolerances allow. 1e-8 in the state is the issue-16 measure
    of "the same gait"; both points satisfy the KKT conditions to tol = 1e-10, so
    they differ by about tol times the KKT system's condition (measured 1e-11)."""
    import walker.spacetime as st

    for slope_rad, opts in ((slope, GaitOptions(seed="paper_large")),
                            (-2 * DEG, GaitOptions(objective="effort_per_length", seed="paper_small"))):
        skipped = optimize_gait(params, slope_rad, opts)
        assert skipped.success, skipped.reason
        assert "the last stage's optimum" in skipped.stages[-1], skipped.stages
        with monkeypatch.context() as m:
            m.setattr(st, "_released_optimum", lambda *args: None)
            solved = optimize_gait(params, slope_rad, opts)
        assert solved.success and solved.stages[-1].startswith("final: "), solved.stages
        assert np.max(np.abs(skipped.x - solved.x)) < 1e-8
        assert np.max(np.abs(skipped.u - solved.u)) < 1e-8 * params.torque_scale
        assert abs(skipped.objective - solved.objective) <= 1e-8 * max(1.0, abs(solved.objective))


def test_unset_limits_have_no_rows_and_warm_multipliers_follow_their_groups(params, slope) -> None:
    """A path group without a limit is left out of the NLP (_Key.limits); a warm
    start from a problem with other rows takes each group's multipliers by name."""
    import walker.spacetime as st

    free = optimize_gait(params, slope, GaitOptions(seed="paper_large"))
    limited = optimize_gait(params, slope, GaitOptions(seed="paper_large", swing_rate_limit=80 * DEG))
    assert free.success and limited.success, (free.reason, limited.reason)
    layout_free = dict(zip(st.GROUP_ORDER, free.warm["layout"]))
    layout_limited = dict(zip(st.GROUP_ORDER, limited.warm["layout"]))
    samples = 2 * free.intervals + 1  # Hermite-Simpson: nodes and midpoints
    assert all(layout_free[g] == 0 for g in st.PATH_GROUPS)
    assert layout_limited["swing_rate"] == samples
    assert all(layout_limited[g] == 0 for g in st.PATH_GROUPS if g != "swing_rate")
    # The limited problem's multipliers, placed in the free problem's rows.
    groups, n_g = {}, 0
    for name, size in layout_free.items():
        groups[name] = slice(n_g, n_g + int(size))
        n_g += int(size)
    lam = st._warm_lam_g(groups, n_g, limited.warm)
    start = 0
    for name, size in layout_limited.items():
        size = int(size)
        if layout_free[name] == size:
            np.testing.assert_array_equal(lam[groups[name]], limited.warm["lam_g"][start:start + size])
        start += size
    assert n_g == len(free.warm["lam_g"])
    # The warm start solves the free problem (to a local optimum: from the limited
    # gait that is another one, 0.0112, not the passive gait).
    again = optimize_gait(params, slope, GaitOptions(seed="paper_large"), initial=limited)
    assert again.success, again.reason
