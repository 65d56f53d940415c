"""The cascade stage (configs/cascade.yaml, experiments.cascade) on a tiny budget.

9 slopes 4.20-4.96 deg x (100 transient + 20 recorded) steps and the first two
doublings, through the same stage as the full config (serial backend). What could
fail if the physics were wrong:

* the number of distinct theta_S+ values is 1 below the located 1 -> 2 slope, 2
  between it and the 2 -> 4 slope, and 4 past that (inside the period-4 window,
  which closes at the 4 -> 8 doubling, 5.0124 deg, above the last slope);
* each located slope is where the flip margin of the n-step gait changes sign (an
  independent evaluation of the multipliers on both sides of it);
* the fixed-step RK4 engine that draws the diagram agrees with CVODES within its
  Richardson error estimate, which is far below walker.cascade.DISTINCT_TOL.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments import pipeline
from experiments.config import ConfigError, from_dict
from walker import WalkerParams, find_gait, simulate
from walker.cascade import DISTINCT_TOL
from walker.gait import flip_margin
from walker.simulate import SimulationOptions

TINY = {
    "description": "tiny cascade", "slope_deg": 4.2,
    "passive": {"enabled": False}, "optimizer": {"enabled": False}, "validation": {"enabled": False},
    "outputs": {"recording": False},
    "cascade": {"enabled": True, "slope_start_deg": 4.20, "slope_stop_deg": 4.96, "slopes": 9,
                "transient_steps": 100, "steps": 20, "chains": 1, "backend": "serial", "doubling_levels": 2,
                "doubling_scan_deg": 0.05, "doubling_tol_deg": 1e-5},
}
PARAMS = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)
START_ERROR = 0.1  # [rad] bound on a chain's distance from the attractor when it enters a slope


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("cascade") / "run"
    metrics = pipeline.run(from_dict(TINY, default_name="tiny_cascade"), out)
    return metrics, out


@pytest.mark.slow  # about 10-15 s on a loaded 2-core machine (the run, then one gait per slope)
def test_distinct_values_follow_the_located_doublings(tiny):
    metrics, out = tiny
    assert metrics["run/status"] == "ok", metrics.get("run/reason")
    d12, d24 = metrics["cascade/doubling_1_2_deg"], metrics["cascade/doubling_2_4_deg"]
    assert 4.30 < d12 < d24 < 4.96
    data = np.load(out / "cascade.npz")
    assert not data["fell"].any()
    assert data["theta_s_deg"].shape == (9, 20)
    checked = {1: 0, 2: 0, 4: 0}
    for slope, n in zip(data["slopes_deg"], data["distinct"]):
        period = 1 if slope < d12 else 2 if slope < d24 else 4
        # Near a doubling the orbit's largest |multiplier| is near 1, and 100 transient
        # steps (100 / period returns) shrink the start's distance only by
        # |multiplier|^(100 / period); skip slopes where that leaves more than
        # DISTINCT_TOL / 10 of START_ERROR.
        gait = find_gait(PARAMS, math.radians(slope), period, least_period=period > 1)
        if START_ERROR * gait.max_multiplier ** (100 / period) > DISTINCT_TOL / 10:
            continue
        assert n == period, f"{n} distinct theta_S+ values at {slope:.4f} deg, expected {period}"
        checked[period] += 1
    assert min(checked.values()) >= 1, checked
    assert (out / "figures" / "bifurcation.png").stat().st_size > 10_000


@pytest.mark.slow  # shares the run above
def test_located_slopes_are_where_the_flip_margin_changes_sign(tiny):
    metrics, _ = tiny
    params = PARAMS
    # The bisection's bracket is doubling_tol_deg wide around the reported midpoint,
    # so 2x that on each side is outside it, on the flip-stable and unstable sides.
    h = 2 * TINY["cascade"]["doubling_tol_deg"]
    for steps, name in ((1, "cascade/doubling_1_2_deg"), (2, "cascade/doubling_2_4_deg")):
        d = metrics[name]
        below = find_gait(params, math.radians(d - h), steps, least_period=steps > 1)
        above = find_gait(params, math.radians(d + h), steps, guess=below)
        assert below.least_period() == steps and above.least_period() == steps
        assert flip_margin(below) > 0 > flip_margin(above), (name, flip_margin(below), flip_margin(above))


def test_rk4_engine_error_is_far_below_the_distinctness_tolerance():
    params = PARAMS
    slope = math.radians(4.6)
    x0 = find_gait(params, slope, 2, least_period=True).state
    ref = simulate(params, slope, x0, 2).post_impact_states[-1]  # CVODES at 1e-12
    rk = [simulate(params, slope, x0, 2, options=SimulationOptions(engine="rk4", rk4_substeps=n))
          .post_impact_states[-1] for n in (8, 16)]
    # RK4's global error is O(h^4): error(h) ~ 16/15 |x_h - x_{h/2}| (Richardson). Twice
    # that bounds it with room for the O(h^5) remainder; CVODES adds 1e-11 at most.
    estimate = 16.0 / 15.0 * np.max(np.abs(rk[0] - rk[1]))
    assert np.max(np.abs(rk[0] - ref)) < 2.0 * estimate + 1e-11
    # Per step, well below DISTINCT_TOL / 100: the margin walker.cascade's comment assumes.
    assert estimate < DISTINCT_TOL / 100


@pytest.mark.parametrize(("change", "names"), [
    ({"slope_stop_deg": 3.0}, "cascade.slope_stop_deg"),
    ({"slopes": 1}, "cascade.slopes"),
    ({"steps": "many"}, "cascade.steps"),
    ({"backend": "cluster"}, "cascade.backend"),
    ({"slopes": 5000, "steps": 10000, "transient_steps": 0}, "cascade.slopes"),
    ({"chains": 20}, "cascade.chains"),
    ({"transient_step": 10}, "cascade.transient_step"),
])
def test_bad_cascade_keys_are_named(change, names):
    data = {**TINY, "cascade": {**TINY["cascade"], **change}}
    with pytest.raises(ConfigError) as err:
        from_dict(data)
    assert names in str(err.value)
