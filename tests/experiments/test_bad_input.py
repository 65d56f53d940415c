"""Every bad input exits 2 within 5 s, with a message naming the key, flag or file,
no traceback, and nothing created on disk (issue 12, item 4).

Each case runs the CLI in process (``experiments.cli.main``) from a temporary
directory, so that a default ``runs/`` would land inside it, and compares the
listing of that directory before and after. A few run as subprocesses to prove that
stderr holds no traceback and that the 5 s include the interpreter's start.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from experiments.cli import main

REPO = Path(__file__).resolve().parent.parent.parent
LIMIT_S = 5.0  # the bound on the time to refuse a bad input, interpreter start included

# A small valid sweep (passive stage only) for the flag cases of `sweep`.
SWEEP = {"description": "bad-input sweep", "optimizer": {"enabled": False}, "passive": {"simulate_steps": 0},
         "sweep": {"axes": [{"key": "slope_deg", "values": [2.0, 3.0]}]}}
RUN = {"description": "bad-input run", "optimizer": {"enabled": False}, "passive": {"simulate_steps": 0}}


def bomb(levels: int, width: int = 9) -> str:
    """Billion laughs: each level is a list of ``width`` aliases of the previous one,
    so the document expands to width**levels scalars from about 45 * levels bytes."""
    lines = ["l0: &l0 [" + ", ".join(['"lol"'] * width) + "]"]
    lines += [f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * width) + "]" for k in range(1, levels)]
    return "\n".join(lines) + "\n"


def nested(depth: int) -> str:
    """A YAML document ``depth`` mappings deep, in flow style: {a: {a: ... 1}}."""
    return "{a: " * depth + "1" + "}" * depth + "\n"


def listing(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture
def root(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


def refuse(capsys, root: Path, argv: list[str], *needles: str) -> str:
    """Run the CLI; assert exit 2 within LIMIT_S, every needle in stderr, and no new
    file or directory under root. Returns stderr."""
    before = listing(root)
    t0 = time.perf_counter()
    code = main(argv)
    elapsed = time.perf_counter() - t0
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    for needle in needles:
        assert needle in err, (needle, err)
    assert "Traceback" not in err
    assert elapsed < LIMIT_S, elapsed
    assert listing(root) == before
    return err


def config(root: Path, text: str | dict, name: str = "cfg.yaml") -> str:
    path = root / name
    path.write_text(text if isinstance(text, str) else yaml.safe_dump(text))
    return str(path)


# ----------------------------------------------------------------------------- config files


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        (nested(3000), ["nested deeper than 64 levels", "line 1"]),
        (nested(5000), ["nested deeper than 64 levels"]),
        ("[" * 4000 + "]" * 4000 + "\n", ["nested deeper than 64 levels"]),
        (bomb(9), ["aliases expand", "alias bomb", "line "]),
        (bomb(10), ["aliases expand", "alias bomb"]),
        ("a: &a [1, *a]\n", ["an alias refers to its own anchor"]),
        ("v: [" + ", ".join(["1"] * 6000) + "]\n", ["more than 5,000 nodes"]),
        ("description: x\n" + "#" * 100_000 + "\n", ["bytes, more than the 100,000 of a config"]),
        ("walker:\n  hip_mass: 10\n  leg_length: 1\n  hip_mass: 12\n",
         ["walker.hip_mass: duplicate key, on lines 2 and 4"]),
        ("slope_deg: 1\ndescription: x\nslope_deg: 2\n", ["slope_deg: duplicate key, on lines 1 and 3"]),
        ("", ["empty config", "description"]),
        ("# only a comment\n", ["empty config"]),
        ("{}\n", ["empty config"]),
        ("optimizer: {max_step_period_s: 0.3, step_period_s: 0.7}\nslope_deg: 3\n",
         ["optimizer.max_step_period_s", "optimizer.step_period_s"]),
        ("optimizer: {max_step_period_s: 1.0e-9}\n", ["optimizer.max_step_period_s: expected a number > 0.01596"]),
        ("validation: {multipliers: false, require_stable: true}\n",
         ["validation.require_stable", "validation.multipliers"]),
        ("sweep:\n  grid: true\n  axes:\n"
         + "".join(f"  - {{key: {k}, range: {{start: {a}, stop: {b}, num: 1000}}}}\n"
                   for k, a, b in (("slope_deg", 1, 5), ("walker.mass_ratio", 0.1, 1), ("walker.hip_mass", 1, 20))),
         ["sweep.axes: a grid of 1000 x 1000 x 1000 = 1,000,000,000 points", "100,000"]),
        ("sweep: {axes: [{key: slope_deg, values: [1]}], chain: slope_deg, period_doubling_deg: [0.5, 10.0], "
         "period_doubling_step_deg: 1.0e-9}\n", ["sweep.period_doubling_step_deg: 1e-09 deg", "passive solves"]),
        ("mujoco: {modes: [tracking], timestep_s: 1.0e-8}\n",
         ["mujoco.timestep_s: 1e-08 s is 1e+08 MuJoCo steps per simulated second", "100,000"]),
        ("optimizer: {intervals: 2000}\n", ["optimizer.intervals: 2000 intervals is too costly", "400"]),
        ("sweep: {axes: [{key: optimizer.intervals, values: [40, 800]}]}\n",
         ["sweep.axes[0] (optimizer.intervals): 800 intervals is too costly"]),
        # A 1 km leg (the plausible maximum) has steps of up to 2 pi sqrt(L/g) = 63 s.
        ("walker: {leg_length: 1.0e3}\nmujoco: {modes: [tracking], steps: 1000}\n",
         ["mujoco: 1 replays x 1000 steps", "MuJoCo steps, more than the limit"]),
        ("walker: {leg_length: 1.0e6}\n", ["walker.leg_length: expected a number in [0.001, 1000] [m]"]),
        ("mujoco: {modes: [passive], steps: 40, perturbation_deg: 12}\n",
         ["mujoco.perturbation_deg: expected a number in [-10, 10] [deg], received 12"]),
        ("mujoco: {modes: [passive], steps: 10, perturbation_deg: 0.5}\n",
         ["mujoco.steps: a perturbed replay (mujoco.perturbation_deg: 0.5) needs at least 30 steps", "received 10"]),
    ],
    ids=["nested3000", "nested5000", "lists4000", "bomb9", "bomb10", "recursive_alias", "flat_list", "big_file",
         "duplicate_nested",
         "duplicate_top", "empty", "comment_only", "empty_mapping", "period_and_bound", "tiny_period_bound",
         "stable_without_multipliers", "grid_1e9", "pd_scan", "mujoco_rate", "intervals", "swept_intervals",
         "mujoco_total", "implausible_leg", "perturbation_range", "perturbation_steps"],
)
def test_bad_config_is_refused(capsys, root, text, needles):
    path = config(root, text)
    refuse(capsys, root, ["run", path], "cfg.yaml", *needles)


def test_bad_config_of_a_sweep_is_refused_before_its_directory(capsys, root):
    path = config(root, {**SWEEP, "optimizer": {"intervals": 2000}})
    refuse(capsys, root, ["sweep", path, "--backend", "serial"], "optimizer.intervals")


# ----------------------------------------------------------------------------- output flags


def _run_flags(root: Path, case: str) -> tuple[list[str], list[str]]:
    """(flags, needles) of one --out / --runs-root case; creates its fixtures."""
    (root / "afile").write_text("x")
    return {
        "out_empty": (["--out", ""], ["--out ''", "empty"]),
        "out_failed": (["--out", "x.failed"], ["--out 'x.failed'", "reserved"]),
        "out_interrupted": (["--out", "runs/x.interrupted"], ["--out 'runs/x.interrupted'", "reserved"]),
        "out_hidden": (["--out", ".x"], ["--out '.x'", "reserved"]),
        "out_file": (["--out", "afile"], ["--out 'afile'", "exists and is a file"]),
        "out_dir_exists": (["--out", "."], ["--out '.'", "already exists"]),
        "out_under_file": (["--out", "afile/run"], ["--out 'afile/run'", "is a file, not a directory"]),
        "out_deep_under_file": (["--out", "afile/a/b"], ["afile", "is a file, not a directory"]),
        "root_file": (["--runs-root", "afile"], ["--runs-root 'afile'", "exists and is a file"]),
        "root_under_file": (["--runs-root", "afile/runs"], ["--runs-root 'afile/runs'", "is a file"]),
    }[case]


@pytest.mark.parametrize("case", ["out_empty", "out_failed", "out_interrupted", "out_hidden", "out_file",
                                  "out_dir_exists", "out_under_file", "out_deep_under_file", "root_file",
                                  "root_under_file"])
def test_bad_output_of_run_is_refused(capsys, root, case):
    path = config(root, RUN)
    flags, needles = _run_flags(root, case)
    refuse(capsys, root, ["run", path, *flags], *needles)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a mode-0555 directory")
@pytest.mark.parametrize("flag", ["--out", "--runs-root"])
def test_read_only_directory_is_refused(capsys, root, flag):
    path = config(root, RUN)
    ro = root / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        refuse(capsys, root, ["run", path, flag, str(ro / "x")], flag, "not writable")
    finally:
        ro.chmod(0o755)


def _unwritable_dir() -> Path | None:
    """A directory where even root cannot create one (a read-only or virtual file
    system), found by trying; None if this machine has none."""
    for d in ("/sys", "/proc/sys"):
        if Path(d).is_dir():
            try:
                os.rmdir(tempfile.mkdtemp(dir=d))
            except OSError:
                return Path(d)
    return None


@pytest.mark.skipif(_unwritable_dir() is None, reason="no unwritable directory on this machine")
def test_unwritable_file_system_is_refused_even_for_root(capsys, root):
    path = config(root, RUN)
    refuse(capsys, root, ["run", path, "--out", str(_unwritable_dir() / "x")], "--out", "not writable")


@pytest.mark.parametrize(
    ("flags", "needles"),
    [
        (["--out", "afile"], ["--out 'afile'", "exists and is a file"]),
        (["--out", "afile/sweep"], ["--out 'afile/sweep'", "is a file"]),
        (["--out", ""], ["--out ''"]),
        (["--out", "s.failed"], ["--out 's.failed'", "reserved"]),
        (["--backend", "dask", "--scheduler", "not an address"], ["--scheduler 'not an address'", "HOST:PORT"]),
        (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:99999"], ["--scheduler", "HOST:PORT"]),
        (["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"], ["--scheduler tcp://127.0.0.1:1",
                                                                     "no dask scheduler answers"]),
        (["--scheduler", "tcp://127.0.0.1:8786"], ["--scheduler", "needs --backend dask"]),
    ],
    ids=["out_file", "out_under_file", "out_empty", "out_failed", "scheduler_syntax", "scheduler_port",
         "scheduler_dead", "scheduler_without_dask"],
)
def test_bad_flags_of_sweep_are_refused(capsys, root, flags, needles):
    (root / "afile").write_text("x")
    path = config(root, SWEEP)
    refuse(capsys, root, ["sweep", path, *flags], *needles)


# ----------------------------------------------------------------------------- subprocess


@pytest.mark.parametrize(
    ("text", "flags", "needle"),
    [
        (nested(5000), [], "nested deeper than 64 levels"),
        (bomb(10), [], "alias bomb"),
        (yaml.safe_dump(SWEEP), ["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    ],
    ids=["nested", "bomb", "dead_scheduler"],
)
def test_subprocess_exits_2_without_traceback(tmp_path, text, flags, needle):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(text)
    command = "sweep" if flags else "run"
    before = listing(tmp_path)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "experiments", command, str(cfg), *flags], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr
    if command == "run":  # a config error names its file
        assert "cfg.yaml" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.splitlines()) <= 3  # one error line, not a dump
    assert elapsed < LIMIT_S, elapsed
    assert listing(tmp_path) == before


# ----------------------------------------------------------------------------- bounded recording


def test_recording_frames_and_samples_are_bounded_whatever_the_time_scale():
    from experiments import recording as rc
    from experiments.kinematics import MAX_STEP_SAMPLES, periodic_samples

    # A 1 m walker's 10 steps of 0.73 s: 50 Hz of simulated time, as before.
    short = rc._frame_times(0.0, 7.3)
    assert np.allclose(np.diff(short), 1.0 / rc.FRAME_RATE)
    # L = 1e6 m scales every period by sqrt(1e6) = 1000: 7300 s would be 365,000 frames.
    long = rc._frame_times(0.0, 7300.0)
    assert len(long) == rc.MAX_FRAMES and long[0] == 0.0 and long[-1] == 7300.0

    class Gait:  # the .step_period / .sample(t) protocol of periodic_samples
        step_period = 730.0

        def sample(self, t):
            return np.full(4, t), np.zeros(2)

    t, x, _, _ = periodic_samples(Gait(), 10)
    assert len(t) == 10 * (MAX_STEP_SAMPLES + 1)  # + 1: each step has both end points
    # Decimated, not truncated: the whole step is still drawn.
    assert t[-1] == pytest.approx(10 * 730.0) and x[-1, 0] == pytest.approx(730.0)
    Gait.step_period = 0.73  # a 1 m walker keeps its 200 Hz: ceil(0.73 * 200) = 146 samples a step
    assert len(periodic_samples(Gait(), 1)[0]) == 146 + 1


def test_a_live_scheduler_passes_the_check():
    """The probe refuses only what is dead: a scheduler that listens is accepted,
    with and without the tcp:// prefix."""
    distributed = pytest.importorskip("dask.distributed")
    from experiments.scheduler import check_scheduler

    with distributed.LocalCluster(n_workers=0, processes=False, protocol="tcp", dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://")
        check_scheduler(address)
        check_scheduler(address.removeprefix("tcp://"))
