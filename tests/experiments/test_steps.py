"""Runs of n steps end to end. Two-step (stride) runs, small (12 intervals, 2 MuJoCo
steps): asymmetric walkers, per-side limits, the passive homotopy, failures in
metrics and exit codes, the figures and the recording. A period-4 passive gait
(``steps: 4``): its per-step metrics against a forward simulation."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import yaml
from rerun.chunk import RrdReader

from experiments.cli import main
from experiments.config import from_dict
from experiments.pipeline import compute
from walker import simulate

REPO = Path(__file__).resolve().parent.parent.parent


def _run(tmp_path: Path, data: dict, name: str = "two_step") -> tuple[int, dict, Path]:
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    code = main(["run", str(cfg), "--out", str(out), "-q"])
    run_dir = out if out.exists() else next(tmp_path.glob("run.failed"))
    return code, json.loads((run_dir / "metrics.json").read_text()), run_dir


@pytest.mark.slow
def test_lld_downhill_run_reports_where_the_passive_stride_is_lost(tmp_path):
    """3% shorter right leg at 3 deg: no passive stride (a finding, declared in
    expect), an optimized stride, validated, replayed, drawn and recorded per side."""
    data = {"slope_deg": 3.0, "walker": {"right": {"leg_length": 0.97}},
            "passive": {"simulate_steps": 5}, "expect": {"passive": "no_cycle", "simulation": "fell"},
            "optimizer": {"intervals": 12}, "mujoco": {"modes": ["tracking"], "steps": 2}}
    code, m, run = _run(tmp_path, data)
    assert code == 0 and m["run/status"] == "ok" and m["run/two_step"] is True
    assert m["walker/leg_length_discrepancy"] == pytest.approx(0.03 / 0.985)
    assert m["passive/stride/exists"] is False and m["run/stage/passive"] == "failed"
    assert 0.013 < m["passive/stride/lost_discrepancy_lo"] < m["passive/stride/lost_discrepancy_hi"] < 0.0145
    assert "loses it between 1.3" in m["run/stage/passive_reason"]
    assert m["passive/stride/last/leg_length_discrepancy"] == m["passive/stride/lost_discrepancy_lo"]
    assert m["passive/stride/stable_below_discrepancy"] < m["passive/stride/unstable_from_discrepancy"] < 0.005
    assert m["passive/sim/status"] == "fell"  # nothing to converge to
    assert m["opt/success"] is True and m["opt/status"] == "Solve_Succeeded"
    for side in ("left", "right"):
        for key in ("step_period_{}_s", "step_length_{}_m", "torque_rms_ankle_{}_nm", "torque_rms_hip_{}",
                    "effort_{}", "max_swing_rate_{}_deg_s", "strike_rate_{}_rad_s"):
            assert math.isfinite(m["opt/stride/" + key.format(side)]), key
        assert abs(m[f"validate/stride/strike_time_error_{side}_s"]) < 1e-3
    # The two steps differ: the step over the longer left leg (the right step) takes longer.
    assert m["opt/stride/step_period_right_s"] > m["opt/stride/step_period_left_s"]
    assert abs(m["opt/stride/step_period_symmetry_index"]) > 0.1
    assert m["opt/stride/stride_period_s"] == pytest.approx(
        m["opt/stride/step_period_left_s"] + m["opt/stride/step_period_right_s"])
    assert m["validate/ok"] is True and math.isfinite(m["validate/stride/max_multiplier"])
    assert m["mujoco/tracking/steps_completed"] == 2
    assert m["mujoco/tracking/step_period_left_s"] == pytest.approx(m["opt/stride/step_period_left_s"], rel=0.02)
    for f in ("stride.png", "homotopy.png", "phase_portrait.png", "multipliers.png", "mujoco_vs_analytic.png"):
        assert (run / "figures" / f).is_file(), f
    header = (run / "solution.csv").read_text().splitlines()[0]
    assert header.startswith("phase,stance_leg,swing_leg,t_s")
    paths = set(RrdReader(str(run / "recording.rrd")).store().schema().entity_paths())
    for entity in ("/world/analytic/walker/legs", "/series/angles/analytic/left_deg",
                   "/series/rates/analytic/right_deg_s", "/series/torques/analytic/ankle_left_ff_nm",
                   "/series/torques/mujoco_tracking/hip_fb_nm", "/phase/optimized/left", "/phase/mujoco_tracking/right",
                   "/asymmetry", "/metrics/opt/stride/step_length_symmetry_index",
                   "/metrics/passive/stride/lost_discrepancy_lo"):
        assert entity in paths, entity


def test_symmetric_stride_with_a_one_sided_limit_and_its_unconstrained_comparison():
    """A right-only swing-rate limit makes the run two-step; the unconstrained stride
    of the symmetric walker is its passive gait (eq. 13 -> zero torque), both steps equal."""
    cfg = from_dict({"slope_deg": 3.0, "passive": {"simulate_steps": 0},
                     "optimizer": {"intervals": 12, "constraints": {"right": {"swing_rate_limit_deg_s": 50.0}}},
                     "validation": {"multipliers": False}})
    assert cfg.two_step
    m = compute(cfg).metrics
    assert m["run/status"] == "ok"
    assert m["passive/stride/exists"] is True
    assert m["passive/stride/step_period_left_s"] == pytest.approx(0.7343, abs=1e-3)
    assert m["passive/stride/step_period_symmetry_index"] == pytest.approx(0.0, abs=1e-9)
    assert m["opt/stride/max_swing_rate_right_deg_s"] <= 50.0 + 1e-4
    assert m["opt/stride/max_swing_rate_left_deg_s"] > 60.0  # the left swing is free
    assert m["opt/stride/step_length_symmetry_index"] > 0.05  # the limited right step is shorter
    u = "opt_unconstrained/stride"
    assert m[f"{u}/step_period_left_s"] == pytest.approx(m["passive/stride/step_period_left_s"], rel=2e-3)
    assert m[f"{u}/step_length_symmetry_index"] == pytest.approx(0.0, abs=1e-6)
    assert m[f"{u}/effort_symmetry_index"] is None  # both steps torque-free: the ratio is round-off
    assert m[f"{u}/torque_rms_hip_right_nm"] < 1e-6
    assert "validate/stride/max_multiplier" not in m  # validation.multipliers: false


def test_invalid_stride_fails_the_run_with_exit_1(tmp_path):
    data = {"slope_deg": 0.0, "walker": {"right": {"leg_length": 0.97}}, "passive": {"enabled": False},
            "optimizer": {"intervals": 12, "seed": "paper_small", "speed_m_s": 0.7, "stride_period_s": 0.2},
            "outputs": {"recording": False, "figures": False}}
    code, m, run = _run(tmp_path, data)
    assert code == 1 and run.name.endswith(".failed")
    assert m["opt/success"] is False and m["opt/status"] == "Invalid_Step"
    assert m["run/status"] == "failed" and m["run/reason"].startswith("optimizer (Invalid_Step: ")
    assert m["run/stage/validation"] == "skipped"


def test_a_required_passive_stride_that_does_not_exist_fails_the_run(tmp_path):
    data = {"slope_deg": 3.0, "walker": {"right": {"leg_length": 0.97}}, "passive": {"simulate_steps": 0},
            "optimizer": {"enabled": False}, "outputs": {"recording": False, "figures": False}}
    code, m, _ = _run(tmp_path, data)
    assert code == 1 and m["passive/stride/exists"] is False
    assert "no passive stride cycle at leg-length discrepancy 3.046%" in m["run/reason"]


def test_a_period_four_run_reports_each_step_of_the_gait_a_simulation_walks():
    """steps: 4 at 4.95 deg (inside the period-4 window 4.914-5.013 deg): the passive
    stage climbs the cascade to the gait of least period 4. Its per-step metrics are
    checked against an independent forward simulation (walker.simulate, event
    location, rtol = atol = 1e-12) of 4 steps from step 0's reported state: each
    simulated post-impact state and step period is step k's metric, and the 4th
    strike returns to step 0. Tolerance 1e-6 deg (deg/s; s for the periods), i.e.
    1.7e-8 rad: the gait is a Newton root to 1e-9 and each simulated step adds about
    1e-11 of integration error (tolerance 1e-12 times the step's error growth),
    amplified by the step maps (the 4-step map's Jacobian has entries below 2.3), so
    the bound holds a factor of 10 above the worst of these. The structural zero
    multiplier is the Jacobian's error (1e-12) times its condition (about 10): 1e-9."""
    cfg = from_dict({"slope_deg": 4.95, "steps": 4, "passive": {"simulate_steps": 0},
                     "optimizer": {"enabled": False}, "mujoco": {"modes": ["passive"], "steps": 8,
                                                                         "timestep_s": 5e-5}})
    result = compute(cfg)
    m = result.metrics
    assert m["run/status"] == "ok" and m["run/steps"] == 4 and "run/two_step" not in m
    assert m["passive/steps"] == 4 and m["passive/least_period"] == 4 and m["passive/stable"] is True
    assert [m[f"passive/step_{k}/stance"] for k in range(4)] == ["left", "right", "left", "right"]
    periods = [m[f"passive/step_{k}/step_period_s"] for k in range(4)]
    # not a period-2 pattern: steps k and k + 2 differ by far more than the 1e-6 s checked below
    assert max(abs(periods[0] - periods[2]), abs(periods[1] - periods[3])) > 1e-4
    assert m["passive/period_s"] == pytest.approx(sum(periods), abs=1e-12)

    def state(k: int) -> list[float]:
        return [m[f"passive/step_{k}/theta_s_deg"], -m[f"passive/step_{k}/theta_s_deg"],
                m[f"passive/step_{k}/rate_s_deg_s"], m[f"passive/step_{k}/rate_n_deg_s"]]

    sim = simulate(result.params, cfg.slope_rad, [math.radians(v) for v in state(0)], 4)
    assert sim.ok
    for k in range(5):
        assert [math.degrees(v) for v in sim.post_impact_states[k]] == pytest.approx(state(k % 4), abs=1e-6)
    assert list(sim.step_periods) == pytest.approx(periods, abs=1e-6)
    # the 4-step map's multipliers: the largest, and the structural zero of the section
    assert m["passive/max_multiplier"] == pytest.approx(abs(complex(m["passive/multiplier_0_re"],
                                                                    m["passive/multiplier_0_im"])))
    assert m["passive/max_multiplier"] < 1.0 and abs(m["passive/multiplier_3_re"]) < 1e-9
    # MuJoCo walks 8 steps passively from step 0, on step 0's stance leg, and the run
    # checks each step against its pattern step (pipeline.gait_pattern_metrics) within
    # the bars, 0.5 % in period and 0.2 deg in strike angle (their reasoning:
    # tests/test_replay_period_four.py, which walks 40 steps).
    assert m["mujoco/passive/steps_completed"] == 8 and m["mujoco/passive/status"] == "completed"
    assert m["mujoco/passive/pattern/first_step"] == 0 and m["mujoco/passive/pattern/within_bars"] is True
    for k in range(4):
        assert m[f"mujoco/passive/step_{k}/period_error"] <= 5e-3
        assert m[f"mujoco/passive/step_{k}/strike_angle_error_deg"] <= 0.2


def test_a_replay_off_its_pattern_fails_the_run_as_pattern(monkeypatch):
    """With the bars tightened below MuJoCo's model error (1e-6 in period, a step of
    the period-4 gait is off by about 1e-3, tests/test_replay_period_four.py), the
    replay still walks but the run fails with outcome "pattern", and expecting that
    outcome makes it ok."""
    from experiments import pipeline

    monkeypatch.setattr(pipeline, "PATTERN_PERIOD_RTOL", 1e-6)
    raw = {"slope_deg": 4.95, "steps": 4, "passive": {"simulate_steps": 0}, "optimizer": {"enabled": False},
           "mujoco": {"modes": ["passive"], "steps": 4}}
    m = compute(from_dict(raw)).metrics
    assert m["mujoco/passive/status"] == "completed" and m["mujoco/passive/pattern/within_bars"] is False
    assert m["run/status"] == "failed" and m["run/failed_stages"] == "mujoco/passive"
    assert "pattern" in m["run/reason"]
    expected = compute(from_dict({**raw, "expect": {"mujoco": {"passive": "pattern"}}})).metrics
    assert expected["run/status"] == "ok" and expected["run/expected"] == "mujoco/passive pattern"
