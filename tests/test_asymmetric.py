"""Unequal legs: per-leg parameters, the invariants of tests/test_model.py with unequal
legs, and two-step (stride) limit cycles (symmetric reduction, period-2 gaits,
leg-length discrepancy).

Tolerances on integrated quantities come from one estimate: CVODES at rtol = atol =
1e-12 leaves a global error of about 2e-11 per step here (measured against 1e-14; see
tests/fd_bounds.py), and the cycle searches stop at a Newton residual of 1e-11. A
fixed point then carries about that error times 1 / (1 - max|multiplier|) (a few), so
states and periods compared to 1e-9 .. 1e-8 keep a margin of 30x or more; the
finite-difference test derives its bound at run time.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.fd_bounds import assert_fd_jacobian_agrees, integrator_error
from walker import AsymmetricWalkerParams, LegParams, NoLimitCycleError, WalkerParams, find_limit_cycle, simulate
from walker.model import numeric
from walker.params import PARAM_NAMES
from walker.simulate import SimulationOptions
from walker.stride import (
    find_stride_cycle,
    finite_difference_stride_jacobian,
    follow_leg_homotopy,
    section_state,
    stride_map,
    symmetry_index,
)

RNG = np.random.default_rng(20261214)
SLOPE = float(np.deg2rad(3.0))
# Right leg 1% shorter, lighter and with its mass further down; the two-step
# passive gait exists for it at 3 deg (it is lost near 1.4% for equal masses).
UNEQUAL = AsymmetricWalkerParams(left=LegParams(0.5, 0.5, 1.0), right=LegParams(0.45, 0.55, 0.99))
SHORT3 = AsymmetricWalkerParams(left=LegParams(0.5, 0.5, 1.0), right=LegParams(0.5, 0.5, 0.97))


@pytest.fixture(scope="module")
def unequal_cycle():
    return find_stride_cycle(UNEQUAL, SLOPE)


def test_leg_params_validation_and_vector_layout():
    with pytest.raises(ValueError, match=r"LegParams.leg_length must be > 0, got -1.0"):
        LegParams(leg_length=-1.0)
    with pytest.raises(ValueError, match=r"LegParams.mass_distribution must be in \(0, 1\], got 1.2"):
        LegParams(mass_distribution=1.2)
    with pytest.raises(ValueError, match=r"LegParams.mass_ratio must be a real number"):
        LegParams(mass_ratio="0.5")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"AsymmetricWalkerParams.hip_mass must be > 0, got 0.0"):
        AsymmetricWalkerParams(hip_mass=0.0)
    with pytest.raises(ValueError, match=r"AsymmetricWalkerParams.left must be a LegParams"):
        AsymmetricWalkerParams(left=0.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="side must be 'left' or 'right'"):
        UNEQUAL.vector(0.0, "middle")
    v = UNEQUAL.vector(0.1, "right")
    assert v[PARAM_NAMES.index("stance_leg_length")] == 0.99
    assert v[PARAM_NAMES.index("stance_leg_mass")] == pytest.approx(4.5)
    assert v[PARAM_NAMES.index("swing_mass_distribution")] == 0.5
    np.testing.assert_array_equal(UNEQUAL.vector(0.1, "left"), np.r_[v[:3], v[6:9], v[3:6]])
    sym = WalkerParams(mass_ratio=0.3, mass_distribution=0.7, leg_length=0.9)
    a = sym.as_asymmetric()
    assert a.symmetric and a == AsymmetricWalkerParams.from_symmetric(sym)
    for side in ("left", "right"):
        np.testing.assert_array_equal(a.vector(0.05, side), sym.vector(0.05))
    assert a.total_mass == pytest.approx(sym.total_mass)
    assert SHORT3.leg_length_discrepancy == pytest.approx(0.03 / 0.985)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.hip_mass = 3.0  # type: ignore[misc]


def _strike_set_state(p: np.ndarray, theta_s: float) -> np.ndarray:
    """A pre-impact posture (theta_S < 0 behind, theta_N > 0 ahead) with both feet
    on the slope, L_S cos(theta_S) = L_N cos(theta_N), and random rates."""
    theta_n = np.arccos(p[4] * np.cos(theta_s) / p[7])
    return np.array([theta_s, theta_n, RNG.uniform(-3, 0), RNG.uniform(-3, 3)])


@pytest.mark.parametrize("stance", ["left", "right"])
def test_strike_geometry_on_the_slope_with_unequal_legs(stance):
    p = UNEQUAL.vector(SLOPE, stance)
    for _ in range(10):
        x = _strike_set_state(p, -RNG.uniform(0.2, 0.5))
        assert abs(numeric("guard")(x, p)) < 1e-15
        assert abs(numeric("strike_function")(x, p)) < 1e-14
        lead = numeric("swing_foot_ahead")(x, p)
        assert lead == pytest.approx(p[4] * np.sin(-x[0]) + p[7] * np.sin(x[1]), abs=1e-15) and lead > 0
        # The post-impact posture is on the stride section of the new stance leg.
        x_plus = numeric("impact")(x, p)
        q = UNEQUAL.vector(SLOPE, UNEQUAL.other(stance))
        on_section, _ = section_state(x_plus[0], x_plus[2], x_plus[3], q)
        np.testing.assert_allclose(on_section, x_plus, atol=1e-14)


@pytest.mark.parametrize("stance", ["left", "right"])
def test_impact_conserves_both_angular_momenta_with_unequal_legs(stance):
    p = UNEQUAL.vector(SLOPE, stance)
    p_after = UNEQUAL.vector(SLOPE, UNEQUAL.other(stance))
    for _ in range(10):
        x_minus = _strike_set_state(p, -RNG.uniform(0.15, 0.5))
        x_plus = numeric("impact")(x_minus, p)
        assert x_plus[0] == x_minus[1] and x_plus[1] == x_minus[0]
        H_before = numeric("momentum_about_swing_foot")(x_minus, p)
        H_after = numeric("momentum_about_stance_foot")(x_plus, p_after)
        assert abs(H_after - H_before) <= 1e-12 * max(1.0, abs(H_before))
        L_before = numeric("stance_leg_momentum_about_hip")(x_minus, p)
        L_after = numeric("swing_leg_momentum_about_hip")(x_plus, p_after)
        assert abs(L_after - L_before) <= 1e-12 * max(1.0, abs(L_before))
        assert numeric("kinetic_energy")(x_plus, p_after) < numeric("kinetic_energy")(x_minus, p)


def test_energy_is_conserved_in_both_swings_with_unequal_legs(unequal_cycle):
    """Relative drift of T + V below 1e-9 over each step of the stride (the long
    left leg's stance, then the short right leg's), each with its stance vector."""
    sim = simulate(UNEQUAL, SLOPE, unequal_cycle.state, 2)
    assert sim.ok and list(np.unique(sim.stance_leg)) == [0, 1]
    for k, side in enumerate(("left", "right")):
        p = UNEQUAL.vector(SLOPE, side)
        E = np.array([numeric("energy")(x, p) for x in sim.x[sim.step_index == k]])
        # rtol 1e-12 per internal step, ~100 steps per swing: drift <~ 1e-10 (measured 7e-13).
        assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-9


def test_simulated_strikes_of_unequal_legs(unequal_cycle):
    """At each simulated strike the swing foot is on the slope and ahead; the long
    leg's mid-swing scuff (its foot below the slope as it passes) is not a strike."""
    sim = simulate(UNEQUAL, SLOPE, unequal_cycle.state, 2)
    for k, side in enumerate(("left", "right")):
        p = UNEQUAL.vector(SLOPE, side)
        xm = sim.pre_impact_states[k]
        assert abs(numeric("guard")(xm, p)) < 1e-12
        assert numeric("swing_foot_ahead")(xm, p) == pytest.approx(sim.step_lengths[k], abs=1e-15)
        assert sim.step_lengths[k] > 0
    # Step 1: the long left leg swings over the short right leg. Its foot is below
    # the slope when the feet pass, and the step still lasts past that.
    p = UNEQUAL.vector(SLOPE, "right")
    xs = sim.x[sim.step_index == 1]
    lead = np.array([numeric("swing_foot_ahead")(x, p) for x in xs])
    height = np.array([numeric("guard")(x, p) for x in xs])
    passing = np.flatnonzero(np.diff(np.sign(lead)) > 0)[0]
    assert height[passing] < 0 and height[passing + 1] < 0
    assert np.max(height[passing:]) > 0  # the foot emerges, then comes down to strike
    np.testing.assert_allclose(sim.step_periods, unequal_cycle.step_periods, atol=1e-9)


def test_energy_balance_over_a_stride_with_unequal_legs(unequal_cycle):
    """KE lost at the two impacts = gravity work over the stride (total mass times
    g sin(gamma) times the stride length), to 1e-8 relative."""
    c = unequal_cycle
    ke = numeric("kinetic_energy")
    ps = [UNEQUAL.vector(SLOPE, s) for s in c.stance]
    lost = sum(ke(c.pre_impact_states[k], ps[k]) - ke(c.states[(k + 1) % 2], ps[(k + 1) % 2]) for k in range(2))
    work = UNEQUAL.total_mass * UNEQUAL.gravity * np.sin(SLOPE) * c.stride_length
    assert lost > 0
    assert abs(lost - work) / work < 1e-8
    # The two steps are unequal, so a single step does not balance on its own.
    one = ke(c.pre_impact_states[0], ps[0]) - ke(c.states[1], ps[1])
    one_work = UNEQUAL.total_mass * UNEQUAL.gravity * np.sin(SLOPE) * c.step_lengths[0]
    assert abs(one - one_work) / one_work > 1e-4  # 7.7e-4 here


def test_symmetric_stride_cycle_is_the_one_step_cycle_twice(params, slope, cycle):
    sc = find_stride_cycle(params, slope)
    np.testing.assert_allclose(sc.states, [cycle.state, cycle.state], atol=1e-8)
    np.testing.assert_allclose(sc.step_periods, cycle.step_period, atol=1e-8)
    np.testing.assert_allclose(sc.step_lengths, cycle.step_length, atol=1e-8)
    for lam in cycle.multipliers**2:
        assert np.min(np.abs(sc.multipliers - lam)) < 1e-6
    assert sc.step_length_symmetry_index == pytest.approx(0.0, abs=1e-8)
    assert sc.step_period_symmetry_index == pytest.approx(0.0, abs=1e-8)
    # The same walker given as AsymmetricWalkerParams, starting on the right leg.
    sc_r = find_stride_cycle(params.as_asymmetric(), slope, first_stance="right")
    np.testing.assert_allclose(sc_r.state, cycle.state, atol=1e-8)


def test_exact_and_finite_difference_stride_multipliers_agree(unequal_cycle):
    c = unequal_cycle
    # The FD error is bounded at run time (tests/fd_bounds.py): Richardson from h and
    # 2h for the truncation, eps / h with eps measured against CVODES at 1e-14.
    h = 1e-5
    J = finite_difference_stride_jacobian(UNEQUAL, SLOPE, c.state, step=h)
    J_2h = finite_difference_stride_jacobian(UNEQUAL, SLOPE, c.state, step=2 * h)
    tight = SimulationOptions(rtol=1e-14, atol=1e-14)
    eps = integrator_error(lambda x: stride_map(UNEQUAL, SLOPE, x)[0],
                           lambda x: simulate(UNEQUAL, SLOPE, x, 2, options=tight).post_impact_states[2], c.state, h,
                           ratio=100.0)
    assert eps < 1e-9  # far above CVODES' global error at 1e-12: the tolerances are not in force
    assert_fd_jacobian_agrees(c.jacobian, J, J_2h, h, eps, c.multipliers)
    # The other starting leg gives the same gait, shifted by one step.
    other = find_stride_cycle(UNEQUAL, SLOPE, first_stance="right")
    np.testing.assert_allclose(other.states, c.states[::-1], atol=1e-8)
    np.testing.assert_allclose(np.abs(other.multipliers), np.abs(c.multipliers), atol=1e-7)
    assert other.asymmetry() == pytest.approx(c.asymmetry(), abs=1e-9)


def test_asymmetry_metrics_of_the_unequal_walker(unequal_cycle):
    c = unequal_cycle
    m = c.asymmetry()
    # The left (long) leg's step ends on the long leg, reached from the short one.
    assert m["step_length_left_m"] == c.step_lengths[1] and m["step_length_right_m"] == c.step_lengths[0]
    assert m["step_period_left_s"] == c.step_periods[1]
    assert m["step_length_symmetry_index"] == pytest.approx(symmetry_index(c.step_lengths[1], c.step_lengths[0]), abs=0)
    assert abs(m["step_length_symmetry_index"]) > 0.01 and abs(m["step_period_symmetry_index"]) > 0.01
    assert c.speed == pytest.approx(c.stride_length / c.stride_period)


def test_period_two_gait_past_period_doubling(params):
    """mu = beta = 0.5 at 4.6 deg (period doubling at 4.3909 deg): the two-step
    Newton finds the period-2 gait, stable, and a 300-step simulation from near the
    period-1 gait settles on it to 1e-8 in states and step periods."""
    gamma = np.deg2rad(4.6)
    lc = find_limit_cycle(params, gamma)
    assert not lc.stable
    p2 = find_stride_cycle(params, gamma, period_two=True)
    assert abs(p2.step_periods[0] - p2.step_periods[1]) > 1e-2
    assert p2.stable and p2.max_multiplier < 0.5
    sim = simulate(params, gamma, lc.state + 1e-4, 300)
    assert sim.ok
    x, T = sim.post_impact_states, sim.step_periods
    k = 298 if np.abs(x[298] - p2.states[0]).max() < np.abs(x[298] - p2.states[1]).max() else 297
    np.testing.assert_allclose(x[k], p2.states[0], atol=1e-8)
    np.testing.assert_allclose(x[k + 1], p2.states[1], atol=1e-8)
    np.testing.assert_allclose(T[k : k + 2], p2.step_periods, atol=1e-8)
    # The period-1 gait is also a fixed point of the stride map, with squared multipliers.
    p1 = find_stride_cycle(params, gamma, guess=lc)
    np.testing.assert_allclose(p1.state, lc.state, atol=1e-8)
    assert not p1.stable


def test_three_percent_short_leg_on_three_degrees_has_no_passive_stride_cycle():
    """The two-step gait followed from equal legs is lost near a 1.4% discrepancy
    at 3 deg (it is already flip-unstable from about 0.15%); the error says where."""
    with pytest.raises(NoLimitCycleError, match=r"homotopy from the mean walker at fraction 0\.4"):
        find_stride_cycle(SHORT3, SLOPE)


def test_leg_homotopy_reports_where_the_passive_stride_cycle_is_lost():
    """3% shorter right leg at 3 deg: the cycle followed from equal legs is lost
    in a fold (saddle-node): at the last cycle before the bracket a real multiplier
    is close to +1 and the residual Jacobian nearly singular. Along the way the
    cycle passes from stable to flip-unstable (a real multiplier below -1) and
    back; the symmetric start has the one-step multipliers squared."""
    path = follow_leg_homotopy(SHORT3, SLOPE, tol=1e-7, max_step=0.05)
    assert not path.complete
    lo, hi = path.lost_between
    assert 0.0 < lo < hi < 1.0 and hi - lo < 1e-7
    d_lo, d_hi = path.lost_discrepancy
    assert 0.0 < d_lo < d_hi < SHORT3.leg_length_discrepancy
    last = path.cycle.multipliers
    assert np.min(np.abs(last - 1.0)) < 0.02, last
    lc = find_limit_cycle(WalkerParams(leg_length=SHORT3.leg_length), SLOPE)
    np.testing.assert_allclose(np.abs(path.cycles[0].multipliers), np.abs(lc.multipliers) ** 2, atol=1e-8)
    flips = [np.min(c.multipliers.real) < -1.0 for c in path.cycles]
    assert any(flips) and not flips[0] and not flips[-1]


def test_leg_homotopy_completes_for_a_small_discrepancy():
    """0.1% shorter right leg: the path reaches the walker and its end is
    find_stride_cycle's cycle; a stable passive gait with asymmetric steps."""
    walker = AsymmetricWalkerParams(left=LegParams(), right=LegParams(leg_length=0.999))
    path = follow_leg_homotopy(walker, SLOPE)
    assert path.complete and path.lost_between is None
    ref = find_stride_cycle(walker, SLOPE)
    np.testing.assert_allclose(path.cycle.state, ref.state, atol=1e-9)
    assert path.cycle.stable
    assert abs(path.cycle.step_period_symmetry_index) > 1e-3
