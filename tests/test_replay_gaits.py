"""Optimized gaits replayed in MuJoCo: the optimizer's torques drive an independent
engine with real contacts (issue: MuJoCo cross-check, open loop and tracking)."""

from __future__ import annotations

import numpy as np
import pytest

from walker.replay import ReplayOptions, replay
from walker.spacetime import GaitOptions, optimize_gait

DEG = np.pi / 180
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def uphill_gait(params):
    sol = optimize_gait(params, -2 * DEG, GaitOptions(objective="effort_per_length", seed="paper_small"))
    assert sol.success, sol.reason
    return sol


@pytest.fixture(scope="module")
def spastic_gait(params):
    sol = optimize_gait(
        params, 3 * DEG, GaitOptions(objective="effort_per_length", seed="paper_large", swing_rate_limit=50 * DEG)
    )
    assert sol.success, sol.reason
    return sol


def test_uphill_tracking_walks(params, uphill_gait):
    res = replay(params, uphill_gait.slope, "tracking", reference=uphill_gait, options=ReplayOptions(n_steps=50))
    m = res.metrics()
    assert res.ok, res.reason
    assert res.steps_completed >= 50
    assert m["mujoco/tracking/rms_error_deg"] < 1.0
    assert m["mujoco/tracking/feedback_torque_fraction"] < 0.25
    assert m["mujoco/tracking/step_period_s"] == pytest.approx(uphill_gait.step_period, rel=5e-3)


def test_uphill_open_loop_is_reported(params, uphill_gait):
    """Open loop is a finding, not a pass/fail: it either walks or falls with a reason."""
    res = replay(params, uphill_gait.slope, "open_loop", reference=uphill_gait, options=ReplayOptions(n_steps=20))
    assert res.steps_completed >= 1
    assert res.ok or res.reason


def test_spasticity_tracking_walks(params, spastic_gait):
    res = replay(params, spastic_gait.slope, "tracking", reference=spastic_gait, options=ReplayOptions(n_steps=50))
    m = res.metrics()
    assert res.ok, res.reason
    assert res.steps_completed >= 50
    assert m["mujoco/tracking/rms_error_deg"] < 1.0
    assert m["mujoco/tracking/feedback_torque_fraction"] < 0.25


class _Flipped:
    """The uphill reference with its feedforward torques negated (a sign error)."""

    def __init__(self, sol) -> None:
        self.sol, self.stance, self.step_periods = sol, sol.stance, sol.step_periods

    def sample(self, k: int, t: float):
        x, u = self.sol.sample(k, t)
        return x, -u


def test_wrong_torque_sign_is_a_reported_fall(params, uphill_gait):
    res = replay(
        params, uphill_gait.slope, "open_loop", reference=_Flipped(uphill_gait), options=ReplayOptions(n_steps=10)
    )
    assert not res.ok
    assert res.status in ("fell", "slipped", "error") and res.reason


def test_the_linear_hold_removes_the_held_references_sawtooth(params, uphill_gait):
    """Tracking's PD reference held over a control interval stands still while the
    walker moves, so the feedback answers a sawtooth error of about kp rate (t - t_mid):
    its RMS grows in proportion to the interval. Ramped through the interval
    (ReplayOptions.reference_hold = "linear", the default), what is left is the
    models' mismatch, which does not depend on the interval, and is a fraction of
    the held one's. Measured on this gait over 5 steps: 0.070 / 0.149 N m held at 1 / 2
    ms, 0.0138 / 0.0136 ramped; the bounds leave a factor of about 1.5 either way."""
    def feedback(hold: str, interval: float) -> float:
        opts = ReplayOptions(n_steps=5, control_interval=interval, reference_hold=hold)
        res = replay(params, uphill_gait.slope, "tracking", reference=uphill_gait, options=opts)
        assert res.ok, res.reason
        return res.metrics()["mujoco/tracking/feedback_torque_rms_nm"]

    held = [feedback("midpoint", dt) for dt in (1e-3, 2e-3)]
    ramped = [feedback("linear", dt) for dt in (1e-3, 2e-3)]
    assert 1.5 < held[1] / held[0] < 2.5  # proportional to the interval
    assert abs(ramped[1] / ramped[0] - 1) < 0.3  # independent of it
    assert ramped[0] < held[0] / 3
