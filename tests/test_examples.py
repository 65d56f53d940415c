"""Every script in examples/ runs as written (issue 17): exit 0 within its time budget.

Parametrized over the glob, so a new example is picked up without editing this file.
Each runs in a fresh interpreter with the session's compile cache
(SPACETIME_GAIT_CACHE, set by conftest.py), its figures written to a temporary
directory (WALKER_EXAMPLES_OUTPUT) rather than into the repository.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "examples"
EXAMPLES = sorted(EXAMPLES_DIR.glob("*.py"))
BUDGET_S = 30.0  # per example, issue 17 (measured here: 4-8 s each)


def test_there_are_examples():
    assert len(EXAMPLES) >= 5, EXAMPLES


@pytest.mark.slow
@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script: Path, tmp_path: Path):
    env = dict(os.environ)
    env["WALKER_EXAMPLES_OUTPUT"] = str(tmp_path)
    env["MPLBACKEND"] = "Agg"
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    # The examples import walker from this checkout, wherever the venv's editable install points.
    root = str(EXAMPLES_DIR.parent)
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    assert "SPACETIME_GAIT_CACHE" in env  # the session's cache (conftest.py), inherited: never the user's
    before = _files_in_examples()
    start = time.perf_counter()
    try:
        out = subprocess.run(
            [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
            timeout=3 * BUDGET_S,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{script.name} still running after {3 * BUDGET_S:.0f} s")
    elapsed = time.perf_counter() - start
    assert out.returncode == 0, f"{script.name} exited {out.returncode}\n{out.stdout[-2000:]}\n{out.stderr[-4000:]}"
    assert out.stdout.strip(), f"{script.name} printed nothing"
    assert elapsed < BUDGET_S, f"{script.name} took {elapsed:.1f} s (budget {BUDGET_S:.0f} s)"
    assert _files_in_examples() == before, "an example wrote into examples/ (figures go to WALKER_EXAMPLES_OUTPUT)"
    if "WALKER_EXAMPLES_OUTPUT" in script.read_text():
        pngs = sorted(tmp_path.glob("*.png"))
        assert pngs, f"{script.name} wrote no figure to WALKER_EXAMPLES_OUTPUT"
        for png in pngs:
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png


def _files_in_examples() -> set[Path]:
    return {p for p in EXAMPLES_DIR.rglob("*") if "__pycache__" not in p.parts}
