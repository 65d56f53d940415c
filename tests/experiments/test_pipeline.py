"""End to end: every config in configs/ runs through the real entry point and
matches its committed baseline (tests/baselines/<config>.json); determinism; the
check command's table; the run directory's contents."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import baseline as bl
from experiments.baseline import is_timing
from experiments.cli import main
from tests.experiments.conftest import CONFIGS

REPO = Path(__file__).resolve().parent.parent.parent


@pytest.mark.slow
@pytest.mark.parametrize("name", CONFIGS)
def test_config_matches_its_baseline(runs, name, capsys):
    code = main(["check", str(runs[name])])
    out = capsys.readouterr().out
    assert code == 0, out


@pytest.mark.slow
def test_run_directory_is_complete(runs):
    run = runs["uphill"]
    for f in ("config.yaml", "metrics.json", "provenance.json", "recording.rrd", "trajectories.npz", "solution.csv",
              "figures/phase_portrait.png", "figures/step.png", "figures/mujoco_vs_analytic.png"):
        assert (run / f).is_file(), f
    prov = json.loads((run / "provenance.json").read_text())
    assert prov["git_commit"] and isinstance(prov["git_dirty"], bool)
    assert prov["packages"]["casadi"] and prov["packages"]["rerun-sdk"].startswith("0.41")
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["run/status"] == "ok"
    assert metrics["mujoco/tracking/steps_completed"] == 50  # configs/uphill.yaml mujoco.steps (issue 12, item 8)
    assert metrics["run/expected"] == "mujoco/open_loop fell" and metrics["mujoco/open_loop/steps_completed"] < 50
    assert len(prov["config_hash"]) == 64
    sweep = json.loads((runs["slope_sweep"] / "metrics.json").read_text())
    assert sweep["sweep/points"] == 32 and sweep["sweep/failed_points"] == 0
    assert 4.0 < sweep["sweep/period_doubling_slope_deg"] < 5.0
    assert (runs["slope_sweep"] / "figures" / "sweep.png").is_file()


@pytest.mark.slow
def test_check_prints_a_table_and_exits_1_when_out_of_tolerance(runs, tmp_path, capsys):
    base = bl.load(REPO / "tests" / "baselines" / "uphill.json")
    base["metrics"]["opt/step_period_s"]["value"] += 0.01
    base["metrics"]["opt/status"]["value"] = "Something_Else"
    path = tmp_path / "shifted.json"
    bl.write(path, base)
    code = main(["check", str(runs["uphill"]), "--baseline", str(path)])
    out = capsys.readouterr().out
    assert code == 1
    assert "2 of" in out and "opt/step_period_s" in out and "out of tolerance" in out and "differs" in out


@pytest.mark.slow
def test_same_config_twice_gives_identical_metrics(runs, tmp_path):
    """A second run, in a fresh process (the optimizer caches solutions in-process)."""
    out = tmp_path / "again"
    overrides = json.loads((REPO / "tests" / "baselines" / "level.json").read_text())["overrides"]  # as `runs`
    subprocess.run([sys.executable, "-m", "experiments", "run", str(REPO / "configs" / "level.yaml"), "--out", str(out),
                    "-q", *(x for o in overrides for x in ("--set", o))], check=True, cwd=REPO)
    first = json.loads((runs["level"] / "metrics.json").read_text())
    second = json.loads((out / "metrics.json").read_text())
    strip = lambda m: {k: v for k, v in m.items() if not is_timing(k)}  # noqa: E731
    assert strip(first) == strip(second)


def test_baseline_refresh_keeps_hand_edited_tolerances():
    metrics = {"opt/step_period_s": 0.85, "opt/solve_time_s": 0.2, "opt/status": "ok"}
    first = bl.make(metrics, "configs/x.yaml", [])
    assert "opt/solve_time_s" not in first["metrics"]
    first["metrics"]["opt/step_period_s"]["rel"] = 0.5
    again = bl.make({**metrics, "opt/step_period_s": 0.9}, "configs/x.yaml", [], previous=first)
    assert again["metrics"]["opt/step_period_s"] == {"value": 0.9, "abs": 1e-6, "rel": 0.5}
    bad = bl.compare({"opt/step_period_s": 0.9}, again)
    assert [m.name for m in bad] == ["opt/status"] and bad[0].problem == "missing"
