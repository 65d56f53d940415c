"""The per-step decay of a deviation (walker.decay) and MuJoCo's against the multipliers
(issue 14, "MuJoCo confirms the stability").

Synthetic sequences first (an exact ratio, a growth, a complex pair over a floor),
then the perturbed start and the section projection, then the analytic walk of the
passive 3 deg gait against its exact multipliers, and last (slow) MuJoCo's fitted
rate at two timesteps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker import AsymmetricWalkerParams, LegParams, find_gait
from walker.decay import (
    FLOOR_FACTOR,
    analytic_decay,
    deviations,
    fit_decay,
    fit_window,
    onto_section,
    perturbed_state,
)
from walker.model import numeric
from walker.simulate import flow

HALF_DEG = math.radians(0.5)


@pytest.fixture(scope="module")
def gait(params, slope):
    """The passive 3 deg gait as a walker.gait.Gait (its dominant multipliers are a
    complex pair, 0.580 at +-110 deg)."""
    return find_gait(params, slope)


# --- the fit on synthetic sequences ----------------------------------------------


def test_fit_returns_a_geometric_ratio_and_stops_at_the_floor():
    floor = 1e-9
    d = np.maximum(0.01 * 0.7 ** np.arange(90), floor)  # at the floor from step 46, the last third on it
    fit = fit_decay(d)
    assert fit.floor == floor and fit.decaying and fit.first == 0
    # the window ends at the last step above FLOOR_FACTOR floors
    assert d[fit.last] >= FLOOR_FACTOR * floor > d[fit.last + 1]
    assert abs(fit.rate - 0.7) < 1e-12  # ln d is exactly linear in the window: round-off only
    assert fit.log_stderr < 1e-12


def test_fit_of_a_growth_spans_every_step():
    fit = fit_decay(0.01 * 1.6 ** np.arange(6))
    assert not fit.decaying and (fit.first, fit.last) == (0, 5)
    assert abs(fit.rate - 1.6) < 1e-12


def test_fit_envelope_of_a_complex_pair():
    """A rotating dominant mode (0.58 e^(+-1.92 i), the passive gait's) with a fast
    real mode (0.13) and noise at 1e-7: the line fits the envelope of the
    oscillating norm. Its error is bounded by the modulation that the line cannot
    see: ln d_j = j ln r + m_j, and the least-squares slope is off by
    sum (j - jbar) m_j / sum (j - jbar)^2 <= M sum|j - jbar| / sum (j - jbar)^2, M
    the half range of m_j over the window (computed here from the known r)."""
    r, w = 0.58, 1.92
    j = np.arange(50)
    v = np.array([1.0 + 0.3j, -0.8 + 0.5j, 0.4 - 1.2j, 0.2 + 0.9j])  # the pair's complex eigenvector
    fast = np.array([0.5, -0.5, 1.0, 0.3])
    x = 0.01 * np.real(np.outer((r * np.exp(1j * w)) ** j, v)) + 0.004 * np.outer(0.13**j, fast)
    x += 1e-7 * np.random.default_rng(1).standard_normal(x.shape)
    fit = fit_decay(np.linalg.norm(x, axis=1))
    # from 1e-2 to 3 floors (the noise's norm is 2e-7): ln(1e-2 / 6e-7) / ln(1 / 0.58) = 18
    # steps, less a few where the modulation dips first
    assert fit.decaying and fit.points >= 15
    k = np.arange(fit.first, fit.last + 1)
    m = np.log(fit.deviations[k]) - k * math.log(r)
    half_range = 0.5 * (m.max() - m.min())
    kc = k - k.mean()
    bound = half_range * np.sum(np.abs(kc)) / np.sum(kc**2)
    assert abs(math.log(fit.rate) - math.log(r)) <= bound
    # and the bound means something: about 3 M / K for K ~ 18 points and this ellipse's
    # M ~ 0.2, i.e. a few %, well inside the 20 % the issue allows MuJoCo
    assert bound < 0.05


def test_fit_window_needs_positive_deviations():
    with pytest.raises(ValueError, match="window"):
        fit_window(np.array([1e-2, 0.0, 1e-3]), 0, 2)
    assert not fit_decay(np.array([1e-2, 5e-3])).ok  # too short: a reason, not an exception


# --- the perturbed start and the section -------------------------------------------


@pytest.mark.parametrize("legs", ["equal", "unequal"])
def test_perturbed_state_keeps_both_feet_on_the_slope(params, slope, gait, legs):
    walker = params if legs == "equal" else AsymmetricWalkerParams(left=LegParams(leg_length=1.0),
                                                                   right=LegParams(leg_length=0.97))
    p = walker.vector(slope)  # the left leg in stance, as perturbed_state's default
    x = perturbed_state(walker, slope, gait.state, HALF_DEG)
    assert x[0] == pytest.approx(gait.state[0] + HALF_DEG, abs=1e-15)
    np.testing.assert_array_equal(x[2:], gait.state[2:])  # the rates are not moved
    assert abs(float(numeric("guard")(x, p))) < 1e-15  # the trailing foot on the slope
    if legs == "equal":
        assert x[1] == pytest.approx(gait.state[1] - HALF_DEG, abs=1e-15)
    with pytest.raises(ValueError, match="angle"):
        perturbed_state(walker, slope, gait.state, math.radians(11.0))


def test_onto_section_undoes_a_step_along_the_flow_to_second_order(params, slope, gait):
    """A state dt after the post-impact state, on the exact flow, goes back onto the
    section along a linearized flow: the error is O(dt^2) (halving dt quarters it)."""
    p = params.vector(slope)
    errors = []
    for dt in (2e-4, 1e-4):
        x = flow(params, slope, gait.state, dt)
        back = onto_section(x, np.zeros(2), p)
        assert abs(float(numeric("guard")(back, p))) < 1e-3 * float(numeric("guard")(x, p))
        errors.append(float(np.max(np.abs(back - gait.state))))
    assert 3.0 < errors[0] / errors[1] < 5.0  # second order: 4, within the O(dt^3) terms


def test_deviations_compare_each_step_with_its_pattern_step():
    cycle = np.array([[0.2, -0.2, -1.0, -0.4], [0.25, -0.25, -1.1, -0.3]])
    states = cycle[[1, 0, 1]] + np.array([[1e-3, 0, 0, 0], [0, 0, 2e-3, 0], [0, 0, 0, 0]])
    w = np.array([1.0, 1.0, 0.5, 0.5])
    np.testing.assert_allclose(deviations(states, cycle, w, first_step=1), [1e-3, 1e-3, 0.0], atol=1e-17)


# --- the analytic walk ------------------------------------------------------------------


def test_analytic_decay_of_the_passive_gait_is_its_multiplier(gait):
    """The analytic walk from 0.5 deg off the passive 3 deg gait decays at max
    |multiplier| to within the fit's own error estimate (two standard errors plus the
    envelope bias, about 2 % here), over a window of tens of steps to CVODES's floor."""
    fit = analytic_decay(gait, HALF_DEG)
    assert fit.decaying and fit.points >= 30
    assert abs(fit.rate / gait.max_multiplier - 1.0) <= fit.relative_error
    assert fit.relative_error < 0.03


# --- MuJoCo ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def perturbed_walks(params, slope, gait):
    """25 steps at each timestep (about 2 and 4 s): the deviation reaches MuJoCo's floor
    in about 10, and the last third estimates the floor and MuJoCo's own cycle."""
    from walker.replay import ReplayOptions, passive_reference, replay

    ref = passive_reference(params, slope, gait)
    return {dt: replay(params, slope, "passive", reference=ref,
                       options=ReplayOptions(n_steps=25, timestep=dt, initial_offset=HALF_DEG))
            for dt in (1e-4, 5e-5)}


@pytest.mark.slow
def test_replay_starts_off_the_cycle(params, slope, gait, perturbed_walks):
    walk = perturbed_walks[1e-4]
    np.testing.assert_array_equal(walk.post_impact_states[0], perturbed_state(params, slope, gait.state, HALF_DEG))
    np.testing.assert_allclose(walk.cycle_states, gait.states, atol=1e-6)  # passive_reference's spline: 1e-6
    m = walk.metrics()
    assert m["mujoco/passive/decay_rate"] == walk.decay().rate
    assert m["mujoco/passive/decay_fit_steps"] == walk.decay().points


def test_replay_offset_is_checked():
    from walker.replay import ReplayOptions

    with pytest.raises(ValueError, match="initial_offset"):
        ReplayOptions(initial_offset=math.radians(12.0))


@pytest.mark.slow
def test_mujoco_decay_rate_agrees_with_the_multiplier(gait, perturbed_walks):
    """MuJoCo's fitted decay rate from 0.5 deg off the passive 3 deg gait against max
    |multiplier| = 0.580, at timesteps 1e-4 and 5e-5 s.

    What limits the agreement, each part estimated from this run:
    * noise: MuJoCo resolves each strike to a timestep and spreads the impulse over
      its stiff contact, about 1e-4 (weighted norm) per step, so only about 8 steps
      lie above 3 floors; two standard errors of the fitted ln(rate);
    * the envelope of the complex pair over so short a window: the analytic walk's
      noise-free deviation fitted over the same steps, against the multiplier;
    * the MJCF model (its contact impact is not the ideal one, and its
      discretization): the change of the fitted rate between the two timesteps.
    Their sum must stay within the issue's 20 % for the test to mean anything, and
    the analytic fit, which has none of the noise and the model error, is tighter.
    """
    rho = gait.max_multiplier
    analytic = analytic_decay(gait, HALF_DEG)
    fits = {dt: walk.decay() for dt, walk in perturbed_walks.items()}
    model = abs(fits[1e-4].rate - fits[5e-5].rate) / rho
    for dt, fit in fits.items():
        assert fit.decaying and fit.points >= 6, (dt, fit)
        envelope = abs(fit_window(analytic.deviations, fit.first, fit.last).rate / rho - 1.0)
        tol = math.expm1(2.0 * fit.log_stderr) + envelope + model
        assert tol <= 0.2, (dt, tol)
        assert abs(fit.rate / rho - 1.0) <= tol, (dt, fit.rate, rho, tol)
        assert analytic.relative_error < tol
