"""optimizer.stability and the price stage, wired into metrics, verdicts and the CLI
summary (fast: synthetic solutions; the real solves are in configs/uphill_stable.yaml,
its baseline, and configs/stability_price.yaml)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from experiments import price
from experiments.cli import summary_lines
from experiments.config import from_dict
from experiments.outcome import outcome_metrics
from experiments.pipeline import multiplier_gap_metrics, optimizer_stage, stability_metrics


def _report(**kw):
    from walker.spacetime import StabilityReport

    base = dict(bound=0.8, rho=0.8, multipliers=np.array([-0.8, 0.5, -0.1, 0.0], dtype=complex), max_multiplier=0.8,
                unconstrained_objective=40.0, unconstrained_max_multiplier=1.6, effort=44.0, effort_ratio=1.1,
                rho_dual=-2.0, path=(0.8,))
    return StabilityReport(**{**base, **kw})


def test_stability_metrics_carry_the_report_and_the_gap_to_validate():
    sol = SimpleNamespace(stability=_report(), max_multiplier=0.8000001)
    m = stability_metrics(sol)
    assert m["opt/stability/max_multiplier"] == 0.8 and m["opt/stability/bound"] == 0.8
    assert m["opt/stability/effort_ratio"] == 1.1 and m["opt/stability/unconstrained_objective"] == 40.0
    assert m["opt/stability/effort"] == 44.0 and m["opt/stability/solves"] == 1
    assert m["opt/stability/recomputed_max_multiplier"] == 0.8000001
    assert m["opt/stability/multiplier_0_re"] == -0.8 and m["opt/stability/multiplier_3_im"] == 0.0
    assert multiplier_gap_metrics(sol, 0.803) == {"opt/stability/multiplier_gap": pytest.approx(0.003, abs=1e-15)}
    # without optimizer.stability: no stability metrics, no gap
    plain = SimpleNamespace(stability=None, max_multiplier=1.6)
    assert stability_metrics(plain) == {} and multiplier_gap_metrics(plain, 1.6) == {}
    assert multiplier_gap_metrics(sol, math.nan) == {}  # validate's multipliers not computed


def test_a_failed_stability_solve_fails_the_optimizer_stage_with_its_reason():
    why = ("the stability constraint max |multiplier| <= 0.01 could not be met (IPOPT: Infeasible_Problem_Detected; "
           "the gait without it has 1.651): ...")
    sol = SimpleNamespace(success=False, status="Infeasible_Problem_Detected", reason=why)
    stage = optimizer_stage(sol, None)
    assert stage.failed and stage.outcome == "Infeasible_Problem_Detected" and "stability constraint" in stage.reason
    m = outcome_metrics({"optimizer": stage}, {})
    assert m["run/status"] == "failed" and "stability constraint" in m["run/reason"]
    # ... unless the config declares it, with the token the core reports for a bound above the recomputed rho
    cfg = from_dict({"optimizer": {"stability": {"max_multiplier": 0.3}}, "expect": {"optimizer": "Unstable_Solution"}})
    unstable = optimizer_stage(SimpleNamespace(success=False, status="Unstable_Solution", reason="..."), None)
    assert outcome_metrics({"optimizer": unstable}, cfg.expect.entries())["run/status"] == "ok"


def test_the_summary_prints_both_rhos_and_the_price():
    metrics = {"opt/status": "Solve_Succeeded", "run/stage/validation": "ok", "validate/stable": True,
               "validate/max_multiplier": 0.80000015, "opt/stability/rho": 0.8, "opt/stability/max_multiplier": 0.8,
               "opt/stability/multiplier_gap": 1.5e-7, "opt/stability/unconstrained_max_multiplier": 1.65,
               "opt/stability/effort_ratio": 1.021}
    text = "\n".join(summary_lines(metrics))
    for key in ("validate/max_multiplier = 0.8", "opt/stability/rho = 0.8", "opt/stability/effort_ratio = 1.021",
                "opt/stability/multiplier_gap = 1.5e-07", "opt/stability/unconstrained_max_multiplier = 1.65"):
        assert key in text
    assert "opt/stability" not in "\n".join(summary_lines({"opt/status": "Solve_Succeeded"}))


def _rec(solve, bound, success, effort, status="Solve_Succeeded"):
    return {"kind": "point", "name": f"{solve}{bound}", "case": "up", "solve": solve, "bound": bound,
            "success": success, "status": status, "reason": "" if success else "why", "effort": effort,
            "effort_ratio": effort / 40.0, "max_multiplier": bound if solve == "bound" else 1.6,
            "recomputed_max_multiplier": bound}


def test_price_summary_finds_the_smallest_feasible_bound_and_the_failure_below_it():
    recs = [_rec("unconstrained", math.nan, True, 40.0), _rec("bound", 1.0, True, 41.0),
            _rec("bound", 0.5, False, 0.0, "Unstable_Solution"), _rec("bound", 0.7, True, 43.0),
            _rec("bound", 0.6, False, 0.0, "Infeasible_Problem_Detected")]
    s = price.summary(recs)
    assert s["unconstrained_max_multiplier"] == 1.6 and s["unconstrained_effort"] == 40.0
    assert (s["bounds"], s["feasible_bounds"]) == (4, 2)
    assert s["smallest_feasible_rho"] == 0.7 and s["smallest_feasible_effort_ratio"] == 43.0 / 40.0
    # the failure that brackets it from below, not the lower one of the path
    assert (s["least_failed_rho"], s["least_failed_status"]) == (0.6, "Infeasible_Problem_Detected")
    res = price.PriceResult(cases=(SimpleNamespace(label="up", slope_deg=-2.0),), records={"up": recs}, errors=())
    assert price.failure(res) is None  # an infeasible bound is the result, not a failure
    m = price.metrics(res)
    assert m["price/up/smallest_feasible_rho"] == 0.7 and m["price/up/03/effort"] == 43.0
    recs[0] = _rec("unconstrained", math.nan, False, 40.0, "Maximum_Iterations_Exceeded")
    assert price.failure(res)[0] == "failed"


def test_price_config_is_validated():
    from experiments.config import ConfigError

    case = {"label": "up", "slope_deg": -2.0, "seed": "passive"}
    with pytest.raises(ConfigError, match=r"price.cases\[0\].seed: 'passive' needs a downhill slope"):
        from_dict({"price": {"enabled": True, "cases": [case]}})
    with pytest.raises(ConfigError, match=r"price\.cases: labels must differ"):
        from_dict({"price": {"enabled": True, "cases": [{"label": "a"}, {"label": "a"}]}})
    with pytest.raises(ConfigError, match=r"price\.rho_floor: expected a number in"):
        from_dict({"price": {"rho_floor": 0.0}})
    assert from_dict({}).config_hash() == from_dict({"price": {"enabled": False}}).config_hash()
