"""Open-loop stability in the space-time optimization (issue 14, walker.stability).

The map Jacobian is the transcription's own (flow sensitivities of the collocation
equations, the saltation projection, the impact Jacobian); the independent
reference is validate()'s central differences of the forward-integrated n-step map
under the same feedforward torques (walker.simulate, CVODES at rtol 1e-12).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from walker.params import WalkerParams, as_asymmetric
from walker.spacetime import GaitOptions, StabilityOptions, optimize_gait, validate
from walker.stability import (
    JURY_B0_MARGIN,
    cubic_coefficients,
    jury_rows,
    map_jacobian,
    phase_sensitivities,
    sorted_eigenvalues,
)

DEG = math.pi / 180
P = WalkerParams()
UPHILL = GaitOptions(objective="effort_per_length", seed="paper_small")

# Agreement of the NLP's multipliers with validate's: the 1e-3. What it
# must absorb: the central differences (step 1e-5 on CVODES at rtol 1e-12: about
# 1e-12 / 1e-5 = 1e-7 in the Jacobian's entries, and h^2 |P'''| ~ 1e-10 x O(100)) and
# the Hermite-Simpson map's difference from the continuous one, fourth order in dt
# (validate's state errors of these solutions are ~1e-7 rad). Simple multipliers
# move by the same order; the margin is four orders of magnitude above that and two
# below what a wrong map gives (without the saltation projection the 3 deg
# multipliers are off by more than 0.1: asserted below).
MULTIPLIER_TOL = 1e-3


def _no_saltation_multipliers(sol) -> np.ndarray:
    """The one-step map's multipliers with the strike-time (saltation) term left out:
    D_Delta Phi, what a Jacobian that ignored the varying strike time would give."""
    from walker.model import numeric

    S, _ = phase_sensitivities(sol.options.transcription, sol.x[0], sol.u[0], sol.x_mid[0], sol.u_mid[0],
                               float(sol.dt[0]), sol._vectors[0])
    D = np.asarray(numeric("impact_jacobian")(sol.x[0, -1], sol._vectors[0]))
    return sorted_eigenvalues(D @ S[-1])


def _assert_multipliers_agree(nlp: np.ndarray, fd: np.ndarray, tol: float, spectral: bool = False) -> None:
    """Each nonzero NLP multiplier has an FD multiplier within tol relative to max(1,
    |lambda|), or with ``spectral`` to max(1, the spectral radius): an error dJ in the
    Jacobian moves every eigenvalue by up to cond(V) |dJ| (Bauer-Fike), and dJ scales
    with the largest one."""
    scale = max(1.0, float(np.max(np.abs(fd))))
    for lam in nlp:
        if abs(lam) < 1e-6:
            continue  # the structural zero (FD resolves it only to its step)
        err = np.min(np.abs(fd - lam))
        assert err <= tol * (scale if spectral else max(1.0, abs(lam))), (lam, fd)


@pytest.mark.parametrize(
    "case",
    ["passive_3deg", "uphill_2deg_eq14", "spasticity_3deg_50deg_s", "trapezoidal_3deg"],
)
def test_map_jacobian_matches_forward_integration(case: str) -> None:
    """The transcription's map Jacobian has validate's multipliers (central differences
    of forward integration), at orbits that differ in torque, slope, transcription and
    an active swing-rate limit."""
    if case == "passive_3deg":
        sol = optimize_gait(P, 3 * DEG)
    elif case == "uphill_2deg_eq14":
        sol = optimize_gait(P, -2 * DEG, UPHILL)
    elif case == "spasticity_3deg_50deg_s":
        # (the 0.825 s step: without the period bound of 1 s the optimum is a 2.006 s
        # step, whose 40 intervals resolve the map Jacobian to only 6%)
        sol = optimize_gait(P, 3 * DEG, GaitOptions(swing_rate_limit=50 * DEG, max_step_period=1.0))
        assert sol.active["swing_rate"], "the swing-rate limit must bind for this case to test it"
    else:
        sol = optimize_gait(P, 3 * DEG, GaitOptions(transcription="trapezoidal", intervals=80))
    assert sol.success, sol.reason
    check = validate(sol)
    assert check.ok, check.reason
    # The trapezoid is second order: at N = 80 its map differs from the continuous
    # one by ~(T/N)^2 |f''| ~ 1e-4 (measured 2.5e-4 on the 3 deg multiplier pair).
    tol = MULTIPLIER_TOL if sol.options.transcription == "hermite_simpson" else 1e-3
    _assert_multipliers_agree(sol.multipliers, check.multipliers, tol)
    if case == "passive_3deg":
        wrong = _no_saltation_multipliers(sol)
        assert np.max(np.abs(np.abs(wrong[:3]) - np.abs(check.multipliers[:3]))) > 100 * MULTIPLIER_TOL


@pytest.mark.slow
def test_stride_map_jacobian_matches_forward_integration() -> None:
    """The 3 % leg-length-discrepancy stride (two different steps, unequal legs):
    the n-step product of the steps' Jacobians against validate's stride map. Its
    largest multiplier is ~130, so the agreement is relative."""
    a = as_asymmetric(P)
    lld = replace(a, right=replace(a.right, leg_length=0.97))
    sol = optimize_gait(lld, 0.0, replace(UPHILL, speed=0.7), steps=2)
    assert sol.success, sol.reason
    # The right step strikes at the least strike rate, 0.1 rad/s (nearly grazing), so
    # the map is strongly nonlinear: central differences of step 1e-5 give 139 (their
    # second-order error), 1e-4 misses a strike, 1e-6 gives 130.00, 3e-7 129.93
    # (measured); validate's variational equations give 129.92, the NLP's 129.877 is
    # the same at N = 40 and 80 (its Hermite-Simpson map differs from the continuous
    # one by O(dt^4)): 1e-3 relative holds the gap of 3.4e-4.
    check = validate(sol)
    assert check.ok, check.reason
    _assert_multipliers_agree(sol.multipliers, check.multipliers, MULTIPLIER_TOL, spectral=True)


def test_map_jacobian_has_the_structural_zero() -> None:
    """det J = 0 identically: the saltation projection has rank 3 (the Jury rows use
    the cubic factor), on a solution with torques."""
    sol = optimize_gait(P, -2 * DEG, UPHILL)
    J, _, _ = map_jacobian(sol.options.transcription, sol.x, sol.u, sol.x_mid, sol.u_mid, sol.dt, sol._vectors)
    assert abs(np.linalg.det(J)) < 1e-12 * np.linalg.norm(J) ** 4
    assert np.linalg.matrix_rank(J, tol=1e-10 * np.linalg.norm(J)) == 3


# ----------------------------------------------------------------------------- the Jury rows


def test_jury_rows_hold_exactly_when_the_roots_are_inside() -> None:
    """On random cubics (as 4 x 4 matrices with a zero eigenvalue): all six rows >= 0
    iff every nonzero eigenvalue has |lambda| <= rho, away from the |b0| margin."""
    rng = np.random.default_rng(14)
    rho = 0.8
    checked = 0
    for _ in range(3000):
        roots = rng.uniform(0.0, 1.3, 3) * np.exp(1j * rng.uniform(-np.pi, np.pi, 3))
        roots[2] = roots[2].real  # a real root and a conjugate pair, as a real map has
        roots[1] = np.conj(roots[0])
        radius = np.max(np.abs(roots))
        if abs(radius - rho) < 1e-6 or np.prod(np.abs(roots)) > (1 - 2 * JURY_B0_MARGIN) * rho**3:
            continue
        # A real 4 x 4 J with these nonzero eigenvalues and a zero one.
        re, im = roots[0].real, roots[0].imag
        A = np.zeros((4, 4))
        A[:2, :2] = [[re, -im], [im, re]]
        A[2, 2] = roots[2].real
        Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
        J = Q @ A @ Q.T
        rows = np.array(jury_rows(J, rho))
        assert (rows.min() >= -1e-12) == (radius <= rho), (roots, rows)
        checked += 1
    assert checked > 2000


def test_jury_margin_rejects_the_spurious_boundary_point() -> None:
    """(z + 1)(z^2 + 3 z + 1) has a root at -2.6, yet with b0 = 1 and b1 = b0 b2 every
    closed Jury row holds without the margin; with it, row 3 is violated."""
    b2, b1, b0 = 4.0, 4.0, 1.0  # z^3 + 4 z^2 + 4 z + 1 = (z + 1)(z^2 + 3 z + 1)
    assert np.max(np.abs(np.roots([1, b2, b1, b0]))) > 2.5
    J = np.diag([0.0, 0.0, 0.0, 0.0])
    J[1:, 1:] = [[0, 0, -b0], [1, 0, -b1], [0, 1, -b2]]  # companion matrix of the cubic
    assert np.allclose(cubic_coefficients(J), (b2, b1, b0))
    rows = np.array(jury_rows(J, 1.0))
    assert rows.min() < -JURY_B0_MARGIN / 2


def test_stability_options_refuse_bad_values() -> None:
    for kwargs, name in (
        ({"max_multiplier": 0.0}, "max_multiplier"),
        ({"max_multiplier": 20.0}, "max_multiplier"),
        ({}, "max_multiplier"),
        ({"max_multiplier": 0.8, "effort_budget": 1.0}, "effort_budget"),
        ({"minimize": True, "effort_budget": -1.0}, "effort_budget"),
        ({"max_multiplier": 0.8, "form": "lmi"}, "form"),
        ({"max_multiplier": 0.8, "max_gain": 0.5}, "max_gain"),
        ({"max_multiplier": 0.8, "max_torque_rate": 0.0}, "max_torque_rate"),
    ):
        with pytest.raises(ValueError, match=name):
            StabilityOptions(**kwargs)
    with pytest.raises(ValueError, match="stability"):
        GaitOptions(transcription="paper", stability=StabilityOptions(max_multiplier=0.8))


# ----------------------------------------------------------------------------- the bound in the NLP


@pytest.fixture(scope="module")
def uphill_stable():
    """2 deg uphill, eq. 14, from the paper's small seed, rho <= 0.8 (the issue's case)."""
    return optimize_gait(P, -2 * DEG, replace(UPHILL, stability=StabilityOptions(max_multiplier=0.8)))


@pytest.mark.slow
def test_uphill_bound_holds_under_independent_validation(uphill_stable) -> None:
    sol = uphill_stable
    assert sol.success, sol.reason
    rep = sol.stability
    assert rep.unconstrained_max_multiplier > 1.0  # the bound is needed: the plain gait is unstable
    check = validate(sol)
    assert check.ok and not check.early_strike, check.reason
    # The bound holds, independently: FD multipliers within the bound plus their tolerance.
    assert check.max_multiplier <= 0.8 + MULTIPLIER_TOL
    _assert_multipliers_agree(rep.multipliers, check.multipliers, MULTIPLIER_TOL)
    # The NLP's own multipliers (its sensitivity variables) are those of the numpy
    # recomputation from the arrays: the sensitivity rows hold to IPOPT's 1e-10, and
    # the multipliers are simple here (-0.8, 0.5, 0.1).
    np.testing.assert_allclose(np.abs(rep.multipliers), np.abs(sol.multipliers), atol=1e-6)
    # A binding bound costs effort, never saves it (the problem without it is a relaxation).
    assert rep.effort_ratio >= 1.0 - 1e-9
    assert rep.max_multiplier <= 0.8


@pytest.mark.slow
def test_rho_multiplier_is_the_slope_of_the_price(uphill_stable) -> None:
    """StabilityReport.rho_dual (the NLP's multiplier of the fixed rho) is d effort /
    d rho: against the effort of a second solve at rho = 0.81, warm-started."""
    base = uphill_stable
    assert base.success, base.reason
    looser = optimize_gait(P, -2 * DEG, replace(UPHILL, stability=StabilityOptions(max_multiplier=0.81)),
                           initial=base)
    assert looser.success, looser.reason
    slope_fd = (looser.stability.effort - base.stability.effort) / (0.81 - 0.8)
    mid = 0.5 * (looser.stability.rho_dual + base.stability.rho_dual)
    assert slope_fd < 0.0  # a looser bound costs less
    # A one-sided difference over 0.01 in rho: the price curve's curvature over that
    # step (d rho_dual between the two bounds) bounds its error; the mean of the two
    # duals is the midpoint rule, exact to second order.
    assert abs(slope_fd - mid) <= 0.1 * abs(mid) + abs(looser.stability.rho_dual - base.stability.rho_dual)


@pytest.mark.slow
def test_infeasible_bound_fails_and_names_the_constraint() -> None:
    """rho <= 0.02 uphill is far below the smallest feasible bound (0.22-0.23 at N = 40,
    configs/stability_price.yaml): success=False, and the reason names the stability
    constraint and the key to change. On a coarse trapezoidal grid (N = 12) and with
    40 iterations per solve, to keep the test cheap: the point is the report."""
    opts = replace(UPHILL, transcription="trapezoidal", intervals=12, max_iter=40,
                   stability=StabilityOptions(max_multiplier=0.02, steps=1))
    sol = optimize_gait(P, -2 * DEG, opts)
    assert not sol.success
    assert "stability constraint" in sol.reason and "max_multiplier" in sol.reason
    assert sol.stability is not None and sol.stability.unconstrained_max_multiplier > 1.0


@pytest.mark.parametrize("steps,compile_rest", [(1, False), (2, False), (1, True)])
def test_split_functions_are_nlpsols_own(steps, compile_rest, monkeypatch) -> None:
    """The stability NLP's rows, their Jacobian and the Hessian of the Lagrangian
    assembled from the compiled interval functions (_Problem._split_functions)
    against the ones nlpsol derives from the whole NLP, at random points (variables,
    parameters and multipliers of order one, so every row's derivatives count):
    equal to round-off. The two evaluate the same derivatives in another order;
    double precision over a few thousand operations per entry bounds the difference
    by about 1e-12 relative to the largest entry, and a missing or misplaced term is
    of the order of the entries. The sparsity patterns must agree too (a misplaced
    entry that happens to be small would otherwise hide). compile_rest: the other
    rows' functions compiled too, as `experiments cache warm` does
    (spacetime._rest_functions)."""
    import casadi as ca

    from walker.spacetime import _problem, _step_vectors
    from walker.stability import interval_sensitivity_functions

    if interval_sensitivity_functions() is None:
        pytest.skip("no C compiler: the split functions are not used")
    walker = as_asymmetric(P) if steps == 2 else P
    stance = ("left", "right")[:steps]
    if compile_rest:
        monkeypatch.setenv("SPACETIME_GAIT_COMPILE_NLP", "1")
    opts = replace(UPHILL, intervals=5 if compile_rest else 6, stability=StabilityOptions(max_multiplier=0.9))
    prob, _ = _problem(opts, _step_vectors(walker, -2 * DEG, stance))
    assert prob.split is not None
    if compile_rest:  # the library _rest_functions loads (not the interpreted fallback)
        from walker import compiled
        from walker.spacetime import NLP_FLAGS, REST_LIBRARY, _nlp_key_source

        assert compiled.cached(REST_LIBRARY, _nlp_key_source(prob.key) + " rest", NLP_FLAGS) is not None
    own = ca.nlpsol("own", "ipopt", prob.nlp, {"ipopt.print_level": 0, "print_time": False})
    pairs = [(own.get_function("nlp_g"), prob.split["g"], 0), (own.get_function("nlp_jac_g"), prob.split["jac_g"], 1),
             (own.get_function("nlp_hess_l"), prob.split["hess_lag"], 0)]
    rng = np.random.default_rng(7)
    for _ in range(3):
        w = 0.3 * rng.standard_normal(prob.n_w)
        w[prob.stab["rho"]] = 0.9  # the Jury rows scale by 1 / rho^3: a random rho near 0 blows up their round-off
        p = 0.5 + rng.random(prob.nlp["p"].numel())
        lam = (rng.random(), rng.standard_normal(prob.n_g))
        for theirs, ours, out in pairs:
            args = (w, p) + (lam if theirs.n_in() == 4 else ())
            x, y = theirs(*args), ours(*args)
            x, y = (x[out], y[out]) if isinstance(x, (list, tuple)) else (x, y)
            assert ca.DM(x).sparsity() == ca.DM(y).sparsity()
            a, b = np.array(ca.densify(x)), np.array(ca.densify(y))
            assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a))
