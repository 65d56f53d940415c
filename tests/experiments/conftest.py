"""Fixtures of the experiment-framework tests: every config run once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.cli import main

REPO = Path(__file__).resolve().parent.parent.parent
CONFIGS = ("passive_downhill", "slope_sweep", "level", "uphill", "spasticity", "rom_limit", "leg_length_discrepancy",
           "leg_length_discrepancy_downhill", "hemiplegic_spasticity")


@pytest.fixture(scope="session")
def runs(tmp_path_factory) -> dict[str, Path]:
    """Each config run once, as `python -m experiments run` would (in process)."""
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for name in CONFIGS:
        code = main(["run", str(REPO / "configs" / f"{name}.yaml"), "--out", str(root / name), "-q"])
        assert code == 0, f"{name} exited {code}"
        out[name] = root / name
    return out
