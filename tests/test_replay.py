"""MuJoCo replay against the analytic model (issue 3).

Invariants first (mass matrix, torque signs, model checks), then the swing phase
against walker.simulate with its timestep convergence, then whole walks. The walks
are slow (a MuJoCo step of the walk is ~7,400 steps) and marked so.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

import mjcf
from walker import WalkerParams, find_limit_cycle, simulate
from walker.model import NumericFunction, model
from walker.replay import (
    GaitReference,
    ModelMismatchError,
    ReplayOptions,
    ReplayResult,
    build_model,
    passive_reference,
    pinned_dynamics,
    replay,
    resolved_gains,
    swing_phase,
    verify_model,
)


@pytest.fixture(scope="module")
def reference(params, slope, cycle):
    return passive_reference(params, slope, cycle)


@pytest.fixture(scope="module")
def passive_walk(params, slope, cycle) -> ReplayResult:
    return replay(params, slope, "passive", x0=cycle.state, options=ReplayOptions(n_steps=50))


def _random_states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-3.0, 3.0, (n, 2))])


# --- the MJCF model -------------------------------------------------------------


def test_mjcf_ships_with_the_package():
    assert os.path.isfile(mjcf.path())


def test_every_element_is_named(params, slope):
    m = build_model(params, slope)
    kinds = {
        "body": (m.nbody, mujoco.mjtObj.mjOBJ_BODY),
        "joint": (m.njnt, mujoco.mjtObj.mjOBJ_JOINT),
        "geom": (m.ngeom, mujoco.mjtObj.mjOBJ_GEOM),
        "site": (m.nsite, mujoco.mjtObj.mjOBJ_SITE),
        "tendon": (m.ntendon, mujoco.mjtObj.mjOBJ_TENDON),
        "actuator": (m.nu, mujoco.mjtObj.mjOBJ_ACTUATOR),
        "equality": (m.neq, mujoco.mjtObj.mjOBJ_EQUALITY),
    }
    for kind, (count, obj) in kinds.items():
        for i in range(1 if kind == "body" else 0, count):  # body 0 is the world
            assert mujoco.mj_id2name(m, obj, i), f"{kind} {i} has no name"


def test_model_takes_params_and_options():
    p = WalkerParams(mass_ratio=0.3, mass_distribution=0.4, leg_length=0.8, hip_mass=7.0, gravity=9.0)
    opts = ReplayOptions(timestep=5e-5, integrator="Euler")
    m = build_model(p, np.deg2rad(-2.0), opts)
    assert m.opt.timestep == 5e-5
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_allclose(
        m.opt.gravity, 9.0 * np.array([np.sin(np.deg2rad(-2.0)), 0.0, -np.cos(np.deg2rad(-2.0))])
    )
    assert m.body("leg_1").mass[0] == pytest.approx(2.1)
    np.testing.assert_allclose(m.body("leg_0").ipos, [0.0, 0.0, -0.32])
    np.testing.assert_allclose(m.site("foot_1").pos, [0.0, 0.0, -0.8])


def test_verify_model_names_the_first_mismatch(params, slope):
    m = build_model(params, slope)
    verify_model(m, params, slope)  # matches
    with pytest.raises(ModelMismatchError, match=r"body hip mass \[kg\] is 10.0, expected 12.0"):
        verify_model(m, WalkerParams(hip_mass=12.0), slope)
    with pytest.raises(ModelMismatchError, match=r"opt\.gravity"):
        verify_model(m, params, np.deg2rad(4.0))
    with pytest.raises(ModelMismatchError, match=r"body leg_0 ipos"):
        verify_model(m, WalkerParams(mass_distribution=0.6), slope)


def test_mass_matrix_matches_the_analytic_one(params, slope):
    p = params.vector(slope)
    mass_matrix = NumericFunction(model().mass_matrix)
    worst = 0.0
    for x in _random_states(20):
        mj = pinned_dynamics(params, slope, x).mass_matrix
        worst = max(worst, float(np.max(np.abs(mj - mass_matrix(x[:2], p)))))
    assert worst < 1e-9


def test_torque_signs_match_the_analytic_model(params, slope):
    """τ_A on the stance hinge and τ_H on the hip tendon give Q = B u exactly, and
    the same accelerations as walker.model (up to the soft pin, 1e-4 relative)."""
    p = params.vector(slope)
    B = np.array(model().input_map()["B"])
    acc = NumericFunction(model().accelerations)
    rng = np.random.default_rng(1)
    for x in _random_states(10, seed=2):
        u = rng.uniform(-20.0, 20.0, 2)
        mj = pinned_dynamics(params, slope, x, u)
        np.testing.assert_allclose(mj.generalized_force, B @ u, atol=1e-12)
        analytic = acc(x, u, p)
        assert np.max(np.abs(mj.accelerations - analytic)) < 1e-3 * (1.0 + np.max(np.abs(analytic)))
    # A torque alone moves the walker the documented way: +τ_A speeds up the stance
    # leg (M^-1 is positive definite), +τ_H the swing leg.
    x = np.array([0.2, -0.2, 0.0, 0.0])
    rest = pinned_dynamics(params, slope, x).accelerations
    assert pinned_dynamics(params, slope, x, (5.0, 0.0)).accelerations[0] > rest[0]
    assert pinned_dynamics(params, slope, x, (0.0, 5.0)).accelerations[1] > rest[1]


# --- swing phase ------------------------------------------------------------------


def _swing_error(params, slope, cycle, options: ReplayOptions) -> float:
    """Max angle error [rad] of MuJoCo's pinned swing against walker.simulate."""
    sim = simulate(params, slope, cycle.state, 1)
    t, x = swing_phase(params, slope, cycle.state, sim.strike_times[0], options)
    dyn = NumericFunction(model().dynamics)
    p = params.vector(slope)
    spline = CubicHermiteSpline(t, x, np.array([dyn(xi, np.zeros(2), p) for xi in x]), axis=0)
    inside = sim.t <= t[-1]
    return float(np.max(np.abs(spline(sim.t[inside])[:, :2] - sim.x[inside, :2])))


def test_swing_phase_follows_the_analytic_model(params, slope, cycle):
    assert _swing_error(params, slope, cycle, ReplayOptions(timestep=1e-4, integrator="RK4")) < 1e-5


@pytest.mark.slow
def test_swing_error_shrinks_with_the_timestep(params, slope, cycle):
    # Euler is first order (measured 2.5e-4, 1.3e-4, 6e-5 rad; it diverges at 2e-4
    # with the stiff pin); RK4 is at the soft-pin floor (~2e-8 rad) from 2e-4 down.
    euler = [
        _swing_error(params, slope, cycle, ReplayOptions(timestep=h, integrator="Euler")) for h in (1e-4, 5e-5, 2.5e-5)
    ]
    assert euler[0] > 1.7 * euler[1] > 1.7**2 * euler[2]
    rk4 = _swing_error(params, slope, cycle, ReplayOptions(timestep=2e-4, integrator="RK4"))
    assert rk4 < 1e-3 * euler[2]


# --- walking ---------------------------------------------------------------------


def _check_passive(res: ReplayResult, cycle, n: int) -> None:
    assert res.status == "completed", res.reason
    assert res.steps_completed >= n
    assert abs(np.mean(res.step_periods) / cycle.step_period - 1.0) < 0.005
    strike = np.rad2deg(np.abs(res.post_impact_states[1:, 0] - cycle.state[0]))
    assert np.max(strike) < 0.2
    assert np.max(res.rate_errors) < 0.03


@pytest.mark.slow
def test_passive_walk_matches_the_limit_cycle(passive_walk, cycle):
    _check_passive(passive_walk, cycle, 50)
    assert passive_walk.metrics()["mujoco/passive/foot_slip_m"] < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("slope_deg", [1.0, 4.0])
def test_passive_walk_at_other_slopes(params, slope_deg):
    slope = np.deg2rad(slope_deg)
    lc = find_limit_cycle(params, slope)
    _check_passive(replay(params, slope, "passive", x0=lc.state, options=ReplayOptions(n_steps=10)), lc, 10)


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["RK4", "implicitfast"])
def test_passive_walk_with_other_integrators(params, slope, cycle, integrator):
    res = replay(params, slope, "passive", x0=cycle.state, options=ReplayOptions(n_steps=10, integrator=integrator))
    _check_passive(res, cycle, 10)


def test_batched_passive_walk_equals_per_interval_checks(params, slope, cycle):
    """Passive mode advances one log interval per mj_step call and redoes a batch
    per control interval when something may have happened in it; the contact of
    the swing foot is switched on at the end of a batch instead of a control
    interval. Against per-interval checks (log_interval = control_interval) the
    strikes and the states around them are the same to the bit."""
    per_interval = replay(params, slope, "passive", x0=cycle.state, options=ReplayOptions(n_steps=3, log_interval=1e-3))
    batched = replay(params, slope, "passive", x0=cycle.state, options=ReplayOptions(n_steps=3, log_interval=2e-2))
    assert per_interval.steps_completed == batched.steps_completed == 3
    assert np.max(np.abs(batched.strike_times - per_interval.strike_times)) < 1e-4  # one timestep
    np.testing.assert_array_equal(batched.strike_times, per_interval.strike_times)
    np.testing.assert_array_equal(batched.pre_impact_states, per_interval.pre_impact_states)
    np.testing.assert_array_equal(batched.post_impact_states, per_interval.post_impact_states)
    # the batched log is a subsample of the per-interval one, state for state
    common, i, j = np.intersect1d(per_interval.t, batched.t, return_indices=True)
    assert len(common) >= 0.9 * len(batched.t)
    np.testing.assert_array_equal(per_interval.x[i], batched.x[j])
    assert np.all(np.diff(batched.t) <= 2e-2 + 1e-3 + 1e-9)  # + one control interval after a strike


def test_a_fall_inside_a_batch_is_timed_per_control_interval(params, slope, cycle):
    x0 = np.array([cycle.state[0], cycle.state[1], 0.0, 0.0])
    a = replay(params, slope, "passive", x0=x0, options=ReplayOptions(n_steps=5, log_interval=1e-3))
    b = replay(params, slope, "passive", x0=x0, options=ReplayOptions(n_steps=5, log_interval=5e-2))
    assert a.status == b.status == "fell"
    assert a.fall_time == b.fall_time
    assert a.reason == b.reason


@pytest.mark.slow
def test_pinned_variant_walks(params, slope, cycle):
    res = replay(params, slope, "passive", x0=cycle.state, options=ReplayOptions(n_steps=10, contact="pinned"))
    _check_passive(res, cycle, 10)


@pytest.mark.slow
def test_tracking_the_passive_reference(params, slope, cycle, reference):
    res = replay(params, slope, "tracking", reference=reference, options=ReplayOptions(n_steps=50))
    assert res.status == "completed", res.reason
    metrics = res.metrics()
    assert metrics["mujoco/tracking/steps_completed"] == 50
    assert metrics["mujoco/tracking/rms_error_deg"] < 0.05
    assert abs(metrics["mujoco/tracking/step_period_s"] / cycle.step_period - 1.0) < 0.005
    # MuJoCo walks the passive gait by itself: the feedback stays tiny (0.16 N m RMS
    # measured, i.e. 0.016 rad/s^2 normalized, against M_H g L = 98 N m).
    assert np.sqrt(np.mean(res.u_fb**2)) < 0.05 * params.torque_scale


def test_passive_reference_is_a_gait_reference(reference, cycle):
    assert isinstance(reference, GaitReference)
    assert reference.stance == cycle.stance == ("left",)
    x, u = reference.sample(0, 0.0)
    np.testing.assert_allclose(x, cycle.state, atol=1e-9)
    np.testing.assert_array_equal(u, np.zeros(2))
    x_end, _ = reference.sample(0, 2.0 * reference.step_periods[0])  # clamped to the strike
    np.testing.assert_allclose(x_end[0], -x_end[1], atol=1e-6)


def test_open_loop_with_zero_torque_is_the_passive_walk(params, slope, cycle, reference):
    opts = ReplayOptions(n_steps=1, integrator="Euler")  # the passive default (torque modes: implicitfast)
    a = replay(params, slope, "passive", x0=cycle.state, options=opts)
    b = replay(params, slope, "open_loop", reference=reference, options=opts)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.strike_times, b.strike_times)
    assert np.all(b.u_fb == 0.0)


def test_replay_is_deterministic(params, slope, cycle):
    opts = ReplayOptions(n_steps=1)
    a = replay(params, slope, "passive", x0=cycle.state, options=opts)
    b = replay(params, slope, "passive", x0=cycle.state, options=opts)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.foot_pos, b.foot_pos)


def test_result_shapes_and_metric_names(params, slope, cycle, reference):
    res = replay(params, slope, "tracking", reference=reference, options=ReplayOptions(n_steps=1))
    K = len(res.t)
    assert res.x.shape == res.x_ref.shape == (K, 4)
    assert res.u_ff.shape == res.u_fb.shape == (K, 2)
    assert res.hip_pos.shape == (K, 3) and res.foot_pos.shape == (K, 2, 3)
    assert res.post_impact_states.shape == (res.steps_completed + 1, 4)
    assert set(np.unique(res.stance_leg)) == {0, 1}
    names = set(res.metrics())
    for name in (
        "steps_completed",
        "step_period_s",
        "rms_error_deg",
        "post_impact_rate_error",
        "foot_slip_m",
        "feedback_torque_fraction",
        "fall_time_s",
        "status",
    ):
        assert f"mujoco/tracking/{name}" in names
    assert set(res.metrics(prefix="x/")) == {n.replace("mujoco/tracking/", "x/") for n in names}


# --- bad cases are data ------------------------------------------------------------


def test_zero_stance_rate_is_a_reported_fall(params, slope, cycle):
    x0 = np.array([cycle.state[0], cycle.state[1], 0.0, 0.0])
    res = replay(params, slope, "passive", x0=x0, options=ReplayOptions(n_steps=5))
    assert res.status == "fell"
    assert "hip height" in res.reason
    assert res.steps_completed == 0
    assert np.isfinite(res.metrics()["mujoco/passive/fall_time_s"])


@pytest.mark.slow
def test_wrong_torque_sign_is_a_reported_failure(params, slope, reference):
    kp, kd = resolved_gains(params)  # the scaled defaults, (2, 2) per stance leg (equal legs: equal rows)
    flipped = ReplayOptions(n_steps=10, kp=tuple(-kp[0]), kd=tuple(-kd[0]))
    res = replay(params, slope, "tracking", reference=reference, options=flipped)
    assert res.status in ("fell", "slipped")
    assert res.reason
    assert res.steps_completed < 10


@dataclass(frozen=True)
class _BrokenReference:
    stance: tuple[str, ...] = ("left",)
    step_periods: np.ndarray = field(default_factory=lambda: np.array([0.7]))

    def sample(self, k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.27, -0.27, -1.09, -0.38]), np.array([np.nan, 0.0]) if t > 0.1 else np.zeros(2)


def test_non_finite_reference_is_reported(params, slope):
    res = replay(params, slope, "open_loop", reference=_BrokenReference(), options=ReplayOptions(n_steps=2))
    assert res.status == "error"
    assert "not finite" in res.reason


def test_diverging_simulation_is_reported_not_logged(params, slope, cycle, tmp_path, monkeypatch):
    """An unstable timestep (the stiff pin at 1e-3 s) ends in status "error" naming
    MuJoCo's warning, and MuJoCo writes no MUJOCO_LOG.TXT. (RK4 blows up into a
    bad acceleration within a step; Euler first throws the hip through the floor,
    which is reported as a fall.)"""
    monkeypatch.chdir(tmp_path)
    res = replay(
        params,
        slope,
        "passive",
        x0=cycle.state,
        options=ReplayOptions(timestep=1e-3, n_steps=2, contact="pinned", max_slip=1e6, integrator="RK4"),
    )
    assert res.status == "error"
    assert "mjWARN_BADQACC" in res.reason
    assert not list(tmp_path.iterdir())


def test_bad_arguments_raise(params, slope, cycle):
    with pytest.raises(ValueError, match="mode must be one of"):
        replay(params, slope, "walk", x0=cycle.state)
    with pytest.raises(ValueError, match="needs a reference"):
        replay(params, slope, "tracking", x0=cycle.state)
    with pytest.raises(ValueError, match=r"ReplayOptions\.contact"):
        ReplayOptions(contact="glue")
    with pytest.raises(ValueError, match=r"ReplayOptions\.integrator"):
        ReplayOptions(integrator="rk4")
