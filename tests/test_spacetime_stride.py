"""Two-step space-time optimizer (walker.spacetime_stride): symmetric reduction,
unequal-leg guard against the passive stride cycle, and a powered level gait with a
3 % shorter right leg checked by forward integration over two steps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.params import AsymmetricWalkerParams, LegParams, WalkerParams
from walker.simulate import SimulationOptions, simulate
from walker.spacetime import GaitOptions, optimize_gait
from walker.spacetime_stride import STANCE, SideLimits, StrideOptions, optimize_stride
from walker.stride import find_stride_cycle

DEG = math.pi / 180.0


def test_symmetric_reduction(params: WalkerParams) -> None:
    """Equal legs at 3 deg: both phases equal the one-step optimum (zero torque)."""
    gait = optimize_gait(params, 3 * DEG)
    stride = optimize_stride(params, 3 * DEG)
    assert gait.success and stride.success, stride.reason
    for k in range(2):
        assert np.max(np.abs(stride.x[k] - gait.x)) < 1e-6
        assert abs(stride.step_periods[k] - gait.step_period) < 1e-6
    assert np.max(np.abs(stride.u)) < 1e-6 * params.torque_scale
    asym = stride.asymmetry()
    assert abs(asym["step_length_symmetry_index"]) < 1e-8
    assert abs(asym["step_period_symmetry_index"]) < 1e-8


def test_guard_keeps_the_passive_stride_cycle() -> None:
    """1 % shorter right leg at 3 deg (a passive stride cycle exists; the 3 % walker
    has none there): with the unequal-leg guard on, the optimum is that cycle."""
    walker = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.99))
    cycle = find_stride_cycle(walker, 3 * DEG, first_stance=STANCE[0])
    sol = optimize_stride(walker, 3 * DEG, StrideOptions(intervals=30))
    assert sol.success, sol.reason
    assert sol.violations["early_strike"] == 0.0
    assert np.max(np.abs(sol.u)) < 1e-6 * walker.torque_scale
    assert np.allclose(sol.step_periods, cycle.step_periods, atol=1e-5)
    assert np.allclose(sol.step_lengths, cycle.step_lengths, atol=1e-5)


def test_symmetric_reduction_on_level_ground(params: WalkerParams) -> None:
    """Equal legs, level ground, eq. 14 at 0.3 m/s: both phases are the one-step
    powered gait (same torques, same period), within the solver tolerance."""
    gait = optimize_gait(params, 0.0, GaitOptions(objective="effort_per_length", seed="paper_small", speed=0.3))
    stride = optimize_stride(params, 0.0, StrideOptions(objective="effort_per_length", seed="paper_small", speed=0.3))
    assert gait.success and stride.success, stride.reason
    # The bars of the 3 deg test; measured 5e-11 s, 3e-10 rad(/s), 3e-11 M_H L^2.
    for k in range(2):
        assert abs(stride.step_periods[k] - gait.step_period) < 1e-6
        assert np.max(np.abs(stride.x[k] - gait.x)) < 1e-6
        assert np.max(np.abs(stride.u[k] - gait.u)) < 1e-6 * params.torque_scale
    assert stride.objective == pytest.approx(gait.objective, rel=1e-6)


@pytest.fixture(scope="module")
def level_llD():
    """3 % shorter right leg on level ground at 0.7 m/s (about the 3 deg passive
    walker's speed). At 0.3 m/s the long-stance step sits on the 2 pi sqrt(L/g)
    period bound (an ill-posed optimum: the short swing foot reaches the floor only
    with the long stance leg >= 14 deg from the normal, so that stride is long)."""
    walker = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.97))
    # N = 60: at N = 40 the end-state discretization error is 1.1e-4 rad/s (HS, 4th order).
    opts = StrideOptions(intervals=60, objective="effort_per_length", seed="paper_small", speed=0.7)
    return walker, optimize_stride(walker, 0.0, opts)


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
    """Two steps with walker.simulate, phase by phase (each phase's own torque
    profile and stance leg): from each phase's first node the strike is at the last
    node and the post-impact state is the next phase's first node; chained from the
    simulated post-impact state the stride still closes (the powered gait is
    open-loop unstable, so the chained errors are larger)."""
    walker, sol = level_llD
    opts = [SimulationOptions(max_step_time=3 * float(T)) for T in sol.step_periods]

    def step(k: int, x0: np.ndarray):
        sim = simulate(walker, 0.0, x0, 1, torque=sol.torque_schedule(k), options=opts[k], first_stance=STANCE[k])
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


def test_one_sided_swing_rate_limit() -> None:
    """A swing-rate limit on the right leg binds only in phase 0 (right leg swings)."""
    walker = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.99))
    limit = 50 * DEG
    sol = optimize_stride(walker, 3 * DEG, StrideOptions(intervals=30, right=SideLimits(swing_rate_limit=limit)))
    assert sol.success, sol.reason
    assert np.max(np.abs(sol.x[0, :, 3])) == pytest.approx(limit, rel=1e-6)
    assert np.max(np.abs(sol.x[1, :, 3])) > 1.5 * limit


def test_hemiplegic_spasticity_nests_between_free_and_bilateral(params: WalkerParams) -> None:
    """Equal legs at 3 deg, |theta_dot_N| <= 50 deg/s while the right leg swings:
    the limit binds in phase 0 only, the gait is asymmetric, and the optimum nests
    (each problem is the previous one with more constraints): free <= one-sided <=
    both-sided objective."""
    limit = 50 * DEG
    base = {"intervals": 30, "objective": "effort"}
    free = optimize_stride(params, 3 * DEG, StrideOptions(**base))
    hemi = optimize_stride(params, 3 * DEG, StrideOptions(**base, right=SideLimits(swing_rate_limit=limit)))
    both = optimize_stride(
        params,
        3 * DEG,
        StrideOptions(**base, left=SideLimits(swing_rate_limit=limit), right=SideLimits(swing_rate_limit=limit)),
    )
    assert free.success and hemi.success and both.success, (hemi.reason, both.reason)
    assert np.max(np.abs(hemi.x[0, :, 3])) == pytest.approx(limit, rel=1e-6)
    assert np.max(np.abs(hemi.x[1, :, 3])) > 1.5 * limit
    assert free.objective <= hemi.objective <= both.objective
    asym = hemi.asymmetry()
    assert abs(asym["step_period_symmetry_index"]) > 0.01 and abs(asym["step_length_symmetry_index"]) > 0.01
    # The bilateral limit is the symmetric problem: both phases alike.
    assert abs(both.asymmetry()["step_period_symmetry_index"]) < 1e-6
