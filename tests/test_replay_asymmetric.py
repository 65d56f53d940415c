"""MuJoCo replay of walkers with unequal legs (issue 6, point 4).

MJCF leg_0 is the left leg and leg_1 the right one. The model is checked leg by leg,
then the passive stride cycles of walker.stride and the optimized 3% leg-length
discrepancy (LLD) stride gait of walker.spacetime (steps=2) are replayed, each step
with the reference phase and the parameter vector of its own stance leg.

Findings these tests pin down (measured here, timestep 1e-4):

* The 1% LLD passive stride cycle at 3 deg is unstable (largest stride multiplier
  4.4; the symmetric gait's is 0.34): MuJoCo follows it for the first strides and
  then falls (9 steps), as the analytic model does from a 1e-4 perturbation. It is
  tracked for 20 steps with 0.14 N m RMS feedback. A 0.1% LLD cycle (multiplier
  0.69, yet a 6% step-period asymmetry) walks passively with the symmetric
  walker's bars.
* The longer swing leg's foot passes about 3 cm below the floor at mid-swing (3%
  LLD); its contact stays off until it is ahead and above the floor, and it neither
  collides nor registers a strike there.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from walker.model import NumericFunction, model, numeric
from walker.params import LEGS, AsymmetricWalkerParams, LegParams
from walker.replay import (
    GaitReference,
    ModelMismatchError,
    PassiveReference,
    ReplayOptions,
    ReplayResult,
    build_model,
    passive_reference,
    pinned_dynamics,
    replay,
    verify_model,
)
from walker.spacetime import GaitOptions, optimize_gait
from walker.stride import find_stride_cycle

DEG = np.pi / 180
SLOPE = 3 * DEG


def _walker(right_length: float, left_length: float = 1.0) -> AsymmetricWalkerParams:
    return AsymmetricWalkerParams(left=LegParams(leg_length=left_length), right=LegParams(leg_length=right_length))


@pytest.fixture(scope="module")
def lld1() -> AsymmetricWalkerParams:
    """1% shorter right leg."""
    return _walker(0.99)


@pytest.fixture(scope="module")
def cycle1(lld1):
    return find_stride_cycle(lld1, SLOPE)


@pytest.fixture(scope="module")
def lld3() -> AsymmetricWalkerParams:
    """3% shorter right leg."""
    return _walker(0.97)


@pytest.fixture(scope="module")
def gait3(lld3):
    sol = optimize_gait(lld3, 0.0, GaitOptions(objective="effort_per_length", seed="paper_small", speed=0.7), steps=2)
    assert sol.success, sol.reason
    return sol


@pytest.fixture(scope="module")
def tracking3(lld3, gait3) -> ReplayResult:
    return replay(lld3, 0.0, "tracking", reference=gait3, options=ReplayOptions(n_steps=50))


def _side(leg: int) -> str:
    return LEGS[leg]


def _check_against_cycle(res: ReplayResult, cycle, n: int, period_rtol: float = 0.005, angle_deg: float = 0.2):
    """The first n steps of res against a StrideCycle (or a two-step GaitSolution-like
    step_period_of / states): per-side mean step periods, post-impact stance angles
    of the step's own phase, post-impact rates against the impact map."""
    assert res.steps_completed >= n, res.reason
    periods = res.step_periods[:n]
    legs = res.step_stance_leg
    for side in LEGS:
        swings = legs[:n] == 1 - LEGS.index(side)
        assert swings.any()
        assert abs(np.mean(periods[swings]) / cycle.step_period_of(side) - 1.0) < period_rtol, side
    k = [cycle.stance.index(_side(leg)) for leg in legs[1 : n + 1]]  # phase of each post-impact state
    strike = np.rad2deg(np.abs(res.post_impact_states[1 : n + 1, 0] - cycle.states[k, 0]))
    assert np.max(strike) < angle_deg
    assert np.max(res.rate_errors[:n]) < 0.03


# --- the model, leg by leg ---------------------------------------------------------


def test_each_leg_gets_its_own_values():
    walker = AsymmetricWalkerParams(
        left=LegParams(mass_ratio=0.4, mass_distribution=0.3, leg_length=1.1),
        right=LegParams(mass_ratio=0.6, mass_distribution=0.7, leg_length=0.9),
        hip_mass=8.0,
    )
    m = build_model(walker, SLOPE)
    for leg, side in enumerate(LEGS):
        L, beta = walker.leg(side).leg_length, walker.leg(side).mass_distribution
        assert m.body(f"leg_{leg}").mass[0] == pytest.approx(walker.leg_mass(side))
        np.testing.assert_allclose(m.body(f"leg_{leg}").ipos, [0.0, 0.0, -beta * L])
        np.testing.assert_allclose(m.site(f"foot_{leg}").pos, [0.0, 0.0, -L])
        np.testing.assert_allclose(m.geom(f"rod_{leg}").size[1], L / 2)  # capsule half length


def test_verify_model_names_the_leg(lld3):
    m = build_model(lld3, 0.0)
    verify_model(m, lld3, 0.0)
    swapped = AsymmetricWalkerParams(left=lld3.right, right=lld3.left)
    with pytest.raises(ModelMismatchError, match=r"body leg_0 ipos \[m\] \(left leg\)"):
        verify_model(m, swapped, 0.0)
    heavier = AsymmetricWalkerParams(left=lld3.left, right=LegParams(mass_ratio=0.6, leg_length=0.97))
    with pytest.raises(ModelMismatchError, match=r"body leg_1 mass \[kg\] \(right leg\) is 5.0, expected 6.0"):
        verify_model(m, heavier, 0.0)
    longer = AsymmetricWalkerParams(left=lld3.left, right=LegParams(mass_distribution=0.5 * 0.97))
    with pytest.raises(ModelMismatchError, match=r"site foot_1 pos \[m\] \(right leg\)"):
        verify_model(m, longer, 0.0)  # same mass position beta L, other foot


def test_symmetric_asymmetric_params_build_the_same_model(params, slope, cycle):
    a, b = build_model(params, slope), build_model(AsymmetricWalkerParams.from_symmetric(params), slope)
    compared = 0
    for name in dir(a):
        value = getattr(a, name)
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(b, name), err_msg=name)
            compared += 1
    assert compared > 50
    opts = ReplayOptions(n_steps=1)
    ra = replay(params, slope, "passive", x0=cycle.state, options=opts)
    rb = replay(params.as_asymmetric(), slope, "passive", x0=cycle.state, options=opts)
    np.testing.assert_array_equal(ra.x, rb.x)
    np.testing.assert_array_equal(ra.post_impact_states, rb.post_impact_states)
    assert not ra.asymmetric and rb.asymmetric
    assert "mujoco/passive/step_period_left_s" in rb.metrics()
    assert "mujoco/passive/step_period_left_s" not in ra.metrics()


@pytest.mark.parametrize("stance", LEGS)
def test_mass_matrix_per_stance_leg(lld3, stance):
    """MuJoCo's pinned mass matrix with either leg in stance is walker.model's with
    that stance leg's parameter vector, and not the other one's."""
    mass_matrix = NumericFunction(model().mass_matrix)
    rng = np.random.default_rng(3)
    x = np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(-3.0, 3.0, 2)]
    mj = pinned_dynamics(lld3, SLOPE, x, stance=stance).mass_matrix
    right = mass_matrix(x[:2], lld3.vector(SLOPE, stance))
    wrong = mass_matrix(x[:2], lld3.vector(SLOPE, AsymmetricWalkerParams.other(stance)))
    assert np.max(np.abs(mj - right)) < 1e-9
    assert np.max(np.abs(mj - wrong)) > 1e-3


# --- references ----------------------------------------------------------------------


def test_passive_stride_reference(lld1, cycle1):
    ref = passive_reference(lld1, SLOPE, cycle1)
    assert isinstance(ref, GaitReference) and isinstance(ref, PassiveReference)
    np.testing.assert_allclose(ref.step_periods, cycle1.step_periods, rtol=1e-9)
    strike = numeric("strike_function")
    for k, side in enumerate(cycle1.stance):
        x, u = ref.sample(k, 0.0)
        np.testing.assert_allclose(x, cycle1.states[k], atol=1e-9)
        np.testing.assert_array_equal(u, np.zeros(2))
        x_end, _ = ref.sample(k, 2.0 * ref.step_periods[k])  # clamped to the strike
        np.testing.assert_allclose(x_end, cycle1.pre_impact_states[k], atol=1e-6)
        assert abs(strike(x_end, lld1.vector(SLOPE, side))) < 1e-6


def test_bad_stride_references_raise(lld1, cycle1):
    with pytest.raises(TypeError, match="GaitReference"):
        replay(lld1, SLOPE, "tracking", reference=cycle1)  # a StrideCycle has no sample(k, t)
    ref = passive_reference(lld1, SLOPE, cycle1)
    bad = dataclasses.replace(ref, stance=("left", "left"))
    with pytest.raises(ValueError, match=r"step 1 \(stance leg 'right'.*pattern step 1, whose stance leg is 'left'"):
        replay(lld1, SLOPE, "tracking", reference=bad)
    # the pattern's steps must be replayed on their own legs: step 1 of ('left', 'right') is a right step
    with pytest.raises(ValueError, match="pattern step 1, whose stance leg is 'right'"):
        replay(lld1, SLOPE, "tracking", reference=ref, first_step=1, first_stance="left")
    with pytest.raises(ValueError, match="first_step must be an integer in"):
        replay(lld1, SLOPE, "tracking", reference=ref, first_step=2)
    with pytest.raises(ValueError, match="first_stance"):
        replay(lld1, SLOPE, "passive", x0=cycle1.state, first_stance="middle")


# --- passive stride cycles -------------------------------------------------------------


@pytest.mark.slow
def test_passive_stride_of_a_stable_asymmetric_walker():
    """0.1% LLD at 3 deg: a stable stride cycle (multiplier 0.69) with a 6%
    step-period asymmetry, started on either leg."""
    walker = _walker(0.999)
    for first in LEGS:
        cycle = find_stride_cycle(walker, SLOPE, first_stance=first)
        assert cycle.stable
        res = replay(walker, SLOPE, "passive", x0=cycle.state, options=ReplayOptions(n_steps=20), first_stance=first)
        assert res.ok, res.reason
        assert res.step_stance_leg[0] == LEGS.index(first)
        _check_against_cycle(res, cycle, 20)
        m = res.metrics()
        for side in LEGS:
            assert m[f"mujoco/passive/step_period_{side}_s"] == pytest.approx(cycle.step_period_of(side), rel=5e-3)


@pytest.mark.slow
def test_passive_unstable_stride_cycle_is_followed_then_left(lld1, cycle1):
    """1% LLD at 3 deg: the passive stride cycle is unstable (largest multiplier
    4.4), so no engine can stay on it for 20 steps (walker.simulate at 1e-12 has
    left it by 1e-5 after 20). MuJoCo matches it for the first three steps, then
    walks away from it or falls (after 9 steps, measured); either way the run is
    reported."""
    assert cycle1.max_multiplier > 2.0
    res = replay(lld1, SLOPE, "passive", x0=cycle1.state, options=ReplayOptions(n_steps=30))
    _check_against_cycle(res, cycle1, 3)
    assert res.ok or res.reason


@pytest.mark.slow
def test_tracking_the_unstable_passive_stride(lld1, cycle1):
    """The same cycle with zero feedforward and PD on the passive reference: 20 steps
    on the cycle with small feedback (0.14 N m RMS measured, the symmetric walker's
    passive tracking needs 0.16)."""
    ref = passive_reference(lld1, SLOPE, cycle1)
    res = replay(lld1, SLOPE, "tracking", reference=ref, options=ReplayOptions(n_steps=20))
    assert res.ok, res.reason
    _check_against_cycle(res, cycle1, 20)
    assert res.metrics()["mujoco/tracking/rms_error_deg"] < 0.05
    assert np.sqrt(np.mean(res.u_fb**2)) < 0.05 * lld1.torque_scale


# --- the optimized 3% LLD level gait ---------------------------------------------------


@pytest.mark.slow
def test_tracking_the_optimized_level_stride_walks(gait3, tracking3):
    res = tracking3
    m = res.metrics()
    assert res.ok, res.reason
    assert m["mujoco/tracking/steps_completed"] >= 50
    assert m["mujoco/tracking/rms_error_deg"] < 1.0
    assert np.isfinite(m["mujoco/tracking/feedback_torque_fraction"])
    assert m["mujoco/tracking/feedback_torque_fraction"] < 0.25
    for side in LEGS:
        assert m[f"mujoco/tracking/step_period_{side}_s"] == pytest.approx(gait3.step_period_of(side), rel=5e-3)
        # 2%: MuJoCo's lead is between the foot spheres' contact points, which roll and
        # sink into the floor (measured 0.4% on the left step, 0.1% on the right).
        assert m[f"mujoco/tracking/step_length_{side}_m"] == pytest.approx(gait3.step_length_of(side), rel=0.02)
    # the steps alternate between the legs, starting on the left (phase 0)
    assert np.all(res.step_stance_leg == np.arange(len(res.step_stance_leg)) % 2)


@pytest.mark.slow
def test_long_leg_scuff_is_no_strike(lld3, tracking3):
    """While the longer (left) leg swings its foot passes about 3 cm below the floor
    with its contact off; it registers no strike there (the steps keep the
    optimizer's periods, checked above), and the shorter leg stays above the floor."""
    res = tracking3
    swing = 1 - res.stance_leg
    height = res.foot_pos[np.arange(len(swing)), swing, 2]
    depth = lld3.left.leg_length - lld3.right.leg_length
    assert np.min(height[swing == 0]) < -0.5 * depth  # left (long) leg, below the floor
    assert np.min(height[swing == 1]) > -1e-3  # right (short) leg
    # no strike is registered while the swing foot is behind the stance foot or below the floor
    assert np.all(res.step_lengths > 0.0)


@pytest.mark.slow
def test_strike_geometry_and_impact_use_the_stance_legs_vector(lld3, tracking3):
    """At each MuJoCo strike both feet are on the floor, L_S cos θ_S = L_N cos θ_N
    with the lengths of that step's legs to within half a millimetre (contact
    penetration and one timestep of descent; 0.1 mm measured), while the other
    assignment is off by about L_left - L_right, and analytic_post_impact_states is
    the impact map with the stance leg's parameter vector."""
    res = tracking3
    guard, impact = numeric("guard"), numeric("impact")
    depth = lld3.left.leg_length - lld3.right.leg_length
    for j, x in enumerate(res.pre_impact_states):
        side = _side(res.step_stance_leg[j])
        p, p_wrong = lld3.vector(0.0, side), lld3.vector(0.0, AsymmetricWalkerParams.other(side))
        assert abs(guard(x, p)) < 5e-4
        assert abs(guard(x, p_wrong)) > 0.5 * depth
        np.testing.assert_array_equal(res.analytic_post_impact_states[j], impact(x, p))
    assert np.max(res.rate_errors) < 0.03


@pytest.mark.slow
def test_open_loop_optimized_level_stride_is_reported(lld3, gait3):
    """Open loop is a finding, not a pass/fail (3 steps, then a fall at 3.1 s, measured at 0.7 m/s)."""
    res = replay(lld3, 0.0, "open_loop", reference=gait3, options=ReplayOptions(n_steps=50))
    assert res.steps_completed >= 1
    assert res.ok or res.reason
    assert res.status in ("completed", "fell", "slipped", "error")


@pytest.mark.slow
def test_swapped_legs_are_caught(lld3, gait3, tracking3):
    """The gait tracked on a walker with the legs exchanged (the long leg on the
    right): a mapping error of leg_0/leg_1 would look like this. It is far off the
    reference (4.1 deg RMS and a right step of 0.908 s measured at 0.7 m/s, against 0.016 deg and 0.953 s)."""
    swapped = AsymmetricWalkerParams(left=lld3.right, right=lld3.left)
    res = replay(swapped, 0.0, "tracking", reference=gait3, options=ReplayOptions(n_steps=10))
    good = tracking3.metrics()["mujoco/tracking/rms_error_deg"]
    m = res.metrics()
    off = not res.ok or m["mujoco/tracking/rms_error_deg"] > max(1.0, 20 * good)
    assert off, m
    if res.ok:
        right = m["mujoco/tracking/step_period_right_s"]
        # 4x the 0.5% bar a correct replay meets (4.7% measured at 0.7 m/s)
        assert abs(right / gait3.step_period_of("right") - 1.0) > 0.02


def test_result_fields_for_unequal_legs(lld1, cycle1):
    res = replay(lld1, SLOPE, "passive", x0=cycle1.state, options=ReplayOptions(n_steps=2))
    n = res.steps_completed
    assert n == 2
    assert res.step_stance_leg.shape == (n + 1,) and list(res.step_stance_leg) == [0, 1, 0]
    assert res.step_lengths.shape == (n,)
    np.testing.assert_array_equal(res.leg_lengths, [1.0, 0.99])
    np.testing.assert_array_equal(res.step_periods_of("right"), res.step_periods[:1])
    np.testing.assert_array_equal(res.step_periods_of("left"), res.step_periods[1:2])
    names = set(res.metrics())
    for name in ("step_period_left_s", "step_period_right_s", "step_period_symmetry_index", "step_length_left_m"):
        assert f"mujoco/passive/{name}" in names
