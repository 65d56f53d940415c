"""`check`, `baseline` and `reproduce` on bad input: exit 2, a message that names the
file, metric or flag, no traceback, and nothing created or rewritten."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from experiments import baseline as bl
from experiments import cli
from experiments.cli import main

REPO = Path(__file__).resolve().parent.parent.parent
METRICS = {"run/status": "ok", "run/config": "toy", "opt/step_period_s": 0.85, "opt/max_defect": 3e-16,
           "opt/status": "Solve_Succeeded"}


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def tree(root: Path) -> dict[str, bytes]:
    """Every file under root with its content (to show that nothing changed)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def baselines(tmp_path, monkeypatch) -> Path:
    """tests/baselines/ replaced by an empty folder, so that defaults are testable."""
    folder = tmp_path / "baselines"
    folder.mkdir()
    monkeypatch.setattr(cli, "BASELINE_DIR", folder)
    return folder


@pytest.fixture
def run(tmp_path) -> Path:
    """A completed run directory of a made-up config 'toy'."""
    d = tmp_path / "runs" / "toy" / "20261216-000000"
    d.mkdir(parents=True)
    (d / "metrics.json").write_text(json.dumps(METRICS))
    (d / "provenance.json").write_text(json.dumps({"command": ["python", "-m", "experiments", "run",
                                                               "configs/toy.yaml", "--set", "a=1"]}))
    return d


def good_baseline() -> dict:
    return bl.make(METRICS, "configs/toy.yaml", [])


# ----------------------------------------------------------------------------- tolerance values


BAD_TOLERANCES = [
    ({"value": 0.85, "abs": -1}, "'abs'", ">= 0"),
    ({"value": 0.85, "abs": math.nan}, "'abs'", "finite"),
    ({"value": 0.85, "rel": math.inf}, "'rel'", "finite"),
    ({"value": 0.85, "abs": "big"}, "'abs'", "must be a number"),
    ({"value": 0.85, "abs": None}, "'abs'", "must be a number"),
    ({"value": 0.85, "abs": True}, "'abs'", "must be a number"),
    (0.85, "expected an object", "0.85"),
    ({"value": 0.85, "abss": 1e-6}, "unknown field 'abss'", "known:"),
    ({"value": 0.85, "max": 1e-6}, "'max'", "needs a 'why'"),
    ({"value": 0.85, "max": -1e-6, "why": "x"}, "'max'", ">= 0"),
    ({"max": 1e-6, "abs": 1e-6, "why": "x"}, "'max'", "cannot be combined"),
    ({"abs": 1e-6}, "no 'value'", "'max'"),
    ({"value": math.nan, "abs": 1e-6}, "'value'", "finite"),
    ({"value": 0.85, "ignore": "yes"}, "'ignore'", "true or false"),
]


@pytest.mark.parametrize("entry,field,problem", BAD_TOLERANCES)
def test_bad_tolerance_values_are_refused_naming_file_metric_and_field(capsys, tmp_path, run, entry, field,
                                                                       problem):
    base = good_baseline()
    base["metrics"]["opt/step_period_s"] = entry
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(base))  # json writes NaN / Infinity as the baseline would hold them
    code, out, err = run_cli(capsys, "check", run, "--baseline", path)
    assert code == 2 and out == ""
    assert str(path) in err and "'opt/step_period_s'" in err and field in err and problem in err
    with pytest.raises(bl.BaselineError, match="opt/step_period_s"):
        bl.load(path)


def test_bound_entries_pass_below_and_fail_above_or_nonfinite():
    base = {"metrics": {"fd/x": {"value": 2e-6, "max": 1e-5, "why": "h^2 f''' + eps / h"}}}
    assert bl.validate(base) is base
    assert bl.compare({"fd/x": 9e-6}, base) == []
    assert bl.compare({"fd/x": -9e-6}, base) == []
    for bad in (1.1e-5, math.nan, math.inf, "small", None):
        (m,) = bl.compare({"fd/x": bad}, base)
        assert m.problem == "above bound" and "1e-05" in m.allowed
    # A refresh keeps the bound (the value is only a record).
    again = bl.make({"fd/x": 4e-6}, "c", [], previous=base)
    assert again["metrics"]["fd/x"] == {"value": 4e-6, "max": 1e-5, "why": "h^2 f''' + eps / h"}


def test_a_simulated_fall_time_is_checked_and_wall_clock_timings_are_not():
    """fall_time_s ends in _time_s like the timings, but it is physics: a fall that
    moves by a second must fail the check, and "did not fall" (NaN) must match itself."""
    assert bl.is_timing("opt/solve_time_s") and bl.is_timing("run/wall_time_s")
    assert not bl.is_timing("mujoco/open_loop/fall_time_s")
    base = bl.make({"mujoco/open_loop/fall_time_s": 2.5, "mujoco/tracking/fall_time_s": math.nan,
                    "opt/solve_time_s": 0.05}, "c", [])
    assert "opt/solve_time_s" not in base["metrics"]
    same = {"mujoco/open_loop/fall_time_s": 2.5, "mujoco/tracking/fall_time_s": math.nan}
    assert bl.compare(same, base) == []
    (m,) = bl.compare({**same, "mujoco/open_loop/fall_time_s": 3.5}, base)
    assert m.name == "mujoco/open_loop/fall_time_s" and m.problem == "out of tolerance"
    (m,) = bl.compare({**same, "mujoco/tracking/fall_time_s": 1.0}, base)
    assert m.name == "mujoco/tracking/fall_time_s"


def test_round_off_metrics_are_written_as_bounds():
    m = bl.make({"opt/max_defect": 3e-16, "opt/violation/strike": 1e-8, "opt/torque_rms_ankle": 2e-12,
                 "opt/torque_rms_hip": 0.4, "passive/sim/final_state_error": 4e-12, "validate/state_error": 7e-7},
                "c", [])["metrics"]
    assert m["opt/max_defect"]["max"] == 1e-7 and "IPOPT" in m["opt/max_defect"]["why"]
    assert m["opt/violation/strike"]["max"] == 1e-6  # a violation is a bound whatever its value
    assert m["opt/torque_rms_ankle"]["max"] == pytest.approx(1e-5) and "abs" not in m["opt/torque_rms_ankle"]
    assert m["opt/torque_rms_hip"] == {"value": 0.4, "abs": 1e-5, "rel": 1e-3}  # not round-off
    assert "max" in m["passive/sim/final_state_error"] and "max" not in m["validate/state_error"]


def test_committed_baselines_are_valid_and_bound_their_own_values():
    """Every file loads, and the values it records pass its own entries (so a bound
    was never set below the value it replaced)."""
    for path in sorted((REPO / "tests" / "baselines").glob("*.json")):
        base = bl.load(path)
        recorded = {k: e["value"] for k, e in base["metrics"].items() if "value" in e}
        assert bl.compare(recorded, base) == [], path.name
        for name, e in base["metrics"].items():
            assert "max" not in e or e["why"].strip(), (path.name, name)


# ----------------------------------------------------------------------------- bad files


BAD_METRICS = [
    (b'{"run/status": "ok", "opt/st', "not valid JSON"),
    (b"", "is empty"),
    (b"   \n", "is empty"),
    (b"[1, 2, 3]", "got a list"),
    (b'"ok"', "got a str"),
    (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not UTF-8"),
    (b"[" * 100_000 + b"]" * 100_000, "metrics.json"),
    (b'{"run/config": 3}', "run/config must be a config name"),
]


@pytest.mark.parametrize("command", ["check", "baseline"])
@pytest.mark.parametrize("content,problem", BAD_METRICS)
def test_bad_metrics_json_exits_2(capsys, run, baselines, command, content, problem):
    (run / "metrics.json").write_bytes(content)
    before = tree(run.parent.parent.parent)
    code, out, err = run_cli(capsys, command, run)
    assert code == 2 and out == ""
    assert "metrics.json" in err and problem in err
    assert tree(run.parent.parent.parent) == before


BAD_BASELINES = [
    ('{"config": "x", "metrics": {"a": {"valu', "not valid JSON"),
    ("", "not valid JSON"),
    ("{}", "no 'metrics' object"),
    ("[]", "got list"),
    ('{"metrics": []}', "'metrics' must be an object"),
    ('{"run/status": "ok", "opt/step_period_s": 0.85}', "this is a run's metrics.json, not a baseline"),
]


@pytest.mark.parametrize("content,problem", BAD_BASELINES)
def test_bad_baseline_file_exits_2(capsys, tmp_path, run, content, problem):
    path = tmp_path / "b.json"
    path.write_text(content)
    code, out, err = run_cli(capsys, "check", run, "--baseline", path)
    assert code == 2 and out == "" and str(path) in err and problem in err


def test_check_against_another_runs_metrics_says_it_is_a_metrics_file(capsys, run):
    code, _, err = run_cli(capsys, "check", run, "--baseline", run / "metrics.json")
    assert code == 2 and "metrics.json, not a baseline" in err


def test_check_with_a_good_baseline_still_works(capsys, tmp_path, run):
    path = tmp_path / "b.json"
    bl.write(path, good_baseline())
    code, out, _ = run_cli(capsys, "check", run, "--baseline", path)
    assert code == 0 and "ok: 5 metrics" in out


def test_no_traceback_from_the_shell(tmp_path, run):
    """The same through `python -m experiments`: exit 2, one error line, no traceback."""
    path = tmp_path / "b.json"
    path.write_text('{"metrics": {"opt/step_period_s": {"value": 0.85, "abs": "big"}}}')
    res = subprocess.run([sys.executable, "-m", "experiments", "check", str(run), "--baseline", str(path)],
                         capture_output=True, text=True, cwd=REPO, timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.startswith("error: ") and "'abs' must be a number" in res.stderr


# ----------------------------------------------------------------------------- baseline writing


def test_baseline_writes_a_new_file_and_refuses_to_overwrite_without_update(capsys, run, baselines):
    code, out, _ = run_cli(capsys, "baseline", run)
    assert code == 0 and "new" in out
    written = (baselines / "toy.json").read_text()
    assert json.loads(written)["overrides"] == ["a=1"] and json.loads(written)["config"] == "configs/toy.yaml"
    # A second run without --update: refused, the file untouched.
    (run / "metrics.json").write_text(json.dumps({**METRICS, "opt/step_period_s": 0.9}))
    code, _, err = run_cli(capsys, "baseline", run)
    assert code == 2 and "exists; pass --update" in err and str(baselines / "toy.json") in err
    assert (baselines / "toy.json").read_text() == written
    # The same with -o to the existing file.
    code, _, err = run_cli(capsys, "baseline", run, "-o", baselines / "toy.json")
    assert code == 2 and (baselines / "toy.json").read_text() == written
    # With --update: refreshed.
    code, out, _ = run_cli(capsys, "baseline", run, "--update")
    assert code == 0 and "refreshed" in out
    assert bl.load(baselines / "toy.json")["metrics"]["opt/step_period_s"]["value"] == 0.9
    assert sorted(p.name for p in baselines.iterdir()) == ["toy.json"]  # no temporary file left


def test_baseline_without_provenance_exits_2(capsys, run, baselines):
    (run / "provenance.json").unlink()
    code, _, err = run_cli(capsys, "baseline", run)
    assert code == 2 and "no provenance.json" in err
    assert list(baselines.iterdir()) == []


@pytest.mark.parametrize("content", ["{not json", "[]", '{"command": "python -m experiments"}'])
def test_baseline_with_bad_provenance_exits_2(capsys, run, baselines, content):
    (run / "provenance.json").write_text(content)
    code, _, err = run_cli(capsys, "baseline", run)
    assert code == 2 and "provenance.json" in err
    assert list(baselines.iterdir()) == []


def test_baseline_over_a_corrupt_existing_file_exits_2(capsys, run, baselines):
    (baselines / "toy.json").write_text('{"metrics": {"a": ')
    code, _, err = run_cli(capsys, "baseline", run, "--update")
    assert code == 2 and "toy.json" in err and "not valid JSON" in err
    assert (baselines / "toy.json").read_text() == '{"metrics": {"a": '


@pytest.mark.parametrize("where,problem", [
    ("nodir/sub/b.json", "does not exist"),
    ("afile/b.json", "does not exist"),
    ("adir", "is a directory"),
    ("/proc/b.json", "cannot write"),
])
def test_baseline_to_an_unwritable_output_exits_2(capsys, tmp_path, run, baselines, where, problem):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    before = tree(tmp_path)
    target = where if where.startswith("/") else tmp_path / where
    code, _, err = run_cli(capsys, "baseline", run, "-o", target)
    assert code == 2 and str(target) in err and problem in err
    assert tree(tmp_path) == before and not (tmp_path / "nodir").exists()


def test_baseline_of_a_run_with_a_nan_metric_exits_2(capsys, run, baselines):
    (run / "metrics.json").write_text(json.dumps({**METRICS, "opt/step_period_s": math.nan}))
    code, _, err = run_cli(capsys, "baseline", run)
    assert code == 2 and "opt/step_period_s" in err and "finite" in err
    assert list(baselines.iterdir()) == []


ESCAPES = ["../../../../elsewhere/x", "../x", "/tmp/x", "a/b", ".hidden", "x\\y", "x\x00y", "..", "-rf", ""]


@pytest.mark.parametrize("command", ["check", "baseline"])
@pytest.mark.parametrize("name", ESCAPES)
def test_run_config_cannot_lead_outside_the_baselines_folder(capsys, tmp_path, run, baselines, command, name):
    if name == "":  # falls back to the run's parent folder: make that one hostile too
        hostile = tmp_path / "runs" / ".." / "sneaky dir" / "r"
        hostile.mkdir(parents=True)
        for f in ("metrics.json", "provenance.json"):
            (hostile / f).write_bytes((run / f).read_bytes())
        (hostile / "metrics.json").write_text(json.dumps({**METRICS, "run/config": ""}))
        run = hostile
    else:
        (run / "metrics.json").write_text(json.dumps({**METRICS, "run/config": name}))
    before = tree(tmp_path)
    code, _, err = run_cli(capsys, command, run)
    assert code == 2 and "not a plain config name" in err
    assert tree(tmp_path) == before


# ----------------------------------------------------------------------------- reproduce


@pytest.mark.parametrize("argv,problem", [
    (["--only", "nope"], "--only nope: no such paper config"),
    (["--only", "fig2_passive_3deg", "--only", "../uphill"], "--only ../uphill"),
    (["--docs", str(REPO / "docs" / "reproduction")], "pass --update-docs"),
    (["--update-docs", "--docs", "elsewhere"], "do not combine"),
])
def test_reproduce_bad_input_exits_2_and_creates_nothing(capsys, tmp_path, monkeypatch, argv, problem):
    monkeypatch.chdir(tmp_path)  # the default runs/ root is relative to the working directory
    docs = REPO / "docs" / "reproduction"
    tracked = tree(docs)
    code, _, err = run_cli(capsys, "reproduce", "--out", tmp_path / "out", *argv)
    assert code == 2 and problem in err
    assert list(tmp_path.iterdir()) == [] and tree(docs) == tracked


def test_a_refresh_keeps_hand_written_ignores_with_their_reasons():
    """`baseline --update` keeps a metric the file marks as not compared (a chaotic
    figure, with its reason) instead of dropping it, and still leaves out the
    default-ignored wall-clock timings."""
    previous = {"metrics": {"mujoco/open_loop/steps_completed": {"value": 21, "ignore": True, "why": "chaotic"},
                            "opt/step_period_s": {"value": 0.85, "abs": 1e-6, "rel": 0.0}}}
    again = bl.make({"mujoco/open_loop/steps_completed": 17, "opt/step_period_s": 0.85, "run/wall_time_s": 3.0},
                    "c", [], previous=previous)
    assert again["metrics"]["mujoco/open_loop/steps_completed"] == {"value": 17, "ignore": True, "why": "chaotic"}
    assert "run/wall_time_s" not in again["metrics"]
    assert bl.compare({"mujoco/open_loop/steps_completed": 5, "opt/step_period_s": 0.85}, bl.validate(again)) == []
