"""Fixtures of the experiment-framework tests: every config run once per session."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent.parent
CONFIGS = ("passive_downhill", "slope_sweep", "level", "uphill", "spasticity", "rom_limit", "leg_length_discrepancy",
           "leg_length_discrepancy_downhill", "hemiplegic_spasticity")


@pytest.fixture(scope="session")
def runs(tmp_path_factory) -> dict[str, Path]:
    """Each config run once, exactly as a user runs it (`python -m experiments run`,
    a process each, with the overrides its baseline records), two at a time: the runs
    are independent and single-threaded, and this fixture is the suite's largest cost.

    The baselines of the configs other than the main job (uphill) and passive_downhill
    replay 10 MuJoCo steps instead of the configs' 50 (``mujoco.steps=10``), to keep
    the suite within its 10 minutes; the two named configs run in full."""
    root = tmp_path_factory.mktemp("runs")

    def run(name: str) -> subprocess.CompletedProcess:
        overrides = json.loads((REPO / "tests" / "baselines" / f"{name}.json").read_text())["overrides"]
        cmd = [sys.executable, "-m", "experiments", "run", str(REPO / "configs" / f"{name}.yaml"),
               "--out", str(root / name), "-q", *(x for o in overrides for x in ("--set", o))]
        return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)

    with ThreadPoolExecutor(max_workers=max(1, min(2, os.cpu_count() or 1))) as pool:
        done = dict(zip(CONFIGS, pool.map(run, CONFIGS)))
    for name, proc in done.items():
        assert proc.returncode == 0, f"{name} exited {proc.returncode}:\n{proc.stderr[-2000:]}"
    return {name: root / name for name in CONFIGS}
