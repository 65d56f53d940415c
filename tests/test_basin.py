"""Open-loop basins of attraction (walker.basin) and the batched MuJoCo replay
(walker.replay.replay_batch) behind them, on the passive 3 deg gait (max |multiplier|
0.58). The walks cost ~0.5 s of MuJoCo per 10 steps; the small-grid comparison of the
engines is marked slow."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker.basin import (
    BASIN,
    CLASSES,
    DIVERGED,
    FELL,
    OTHER,
    BasinOptions,
    basin_map,
    classify,
    distance,
    grid_states,
)
from walker.model import numeric
from walker.replay import ReplayOptions, passive_reference, replay, replay_batch


def test_grid_states_are_post_impact_states_on_the_slope(params, slope, cycle):
    """Each grid point has both feet on the slope (the model's swing-foot height is 0),
    the stance angle and rate offset as asked, and the cycle's swing rate."""
    opts = BasinOptions(points=5, stance_angle=math.radians(4.0), stance_rate=math.radians(30.0))
    states = grid_states(cycle, opts)
    assert states.shape == (5, 5, 4)
    height = numeric("guard")
    p = params.vector(slope)
    for x in states.reshape(-1, 4):
        assert abs(float(np.ravel(height(x, p))[0])) < 1e-12  # [m]; exact geometry: theta_N = -theta_S
    x = cycle.state
    np.testing.assert_allclose(states[:, 0, 0] - x[0], np.radians(np.linspace(-4.0, 4.0, 5)), atol=1e-15)
    np.testing.assert_allclose(states[0, :, 2] - x[2], np.radians(np.linspace(-30.0, 30.0, 5)), atol=1e-14)
    assert np.all(states[..., 3] == x[3])
    assert np.all(states[..., 1] < 0.0)  # the trailing leg behind: a post-impact posture


def test_classify_names_each_outcome():
    """Logic of the classes on hand-made walks (scaled norm: time scale 1)."""
    cycle = np.array([[0.2, -0.2, -1.0, -0.3]])
    walk = np.tile(cycle[0], (4, 1))
    assert classify(walk, 3, cycle, 1.0, 0.02) == (BASIN, 0.0)
    assert classify(walk, 2, cycle, 1.0, 0.02)[0] == FELL  # one strike short of the walk
    other = walk.copy()
    other[1:] = [0.1, -0.1, -0.5, 0.0]  # settled on another gait
    assert classify(other, 3, cycle, 1.0, 0.02)[0] == OTHER
    drift = walk + np.arange(4)[:, None] * 0.05  # still moving away
    code, d = classify(drift, 3, cycle, 1.0, 0.02)
    assert code == DIVERGED and d == pytest.approx(0.15)
    assert distance(np.array([0.0, 0.0, 1.0, 0.0]), np.zeros(4), 0.5) == pytest.approx(0.5)
    assert CLASSES[BASIN] == "basin"


def test_the_cycle_point_is_in_the_basin_in_both_engines(cycle):
    """x* itself (a one-point grid) walks 10 steps and stays on the cycle: in the
    analytic model to its Newton residual (1e-9) plus 10 CVODES steps at 1e-12,
    so within 1e-6; MuJoCo on its own fixed point, within half the tolerance (its
    post-impact state differs from the analytic one by ~1e-3 rad, ~1e-2 rad/s)."""
    res = basin_map(cycle, BasinOptions(points=1, steps=10))
    for engine in ("analytic", "mujoco"):
        m = res.maps[engine]
        assert m.outcome[0, 0] == BASIN, engine
        assert m.steps_completed[0, 0] == 10
    assert res.maps["analytic"].final_distance[0, 0] < 1e-6
    assert res.maps["mujoco"].final_distance[0, 0] < 0.5 * res.options.tolerance
    assert res.agreement == 1.0 and res.fraction("mujoco") == 1.0


def test_points_far_outside_fall_in_both_engines(cycle):
    """+-20 deg of stance angle and +-170 deg/s of stance rate (the grid's four
    corners) are far outside the passive gait's basin (a few degrees wide): every
    corner falls, in both engines, before its 20 steps."""
    res = basin_map(cycle, BasinOptions(points=2, stance_angle=math.radians(20.0), stance_rate=3.0, steps=20))
    for engine in ("analytic", "mujoco"):
        m = res.maps[engine]
        assert np.all(m.outcome == FELL), (engine, m.outcome)
        assert np.all(m.steps_completed < 20)
        assert m.fraction == 0.0
    assert np.all(np.isnan(res.maps["mujoco"].final_distance))


def test_batch_replay_equals_the_replay(params, slope, cycle):
    """replay_batch against replay open loop at the basin map's settings, from the
    cycle point, a point that walks back to it and one that falls: the same status,
    steps and strike MuJoCo steps (strike times within half a timestep), and
    post-impact states within 1e-5. With the strikes on the same steps the runs
    differ only through the constraint solver's warm start, which moves each
    step's accelerations by the solver's tolerance (1e-8 relative, ~1e-7 rad/s^2):
    over 4 steps of ~3,700 timesteps of 2e-4 s that is ~1e-7 rad/s, 100x below
    the bound."""
    ref = passive_reference(params, slope, cycle)
    basin = BasinOptions()
    opts = ReplayOptions(n_steps=4, timestep=basin.mujoco_timestep, contact_solref=basin.mujoco_solref)
    x = cycle.state
    x0 = x + np.array([[0.0, 0.0, 0.0, 0.0], [0.01, -0.01, -0.03, 0.0], [0.05, -0.05, 0.5, 0.0]])
    batch = replay_batch(params, slope, x0, ref, opts)
    dt = opts.timestep
    for i, start in enumerate(x0):
        one = replay(params, slope, "open_loop", start, ref, opts)
        n = one.steps_completed
        assert batch.status[i] == one.status, (i, batch.reason[i], one.reason)
        assert batch.steps_completed[i] == n
        np.testing.assert_allclose(batch.strike_times[i, :n], one.strike_times, atol=0.5 * dt)
        np.testing.assert_allclose(batch.post_impact_states[i, : n + 1], one.post_impact_states[: n + 1], atol=1e-5)
    assert batch.status[:2] == ("completed", "completed") and batch.status[2] != "completed"


@pytest.mark.slow
def test_passive_basin_engines_agree_on_a_small_grid(cycle):
    """Issue 14's acceptance (>= 95 % agreement) on a 4 x 4 grid of +-2 deg, +-20
    deg/s that holds both in-basin and falling points (the basin is a thin band
    along the diagonal of decreasing angle with increasing rate): with 16 points,
    95 % allows no disagreement."""
    res = basin_map(cycle, BasinOptions(points=4, stance_angle=math.radians(2.0), stance_rate=math.radians(20.0),
                                        steps=10), workers=2)
    a = res.maps["analytic"]
    assert 0 < np.sum(a.outcome == BASIN) < a.outcome.size  # the grid crosses the basin's edge
    assert res.agreement >= 0.95
    m = res.metrics("passive")
    assert m["basin/passive/agreement"] == res.agreement
    assert m["basin/passive/analytic/fraction"] == a.fraction
    assert m["basin/passive/mujoco/fraction"] == res.maps["mujoco"].fraction


def test_bad_options_raise(cycle):
    with pytest.raises(ValueError, match=r"BasinOptions\.points"):
        BasinOptions(points=0)
    with pytest.raises(ValueError, match=r"BasinOptions\.stance_angle"):
        BasinOptions(stance_angle=-0.1)
    with pytest.raises(ValueError, match=r"BasinOptions\.tolerance"):
        BasinOptions(tolerance=0.0)
    with pytest.raises(ValueError, match="engines"):
        basin_map(cycle, BasinOptions(points=1), engines=("bullet",))
    with pytest.raises(TypeError, match="gait must be"):
        basin_map(np.zeros(4))
