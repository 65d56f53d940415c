"""Open-loop stability of a transcribed gait: the n-step map's Jacobian from the
transcription itself, and a smooth spectral-radius bound on it for IPOPT.

The map. A feedforward torque is a function of the time since the last strike,
held at its final value after the planned step period (DESIGN.md). Step k's map
takes its post-impact state x0 to the next post-impact state,

    P_k(x0) = Delta(phi(T(x0), x0), p_k),   strike_function(phi(T, x0), p_k) = 0,

so its Jacobian at the optimized orbit is (Hybrid Event Shaping; Zhu et al.)

    J_k = D_Delta(x^-) (I - f^- g^T / (g^T f^-)) Phi_k,

with Phi_k = d x_N / d x_0 the sensitivity of the DISCRETIZED flow under the fixed
torque samples and time step (the transcription's own equations differentiated:
for Hermite-Simpson the collocation rows in (S_{j+1}, S_c) given S_j, for the
trapezoid in S_{j+1}), f^- the state derivative at the strike under the last
torque sample, g the strike function's gradient and D_Delta the impact map's
Jacobian. The middle factor is the saltation projection for the varying strike
time; the clock of the next step's torque restarts at the strike, so no f^+ term
appears. The n-step map's Jacobian is J = J_{n-1} ... J_0 (from step 0's
post-impact state). The projection has rank 3, so J has one structural zero
eigenvalue: det J = 0 identically, and the characteristic polynomial is
lambda (lambda^3 - c1 lambda^2 + c2 lambda - c3).

The bound |lambda| <= rho on the three other eigenvalues. Two smooth forms were
built and measured (the report of issue 14, and benchmarks/bench_stability.py):

* ``"jury"`` (default): the Jury (Schur-Cohn) conditions on the cubic scaled to the
  unit disc, z^3 + b2 z^2 + b1 z + b0 with b_i = a_i / rho^(3-i): p(1) >= 0,
  -p(-1) >= 0, 1 - e -+ b0 >= 0, 1 - b0^2 -+ (b0 b2 - b1) >= 0. Six polynomial rows
  in the 16 entries of J and 1 / rho, no extra variables. Their strict form (e = 0)
  is necessary and sufficient for |z| < 1, but the closed form admits spurious
  points with a root outside, all at |b0| = 1 (there the Schur reduction to the
  quadratic is undefined; e.g. (z + 1)(z^2 + 3 z + 1): b0 = 1 and b1 = b0 b2 make
  every row hold). IPOPT found them: at 3 deg downhill below rho = 0.03 and at 2 deg
  uphill for rho <= 0.09 it converged to rows that hold with multipliers of 0.19 and
  0.74. With |b0| < 1 the reduction is defined and the reduced quadratic's closed
  conditions are exact (its triangle), so the margin e = 1e-3 (the product of the
  three multipliers at most 0.999 rho^3) removes them. Every solution's
  eigenvalues are still recomputed, and a spectral radius above the bound is a
  failure, never a success.
* ``"stein"``: a Stein (discrete Lyapunov) certificate rho^2 P - J^T P J = M M^T
  with P = L L^T, L and M lower triangular, diag L >= 0.05 and tr P = 4: exact
  (for J v = lambda v, (rho^2 - |lambda|^2) v* P v = |M^T v|^2 >= 0), but 20 more
  variables, ten more equalities and a certificate that grows ill-conditioned as
  a multiplier nears the bound.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import NamedTuple

import casadi as ca
import numpy as np

from walker.model import model, numeric

FORMS = ("jury", "stein")
RHO_MIN = 0.01  # [-] least spectral-radius bound: the Jury rows divide by rho^3
JURY_B0_MARGIN = 1e-3  # [-] |b0| <= 1 - this: the closed Jury rows' spurious points all have |b0| = 1
STEIN_DIAG = 0.05  # [-] least diagonal of the Stein certificate's Cholesky factor L


# ----------------------------------------------------------------------------- polynomial


def cubic_coefficients(J):
    """(a2, a1, a0) of det(lambda I - J) / lambda = lambda^3 + a2 lambda^2 + a1
    lambda + a0 for a 4 x 4 J with det J = 0 (SX or numpy), by Newton's identities
    on the traces of J, J^2 and J^3."""
    J2 = J @ J
    t1, t2, t3 = _trace(J), _trace(J2), _trace(J2 @ J)
    c1 = t1
    c2 = (t1**2 - t2) / 2
    c3 = (t1**3 - 3 * t1 * t2 + 2 * t3) / 6
    return -c1, c2, -c3


def _trace(A):
    return ca.trace(A) if isinstance(A, (ca.SX, ca.MX, ca.DM)) else np.trace(A)


def jury_rows(J, rho):
    """The six Jury rows (each >= 0 iff, in their strict form, every non-structural
    eigenvalue of J is inside |lambda| < rho) as a list of expressions."""
    a2, a1, a0 = cubic_coefficients(J)
    b2, b1, b0 = a2 / rho, a1 / rho**2, a0 / rho**3
    cross = b0 * b2 - b1
    e = JURY_B0_MARGIN
    return [1 + b2 + b1 + b0, 1 - b2 + b1 - b0, 1 - e - b0, 1 - e + b0, 1 - b0**2 - cross, 1 - b0**2 + cross]


def lower_triangular(v) -> ca.SX:
    """4 x 4 lower-triangular SX matrix from its 10 entries, row by row."""
    L = ca.SX.zeros(4, 4)
    i = 0
    for r in range(4):
        for c in range(r + 1):
            L[r, c] = v[i]
            i += 1
    return L


def tril_indices() -> tuple[np.ndarray, np.ndarray]:
    return np.tril_indices(4)


# ----------------------------------------------------------------------------- the symbolic map


def step_jacobian(x_minus, u_minus, p, Phi):
    """J_k = D_Delta (I - f g^T / (g^T f)) Phi (module docstring), symbolic or numeric
    (x_minus (4,) pre-impact state, u_minus (2,) torque at the strike [N m], p the
    step's parameter vector, Phi (4, 4) the step's flow sensitivity)."""
    m = model()
    f = m.dynamics(x_minus, u_minus, p)
    g = m.strike_gradient(x_minus, p)
    D = m.impact_jacobian(x_minus, p)
    rate = g @ f
    return D @ (Phi - f @ (g @ Phi) / rate)


def sensitivity_rows(transcription: str, X, U, Xc, Uc, S, dt, p) -> ca.SX:
    """The transcription's equations differentiated with respect to x_0 at fixed
    torques and dt: S (4, 4 (N+1)) node sensitivities with S_0 = I. Returns the
    stacked residuals.

    Hermite-Simpson's midpoint row is explicit in the midpoint, so its derivative
    gives the midpoint sensitivity S_c = (S_j + S_{j+1}) / 2 + dt / 8 (A_j S_j -
    A_{j+1} S_{j+1}) as an expression, substituted into the Simpson row: one 4 x 4
    block of rows and variables per interval instead of two. (Carried as 16 more
    variables and rows per interval, the midpoint sensitivities doubled the
    sensitivity part of the KKT system and its band: 56 IPOPT iterations in 0.86 s
    against 0.12 s for the solve without the bound; benchmarks/bench_stability.py.)"""
    m = model()
    N = X.shape[1] - 1

    def block(M, j):
        return M[:, 4 * j : 4 * j + 4]

    A = [m.dynamics_jacobian(X[:, j], U[:, j], p) for j in range(N + 1)]
    rows = [ca.vec(block(S, 0) - ca.SX.eye(4))]
    for j in range(N):
        S0, S1 = block(S, j), block(S, j + 1)
        if transcription == "trapezoidal":
            rows.append(ca.vec(S1 - S0 - dt / 2 * (A[j] @ S0 + A[j + 1] @ S1)))
            continue
        Ac = m.dynamics_jacobian(Xc[:, j], Uc[:, j], p)
        Sm = (S0 + S1) / 2 + dt / 8 * (A[j] @ S0 - A[j + 1] @ S1)
        rows.append(ca.vec(S1 - S0 - dt / 6 * (A[j] @ S0 + 4 * Ac @ Sm + A[j + 1] @ S1)))
    return ca.vertcat(*rows)


INTERVAL_VARIABLES = 51  # the length of interval_variables


def interval_variables(X, U, Xc, Uc, S, dt, j: int):
    """Hermite-Simpson interval j's local variables in the order of
    interval_sensitivity_functions: x_j (4), u_j (2), x_c (4), u_c (2), x_{j+1} (4),
    u_{j+1} (2), dt (1), vec S_j (16), vec S_{j+1} (16) (the arguments as in
    sensitivity_rows)."""
    return ca.vertcat(X[:, j], U[:, j], Xc[:, j], Uc[:, j], X[:, j + 1], U[:, j + 1], dt,
                      ca.vec(S[:, 4 * j : 4 * j + 8]))


class IntervalFunctions(NamedTuple):
    """One Hermite-Simpson interval's sensitivity rows and their derivatives, compiled
    (interval_sensitivity_functions). Arguments: z (51,) the interval's variables
    (interval_variables), p the step's parameter vector, and for the Hessian lam (16,)
    the rows' multipliers."""

    rows: ca.Function  # (z, p) -> the 16 rows
    jacobian: ca.Function  # (z, p) -> d rows / dz (16, 51)
    hessian: ca.Function  # (z, p, lam) -> the upper triangle of d^2 (lam . rows) / dz^2 (51, 51)


@cache
def interval_sensitivity_functions() -> IntervalFunctions | None:
    """One Hermite-Simpson interval's sensitivity rows, their Jacobian and their
    Hessian, compiled in one library, or None without a C compiler.

    The sensitivity rows are most of the stability NLP's cost: at N = 40 they are
    88k of its 118k instructions of rows, 392k of 484k of Jacobian, and in the
    Hessian, where they carry the third derivatives of the dynamics, 47.7k per
    interval, 1.78M in all against 236k without them (11 ms per IPOPT iteration
    interpreted). Compiled once (about 30 s at -O2, cached), the three run over the 40
    intervals in about 1 ms; the stability NLP's functions are these mapped over the
    intervals plus the functions of the other rows, interpreted or compiled by
    `experiments cache warm` (walker.spacetime._Problem._split_functions). Whole-NLP
    compilation is no substitute: gcc -O1 on the stability NLP ran for more than 12
    minutes in 7 GB."""
    from walker import compiled

    if not compiled.enabled():
        return None
    m = model()
    x0, xc, x1 = (ca.SX.sym(n, 4) for n in ("x0", "xc", "x1"))
    u0, uc, u1 = (ca.SX.sym(n, 2) for n in ("u0", "uc", "u1"))
    dt, p = ca.SX.sym("dt"), ca.SX.sym("p", m.dynamics.size1_in(2))
    S = ca.SX.sym("S", 4, 8)
    X, U = ca.horzcat(x0, x1), ca.horzcat(u0, u1)
    rows = sensitivity_rows("hermite_simpson", X, U, xc, uc, S, dt, p)[16:]
    z = interval_variables(X, U, xc, uc, S, dt, 0)
    lam = ca.SX.sym("lam", rows.numel())
    fns = IntervalFunctions(
        ca.Function("hs_sensitivity_rows", [z, p], [rows]),
        ca.Function("hs_sensitivity_jacobian", [z, p], [ca.jacobian(rows, z)]),
        ca.Function("hs_sensitivity_hessian", [z, p, lam], [ca.triu(ca.hessian(ca.dot(lam, rows), z)[0])]),
    )
    # adj1_hs_sensitivity_rows: the rows' reverse derivative, which CasADi looks up in
    # the library (nlpsol builds the Lagrangian's gradient from g once, for the bound
    # multipliers). Not their full Jacobian: with the parameters' columns it took the
    # compile from 15 to 70 s.
    # -O2: the mapped Hessian of 40 intervals takes 0.73 ms against 1.40 ms at the
    # project's usual -O1, for 22 s of gcc once instead of 12 (a small function, unlike
    # the whole NLPs, for which -O2 only doubles the compile; LIBRARY-NOTES).
    lib = compiled.library("hs_sensitivity", [*fns, fns.rows.reverse(1)], flags=("-O2", "-shared", "-fPIC"))
    loaded = compiled.load_all(fns, lib) if lib is not None else None
    return None if loaded is None else IntervalFunctions(*loaded)


# ----------------------------------------------------------------------------- numeric


def phase_sensitivities(
    transcription: str, x: np.ndarray, u: np.ndarray, x_mid: np.ndarray, u_mid: np.ndarray, h: float, p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Numeric flow sensitivities of one transcribed phase: (S (N+1, 4, 4), Sc (N, 4,
    4) or (0, 4, 4)), S_j = d x_j / d x_0 of the discretized flow at fixed torques and
    time step h [s] (x (N+1, 4), u (N+1, 2), x_mid (N, 4), u_mid (N, 2)). The same
    equations as sensitivity_rows, solved interval by interval."""
    if transcription not in ("hermite_simpson", "trapezoidal"):
        raise ValueError(f"the map Jacobian needs a one-step transcription (hermite_simpson or trapezoidal), "
                         f"got {transcription!r}")
    jac = numeric("dynamics_jacobian")
    N = len(x) - 1
    I4 = np.eye(4)
    A = np.array([jac(x[j], u[j], p) for j in range(N + 1)])
    # Each interval's transition, solved for all intervals at once (a batched solve:
    # the per-interval loop of small numpy calls cost 6 ms at N = 40), then chained.
    if transcription == "trapezoidal":
        T = np.linalg.solve(I4 - h / 2 * A[1:], I4 + h / 2 * A[:-1])
    else:
        Ac = np.array([jac(x_mid[j], u_mid[j], p) for j in range(N)])
        lhs = np.zeros((N, 8, 8))
        lhs[:, :4, :4] = I4 - h / 6 * A[1:]
        lhs[:, :4, 4:] = -4 * h / 6 * Ac
        lhs[:, 4:, :4] = -I4 / 2 + h / 8 * A[1:]
        lhs[:, 4:, 4:] = I4
        T = np.linalg.solve(lhs, np.concatenate([I4 + h / 6 * A[:-1], I4 / 2 + h / 8 * A[:-1]], axis=1))
    S = np.zeros((N + 1, 4, 4))
    S[0] = I4
    for j in range(N):
        S[j + 1] = T[j, :4] @ S[j]
    Sc = T[:, 4:] @ S[:-1] if transcription == "hermite_simpson" else np.zeros((0, 4, 4))
    return S, Sc


def map_jacobian(
    transcription: str,
    x: np.ndarray,
    u: np.ndarray,
    x_mid: np.ndarray,
    u_mid: np.ndarray,
    dt: np.ndarray,
    vectors: Sequence[np.ndarray],
) -> tuple[np.ndarray, list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """The transcription's n-step map Jacobian from step 0's post-impact state:
    (J (4, 4), [J_k (4, 4)] per step, [(S, Sc)] per step), from a solution's arrays
    (x (n, N+1, 4), u (n, N+1, 2), x_mid, u_mid, dt (n,) [s], one parameter vector
    per step)."""
    J = np.eye(4)
    steps, sens = [], []
    for k, p in enumerate(vectors):
        S, Sc = phase_sensitivities(transcription, x[k], u[k], x_mid[k], u_mid[k], float(dt[k]), p)
        Jk = np.asarray(step_jacobian(x[k, -1], u[k, -1], p, S[-1]), dtype=float)
        steps.append(Jk)
        sens.append((S, Sc))
        J = Jk @ J
    return J, steps, sens


def sorted_eigenvalues(J: np.ndarray) -> np.ndarray:
    """Eigenvalues (4,) of J sorted by decreasing modulus (complex)."""
    ev = np.linalg.eigvals(J)
    return ev[np.argsort(-np.abs(ev), kind="stable")]


def stein_seed(J: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """(L entries (10,), M entries (10,)) of a Stein certificate near J for the bound
    rho: P solves P - (J / r)^T P (J / r) = I with r = max(rho, 1.05 rho(J)),
    scaled to tr P = 4 and, if needed, its Cholesky factor's diagonal raised to the
    least allowed; M from the Cholesky factor of rho^2 P - J^T P J where that is
    positive definite, else a small diagonal."""
    from scipy.linalg import solve_discrete_lyapunov

    r = max(rho, 1.05 * float(np.max(np.abs(np.linalg.eigvals(J)))), RHO_MIN)
    P = solve_discrete_lyapunov((J / r).T, np.eye(4))
    P = 4 * P / np.trace(P)
    L = np.linalg.cholesky(P)
    np.fill_diagonal(L, np.maximum(np.diag(L), STEIN_DIAG))
    P = L @ L.T
    R = rho**2 * P - J.T @ P @ J
    try:
        M = np.linalg.cholesky(R + 1e-12 * np.eye(4))
    except np.linalg.LinAlgError:
        M = 0.1 * np.eye(4)
    ti = tril_indices()
    return L[ti], M[ti]
