"""walker.step_map: one integration per step under a torque schedule, and the step
map's Jacobian from the variational equations with the saltation matrix, against
the independent paths they replace in validate(): simulate's interval-by-interval
integration and central differences of the map it integrates (issue 16)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.params import WalkerParams
from walker.simulate import SimulationOptions, simulate
from walker.spacetime import GaitOptions, _fd_map_jacobian, _sensitivity_map_jacobian, optimize_gait, validate
from walker.step_map import SENSITIVITY_TOL, integrate_step

DEG = math.pi / 180

# CVODES at rtol = atol = 1e-12: the global error of a step's integration (about
# 200 internal steps, |x| ~ 1) is at most a few hundred times the local tolerance,
# ~1e-10, through the torque's kinks at the nodes too. Two integrations that share
# no step sequence then differ by up to twice that; 1e-8 keeps a margin of 50.
INTEGRATION_ERROR = 1e-8  # [rad, rad/s, s]
# The error of the map's value that central differences divide by h: the same.
MAP_ERROR = INTEGRATION_ERROR


@pytest.fixture(scope="module")
def uphill():
    """A gait with torques everywhere: eq. 14 at 2 deg uphill (the paper's small seed)."""
    sol = optimize_gait(WalkerParams(), -2 * DEG, GaitOptions(objective="effort_per_length", seed="paper_small"))
    assert sol.success, sol.reason
    return sol


def test_one_integration_strikes_where_simulate_does(uphill):
    """integrate_step (one CVODES run over the step, the torque looked up in time)
    against simulate (one run per torque interval): the same strike and state."""
    sol = uphill
    T, torque, p = float(sol.step_periods[0]), sol.torque_schedule(0), sol._vectors[0]
    _, _, t_strike, x_minus, bad, x_end = integrate_step(p, sol.x[0, 0], torque, 3 * T)
    assert bad is None
    sim = simulate(sol.params, sol.slope, sol.x[0, 0], 1, torque=torque,
                   options=SimulationOptions(max_step_time=3 * T), first_stance=sol.stance[0])
    assert sim.ok
    assert abs(t_strike - sim.strike_times[0]) < INTEGRATION_ERROR
    np.testing.assert_allclose(x_minus, sim.pre_impact_states[0], atol=INTEGRATION_ERROR)
    # x_end is the state at T = N dt, which for a converged NLP is its last node up to
    # the Hermite-Simpson discretization error (validate's state error, ~1e-7 here).
    assert np.max(np.abs(x_end - sol.x[0, -1])) < 1e-5


def test_sensitivity_jacobian_matches_central_differences(uphill):
    """The n-step map's Jacobian from the variational equations, the saltation
    matrix and the impact Jacobian, against central differences of the map
    integrated by simulate.

    The error of central differences with step h: the strike is at the end of the
    torque profile (the NLP's last node), where the torque's slope jumps to the
    hold's zero, so the map is C1 with a jump in its second derivative there and
    the error is C h (first order, measured: it halves with h), not the C h^2 of a
    smooth map; plus MAP_ERROR / h. C h is estimated from the same differences at
    2 h, |J_2h - J_h| (= C h at first order, 3 C h^2 at second: it bounds both),
    and the variational integration adds about SENSITIVITY_TOL times |J|."""
    sol = uphill
    h = 1e-4
    J = _sensitivity_map_jacobian(sol)
    J_h, J_2h = _fd_map_jacobian(sol, h), _fd_map_jacobian(sol, 2 * h)
    truncation = np.abs(J_2h - J_h)
    bound = 2.0 * truncation + 2.0 * MAP_ERROR / h + 100 * SENSITIVITY_TOL * np.max(np.abs(J))
    err = np.abs(J - J_h)
    assert np.all(err <= bound), (err, bound)
    # The check has teeth: the bound is far below the entries (a wrong saltation
    # matrix or a missing impact Jacobian changes them by O(1)).
    assert np.max(bound) < 0.05 * np.max(np.abs(J))
    ev = np.sort(np.abs(np.linalg.eigvals(J)))
    assert ev[0] < 1e-9 * ev[-1]  # the post-impact map's structural zero


def test_validate_multipliers_by_both_methods(uphill):
    """validate's default multipliers (sensitivities) and its finite-difference
    ones (the old path, step 1e-5: by the estimate above, C h ~ 2e-4 in the
    Jacobian's entries) agree within the baselines' tolerance of every multiplier
    metric (experiments/baseline.py: 1e-3), so switching the method moves no
    reported figure beyond it; an unknown method is refused."""
    a = validate(uphill)
    b = validate(uphill, method="finite_difference")
    assert a.ok and b.ok
    np.testing.assert_allclose(a.multipliers, b.multipliers, atol=1e-3)
    assert a.strike_times[0] == b.strike_times[0]  # the same forward check
    with pytest.raises(ValueError, match="method"):
        validate(uphill, method="exact")


def test_compiled_dop853_path_matches_cvodes(uphill, monkeypatch):
    """integrate_step's fast path (compiled fixed-step DOP853, one step per sample,
    accepted where its error estimate meets the tolerances) against the CVODES path
    it skips: the same strike and states; and a sample that crosses a torque
    interval's end is refused (the pieces are smooth only inside one)."""
    import walker.step_map as step_map
    from walker import compiled

    if not compiled.enabled():
        pytest.skip("no C compiler: the fast path is off")
    sol = uphill
    T, torque, p = float(sol.step_periods[0]), sol.torque_schedule(0), sol._vectors[0]
    assert step_map._fast_flows() is not None
    fast = integrate_step(p, sol.x[0, 0], torque, 3 * T)
    with monkeypatch.context() as m:
        m.setattr(step_map, "_fast_flows", lambda *a: None)
        slow = integrate_step(p, sol.x[0, 0], torque, 3 * T)
    assert fast[4] is None and slow[4] is None
    assert abs(fast[2] - slow[2]) < INTEGRATION_ERROR
    np.testing.assert_allclose(fast[3], slow[3], atol=INTEGRATION_ERROR)
    np.testing.assert_allclose(fast[5], slow[5], atol=INTEGRATION_ERROR)
    h = float(torque.h)
    assert step_map._pieces(torque, np.array([0.5 * h]), np.array([0.75 * h])) is None
    s, c = step_map._pieces(torque, np.array([1.5 * h]), np.array([0.5 * h]))
    assert s[0] == pytest.approx(0.5 * h) and np.allclose(c[:, 0], step_map._coefficients(torque)[6:12])
