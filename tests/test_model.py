"""Physical invariants of the symbolic model (each would fail if the physics were wrong)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from tests.reference_walker import ReferenceWalker
from walker import WalkerParams, simulate
from walker.model import NumericFunction, model

RNG = np.random.default_rng(20261213)


def random_states(n: int) -> np.ndarray:
    q = RNG.uniform(-0.6, 0.6, size=(n, 2))
    qd = RNG.uniform(-3.0, 3.0, size=(n, 2))
    return np.hstack([q, qd])


def test_mass_matrix_and_bias_match_the_hand_derived_equations(params, slope):
    """Lagrange via CasADi against closed forms derived on paper (tests/reference_walker.py)."""
    m = model()
    ref = ReferenceWalker(0.5, 0.5, 1.0, 10.0, 9.81, slope)
    p = params.vector(slope)
    for x in random_states(20):
        u = RNG.normal(size=2)
        xdot = np.array(m.dynamics(x, u, p)).ravel()
        np.testing.assert_allclose(xdot, ref.rhs(0.0, x, u), rtol=1e-12, atol=1e-12)
        M = np.array(m.mass_matrix(x[:2], p))
        np.testing.assert_allclose(M, M.T, atol=0)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_energy_is_conserved_during_a_passive_swing(params, slope, cycle):
    """Relative drift of T + V over one passive step below 1e-9."""
    sim = simulate(params, slope, cycle.state, 1)
    energy = NumericFunction(model().energy)
    p = params.vector(slope)
    E = np.array([energy(x, p) for x in sim.x])
    drift = np.max(np.abs(E - E[0])) / abs(E[0])
    assert drift < 1e-9
    # ...and it is not conserved when the hip torque does work (the check can fail).
    sim_t = simulate(params, slope, cycle.state, 1, torque=lambda t, x: np.array([0.0, 2.0]))
    E_t = np.array([energy(x, p) for x in sim_t.x])
    assert np.max(np.abs(E_t - E_t[0])) / abs(E_t[0]) > 1e-3


@pytest.mark.parametrize("mass_ratio,beta", [(0.5, 0.5), (0.1, 0.9), (2.0, 0.3), (1e-6, 1.0)])
def test_impact_conserves_both_angular_momenta(mass_ratio, beta):
    m = model()
    prm = WalkerParams(mass_ratio=mass_ratio, mass_distribution=beta)
    p = prm.vector(0.05)
    p_after = np.array(ca.vertcat(p[0:3], p[6:9], p[3:6])).ravel()
    for _ in range(10):
        a = RNG.uniform(0.05, 0.5)
        x_minus = np.array([-a, a, RNG.uniform(-3, 0), RNG.uniform(-3, 3)])
        x_plus = np.array(m.impact(x_minus, p)).ravel()
        # The legs swap.
        assert x_plus[0] == x_minus[1] and x_plus[1] == x_minus[0]
        H_before = float(m.momentum_about_swing_foot(x_minus, p))
        H_after = float(m.momentum_about_stance_foot(x_plus, p_after))
        assert abs(H_after - H_before) <= 1e-12 * max(1.0, abs(H_before))
        L_before = float(m.stance_leg_momentum_about_hip(x_minus, p))
        L_after = float(m.swing_leg_momentum_about_hip(x_plus, p_after))
        assert abs(L_after - L_before) <= 1e-12 * max(1.0, abs(L_before))
        # Plastic impact: kinetic energy is lost, never gained.
        assert float(m.kinetic_energy(x_plus, p_after)) < float(m.kinetic_energy(x_minus, p))


def test_impact_matches_the_independent_momentum_computation(params, slope):
    ref = ReferenceWalker(0.5, 0.5, 1.0, 10.0, 9.81, slope)
    m = model()
    for _ in range(10):
        a = RNG.uniform(0.05, 0.5)
        x_minus = np.array([-a, a, RNG.uniform(-3, 0), RNG.uniform(-3, 3)])
        np.testing.assert_allclose(
            np.array(m.impact(x_minus, params.vector(slope))).ravel(), ref.impact(x_minus), atol=1e-12
        )


def test_energy_balance_on_the_limit_cycle(params, slope, cycle):
    """Kinetic energy lost at impact = work of gravity over the step, to 1e-8 relative."""
    m = model()
    p = params.vector(slope)
    sim = simulate(params, slope, cycle.state, 1)
    x_minus, x_plus = sim.pre_impact_states[0], sim.post_impact_states[1]
    lost = float(m.kinetic_energy(x_minus, p)) - float(m.kinetic_energy(x_plus, p))
    # Gravity work: total mass times g sin(gamma) times the distance the centre of
    # mass moves down the slope, which on a period-one gait is one step length.
    work = params.total_mass * params.gravity * np.sin(slope) * sim.step_lengths[0]
    assert lost > 0
    assert abs(lost - work) / work < 1e-8
    # Periodicity closes the books: the kinetic energy gained in swing (the
    # potential drop, measured from the fixed stance foot) equals the loss.
    gained = float(m.kinetic_energy(x_minus, p)) - float(m.kinetic_energy(cycle.state, p))
    assert abs(gained - lost) / lost < 1e-8


def test_symbolic_and_numeric_evaluation_agree(params, slope):
    m = model()
    xs, us, ps = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", 9)
    sym_fn = ca.Function("f", [xs, us, ps], [m.dynamics(xs, us, ps), m.impact(xs, ps), m.energy(xs, ps)])
    fast = NumericFunction(m.dynamics)
    p = params.vector(slope)
    for x in random_states(5):
        u = RNG.normal(size=2)
        out = sym_fn(x, u, p)
        np.testing.assert_array_equal(np.array(out[0]).ravel(), np.array(m.dynamics(x, u, p)).ravel())
        np.testing.assert_array_equal(np.array(out[1]).ravel(), np.array(m.impact(x, p)).ravel())
        np.testing.assert_array_equal(fast(x, u, p), np.array(m.dynamics(x, u, p)).ravel())


def test_input_map_follows_virtual_work(params, slope):
    """Q = (tau_A - tau_H, tau_H): inverse dynamics of the forward dynamics returns u."""
    m = model()
    p = params.vector(slope)
    np.testing.assert_array_equal(np.array(m.input_map()["B"]), [[1.0, -1.0], [0.0, 1.0]])
    for x in random_states(5):
        u = RNG.normal(size=2)
        qdd = np.array(m.accelerations(x, u, p)).ravel()
        np.testing.assert_allclose(np.array(m.inverse_dynamics(x[:2], x[2:], qdd, p)).ravel(), u, atol=1e-10)


def test_guard_signs_and_strike_function(params, slope):
    m = model()
    p = params.vector(slope)
    a = 0.25
    # On the strike set the foot is on the ground and ahead.
    x = np.array([-a, a, -1.0, 0.5])
    assert abs(float(m.guard(x, p))) < 1e-15
    assert float(m.swing_foot_ahead(x, p)) > 0
    assert abs(float(m.strike_function(x, p))) < 1e-15
    # Mid swing with the swing leg between the stance leg and its mirror: below ground.
    assert float(m.guard(np.array([0.2, 0.1, 0, 0]), p)) < 0
    # Equal legs: elevation equals (theta_S + theta_N) / 2 with the foot ahead.
    for th_s, th_n in [(-0.2, 0.3), (0.05, 0.4), (-0.3, 0.1)]:
        assert float(m.strike_function(np.array([th_s, th_n, 0, 0]), p)) == pytest.approx((th_s + th_n) / 2, abs=1e-14)
