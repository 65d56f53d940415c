"""Pathologic gaits that always solve (issue 15): the grid of swing-rate and
range-of-motion limits, each case from two seeds and for both objectives, checked by
validate and by an independent forward integration (scipy's DOP853), with the cost
monotone in the limit; the graze rule; failures that name what binds."""

from __future__ import annotations

import importlib
import itertools
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from functools import cache

import numpy as np
import pytest

import walker.spacetime as spacetime_module
from walker.params import WalkerParams
from walker.replay import ReplayOptions, replay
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
    if not sol.active.get(group) and abs(sol.objective - free) > COST_TOL * max(1.0, abs(free)):
        # An inactive limit leaves an optimum of the unconstrained problem: the
        # global one, or (non-convex: at 4 deg and 120 deg/s the passive gait breaks
        # the limit, and the cheapest gait within it is the torque-assisted
        # short-step gait, T = 0.58 s) a local one, which the unconstrained
        # problem started from it keeps. The unconstrained problem with the same NLP
        # rules (crossing_rules: the skim margin binds on the short step, 6% of its
        # tiny effort), so that the two differ by the limit alone.
        again = optimize_gait(WALKER, math.radians(slope_deg), GaitOptions(objective=objective, crossing_rules=True),
                              initial=sol)
        assert again.success and abs(again.objective - sol.objective) <= COST_TOL * max(1.0, abs(sol.objective)), (
            sol.objective, again.objective, free)
    # a limit never makes the gait cheaper than without it
    assert sol.objective >= free - COST_TOL * max(1.0, abs(free))


def monotone(objectives: list[float]) -> None:
    """objectives ordered from the tightest limit to the loosest: non-increasing."""
    for tight, loose in itertools.pairwise(objectives):
        assert tight >= loose - COST_TOL * max(1.0, abs(loose)), objectives


GRID = [(objective, seed) for objective in ("effort", "effort_per_length") for seed in ("passive", "paper_small")]


def _solve_case(case: tuple[float, dict]) -> object:
    """optimize_gait for (slope [deg], GaitOptions fields): a grid case, in a worker."""
    slope_deg, fields = case
    return optimize_gait(WALKER, math.radians(slope_deg), GaitOptions(**fields))


@pytest.fixture(scope="module")
def solver_pool():
    """Two worker processes for the grid's solves (the cases are independent; the
    checks stay in the test). "spawn": CasADi and OpenBLAS threads do not survive a
    fork."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, min(2, os.cpu_count() or 1)), mp_context=context) as pool:
        yield pool


@pytest.mark.slow
@pytest.mark.parametrize("objective,seed", GRID)
def test_swing_rate_grid_solves_and_costs_rise_as_the_limit_tightens(objective, seed, solver_pool):
    cases = [(slope_deg, {"objective": objective, "seed": seed, "swing_rate_limit": math.radians(rate)})
             for slope_deg in SLOPES_DEG for rate in RATES_DEG_S]
    sols = iter(solver_pool.map(_solve_case, cases))
    for slope_deg in SLOPES_DEG:
        costs = []
        for rate in RATES_DEG_S:
            sol = next(sols)
            check_case(sol, objective, slope_deg, "swing_rate")
            assert np.max(np.abs(sol.x[..., 3])) <= math.radians(rate) * (1 + 1e-6)
            costs.append(sol.objective)
        monotone(costs)


@pytest.mark.slow
@pytest.mark.parametrize("objective,seed", GRID)
def test_swing_angle_grid_solves_and_costs_rise_as_the_range_shrinks(objective, seed, solver_pool):
    cases = [(slope_deg, {"objective": objective, "seed": seed,
                          "swing_angle_limits": (-math.radians(rom), math.radians(rom))})
             for slope_deg in ROM_SLOPES_DEG for rom in ROMS_DEG]
    sols = iter(solver_pool.map(_solve_case, cases))
    for slope_deg in ROM_SLOPES_DEG:
        costs = []
        for _ in ROMS_DEG:
            sol = next(sols)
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


def hip_angle_signs(sol) -> tuple[np.ndarray, np.ndarray]:
    """Times (4001,) [s] over step 0 and the sign of theta_N - theta_S there, on the
    transcription's interpolant."""
    ts = np.linspace(0.0, float(sol.step_periods[0]), 4001)
    x, _ = sol.sample_many(0, ts)
    return ts, np.sign(x[:, 1] - x[:, 0])


def test_a_swing_leg_that_swings_back_past_the_stance_leg_is_not_a_step():
    """The rule "a step's legs cross once". At 3.5 deg, eq. 13, 35 deg/s, the 'auto'
    gait is a slow step at the 2.006 s period bound whose legs cross once. Without the
    NLP's legs-cross-once rows, IPOPT goes on from it to a cheaper shuffle: the swing
    leg goes ahead, back behind the stance leg and ahead again. The point-foot strike
    rule misses the return, where the feet meet; validate rejects it, and MuJoCo,
    whose feet are spheres, strikes there, while it walks the 'auto' gait."""
    slope = math.radians(3.5)
    opts = GaitOptions(objective="effort", seed="passive", swing_rate_limit=math.radians(35))
    auto = optimize_gait(WALKER, slope, opts)
    assert auto.success, auto.reason
    assert np.count_nonzero(np.diff(hip_angle_signs(auto)[1])) == 1
    shuffle = optimize_gait(WALKER, slope, replace(opts, crossing_rules=False), initial=auto)  # one solve
    assert shuffle.status == "Invalid_Step" and shuffle.objective < auto.objective, (shuffle.status, shuffle.objective)
    check = validate(shuffle, multipliers=False)
    assert not check.ok and "passes back behind the stance foot" in check.reason, check.reason
    t_back = float(check.reason.split("stance foot at ")[1].split(" s")[0])
    ts, signs = hip_angle_signs(shuffle)
    flips = ts[1:][np.diff(signs) != 0]
    assert len(flips) == 3, flips  # forward, back, forward
    # The forward integration's samples are a quarter of a torque interval apart.
    assert abs(t_back - flips[1]) <= float(shuffle.dt[0]), (t_back, flips)
    # MuJoCo (feet: 0.5 mm spheres) ends the step at the return. Near it the swing
    # foot's tip is 2 L sin(sigma) sin(delta) above the slope, sigma ~ 3.3 deg,
    # delta' ~ -11 deg/s: it descends about 22 mm/s, 23 ms per foot radius; 0.05 s
    # allows two radii.
    res = replay(WALKER, slope, "tracking", reference=shuffle, options=ReplayOptions(n_steps=1), allow_failed=True)
    assert abs(res.strike_times[0] - t_back) < 0.05, (res.strike_times[0], t_back)
    # The 'auto' gait's step ends at its last node: validate's tolerance, 0.02 T.
    res = replay(WALKER, slope, "tracking", reference=auto, options=ReplayOptions(n_steps=1))
    T = float(auto.step_periods[0])
    assert abs(res.strike_times[0] - T) < STRIKE_TOL * T, (res.strike_times[0], T)


def min_height_ahead(sol) -> tuple[float, float]:
    """(least height [m] of the swing foot above the slope while ahead of the stance
    foot, before validate's strike tolerance; its time [s]) on the interpolant, L = 1 m."""
    T = float(sol.step_periods[0])
    ts = np.linspace(0.0, T, 4001)
    x, _ = sol.sample_many(0, ts)
    ahead = (x[:, 1] > x[:, 0]) & (ts < (1 - STRIKE_TOL) * T)
    height = np.cos(x[:, 0]) - np.cos(x[:, 1])
    j = int(np.argmin(np.where(ahead, height, np.inf)))
    return float(height[j]), float(ts[j])


def test_a_touch_down_graze_is_not_a_strike_and_the_skim_margin_removes_it(monkeypatch):
    """1.5 deg, eq. 14, 35 deg/s: a slow step at the period bound. Without the skim
    margin (SKIM_MARGIN = 0) it skims the slope just after the feet pass and dips
    micrometres below it between two NLP samples, touching down in one torque
    interval and rising in the next. Both engines of walker.simulate call that a graze
    (GRAZE_DEPTH = 0.01 mm) and strike at the last node; with the rule's depth set
    below the dip both strike at the dip, and so does MuJoCo, whose armed foot touches
    the floor there. With the margin (the default) the foot stays above the slope."""
    slope, opts = math.radians(1.5), GaitOptions(objective="effort_per_length", swing_rate_limit=math.radians(35))
    kept = optimize_gait(WALKER, slope, opts)
    assert kept.success, kept.reason
    assert min_height_ahead(kept)[0] > 0.0
    # The NLP rebuilt, interpreted, with its legs-cross-once rows but without the margin.
    monkeypatch.setenv("SPACETIME_GAIT_COMPILE", "0")
    monkeypatch.setattr(spacetime_module, "_PROBLEMS", {})
    monkeypatch.setattr(spacetime_module, "SKIM_MARGIN", 0.0)
    sol = optimize_gait(WALKER, slope, opts)
    assert sol.success, sol.reason
    T = float(sol.step_periods[0])
    depth, t_dip = min_height_ahead(sol)
    assert -spacetime_module.GRAZE_DEPTH < depth < 0.0  # a dip, shallower than the rule

    def strikes() -> list[float]:
        out = []
        for engine in ("scipy", "casadi"):
            sim = simulate(sol.params, sol.slope, sol.x[0, 0], 1, torque=sol.torque_schedule(0),
                           options=SimulationOptions(engine=engine, max_step_time=3 * T))
            assert sim.ok, sim.reason
            out.append(float(sim.strike_times[0]))
        return out

    assert all(t >= (1 - STRIKE_TOL) * T for t in strikes())
    # The foot goes below the slope within an NLP interval of its deepest point.
    res = replay(WALKER, slope, "tracking", reference=sol, options=ReplayOptions(n_steps=1))
    assert abs(res.strike_times[0] - t_dip) < float(sol.dt[0]), (res.strike_times[0], t_dip)
    monkeypatch.setattr(importlib.import_module("walker.simulate"), "GRAZE_DEPTH", 1e-10)
    assert all(abs(t - t_dip) < float(sol.dt[0]) for t in strikes())


def test_the_longest_step_keeps_the_cost_monotone():
    """3.5 deg, eq. 13 (a slope of the second grid): tightening the limit from 45 to
    35 deg/s reaches a slow step at the 2.006 s period bound, which is feasible at
    45 deg/s too; the continuation at 45 ends on a 0.96 s step that costs more. The
    longest-step route (period fixed at its bound, then free) finds the slow branch
    at 45, so the cost does not fall as the limit tightens."""
    costs = []
    for rate in (35, 45):
        sol = optimize_gait(WALKER, math.radians(3.5), GaitOptions(objective="effort",
                                                                   swing_rate_limit=math.radians(rate)))
        check_case(sol, "effort", 3.5, "swing_rate")
        costs.append(sol.objective)
    assert "the longest step" in sol.strategy, sol.strategy
    monotone(costs)
