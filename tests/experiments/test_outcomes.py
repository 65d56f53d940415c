"""The run's outcome is what happened (issue 12, item 2): ``ok`` only when every
enabled stage succeeded or failed exactly as the config's ``expect`` declares; the
summary's validation verdict; -q/-v/-vv, `list`, and the sweep subcommand's outputs."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.cli import _parser, main, summary_lines
from experiments.config import ConfigError, load
from experiments.outcome import Stage, failed_stage, outcome_metrics, verdict
from experiments.rundir import is_complete

REPO = Path(__file__).resolve().parent.parent.parent
CFG = REPO / "configs"
FAST = ["--set", "outputs.recording=false", "--set", "outputs.figures=false", "--set", "outputs.trajectories=false"]
# The fitted walker's passive analysis alone (about 1 s): its Fig. 2 simulation falls at step 1.
FITTED_PASSIVE = [str(CFG / "paper" / "fitted_passive.yaml"), "--set", "optimizer.enabled=false",
                  "--set", "mujoco.modes=[]", *FAST]


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def metrics_of(out: str) -> dict:
    """metrics.json of the run whose directory the first summary line names."""
    first = out.splitlines()[0]
    return json.loads((Path(first.rsplit(" -> ", 1)[1]) / "metrics.json").read_text())


# ----------------------------------------------------------------------------- the verdict (no solver)


def test_every_failed_stage_is_named_and_fails_the_run():
    stages = {"optimizer": failed_stage("Invalid_Step", "Invalid_Step: IPOPT converged, but ..."),
              "validation": Stage("skipped", "no optimized gait to validate"),
              "mujoco/open_loop": failed_stage("fell", "fell after 21 of 50 steps: hip height ...")}
    m = outcome_metrics(stages, {})
    assert m["run/status"] == "failed"
    assert m["run/failed_stages"] == "optimizer,mujoco/open_loop"
    assert m["run/reason"] == ("optimizer (Invalid_Step: IPOPT converged, but ...), "
                               "mujoco/open_loop (fell after 21 of 50 steps: hip height ...)")
    assert verdict(m).startswith("failed: optimizer (Invalid_Step")


def test_an_expected_failure_that_happens_is_ok_and_reported():
    stages = {"optimizer": failed_stage("Invalid_Step", "Invalid_Step: ..."), "validation": Stage("skipped", "x")}
    m = outcome_metrics(stages, {"optimizer": "Invalid_Step"})
    assert (m["run/status"], m["run/failed_stages"], m["run/expected"]) == ("ok", "", "optimizer Invalid_Step")
    assert verdict(m) == "ok (expected: optimizer Invalid_Step)"
    # "failed" matches any failure of the stage ...
    assert outcome_metrics(stages, {"optimizer": "failed"})["run/status"] == "ok"


@pytest.mark.parametrize(
    ("stages", "expected", "message"),
    [
        ({"optimizer": Stage("ok")}, {"optimizer": "Invalid_Step"}, "expected Invalid_Step, but the stage succeeded"),
        ({"optimizer": failed_stage("Maximum_Iterations_Exceeded", "Maximum_Iterations_Exceeded: ...")},
         {"optimizer": "Invalid_Step"}, "; expected Invalid_Step"),
        ({"validation": Stage("skipped", "no optimized gait to validate")}, {"validation": "rejected"},
         "but the stage was skipped"),
        ({}, {"mujoco/open_loop": "fell"}, "mujoco/open_loop (expected fell, but the stage is not enabled)"),
        # ... except an exception, which is a bug, never a result.
        ({"optimizer": failed_stage("exception", "exception in stage optimizer: ValueError: x")},
         {"optimizer": "failed"}, "ValueError"),
    ],
)
def test_an_expected_failure_that_does_not_happen_fails_the_run(stages, expected, message):
    m = outcome_metrics(stages, expected)
    assert m["run/status"] == "failed" and message in m["run/reason"]
    assert m["run/failed_stages"] == ",".join(expected)


def test_summary_always_shows_the_validation_verdict():
    base = {"run/stage/validation": "ok", "validate/ok": True}
    lines = summary_lines({**base, "validate/stable": False, "validate/max_multiplier": 1.65065})
    assert "validate/stable = False" in lines and "validate/max_multiplier = 1.65065" in lines
    assert "validate/stable = unknown (validation.multipliers: false)" in summary_lines(base)
    skipped = summary_lines({"run/stage/validation": "skipped"})
    assert skipped == ["validate/stable = unknown (validation skipped)"]
    stride = summary_lines({**base, "validate/stride/impact_link": 0.0, "validate/stride/stable": True,
                            "validate/stride/max_multiplier": 0.5})
    assert "validate/stride/stable = True" in stride


# ----------------------------------------------------------------------------- the expect schema


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["expect.mujoco.open_lop=fell"], "expect.mujoco.open_lop: unknown key; did you mean open_loop?"),
        (["expect.optimizer=Invalid_Stp"], "(did you mean Invalid_Step?)"),
        (["expect.mujoco.tracking=walked"], "expect.mujoco.tracking: expected one of 'failed', 'fell'"),
        (["expect.nope=failed"], "expect.nope: unknown key"),
    ],
)
def test_expect_is_validated_like_every_key(overrides, message):
    with pytest.raises(ConfigError) as err:
        load(CFG / "uphill.yaml", overrides)
    assert message in str(err.value)


@pytest.mark.parametrize(
    ("text", "instead"),
    [
        ("optimizer:\n  required: false\n", "expect.optimizer"),
        ("validation: {required: false}\n", "expect.validation"),
        ("passive:\n  required: false\n", "expect.passive"),
        ("mujoco:\n  require_walking: [tracking]\n", "expect.mujoco"),
        ("optimizer: {stride: true}\n", "`steps: 2`"),
    ],
)
def test_removed_keys_say_what_to_write_instead(capsys, tmp_path, text, instead):
    path = tmp_path / "old.yaml"
    path.write_text(text)
    code, _, err = run_cli(capsys, "run", str(path), "--runs-root", str(tmp_path / "runs"))
    assert code == 2 and ": removed; " in err and instead in err
    assert not (tmp_path / "runs").exists()


def test_every_shipped_config_declares_only_stages_it_runs():
    """An expect entry for a stage the config does not run could never hold."""
    for path in sorted(CFG.rglob("*.yaml")):
        cfg = load(path)
        passive = cfg.passive.enabled and cfg.slope_deg > 0
        enabled = {f"mujoco/{m}" for m in cfg.mujoco.modes}
        enabled |= {"passive"} if passive else set()
        enabled |= {"simulation"} if passive and cfg.passive.simulate_steps else set()
        enabled |= {"optimizer", "validation"} if cfg.optimizer.enabled else set()
        enabled |= {"sweep"} if cfg.sweep.enabled else set()
        assert set(cfg.expect.entries()) <= enabled, path


# ----------------------------------------------------------------------------- end to end


def test_fitted_walker_falling_is_a_failure_unless_expected(capsys, tmp_path):
    """Issue 12: `run configs/paper/fitted_passive.yaml` printed ok while
    passive/sim/status = fell."""
    code, out, err = run_cli(capsys, "run", *FITTED_PASSIVE, "--set", "expect.simulation=null",
                             "--runs-root", str(tmp_path))
    m = metrics_of(out)
    assert code == 1 and m["passive/sim/status"] == "fell"
    assert m["run/status"] == "failed" and m["run/failed_stages"] == "simulation"
    assert out.startswith("fitted_passive: failed: simulation (fell after ")
    assert "run failed: simulation (fell after" in err
    # As shipped, the fall is declared: exit 0, and the line says so.
    code, out, _ = run_cli(capsys, "run", *FITTED_PASSIVE, "--runs-root", str(tmp_path))
    assert code == 0 and out.startswith("fitted_passive: ok (expected: simulation fell) in ")
    assert metrics_of(out)["run/expected"] == "simulation fell"


def test_a_declared_failure_that_does_not_happen_exits_1(capsys, tmp_path):
    # 3 deg, common walker: the Fig. 2 simulation converges, so "fell" does not happen.
    code, out, _ = run_cli(capsys, "run", str(CFG / "passive_downhill.yaml"), "--set", "optimizer.enabled=false",
                           "--set", "mujoco.modes=[]", "--set", "passive.simulate_steps=20",
                           "--set", "expect.simulation=fell", *FAST, "--runs-root", str(tmp_path))
    assert code == 1
    assert "simulation (expected fell, but the stage succeeded)" in out.splitlines()[0]
    # A declared outcome other than the one that happens is a failure too.
    code, out, _ = run_cli(capsys, "run", *FITTED_PASSIVE, "--set", "expect.simulation=stopped",
                           "--runs-root", str(tmp_path))
    assert code == 1 and "; expected stopped)" in out.splitlines()[0]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("config", "overrides", "stage", "head"),
    [
        # a swing rate of 1 deg/s leaves no step: every route fails, the reason names the limit's key
        ("spasticity.yaml", ["optimizer.constraints.swing_rate_limit_deg_s=1", "optimizer.compare_unconstrained=false"],
         "optimizer", "optimizer (Invalid_Step: no valid gait found"),
        # the uphill open loop falls long before 400 steps (|multiplier| 1.65); 40 are enough to see it
        ("uphill.yaml", ["expect.mujoco.open_loop=null", "mujoco.modes=[open_loop]", "mujoco.steps=40",
                         "validation.multipliers=false"], "mujoco/open_loop", "mujoco/open_loop (fell after "),
    ],
)
def test_solver_and_replay_failures_print_failed(capsys, tmp_path, config, overrides, stage, head):
    argv = ["run", str(CFG / config), *FAST, "--runs-root", str(tmp_path)]
    for o in overrides:
        argv += ["--set", o]
    code, out, _ = run_cli(capsys, *argv)
    m = metrics_of(out)
    assert code == 1 and m["run/status"] == "failed" and m["run/failed_stages"] == stage
    assert f": failed: {head}" in out.splitlines()[0]
    if stage.startswith("mujoco/"):
        assert m["mujoco/open_loop/steps_completed"] < 40
    else:
        assert "relax `optimizer.constraints.swing_rate_limit_deg_s`" in out.splitlines()[0]


@pytest.mark.slow
def test_uphill_summary_shows_that_its_cycle_is_unstable(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "run", str(CFG / "uphill.yaml"), "--set", "mujoco.modes=[]",
                           "--set", "expect.mujoco.open_loop=null", *FAST, "--runs-root", str(tmp_path))
    m = metrics_of(out)
    assert code == 0 and m["validate/stable"] is False and m["validate/max_multiplier"] > 1.0
    assert "  validate/stable = False" in out
    assert f"  validate/max_multiplier = {m['validate/max_multiplier']:.6g}" in out


# ----------------------------------------------------------------------------- small things of item 7


def test_quiet_prints_only_the_run_directory(capsys, tmp_path):
    code, out, _ = run_cli(capsys, "run", *FITTED_PASSIVE, "--runs-root", str(tmp_path), "-q")
    assert code == 0
    (line,) = out.splitlines()
    assert is_complete(line) and Path(line).parent == tmp_path / "fitted_passive"


def test_verbose_works_before_and_after_the_command():
    ap = _parser()
    for argv, total in ((["-v", "list"], 1), (["list", "-v"], 1), (["-v", "list", "-vv"], 3),
                        (["run", "x.yaml", "-v", "--out", "d"], 1)):
        args = ap.parse_args(argv)
        assert args.verbose + args.verbose_after == total, argv


def test_list_shows_the_paper_configs(capsys):
    code, out, _ = run_cli(capsys, "list")
    assert code == 0 and "INVALID" not in out
    for path in sorted((CFG / "paper").glob("*.yaml")):
        assert f"paper/{path.name}" in out


@pytest.mark.slow
def test_debug_logging_leaves_out_matplotlib_font_search(tmp_path):
    """-vv after the command, in a fresh process (logging is configured once per process)."""
    env = {**os.environ, "MPLCONFIGDIR": str(tmp_path / "mpl")}  # a fresh font cache: the search logs the most
    argv = [sys.executable, "-m", "experiments", "run", *FITTED_PASSIVE[:5], "--set", "outputs.recording=false",
            "--runs-root", str(tmp_path), "-vv"]
    res = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "DEBUG" in res.stderr or "INFO experiments: stage passive" in res.stderr
    assert "matplotlib" not in res.stderr and "findfont" not in res.stderr


@pytest.mark.slow
def test_sweep_subcommand_writes_what_run_writes(capsys, tmp_path):
    """The slope sweep of configs/paper/period_doubling.yaml, shortened, through `run`
    and through `sweep`: the same figure and the same period-doubling slope."""
    axes = "sweep.axes=[{key: slope_deg, range: {start: 3.0, stop: 6.0, num: 7}}]"
    common = [str(CFG / "paper" / "period_doubling.yaml"), "--set", axes, "--set", "passive.simulate_steps=0",
              "--set", "outputs.recording=false"]
    code, out, _ = run_cli(capsys, "run", *common, "--out", str(tmp_path / "run"))
    assert code == 0, out
    code, out, _ = run_cli(capsys, "sweep", *common, "--backend", "serial", "--out", str(tmp_path / "sweep"))
    assert code == 0, out
    ran = json.loads((tmp_path / "run" / "metrics.json").read_text())["sweep/period_doubling_slope_deg"]
    swept = json.loads((tmp_path / "sweep" / "summary.json").read_text())["sweep/period_doubling_slope_deg"]
    # Both bisect the same bracket (the first pair of points whose flip margin changes
    # sign) to walker.period_doubling_slope's default tol, 1e-7 rad: each is within
    # tol/2 of the flip, so they agree within 1e-7 rad.
    assert 3.0 < ran < 6.0 and math.isclose(swept, ran, rel_tol=0.0, abs_tol=math.degrees(1e-7))
    for d in ("run", "sweep"):
        assert (tmp_path / d / "figures" / "sweep.png").is_file(), d


@pytest.mark.slow
def test_dask_info_logs_only_with_verbose(tmp_path):
    """A two-point passive sweep on a one-worker LocalCluster, in fresh processes
    (dask reads its logging config once, at import)."""
    pytest.importorskip("distributed")
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("passive: {simulate_steps: 0}\noptimizer: {enabled: false}\nvalidation: {enabled: false}\n"
                   "outputs: {recording: false, figures: false}\n"
                   "sweep: {axes: [{key: slope_deg, values: [2.0, 3.0]}], stages: [passive]}\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    errs = {}
    for flag in ("", "-v"):
        argv = [sys.executable, "-m", "experiments", "sweep", str(cfg), "--backend", "dask", "--workers", "1",
                "--out", str(tmp_path / f"sweep{flag}"), *([flag] if flag else [])]
        res = subprocess.run(argv, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        errs[flag] = res.stderr
    assert "INFO" not in errs[""]
    assert "INFO distributed.scheduler" in errs["-v"]
