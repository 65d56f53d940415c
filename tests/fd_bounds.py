"""Error bounds of central-difference Jacobians of integrated maps, derived at run time.

A central difference with step h of a map P integrated to a global error eps has
an error of about |C| h^2 + eps / h (C = P''' / 6, per entry). Both parts are
estimated here from quantities the test computes, never from a value seen on one
machine (the eps / h part differs between BLAS kernels and CPUs):

* eps: the largest difference, over every point the two differences evaluate,
  between the map at its default tolerance and the same map integrated with a
  tolerance ``ratio`` times tighter. With errors proportional to the tolerance,
  the default map's error is at most that difference times ratio / (ratio - 1).
* C h^2: Richardson. With J_h - J = C h^2 + O(h^4) + noise_h and
  J_2h - J = 4 C h^2 + O(h^4) + noise_2h, |C| h^2 <= (|J_2h - J_h| + |noise_h| +
  |noise_2h|) / 3, where |noise_h| <= eps / h and |noise_2h| <= eps / (2 h).

A simple eigenvalue lambda of J (right eigenvector x, left y) moves by
y^H E x / (y^H x) + O(||E||^2) when J is perturbed by E, so by at most
|y|^T B |x| / |y^H x| to first order when |E| <= B entrywise. The O(||E||^2) term
is smaller by a factor of about kappa ||E|| / gap, below 1e-3 for the bounds of
this suite (||E|| ~ 1e-6, condition number kappa ~ 10, eigenvalue gaps ~ 0.1).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg

Map = Callable[[np.ndarray], np.ndarray]


def integrator_error(f: Map, f_tight: Map, state: np.ndarray, step: float, ratio: float) -> float:
    """Bound on the global error of f over the 16 points x +- h e_j, x +- 2h e_j that
    the central differences with steps h and 2h evaluate: the largest |f - f_tight|
    (max norm) there, times ratio / (ratio - 1).

    Args:
        f: the map at its default tolerance, (4,) -> (4,).
        f_tight: the same map integrated with a tolerance ``ratio`` times tighter.
        state: (4,) base point x.
        step: h, in the units of the state.
        ratio: default tolerance over the tight one (> 1).
    """
    worst = 0.0
    for j in range(4):
        for s in (-2.0, -1.0, 1.0, 2.0):
            x = np.array(state, dtype=float)
            x[j] += s * step
            worst = max(worst, float(np.max(np.abs(f(x) - f_tight(x)))))
    return worst * ratio / (ratio - 1.0)


def central_difference_bound(J_h: np.ndarray, J_2h: np.ndarray, step: float, eps: float) -> np.ndarray:
    """(4, 4) entrywise bound on |J_h - J| (see the module docstring).

    Args:
        J_h, J_2h: (4, 4) central differences with steps h and 2h.
        step: h.
        eps: global error of each map evaluation (``integrator_error``).
    """
    noise = eps / step  # (e+ - e-) / (2h) with |e+-| <= eps
    truncation = (np.abs(J_2h - J_h) + noise + 0.5 * noise) / 3.0
    return truncation + noise


def eigenvalue_bounds(J: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of J (k,) and, for each, the first-order bound
    |y|^T B |x| / |y^H x| (k,) on how far an eigenvalue of J + E lies from it when
    |E| <= B entrywise (J: (k, k), B: (k, k))."""
    w, vl, vr = scipy.linalg.eig(J, left=True, right=True)
    overlap = np.abs(np.sum(vl.conj() * vr, axis=0))
    spread = np.einsum("ik,ij,jk->k", np.abs(vl), B, np.abs(vr))
    return w, spread / overlap


def assert_fd_jacobian_agrees(J: np.ndarray, J_h: np.ndarray, J_2h: np.ndarray, step: float, eps: float,
                              multipliers: np.ndarray, *, dominant_only: bool = False) -> np.ndarray:
    """Assert that the central differences J_h (step h) agree with the exact Jacobian J
    (k, k) entrywise and in their eigenvalues within the run-time FD bound, and that the
    bound is tight enough to mean something: below 1e-3 of the largest |multiplier|,
    for every eigenvalue, or with ``dominant_only`` for the largest one, the others
    then only below the stability margin 1 - max|multiplier| (the verdict they feed).
    Returns the eigenvalues of J (k,), for further checks."""
    B = central_difference_bound(J_h, J_2h, step, eps)
    assert np.all(np.abs(J_h - J) <= B)
    ev_exact, bound = eigenvalue_bounds(J, B)
    ev_fd = np.linalg.eigvals(J_h)
    for lam, b in zip(ev_exact, bound):
        assert np.min(np.abs(ev_fd - lam)) <= b, (lam, ev_fd, b)
    largest = np.max(np.abs(multipliers))
    if dominant_only:
        assert bound[np.argmax(np.abs(ev_exact))] < 1e-3 * largest
        assert np.max(bound) < 1.0 - largest
    else:
        assert np.max(bound) < 1e-3 * largest
    return ev_exact
