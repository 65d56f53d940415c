"""Tracking PD gains scaled with the walker (walker.gains; issue 15, deliverable 5).

Fast: the loops' inertias and stiffnesses against closed forms derived here from the
point masses, the scaling of the gains with M_H g L and M_H L^2 sqrt(g/L), each
loop's closed-loop frequency and damping, the coupled linearized closed loop, the
option and config plumbing. Slow: the 2 deg uphill gait tracked in MuJoCo by the
two extreme walkers of the issue's grid and the issue's 0.8 m / 60 kg walker.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from walker import WalkerParams
from walker.gains import ANKLE_DAMPING, ANKLE_FREQUENCY, HIP_DAMPING, HIP_FREQUENCY, loop_model, tracking_gains
from walker.model import numeric
from walker.params import AsymmetricWalkerParams, LegParams

# Round-off of a few products of the parameters (the model's Functions are exact
# expressions; the Jacobian at rest is analytic, not a finite difference).
RTOL = 1e-12
UPHILL = Path(__file__).resolve().parent.parent / "configs" / "uphill.yaml"


def _closed_forms(p: WalkerParams) -> tuple[float, float, float, float]:
    """(I_A, G_A, I_H, G_H) of a symmetric walker from its point masses at q = 0:
    hip at height L, stance-leg mass at (1-β)L, swing-leg mass (legs together) at
    (1-β)L on the same line; the swing leg about the hip at βL."""
    m, b, L, M, g = p.leg_mass, p.mass_distribution, p.leg_length, p.hip_mass, p.gravity
    return (M + 2 * m * (1 - b) ** 2) * L**2, (M + 2 * m * (1 - b)) * g * L, m * b**2 * L**2, m * b * g * L


WALKERS = [
    WalkerParams(),
    WalkerParams(hip_mass=80.0, leg_length=1.5),
    WalkerParams(hip_mass=5.0, leg_length=0.5, gravity=3.71),
    WalkerParams(mass_ratio=2.0, mass_distribution=0.2),
    WalkerParams(mass_ratio=0.05, mass_distribution=1.0),
]


@pytest.mark.parametrize("p", WALKERS, ids=lambda p: f"mu{p.mass_ratio}-beta{p.mass_distribution}-L{p.leg_length}")
def test_loop_model_matches_the_point_masses(p):
    lm = loop_model(p)
    expected = _closed_forms(p)
    actual = (lm.ankle_inertia, lm.ankle_toppling, lm.hip_inertia, lm.hip_restoring)
    np.testing.assert_allclose(actual, expected, rtol=RTOL)
    assert lm.frequency == pytest.approx(math.sqrt(p.gravity / p.leg_length), rel=RTOL)


def test_gains_scale_with_torque_and_time_units():
    """kp / (M_H g L) and kd / (M_H L^2 sqrt(g/L)) depend on mu and beta only."""
    ref = WalkerParams()

    def unitless(p: WalkerParams) -> np.ndarray:
        g = tracking_gains(p)
        w0 = math.sqrt(p.gravity / p.leg_length)
        return np.concatenate([np.array(g.kp) / (p.hip_mass * p.gravity * p.leg_length),
                               np.array(g.kd) / (p.hip_mass * p.leg_length**2 * w0)])

    base = unitless(ref)
    for m in (5.0, 30.0, 80.0):
        for L in (0.5, 0.8, 1.5):
            for g in (9.81, 1.62):
                np.testing.assert_allclose(unitless(WalkerParams(hip_mass=m, leg_length=L, gravity=g)), base,
                                           rtol=RTOL)


@pytest.mark.parametrize("p", WALKERS, ids=lambda p: f"mu{p.mass_ratio}-beta{p.mass_distribution}-L{p.leg_length}")
def test_each_loop_has_its_target_frequency_and_damping(p):
    """Each loop alone, I x'' + kd x' + (kp - G) x = 0 (G > 0 toppling for the
    ankle, -G restoring for the hip), has the module's frequency and damping."""
    lm, g = loop_model(p), tracking_gains(p)
    w0 = lm.frequency
    w_a = math.sqrt((g.kp[0] - lm.ankle_toppling) / lm.ankle_inertia)
    assert w_a / w0 == pytest.approx(ANKLE_FREQUENCY, rel=1e-9)
    assert g.kd[0] / (2 * lm.ankle_inertia * w_a) == pytest.approx(ANKLE_DAMPING, rel=1e-9)
    w_h = math.sqrt((g.kp[1] + lm.hip_restoring) / lm.hip_inertia)
    # the swing leg's own pendulum, sqrt(g / (beta L)), is faster than the target
    # when beta < 1 / HIP_FREQUENCY^2: then kp_H = 0 and the loop runs at it
    own = math.sqrt(lm.hip_restoring / lm.hip_inertia)
    assert w_h == pytest.approx(max(HIP_FREQUENCY * w0, own), rel=1e-9)
    assert g.kd[1] / (2 * lm.hip_inertia * w_h) == pytest.approx(HIP_DAMPING, rel=1e-9)
    assert min(g.kp) >= 0.0 and min(g.kd) > 0.0


def test_a_swing_leg_faster_than_the_target_gets_no_stiffness():
    p = WalkerParams(mass_distribution=0.05)  # sqrt(g / (beta L)) = 4.5 sqrt(g/L) > 3
    assert tracking_gains(p).kp[1] == 0.0


def _closed_loop_eigenvalues(p: WalkerParams, kp, kd) -> np.ndarray:
    """Eigenvalues (4,) [rad/s] of walker.model linearized at q = 0 (zero slope)
    with both PD loops: τ_A = -kp_A θ_S - kd_A θ̇_S, τ_H = -kp_H φ - kd_H φ̇,
    φ = θ_N - θ_S, generalized force Q = (τ_A - τ_H, τ_H)."""
    pv = p.vector(0.0)
    M = numeric("mass_matrix")(np.zeros(2), pv)
    K = -M @ numeric("dynamics_jacobian")(np.zeros(4), np.zeros(2), pv)[2:, :2]
    B = np.array([[1.0, -1.0], [0.0, 1.0]])  # Q = B (τ_A, τ_H)
    C = np.array([[1.0, 0.0], [-1.0, 1.0]])  # (θ_S, φ) = C q
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)],
                  [-Minv @ (K + B @ np.diag(kp) @ C), -Minv @ (B @ np.diag(kd) @ C)]])
    return np.linalg.eigvals(A)


@pytest.mark.parametrize("mu", [0.05, 0.5, 2.0])
@pytest.mark.parametrize("beta", [0.1, 0.5, 1.0])
def test_the_coupled_closed_loop_is_stable_and_damped(mu, beta):
    """Both loops at once (the hip torque's reaction on the stance leg couples
    them): the loop design assumes they are separate, so this is the check that
    the coupling leaves the closed loop stable and at least half as damped as the
    less damped loop's target (0.2); open loop, the walker topples."""
    p = WalkerParams(mass_ratio=mu, mass_distribution=beta)
    g = tracking_gains(p)
    open_loop = _closed_loop_eigenvalues(p, (0.0, 0.0), (0.0, 0.0))
    assert np.max(open_loop.real) > 0.0
    ev = _closed_loop_eigenvalues(p, g.kp, g.kd)
    assert np.all(ev.real < 0.0)
    assert np.min(-ev.real / np.abs(ev)) >= 0.5 * min(ANKLE_DAMPING, HIP_DAMPING)


def test_reference_walker_gains_are_close_to_the_old_fixed_ones():
    """mu = beta = 0.5, M_H = 10 kg, L = 1 m: (423, 86) N m/rad, (59, 9.4) N m s/rad
    against the fixed (400, 100) and (60, 10) used before (the docstrings' claim)."""
    g = tracking_gains(WalkerParams())
    np.testing.assert_allclose(g.kp, (400.0, 100.0), rtol=0.15)
    np.testing.assert_allclose(g.kd, (60.0, 10.0), rtol=0.15)


def test_unequal_legs_get_gains_per_stance_leg():
    leg = LegParams()
    walker = AsymmetricWalkerParams(left=leg, right=LegParams(leg_length=0.9, mass_ratio=0.7))
    mirrored = AsymmetricWalkerParams(left=walker.right, right=walker.left)
    left, right = tracking_gains(walker, "left"), tracking_gains(walker, "right")
    assert left != right
    assert tracking_gains(mirrored, "right") == left and tracking_gains(mirrored, "left") == right
    equal = WalkerParams()
    assert tracking_gains(equal.as_asymmetric(), "right") == tracking_gains(equal, "left")
    with pytest.raises(ValueError, match="stance"):
        tracking_gains(equal, "middle")
    with pytest.raises(ValueError, match="ankle"):
        tracking_gains(equal, ankle=(0.0, 0.5))


def test_options_resolve_to_the_scaled_gains_unless_given():
    from walker.replay import ReplayOptions, resolved_gains

    p = WalkerParams(hip_mass=60.0, leg_length=0.8)
    g = tracking_gains(p)
    kp, kd = resolved_gains(p, ReplayOptions())
    assert kp.shape == kd.shape == (2, 2)
    np.testing.assert_array_equal(kp, [g.kp, g.kp])
    np.testing.assert_array_equal(kd, [g.kd, g.kd])
    kp, kd = resolved_gains(p, ReplayOptions(kp=(500.0, 120.0)))  # kp alone: kd stays scaled
    np.testing.assert_array_equal(kp, [(500.0, 120.0)] * 2)
    np.testing.assert_array_equal(kd, [g.kd, g.kd])
    for mode in ("passive", "open_loop"):
        assert not np.any(resolved_gains(p, ReplayOptions(kp=(1.0, 1.0)), mode)[0])
    for bad in ((1.0, math.nan), (1.0,), ("a", "b")):
        with pytest.raises(ValueError, match=r"ReplayOptions\.kp"):
            ReplayOptions(kp=bad)


def test_config_passes_explicit_gains_and_null_means_scaled():
    from experiments.config import from_dict
    from experiments.pipeline import replay_options

    assert replay_options(from_dict({})).kp is None and replay_options(from_dict({})).kd is None
    opts = replay_options(from_dict({"mujoco": {"kp": [500.0, 120.0], "kd": None}}))
    assert opts.kp == (500.0, 120.0) and opts.kd is None


# --------------------------------------------------------------------- MuJoCo (slow)

# The requirement, not values seen: the tracked gait within 0.1 deg RMS of
# its reference, the feedback supplying under 25% of the torque (RMS feedback over
# RMS feedforward, mujoco/tracking/feedback_torque_fraction).
MAX_RMS_DEG = 0.1
MAX_FEEDBACK = 0.25


@pytest.fixture(scope="module")
def uphill():
    """The 2 deg uphill eq. 14 gait of configs/uphill.yaml for a walker, via the
    config layer (its objective, seed, transcription and intervals)."""
    from experiments import config, pipeline

    def solve(hip_mass: float, leg_length: float):
        cfg = config.load(UPHILL, [f"walker.hip_mass={hip_mass}", f"walker.leg_length={leg_length}"])
        params = pipeline.params_of(cfg)
        sol = pipeline.optimize(cfg, params, cfg.slope_rad, pipeline.optimizer_options(cfg))
        assert sol.success, sol.reason
        return cfg, params, sol

    return solve


@pytest.mark.slow
@pytest.mark.parametrize("hip_mass, leg_length, steps", [
    # The grid's lightest and shortest walker and its heaviest and longest, 30 steps
    # (the config's 50 in benchmarks/bench_tracking_gains.py): past the open loop's
    # falls (after 13-27 steps over the grid), so a loop that does not hold the
    # unstable cycle fails here.
    (5.0, 0.5, 30),
    (80.0, 1.5, 30),
    # the walker, whose fixed gains fell: 12 steps, which include a strike on
    # a log time (strike 10, measured), whose impact-step log sample made the
    # feedback fraction 0.54 before the replay skipped it
    (60.0, 0.8, 12),
])
def test_scaled_gains_track_the_uphill_gait(uphill, hip_mass, leg_length, steps):
    from walker.replay import ReplayOptions, replay

    cfg, params, sol = uphill(hip_mass, leg_length)
    opts = ReplayOptions(n_steps=steps, timestep=cfg.mujoco.timestep_s)
    res = replay(params, cfg.slope_rad, "tracking", reference=sol, options=opts)
    m = res.metrics()
    assert res.ok and res.steps_completed == steps, res.reason
    assert m["mujoco/tracking/rms_error_deg"] < MAX_RMS_DEG
    assert m["mujoco/tracking/feedback_torque_fraction"] < MAX_FEEDBACK
    g = tracking_gains(params)
    assert (m["mujoco/tracking/kp_ankle_nm_per_rad"], m["mujoco/tracking/kp_hip_nm_per_rad"]) == g.kp
    assert (m["mujoco/tracking/kd_ankle_nm_s_per_rad"], m["mujoco/tracking/kd_hip_nm_s_per_rad"]) == g.kd
    # no log sample inside the control interval that starts with the impact step
    since = res.t[:, None] - res.strike_times[None, :]
    after = np.where(since > 0.0, since, np.inf).min(axis=1)
    assert np.min(after) >= opts.control_interval - 0.5 * opts.timestep
