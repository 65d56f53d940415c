"""Pathologic gaits that always solve (issue 15): the grid of swing-rate and
range-of-motion limits, each case from two seeds and for both objectives, checked by
validate and by an independent forward integration (scipy's DOP853), with the cost
monotone in the limit; the graze rule; failures that name what binds."""

from __future__ import annotations

import importlib
import itertools
import math
from functools import cache

import numpy as np
import pytest

import walker.spacetime as spacetime_module
from walker.params import WalkerParams
from walker.simulate import SimulationOptions, simulate
from walker.spacetime import GaitOptions, optimize_gait, validate

WALKER = WalkerParams()
SLOPES_DEG = (1, 2, 3, 4)
RATES_DEG_S = (40, 50, 60, 80, 120)  # tighter first
ROM_SLOPES_DEG = (1, 3)
ROMS_DEG = (10, 15, 20)
# validate's own tolerance on the strike time (a fraction of the step period): a
# later strike is the discretization error of the grid, an earlier one is invalid.
STRIKE_TOL = 0.02
# IPOPT stops at tol = 1e-10 on the scaled NLP error; objectives of one problem
# reached by different routes agree to about 1e-8 relative, so 1e-6 is round-off
# with a wide margin, and a real ordering error is of the size of the limits' cost.
COST_TOL = 1e-6


@cache
def unconstrained(objective: str, slope_deg: int) -> float:
    sol = optimize_gait(WALKER, math.radians(slope_deg), GaitOptions(objective=objective))
    assert sol.success, sol.reason
    return sol.objective


def independent_strike_ok(sol) -> None:
    """The step integrated by DOP853 (not the CVODES path of validate) strikes at its
    last node, not before."""
    T = float(sol.step_periods[0])
    sim = simulate(sol.params, sol.slope, sol.x[0, 0], 1, torque=sol.torque_schedule(0),
                   options=SimulationOptions(engine="scipy", max_step_time=3 * T))
    assert sim.ok, sim.reason
    assert sim.strike_times[0] >= T * (1 - STRIKE_TOL), (sim.strike_times[0], T)


def check_case(sol, objective: str, slope_deg: int, group: str) -> None:
    assert sol.success, f"{sol.status}: {sol.reason}"
    assert sol.strategy
    check = validate(sol, multipliers=False)
    assert check.ok, check.reason
    independent_strike_ok(sol)
    free = unconstrained(objective, slope_deg)
    if not sol.active.get(group):
        # an inactive limit leaves the unconstrained gait
        assert abs(sol.objective - free) <= COST_TOL * max(1.0, abs(free)), (sol.objective, free)
    # a limit never makes the gait cheaper than without it
    assert sol.objective >= free - COST_TOL * max(1.0, abs(free))


def monotone(objectives: list[float]) -> None:
    """objectives ordered from the tightest limit to the loosest: non-increasing."""
    for tight, loose in itertools.pairwise(objectives):
        assert tight >= loose - COST_TOL * max(1.0, abs(loose)), objectives


GRID = [(objective, seed) for objective in ("effort", "effort_per_length") for seed in ("passive", "paper_small")]


@pytest.mark.slow
@pytest.mark.parametrize("objective,seed", GRID)
def test_swing_rate_grid_solves_and_costs_rise_as_the_limit_tightens(objective, seed):
    for slope_deg in SLOPES_DEG:
        costs = []
        for rate in RATES_DEG_S:
            opts = GaitOptions(objective=objective, seed=seed, swing_rate_limit=math.radians(rate))
            sol = optimize_gait(WALKER, math.radians(slope_deg), opts)
            check_case(sol, objective, slope_deg, "swing_rate")
            assert np.max(np.abs(sol.x[..., 3])) <= math.radians(rate) * (1 + 1e-6)
            costs.append(sol.objective)
        monotone(costs)


@pytest.mark.slow
@pytest.mark.parametrize("objective,seed", GRID)
def test_swing_angle_grid_solves_and_costs_rise_as_the_range_shrinks(objective, seed):
    for slope_deg in ROM_SLOPES_DEG:
        costs = []
        for rom in ROMS_DEG:
            lim = math.radians(rom)
            opts = GaitOptions(objective=objective, seed=seed, swing_angle_limits=(-lim, lim))
            sol = optimize_gait(WALKER, math.radians(slope_deg), opts)
            check_case(sol, objective, slope_deg, "swing_angle")
            costs.append(sol.objective)
        monotone(costs)


def test_a_graze_below_the_rule_is_not_a_strike(monkeypatch):
    """The 2 deg, 60 deg/s gait: the guard holds at the samples, the feet pass
    between two of them, and the swing foot emerges ahead of the stance foot
    nanometres to micrometres below the slope (5 nm here). Both engines of walker.simulate
    call that a graze (GRAZE_DEPTH = 0.01 mm), not a strike; with the rule's depth
    set below it, the same gait strikes early and is rejected."""
    sol = optimize_gait(WALKER, math.radians(2), GaitOptions(swing_rate_limit=math.radians(60), strategy="single"))
    assert sol.success, sol.reason
    assert validate(sol, multipliers=False).ok
    independent_strike_ok(sol)
    # (walker.simulate the module: the package exports the function of that name)
    monkeypatch.setattr(importlib.import_module("walker.simulate"), "GRAZE_DEPTH", 1e-10)
    monkeypatch.setattr(spacetime_module, "GRAZE_DEPTH", 1e-10)
    strict = validate(sol, multipliers=False)
    assert not strict.ok and strict.early_strike, strict.reason


def test_an_impossible_limit_fails_naming_what_binds():
    """1 deg/s leaves no step: every route fails, and the reason names the binding
    limit and the period bound with the options to change."""
    sol = optimize_gait(WALKER, math.radians(3), GaitOptions(swing_rate_limit=math.radians(1)))
    assert not sol.success
    assert "GaitOptions.swing_rate_limit" in sol.reason and "swing_rate is at its limit 1 deg/s" in sol.reason
    assert "GaitOptions.max_step_period" in sol.reason
    assert sol.strategy == "none succeeded; max_step_period relaxed from 2.006 s to 3.009 s"
    assert len(sol.attempts) >= 4


def test_the_easy_case_is_one_solve():
    """No limit and a seed that solves: the 'auto' strategy is the single solve."""
    auto = optimize_gait(WALKER, math.radians(3), GaitOptions())
    single = optimize_gait(WALKER, math.radians(3), GaitOptions(strategy="single"))
    assert auto.success and len(auto.attempts) == 1
    assert np.array_equal(auto.x, single.x)
