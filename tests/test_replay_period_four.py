"""MuJoCo walks the period-4 passive gait (issue 13): the four-step pattern of step
periods and strike angles survives an independent engine with real contacts.

The gait: mu = beta = 0.5, L = 1 m at 4.95 deg, inside the period-4 window
(4.9141, 5.0125) deg of the cascade (tests/test_gait.py). Its multipliers are
0.294, 0.0103, 2.8e-4 and the structural 0, so it attracts, and its four steps
differ by far more than the bars: step periods 0.796, 0.713, 0.798, 0.695 s and
strike angles 17.33, 19.44, 16.96, 19.52 deg, against the period-one gait's 0.761 s
and 18.42 deg (unstable here, largest multiplier -1.50) of the same slope.

Bars (step period 0.5 %, strike angle 0.2 deg, at every step): the issue's, and
those that tests/test_replay.py's ``_check_passive`` applies to the period-one
walks. There MuJoCo's departure from the analytic cycle is the model error of a
step (the soft plastic impact, whose post-impact rates ``rate_errors`` bounds by
3 %, and the timestep) held by a strongly attracting cycle, and it is far below
the bars (0.005 % and 0.04 deg, ReplayOptions' docstring). The same model error
acts on the period-4 gait, but this cycle amplifies it: it attracts slowly per
step (0.294^(1/4) = 0.74) and its short steps are sensitive, so by the exact step
Jacobians (walker.gait) a post-impact stance rate error of 1e-3 rad/s, summed over
the steps that carry it, moves a short step's period by up to 3 %. The errors are
that linear response: the linearized cycle driven by the per-step model errors
measured in the replay (MuJoCo's step against walker.simulate's step from
MuJoCo's own post-impact state) reproduces MuJoCo's period errors to 0.15 % at
timestep 1e-4 s and 0.07 % at 5e-5 s. They are the timestep's (RMS period error
0.17 %, 0.10 %, 0.056 % at 1e-4, 5e-5, 2.5e-5 s); at the default 1e-4 s the worst
step is 0.46 %, too close to the bar, so the replay runs at 5e-5 s, where the
worst period error is 0.23 % (2.2x below the bar; 0.25-0.27 % with a foot radius
of 0.3 or 0.1 mm, 0.23 % with a 4x stiffer contact) and the worst strike angle
error 0.041 deg (5x below). Measured on this machine, December 2026; the commands
are in the helper's report of issue 13.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker import simulate
from walker.gait import find_gait, match_pattern
from walker.model import THETA_N
from walker.replay import ReplayOptions, ReplayResult, passive_reference, replay

SLOPE = math.radians(4.95)
PERIOD_RTOL = 0.005  # the bar on each step period [-]
ANGLE_DEG = 0.2  # the bar on each strike angle [deg]
# Half the default timestep: the period-4 gait amplifies the timestep's error (see above).
OPTIONS = ReplayOptions(n_steps=40, timestep=5e-5)


@pytest.fixture(scope="module")
def gait4(params):
    gait = find_gait(params, SLOPE, steps=4, least_period=True)
    assert gait.least_period() == 4 and gait.stable
    return gait


@pytest.fixture(scope="module")
def walk4(params, gait4) -> ReplayResult:
    return replay(params, SLOPE, "passive", x0=gait4.states[0], options=OPTIONS)


@pytest.mark.slow
def test_mujoco_keeps_the_four_step_pattern(params, gait4, walk4):
    """40 passive MuJoCo steps from the analytic gait's state, every one within the
    bars of its own pattern step; and the same walk is far outside the bars of the
    period-one gait, so the check sees the pattern."""
    assert walk4.ok, walk4.reason
    assert walk4.steps_completed == 40
    match = walk4.compare_with(gait4)
    assert match.first_step == 0  # the walk starts at pattern step 0
    assert np.all(np.bincount(match.pattern_steps) == 10)
    assert np.max(np.abs(match.period_errors)) < PERIOD_RTOL, match.max_period_errors
    assert np.max(np.rad2deg(np.abs(match.strike_angle_errors))) < ANGLE_DEG, match.max_strike_angle_errors_deg
    # Against the period-one gait of the same slope the same steps miss by the
    # pattern's own spread (8.9 % and 1.5 deg measured).
    wrong = walk4.compare_with(find_gait(params, SLOPE))
    assert np.max(np.abs(wrong.period_errors)) > 4 * PERIOD_RTOL
    assert np.max(np.rad2deg(np.abs(wrong.strike_angle_errors))) > 4 * ANGLE_DEG


@pytest.mark.slow
def test_mujoco_pattern_errors_are_not_those_of_a_shifted_pattern(gait4, walk4):
    """The walk against the right pattern at the wrong phase (pattern step 1 first)
    misses the bars: the phase found by match_pattern is the walk's."""
    shifted = match_pattern(gait4, walk4.step_periods[1:], walk4.strike_angles[1:])
    assert shifted.first_step == 1
    k = np.arange(40) % 4
    off = walk4.step_periods / gait4.step_periods[(k + 1) % 4] - 1.0
    assert np.max(np.abs(off)) > 4 * PERIOD_RTOL


def test_match_pattern_on_the_analytic_walk(params, gait4):
    """walker.simulate from the gait's step-2 state: phase 2, and errors at the
    simulation's accuracy (walker.gait accepts a gait only when its simulated
    strikes agree with Newton's to 1e-7 s; CVODES runs at 1e-12)."""
    sim = simulate(params, SLOPE, gait4.states[2], 8, first_stance="left")
    match = match_pattern(gait4, sim.step_periods, sim.pre_impact_states[:, THETA_N])
    assert match.first_step == 2 and match.steps == 4
    np.testing.assert_array_equal(match.pattern_steps, [2, 3, 0, 1, 2, 3, 0, 1])
    assert np.max(np.abs(match.period_errors)) < 1e-7
    assert np.max(np.abs(match.strike_angle_errors)) < 1e-7
    assert match.max_period_errors.shape == match.max_strike_angle_errors_deg.shape == (4,)
    late = match_pattern(gait4, sim.step_periods, sim.pre_impact_states[:, THETA_N], skip=5)
    assert late.first_step == 2 and list(late.pattern_steps) == [3, 0, 1]
    with pytest.raises(ValueError, match="skip"):
        match_pattern(gait4, sim.step_periods, sim.pre_impact_states[:, THETA_N], skip=8)


def test_passive_reference_of_the_period_four_gait(params, gait4):
    ref = passive_reference(params, SLOPE, gait4)
    assert ref.stance == gait4.stance == ("left", "right", "left", "right")
    np.testing.assert_allclose(ref.step_periods, gait4.step_periods, rtol=1e-9)
    for k in range(4):
        x, u = ref.sample(k, 0.0)
        np.testing.assert_allclose(x, gait4.states[k], atol=1e-9)
        np.testing.assert_array_equal(u, np.zeros(2))
        np.testing.assert_allclose(ref.sample(k, 2.0 * ref.step_periods[k])[0], gait4.pre_impact_states[k], atol=1e-6)
