"""Hybrid forward integration: events, falls, the paper's protocol, two engines."""

from __future__ import annotations

import time

import numpy as np
import pytest

from walker import SimulationOptions, find_limit_cycle, simulate
from walker.limit_cycle import classify_gait


def test_paper_protocol_converges_to_the_limit_cycle(params, slope, cycle):
    """100 steps from +-15 deg, stance leg at 60 deg/s forward, swing leg at rest
    (paper, Figure 2): converged to four decimals, equal to find_limit_cycle."""
    x0 = np.deg2rad([15.0, -15.0, -60.0, 0.0])
    sim = simulate(params, slope, x0, 100)
    assert sim.ok and sim.steps_completed == 100
    post = sim.post_impact_states
    # Four decimals (rad and rad/s) reached within a few steps and kept.
    first = next(k for k in range(1, 101) if np.all(np.abs(post[k:] - post[-1]) < 5e-5))
    assert first <= 25
    # After 100 steps the start has decayed (0.58^100); what is left is each step's
    # integration error eps ~ 2e-11 (CVODES at 1e-12 against 1e-14, measured; see
    # tests/fd_bounds.py) summed by the contracting map, eps / (1 - 0.58) ~ 5e-11,
    # plus the cycle's Newton tolerance 1e-11. 1e-8 is 100x that estimate.
    np.testing.assert_allclose(post[-1], cycle.state, atol=1e-8)
    assert sim.step_periods[-1] == pytest.approx(cycle.step_period, abs=1e-8)
    assert np.all(np.abs(cycle.multipliers) < 1)


def test_two_engines_agree(params, slope):
    x0 = np.deg2rad([15.0, -15.0, -60.0, 0.0])
    a = simulate(params, slope, x0, 5, options=SimulationOptions(engine="casadi"))
    b = simulate(params, slope, x0, 5, options=SimulationOptions(engine="scipy"))
    # Both integrate to 1e-12: each step's global error is ~2e-11 (measured), carried
    # through 5 steps of a map whose Jacobian norm is ~1 off the cycle: ~1e-10. 1e-9
    # leaves 10x for other CPUs (measured 2e-11 / 3e-11 here).
    np.testing.assert_allclose(a.post_impact_states, b.post_impact_states, atol=1e-9)
    np.testing.assert_allclose(a.strike_times, b.strike_times, atol=1e-9)


def test_scuff_is_ignored_and_the_long_step_is_taken(params, slope, cycle):
    sim = simulate(params, slope, cycle.state, 1)
    th_s, th_n = sim.x[:, 0], sim.x[:, 1]
    crossing = np.nonzero(np.diff(np.sign(th_n - th_s)))[0]
    assert len(crossing) == 1  # the legs pass each other once, mid-swing ...
    assert sim.t[crossing[0]] < 0.6 * sim.strike_times[0]  # ... and the step goes on
    x_minus = sim.pre_impact_states[0]
    # The strike time is located by brentq to xtol 1e-14 s; the guard's rate is ~3 rad/s.
    assert x_minus[1] == pytest.approx(-x_minus[0], abs=1e-12) and x_minus[1] > 0
    assert x_minus[3] < 0  # long step: the swing leg has peaked and swings back


def test_early_strike_of_the_invalid_orbit_is_detected(params, slope):
    """DESIGN.md pitfall: the zero-torque periodic orbit with T = 0.5819 s passes
    the stance foot below the ground and emerges ahead at about 0.34 s; that is a
    strike, so the step ends there, not at 0.58 s."""
    from walker.limit_cycle import _newton

    z, _, norm, _ = _newton(np.array([0.2570, -1.2106, -0.7125, 0.5819]), params.vector(slope), 3.0)
    assert norm < 1e-9 and z[3] == pytest.approx(0.5819, abs=1e-3)
    x0 = np.array([z[0], -z[0], z[1], z[2]])
    sim = simulate(params, slope, x0, 1)
    assert sim.ok
    assert 0.30 < sim.strike_times[0] < 0.36
    # The scipy engine sees the same.
    sim_b = simulate(params, slope, x0, 1, options=SimulationOptions(engine="scipy"))
    # Two integrators at 1e-12 over 0.34 s: ~2e-11 each (as in test_two_engines_agree).
    assert sim_b.strike_times[0] == pytest.approx(sim.strike_times[0], abs=1e-9)


@pytest.mark.parametrize(
    "x0,status",
    [
        (np.deg2rad([15.0, -15.0, 0.0, 0.0]), "stopped"),  # no forward rate: falls back
        (np.deg2rad([15.0, -15.0, -400.0, 0.0]), "fell"),  # far too fast
    ],
)
def test_falls_are_reported_not_raised(params, slope, x0, status):
    t0 = time.perf_counter()
    sim = simulate(params, slope, x0, 10)
    assert time.perf_counter() - t0 < 10
    assert not sim.ok
    assert sim.status in ("fell", "stopped")
    assert sim.reason
    assert sim.steps_completed < 10


def test_torque_law_gets_the_time_since_strike(params, slope, cycle):
    seen = []

    def law(t: float, x: np.ndarray) -> np.ndarray:
        seen.append(t)
        return np.zeros(2)

    sim = simulate(params, slope, cycle.state, 2, torque=law)
    assert sim.ok
    assert seen.count(0.0) >= 2  # the clock restarts at each strike
    assert max(seen) < 1.5 * cycle.step_period
    # Two steps of DOP853 at 1e-12 from the fixed point: ~2 eps ~ 4e-11 (measured 3e-12).
    np.testing.assert_allclose(sim.post_impact_states[-1], cycle.state, atol=1e-9)
    # A real torque changes the gait.
    pushed = simulate(params, slope, cycle.state, 1, torque=lambda t, x: np.array([0.0, 1.0]))
    assert np.max(np.abs(pushed.post_impact_states[1] - cycle.state)) > 1e-3


def test_casadi_engine_refuses_a_torque(params, slope, cycle):
    with pytest.raises(ValueError, match="passive walker or a PiecewiseTorque"):
        simulate(
            params, slope, cycle.state, 1, torque=lambda t, x: np.zeros(2), options=SimulationOptions(engine="casadi")
        )


def test_classify_gait():
    a = np.array([1.0, 0, 0, 0])
    b = np.array([1.1, 0, 0, 0])
    assert classify_gait(np.tile(a, (20, 1))) == "period-1"
    assert classify_gait(np.array([a, b] * 10)) == "period-2"
    assert classify_gait(np.random.default_rng(0).normal(size=(20, 4))) == "other"


def test_deterministic(params, slope):
    x0 = np.deg2rad([15.0, -15.0, -60.0, 0.0])
    a = simulate(params, slope, x0, 3)
    b = simulate(params, slope, x0, 3)
    np.testing.assert_array_equal(a.x, b.x)
    _ = find_limit_cycle  # imported for the fixtures' module


def test_compiled_dop853_path_matches_cvodes_and_a_tight_reference(params, slope, monkeypatch):
    """The passive fast path (fixed-step DOP853, compiled, accepted where its error
    estimate meets the tolerances) gives the steps CVODES gives, and is closer than
    CVODES at 1e-12 to CVODES at 1e-14; a fall ends the same way on both paths."""
    import sys

    from walker import compiled

    sim_mod = sys.modules["walker.simulate"]
    if not compiled.enabled():
        pytest.skip("no C compiler: the fast path is off")
    assert sim_mod._dop853_flows(1e-12, 1e-12) is not None
    x0 = np.deg2rad([15.0, -15.0, -60.0, 0.0])
    fast = simulate(params, slope, x0, 20)
    fell_fast = simulate(params, float(np.deg2rad(5.0)), x0, 20)
    with monkeypatch.context() as m:
        m.setattr(sim_mod, "_dop853_flows", lambda rtol, atol: None)
        slow = simulate(params, slope, x0, 20)
        fell_slow = simulate(params, float(np.deg2rad(5.0)), x0, 20)
        tight = simulate(params, slope, x0, 20, options=SimulationOptions(rtol=1e-14, atol=1e-14))
    assert fast.ok and slow.ok
    # CVODES at 1e-12 is ~2e-11 per step off (test above); the two paths agree to that.
    np.testing.assert_allclose(fast.post_impact_states, slow.post_impact_states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.strike_times, slow.strike_times, rtol=0, atol=1e-9)
    err_fast = np.abs(fast.post_impact_states - tight.post_impact_states).max()
    err_slow = np.abs(slow.post_impact_states - tight.post_impact_states).max()
    assert err_fast < err_slow
    # A fall (5 deg from this start) ends the same way on both paths.
    ends = [(r.status, r.steps_completed) for r in (fell_fast, fell_slow)]
    assert ends[0] == ends[1] and ends[0][0] == "fell"
