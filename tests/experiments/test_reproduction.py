"""The key numbers of REPRODUCTION.md, guarded by baselines.

* Every ``configs/paper/*.yaml`` runs, shortened (``SHORT`` overrides), through the
  real entry point and matches ``tests/baselines/paper_<config>.json`` (the same
  pattern as test_pipeline.py).
* The analyses that are not pipeline stages (parameter fit, eqs. 18-20, period
  doubling, exact vs finite-difference multipliers, convergence orders) run in
  ``--quick`` form and match ``tests/baselines/paper_analyses.json``.
* A few claims are asserted directly, so that a verdict of REPRODUCTION.md cannot
  silently flip with a refreshed baseline.

Refresh a config baseline with ``python -m experiments run configs/paper/X.yaml
--set ... --out DIR`` then ``python -m experiments baseline DIR -o
tests/baselines/paper_X.json --update``; the analyses baseline with
``python -c "from tests.experiments.test_reproduction import write_analyses_baseline as w; w()"``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from experiments import baseline as bl
from experiments.cli import main
from tests.fd_bounds import central_difference_bound, eigenvalue_bounds, integrator_error

REPO = Path(__file__).resolve().parent.parent.parent
BASELINES = REPO / "tests" / "baselines"

# Shortened versions of the paper configs (fewer MuJoCo steps, coarser sweeps).
SHORT: dict[str, list[str]] = {
    "fig2_passive_3deg": ["mujoco.steps=3"],
    "eq13_large_seed": ["validation.multipliers=false"],
    "slope_trends": ["sweep.axes=[{key: slope_deg, range: {start: 0.25, stop: 8.0, num: 6}}]"],
    "period_doubling": ["sweep.axes=[{key: slope_deg, range: {start: 3.0, stop: 6.0, num: 7}}]",
                        "passive.simulate_steps=60"],
    # 3 steps end before the open-loop fall (after 21), which the full config declares
    "uphill_2deg": ["mujoco.steps=3", "expect.mujoco.open_loop=null"],
    "uphill_0p5deg": [],
    "level_eq14": [],
    "level_speed": ["mujoco.steps=3", "mujoco.modes=[tracking]", "validation.multipliers=false"],
    "spasticity_3deg": ["mujoco.steps=3", "mujoco.modes=[tracking]", "validation.multipliers=false",
                        "expect.mujoco.open_loop=null"],
    "spasticity_uphill": ["mujoco.steps=3", "validation.multipliers=false"],
    "fitted_passive": ["mujoco.steps=3", "mujoco.modes=[passive]", "passive.simulate_steps=30"],
    "fitted_uphill_2deg": ["mujoco.steps=3", "mujoco.modes=[tracking]", "expect.mujoco.open_loop=null"],
}


def test_every_paper_config_has_a_short_version_and_a_baseline():
    names = sorted(p.stem for p in (REPO / "configs" / "paper").glob("*.yaml"))
    assert sorted(SHORT) == names
    for name in names:
        assert (BASELINES / f"paper_{name}.json").is_file(), name


def _run(name: str, out: Path) -> int:
    argv = ["run", str(REPO / "configs" / "paper" / f"{name}.yaml"), "--out", str(out), "-q"]
    for s in SHORT[name]:
        argv += ["--set", s]
    return main(argv)


@pytest.fixture(scope="module")
def paper_runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("paper")
    out = {}
    for name in SHORT:
        code = _run(name, root / name)
        assert code == 0, f"{name} exited {code}"
        out[name] = root / name
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SHORT))
def test_paper_config_matches_its_baseline(paper_runs, name, capsys):
    code = main(["check", str(paper_runs[name]), "--baseline", str(BASELINES / f"paper_{name}.json")])
    assert code == 0, capsys.readouterr().out


@pytest.mark.slow
def test_paper_verdicts_hold(paper_runs):
    """The numbers behind the verdicts, asserted directly."""
    import json

    m = {name: json.loads((d / "metrics.json").read_text()) for name, d in paper_runs.items()}
    p = m["fig2_passive_3deg"]
    assert p["passive/sim/converged_step"] <= 15 and p["passive/stable"]  # Fig. 2: converges in a few steps
    assert p["opt/torque_rms_ankle"] < 1e-6 and p["opt/torque_rms_hip"] < 1e-6  # eq. 13 = passive gait
    assert abs(p["opt/theta_s_deg"] - p["passive/theta_s_deg"]) < 1e-4
    big = m["eq13_large_seed"]
    assert big["opt/torque_rms_ankle"] < 1e-6 and abs(big["opt/theta_s_deg"] - p["passive/theta_s_deg"]) < 1e-4
    up = m["uphill_2deg"]
    assert up["opt/torque_rms_ankle"] > 1.5 * up["opt/torque_rms_hip"]  # not within 14% (differs from paper)
    assert up["opt/step_period_s"] < 0.5 * 2 * math.pi  # not at the 2 pi sqrt(L/g) bound
    assert up["validate/max_multiplier"] > 1.0  # feedforward-only uphill gait: unstable (see REPRODUCTION.md)
    # eq. 14 alone degenerates on level ground: the step shrinks to the minimum lead (1 cm)
    assert m["level_eq14"]["opt/step_length_m"] < 0.0101 and m["level_eq14"]["opt/objective"] < 1e-6
    sp = m["spasticity_3deg"]
    assert sp["opt/objective"] > sp["opt_unconstrained/objective"]
    assert sp["opt/step_period_s"] > sp["opt_unconstrained/step_period_s"]  # slower, as the paper
    # Uphill the least-effort gait found without the limit (from the limited gait, at the
    # period bound) keeps its swing under 50 deg/s: the limit does not bind, and both
    # problems have the same optimum (two routes to one optimum agree to about 1e-8
    # relative; 1e-6 is round-off with a margin).
    su = m["spasticity_uphill"]
    assert not su["opt/active/swing_rate"] and su["opt_unconstrained/max_swing_rate_deg_s"] <= 50.0
    assert abs(su["opt/objective"] - su["opt_unconstrained/objective"]) <= 1e-6 * su["opt/objective"]


# ----------------------------------------------------------------------------- analyses

# The FD figures (experiments.reproduce.fd_vs_exact: central differences, step
# h = 1e-6, of the stride map integrated by CVODES at rtol = atol = 1e-12) are
# round-off-level, so bounds: per Jacobian entry |C| h^2 + (7/6) eps / h
# (tests/fd_bounds.py), with eps <= 1e-10 (100x the tolerance; measured 1.4e-11
# against CVODES at 1e-14 under every OpenBLAS kernel) and |C| h^2 ~ 2e-9 (from
# Richardson at h = 1e-5): 1.2e-4. An eigenvalue moves by at most
# |y|^T B |x| / |y^H x| <= 23 max(B) for this Jacobian (its eigenvectors): 3e-3.
FD_BOUNDS = {
    "fd/max_jacobian_diff": {"max": 1.2e-4, "why": "central difference h = 1e-6 of a map integrated to eps <= 1e-10: "
                             "|C| h^2 + (7/6) eps / h <= 1.2e-4 (tests/experiments/test_reproduction.py FD_BOUNDS)"},
    "fd/max_eigenvalue_diff": {"max": 3e-3, "why": "first-order eigenvalue perturbation of the Jacobian bound "
                               "1.2e-4: |y|^T B |x| / |y^H x| <= 23 x 1.2e-4 (tests/experiments/test_reproduction.py "
                               "FD_BOUNDS)"},
}
ANALYSES_TOL = {
    "*/order_*": {"abs": 0.05, "rel": 0.0},
    "*_state_error": {"abs": 1e-8, "rel": 0.05},
    "fit/*": {"abs": 1e-3, "rel": 1e-3},
    "*period_doubling_deg": {"abs": 1e-3, "rel": 0.0},
}


def _analyses_numbers() -> dict:
    from experiments.reproduce import analyses

    numbers, _ = analyses(quick=True, log=lambda s: None)
    return {k: v for k, v in numbers.items() if not k.endswith("_time_s")}


def write_analyses_baseline() -> None:
    import fnmatch

    base = bl.make(_analyses_numbers(), "python -m experiments reproduce --quick", [])
    for name, entry in base["metrics"].items():
        if name in FD_BOUNDS:
            base["metrics"][name] = {"value": entry["value"], **FD_BOUNDS[name]}
            continue
        for pattern, tol in ANALYSES_TOL.items():
            if fnmatch.fnmatchcase(name, pattern) and "abs" in entry:
                entry.update(tol)
                break
    bl.write(BASELINES / "paper_analyses.json", base)


@pytest.mark.slow
def test_analyses_match_their_baseline():
    numbers = _analyses_numbers()
    bad = bl.compare(numbers, bl.load(BASELINES / "paper_analyses.json"))
    assert not bad, bl.table(bad)
    # the verdicts
    assert numbers["common/period_change_pct"] > 10  # the paper's < 3% is not reproduced
    assert 4.3 < numbers["common/period_doubling_deg"] < 4.5
    assert numbers["common/period2_sim_kind"] == "period-2" and numbers["common/period1_sim_kind"] == "period-1"
    assert numbers["common/theory/eq20_printed_negative_everywhere"]
    # The FD figures within their error bound computed here, at run time (tests/fd_bounds.py).
    B, eig_bound = _fd_error_bounds()
    assert numbers["fd/max_jacobian_diff"] <= B.max()
    assert numbers["fd/max_eigenvalue_diff"] <= eig_bound.max()
    assert numbers["fit/eigen_residual"] > 0.05  # no (mu, beta, slope) reproduces the paper's eigenvalues
    assert 1.8 < numbers["order/paper/order_0"] < 2.3 and numbers["order/hermite_simpson/order_0"] > 3.5


def _fd_error_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Run-time bounds of the FD figures of fd_vs_exact (step 1e-6, the default of
    finite_difference_jacobian): (entrywise Jacobian bound (4, 4), eigenvalue bounds (4,))."""
    from walker import WalkerParams, find_limit_cycle, simulate
    from walker.limit_cycle import finite_difference_jacobian, stride_map
    from walker.simulate import SimulationOptions

    p = WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0)
    slope = math.radians(3.0)
    lc = find_limit_cycle(p, slope)
    h = 1e-6
    J_h = finite_difference_jacobian(p, slope, lc.state, step=h)
    J_2h = finite_difference_jacobian(p, slope, lc.state, step=2 * h)
    tight = SimulationOptions(rtol=1e-14, atol=1e-14)
    eps = integrator_error(lambda x: stride_map(p, slope, x)[0],
                           lambda x: simulate(p, slope, x, 1, options=tight).post_impact_states[1], lc.state, h,
                           ratio=100.0)
    B = central_difference_bound(J_h, J_2h, h, eps)
    return B, eigenvalue_bounds(lc.jacobian, B)[1]


def test_fd_figure_bounds_hold_and_are_derived():
    """The static bounds of paper_analyses.json cover the run-time ones (so a CPU
    whose error is larger, but still within the estimate, passes)."""
    base = bl.load(BASELINES / "paper_analyses.json")["metrics"]
    B, eig_bound = _fd_error_bounds()
    for name, bound in FD_BOUNDS.items():
        assert {k: base[name][k] for k in ("max", "why")} == bound
    assert B.max() <= FD_BOUNDS["fd/max_jacobian_diff"]["max"]
    assert eig_bound.max() <= FD_BOUNDS["fd/max_eigenvalue_diff"]["max"]


def test_fitted_configs_use_the_fitted_walker():
    """configs/paper/fitted_*.yaml carry the parameters of the fit (REPRODUCTION.md
    section 'The walker's parameters'); one limit cycle checks them."""
    from experiments.config import load
    from experiments.reproduce import eigenvalue_residual

    base = bl.load(BASELINES / "paper_analyses.json")["metrics"]
    cfg = load(REPO / "configs" / "paper" / "fitted_passive.yaml")
    w = cfg.walker
    assert w.mass_ratio == pytest.approx(base["fit/mu"]["value"], abs=2e-3)
    assert w.mass_distribution == pytest.approx(base["fit/beta"]["value"], abs=2e-3)
    assert w.leg_length == pytest.approx(base["fit/leg_length_m"]["value"], abs=2e-3)
    assert cfg.slope_deg == pytest.approx(base["fit/slope_deg"]["value"], abs=2e-2)
    r, _ = eigenvalue_residual(w.mass_ratio, w.mass_distribution, cfg.slope_deg)
    assert np.linalg.norm(r) == pytest.approx(base["fit/eigen_residual"]["value"], abs=2e-3)
