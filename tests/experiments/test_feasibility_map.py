"""The feasibility map (experiments.feasibility, configs/spasticity_map.yaml): the
objective each point gets from its slope (sweep.by_slope), the counts, failed points
drawn as failures and never as successes, and the wiring from `run` through the
sweep backends to the figure, the recording and the metrics on a 2 x 2 grid."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from experiments import feasibility, sweeps
from experiments.cli import main
from experiments.config import ConfigError, from_dict, load
from experiments.pipeline import _sweep_stage

REPO = Path(__file__).resolve().parent.parent.parent
CONFIG = REPO / "configs" / "spasticity_map.yaml"
LIMIT = "optimizer.constraints.swing_rate_limit_deg_s"


def test_each_point_gets_its_slopes_objective_seed_and_speed():
    """Downhill eq. 13 from the passive gait, level and uphill eq. 14 from the small
    seed (level ground at 0.3 m/s); the swept limit survives the case's settings."""
    pl = sweeps.plan(load(CONFIG))
    assert len(pl.points) == 9 * 13  # every cell on its own (the auto strategy)
    chained = sweeps.plan(load(CONFIG, ["sweep.chain=optimizer.constraints.swing_rate_limit_deg_s"]))
    assert len(chained.chains) == 9  # one chain per slope, along the limit
    for p in pl.points:
        o, slope = p.config.optimizer, p.config.slope_deg
        assert o.constraints.swing_rate_limit_deg_s == p.values[1]
        if slope > 0:
            assert (o.objective, o.seed, o.speed_m_s) == ("effort", "passive", None)
        elif slope == 0:
            assert (o.objective, o.seed, o.speed_m_s) == ("effort_per_length", "paper_small", 0.3)
        else:
            assert (o.objective, o.seed, o.speed_m_s) == ("effort_per_length", "paper_small", None)
    # a chain walks its slope from the loosest limit to the tightest (the continuation)
    chain = chained.chains[0]
    assert [p.values[1] for p in chain] == sorted((p.values[1] for p in chain), reverse=True)


def test_by_slope_is_validated():
    base = {"optimizer": {"enabled": False, "seed": "passive"},
            "sweep": {"grid": True, "stages": ["optimizer"],
                      "axes": [{"key": "slope_deg", "values": [-1.0, 2.0]}, {"key": LIMIT, "values": [50.0]}]}}
    # the uphill point would get optimizer.seed passive
    with pytest.raises(ConfigError, match=r"sweep.by_slope.uphill.seed: 'passive' needs a downhill slope.*"
                                          r"slope_deg -1 gets it from optimizer.seed"):
        from_dict({**base, "sweep": {**base["sweep"], "by_slope": {"uphill": {"objective": "effort_per_length"}}}})
    with pytest.raises(ConfigError, match=r"sweep.by_slope.level.seed.*from sweep.by_slope.level.seed"):
        from_dict({**base, "sweep": {**base["sweep"], "axes": [{"key": "slope_deg", "values": [0.0, 2.0]}],
                                     "by_slope": {"level": {"seed": "passive"}}}})
    with pytest.raises(ConfigError, match=r"sweep.by_slope: .* needs sweep.axes and the optimizer in sweep.stages"):
        from_dict({"sweep": {"axes": [{"key": "slope_deg", "values": [1.0]}],
                             "by_slope": {"uphill": {"seed": "paper_small"}}}})
    with pytest.raises(ConfigError, match=r"sweep.by_slope.uphill.objective: expected one of"):
        from_dict({**base, "sweep": {**base["sweep"], "by_slope": {"uphill": {"objective": "eq14"}}}})
    with pytest.raises(ConfigError, match=r"sweep.workers: needs sweep.backend local or dask"):
        from_dict({"sweep": {"axes": [{"key": "slope_deg", "values": [1.0]}], "workers": 2}})
    ok = from_dict({**base, "sweep": {**base["sweep"], "by_slope": {"uphill": {"seed": "paper_small"}}}})
    assert ok.sweep.by_slope.case(-1.0)[0] == "uphill" and ok.sweep.by_slope.case(0.0)[0] == "level"


def _rows() -> list[dict]:
    """A 3 x 2 grid of hand-made points: every kind of failure beside successes. The
    failed solve carries its last iterate's numbers, as real records do."""
    ok = {"status": "ok", "reason": "", "opt/success": True, "opt/status": "Solve_Succeeded", "validate/ok": True}
    return [
        {"slope_deg": -1.0, LIMIT: 150.0, **ok, "opt/objective_name": "effort_per_length", "opt/objective": 13.8,
         "opt/step_period_s": 0.81, "opt/max_multiplier": 0.87, "opt/active/swing_rate": False},
        {"slope_deg": -1.0, LIMIT: 50.0, **ok, "opt/objective_name": "effort_per_length", "opt/objective": 15.1,
         "opt/step_period_s": 0.77, "opt/max_multiplier": 0.75, "opt/active/swing_rate": True},
        {"slope_deg": 3.0, LIMIT: 150.0, **ok, "opt/objective_name": "effort", "opt/objective": 1e-20,
         "opt/step_period_s": 0.73, "opt/max_multiplier": 0.58, "opt/active/swing_rate": False},
        {"slope_deg": 3.0, LIMIT: 50.0, "status": "failed", "reason": "optimizer: Invalid_Step: strikes early",
         "opt/success": False, "opt/status": "Invalid_Step", "opt/objective_name": "effort", "opt/objective": 2.8,
         "opt/step_period_s": 0.66},
        {"slope_deg": 5.0, LIMIT: 150.0, "status": "failed", "reason": "validation: mismatch", "opt/success": True,
         "opt/status": "Solve_Succeeded", "validate/ok": False, "opt/objective_name": "effort",
         "opt/objective": 0.5, "opt/step_period_s": 0.7, "opt/max_multiplier": 1.5},
        {"slope_deg": 5.0, LIMIT: 50.0, "status": "error", "reason": "RuntimeError: boom"},
    ]


def test_metrics_count_every_failure_by_its_reason():
    m = feasibility.metrics(_rows(), ("slope_deg", LIMIT))
    assert (m["map/points"], m["map/succeeded"], m["map/failed"]) == (6, 3, 3)
    assert m["map/success_fraction"] == pytest.approx(0.5)
    assert {k: v for k, v in m.items() if k.startswith("map/status/")} == {
        "map/status/Invalid_Step": 1, "map/status/validation_rejected": 1, "map/status/error": 1}
    assert (m["map/uphill/points"], m["map/uphill/succeeded"]) == (2, 2)
    assert (m["map/downhill/points"], m["map/downhill/succeeded"]) == (4, 1)
    assert m["map/limit_active"] == 1
    # successes only: the rejected gait's 1.5 is not counted as unstable
    assert (m["map/open_loop_stable"], m["map/open_loop_unstable"]) == (3, 0)


def test_failed_points_are_never_drawn_as_values():
    """Every value panel leaves the failed cells out of its colour mesh (they are the
    hatched patches underneath); the success panel colours them as failures."""
    rows, keys = _rows(), ("slope_deg", LIMIT)
    g = feasibility.grid(rows, keys)
    assert g["xs"] == [-1.0, 3.0, 5.0] and g["ys"] == [50.0, 150.0]
    failed = np.array([[False, True, True], [False, False, True]])  # (limit, slope)
    assert np.array_equal(g["token"] != "ok", failed)
    for name in ("objective", "step_period", "max_multiplier"):
        assert np.all(np.isnan(g[name][failed])) and np.all(np.isfinite(g[name][~failed]))
    cfg = load(CONFIG)
    fig = feasibility.make_figure(rows, keys, cfg)
    try:
        ax_ok, ax_eff, ax_T, ax_rho = fig.axes[:4]
        for ax in (ax_eff, ax_T, ax_rho):
            meshes = [c for c in ax.collections if hasattr(c, "get_array") and c.get_array() is not None]
            assert meshes, ax.get_title()
            coloured = np.zeros(failed.shape, dtype=bool)
            for mesh in meshes:
                coloured |= ~np.ma.getmaskarray(mesh.get_array()).reshape(failed.shape)
            assert np.array_equal(coloured, ~failed), ax.get_title()
        hatched = [p for p in ax_ok.patches if p.get_hatch()]
        assert len(hatched) == int(failed.sum())
        # two objectives, two colour bars, and the dashed line where the objective changes
        assert any("eq. 13" in a.get_ylabel() for a in fig.axes) and any("eq. 14" in a.get_ylabel() for a in fig.axes)
        assert any(line.get_linestyle() == "--" for line in ax_eff.lines)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_failed_points_fail_the_stage_only_when_not_allowed():
    cfg = load(CONFIG)
    rows = _rows()
    assert cfg.sweep.allow_failed_points
    stage = _sweep_stage(cfg, [r for r in rows if r["status"] != "error"])
    assert stage.status == "ok"  # infeasible cells are the map's data
    stage = _sweep_stage(cfg, rows)  # ... but a point that raised is a bug
    assert stage.failed and stage.outcome == "failed" and "RuntimeError: boom" in stage.reason
    strict = from_dict({**cfg.to_dict(), "sweep": {**cfg.to_dict()["sweep"], "allow_failed_points": False}})
    assert _sweep_stage(strict, rows[:4]).outcome == "points_failed"


@pytest.mark.slow
def test_run_draws_the_map_of_a_tiny_grid(tmp_path):
    """`python -m experiments run configs/spasticity_map.yaml` on a 2 x 2 grid at 12
    intervals, serial backend: every point is counted once, by the status its record
    has, the figure and the recording's map exist, and each point minimized its
    slope's objective. (Whether a point succeeds is the optimizer's business: the
    test holds the map to its records, not to a count of successes.)"""
    out = tmp_path / "run"
    axes = f"[{{key: slope_deg, values: [-1.0, 3.0]}}, {{key: {LIMIT}, values: [150.0, 50.0]}}]"
    code = main(["run", str(CONFIG), "--out", str(out), "-q", "--set", f"sweep.axes={axes}",
                 "--set", "optimizer.intervals=12", "--set", "sweep.backend=serial"])
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    points = [{k.split("/", 2)[2]: v for k, v in m.items() if k.startswith(f"sweep/{i:02d}/")} for i in range(4)]
    assert m["sweep/points"] == m["map/points"] == 4
    ok = sum(p["status"] == "ok" for p in points)
    assert m["map/succeeded"] == ok and m["map/failed"] == 4 - ok
    assert m["map/success_fraction"] == pytest.approx(ok / 4)
    assert sum(v for k, v in m.items() if k.startswith("map/status/")) == 4 - ok
    for p in points:
        assert p["opt/objective_name"] == ("effort" if p["slope_deg"] > 0 else "effort_per_length")
        if p["status"] == "ok":  # the map's stability number is the optimizer's own, finite
            assert math.isfinite(p["opt/max_multiplier"]) and p["opt/success"] and p["validate/ok"]
    assert (out / "figures" / "feasibility_map.png").stat().st_size > 10_000
    assert not (out / "figures" / "sweep.png").exists()  # curves over one key of a grid would mix the other

    from rerun.chunk import RrdReader

    paths = {str(p) for p in RrdReader(out / "recording.rrd").store().schema().entity_paths()}
    assert "/map/figure" in paths and "/metrics/map/succeeded" in paths
