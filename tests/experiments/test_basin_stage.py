"""The basin stage end to end on a tiny budget (configs/basin_passive.yaml with a
2 x 2 grid of 3 steps), in process: its metrics under DESIGN.md's names, basin.png
in the run directory, and the maps in the recording."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from experiments.config import load
from experiments.pipeline import run

REPO = Path(__file__).resolve().parent.parent.parent


@pytest.mark.slow
def test_basin_stage_writes_metrics_figure_and_recording(tmp_path):
    cfg = load(REPO / "configs" / "basin_passive.yaml", ["basin.points=2", "basin.steps=3", "basin.workers=1"])
    out = tmp_path / "run"
    result = run(cfg, out)
    assert result["run/status"] == "ok", result.get("run/reason")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run/stage/basin"] == "ok"
    for engine in ("analytic", "mujoco"):
        fraction = metrics[f"basin/passive/{engine}/fraction"]
        counts = sum(metrics[f"basin/passive/{engine}/{c}"] for c in ("basin", "fell", "diverged", "other"))
        assert counts == metrics["basin/passive/points"] == 4
        assert fraction == metrics[f"basin/passive/{engine}/basin"] / 4
    assert 0.0 <= metrics["basin/passive/agreement"] <= 1.0
    assert (out / "figures" / "basin.png").stat().st_size > 10_000
    paths = {str(p) for p in RrdReader(str(out / "recording.rrd")).store().schema().entity_paths()}
    for entity in ("/basin/figure", "/basin/passive/analytic", "/basin/passive/mujoco",
                   "/metrics/basin/passive/agreement"):
        assert entity in paths, entity
