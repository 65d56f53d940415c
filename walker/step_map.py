"""One step under a feedforward torque schedule, in one integration, and the
Jacobian of its step map from the variational equations.

A ``PiecewiseTorque`` (the optimizer's torque profile: polynomial pieces on K
uniform intervals of length h, the end value held after K h) enters the swing ODE
as a function of time: CVODES looks the current interval up itself (k = floor(t /
h), clipped), so the whole step is one integration, not one per interval. Its dense
output (samples at h / _SAMPLES_PER_INTERVAL) goes through the event scan of
walker.simulate (the same strike and graze rules).

The step map x0 -> x+ = Delta(x-(x0)), x- = Phi(t*(x0), x0) the state at the strike
g(x-) = 0, has the Jacobian (e.g. Hiskens and Pai 2000, the saltation matrix of a
state-dependent switch)

    dx+/dx0 = D(x-) (I - f- g_x / (g_x f-)) Phi_x(t*, x0),

with Phi_x from CVODES's forward sensitivities, f- the dynamics just before the
strike (torque included), g_x the strike function's gradient and D the impact
map's Jacobian, all from walker.model. It is exact up to the integrator's
tolerance, where central differences of the map carry an error of about h^2 |F3| + eps/h
(F3 the map's third derivative, eps the integration tolerance; DESIGN.md).
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import numpy as np

from walker.model import THETA_S, NumericFunction, model, numeric
from walker.params import N_PARAMS
from walker.simulate import _POLY_DEGREE, PiecewiseTorque, _collect, _scan

_SAMPLES_PER_INTERVAL = 4  # dense-output samples per torque interval, as simulate's _POLY_GRID
_FIRST_CHUNK = 1.1  # the first integration spans this many step periods (then holds of 0.25 of it)
# Tolerance (relative and absolute) of the variational equations. Phi's entries are
# of order 1-10, so their error is about 1e-7, far below what the multipliers are
# compared with (1e-3 in the baselines) and below the error of the central
# differences they replace (h^2 times the map's third derivative plus 1e-12 / h,
# about 1e-7 at h = 1e-5); 1e-12 would cost 3x the time for digits nobody reads.
SENSITIVITY_TOL = 1e-8


def _coefficients(torque: PiecewiseTorque) -> np.ndarray:
    """(6 K,) the torque's pieces padded to quadratics, interval by interval, each
    (c_0A, c_1A, c_2A, c_0H, c_1H, c_2H) [N m / s^j]."""
    K, d = torque.coeffs.shape[:2]
    c = np.zeros((K, _POLY_DEGREE + 1, 2))
    c[:, :d] = torque.coeffs
    return c.transpose(0, 2, 1).reshape(-1)


@cache
def _flows(K: int, samples: int, rtol: float = 1e-12, atol: float = 1e-12):
    """CVODES flows of the swing ODE under a K-interval PiecewiseTorque, built once per (K, samples).

    Inputs of each: x0 (4,), t0 [s] (time since the strike at the start), D [s]
    (duration), h [s] (interval length), c (6 K,) (``_coefficients``), p.
    grid -> (4, samples) states at t0 + D j / samples, j = 1..samples;
    end -> (4,) the state at t0 + D; sens -> (20,) the state and its Jacobian in
    x0 (column-major) at t0 + D, from the variational equations dPhi/dt = A Phi
    integrated with the state (Adams with functional iteration, SENSITIVITY_TOL).
    """
    m = model()
    x, tau = ca.MX.sym("x", 4), ca.MX.sym("tau")  # tau in [0, 1]: scaled time
    t0, D, h = ca.MX.sym("t0"), ca.MX.sym("D"), ca.MX.sym("h")
    c, p = ca.MX.sym("c", 6, K), ca.MX.sym("p", N_PARAMS)
    t = t0 + tau * D
    k = ca.fmin(ca.fmax(ca.floor(t / h), 0), K - 1)
    s = ca.fmin(t - k * h, h)  # after the last interval: its end value, held
    ck = c[:, k]
    u = ca.vertcat(ck[0] + s * (ck[1] + s * ck[2]), ck[3] + s * (ck[4] + s * ck[5]))
    P = ca.vertcat(t0, D, h, ca.vec(c), p)
    dae = {"x": x, "t": tau, "p": P, "ode": D * m.dynamics(x, u, p)}
    opts = {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams", "disable_internal_warnings": True}
    # Interpreted, not walker.compiled: a compiled right-hand side halves an uphill
    # forward check (39 -> 16 ms) but costs 3.5 s of gcc per number of intervals K
    # on first use, which a first run (and the test suite, K = 10..80) would pay.
    G = ca.integrator("schedule_grid", "cvodes", dae, 0.0, np.linspace(0.0, 1.0, samples + 1)[1:], opts)
    F = ca.integrator("schedule_end", "cvodes", dae, 0.0, 1.0, opts)
    Phi = ca.MX.sym("Phi", 4, 4)
    variational = {"x": ca.vertcat(x, ca.vec(Phi)), "t": tau, "p": P,
                   "ode": ca.vertcat(dae["ode"], ca.vec(D * m.dynamics_jacobian(x, u, p) @ Phi))}
    S = ca.integrator("schedule_sens", "cvodes", variational, 0.0, 1.0, {
        **opts, "abstol": SENSITIVITY_TOL, "reltol": SENSITIVITY_TOL, "nonlinear_solver_iteration": "functional"})
    xs, ts, Ds, hs = ca.MX.sym("x0", 4), ca.MX.sym("t0"), ca.MX.sym("D"), ca.MX.sym("h")
    cs, ps = ca.MX.sym("c", 6 * K), ca.MX.sym("p", N_PARAMS)
    args = [xs, ts, Ds, hs, cs, ps]
    Ps = ca.vertcat(ts, Ds, hs, cs, ps)
    sens = S(x0=ca.vertcat(xs, ca.vec(ca.DM.eye(4))), p=Ps)["xf"]
    return (
        NumericFunction(ca.Function("schedule_grid", args, [G(x0=xs, p=Ps)["xf"]])),
        NumericFunction(ca.Function("schedule_end", args, [F(x0=xs, p=Ps)["xf"]])),
        NumericFunction(ca.Function("schedule_sens", args, [sens])),
    )


def torque_values(torque: PiecewiseTorque, t: np.ndarray) -> np.ndarray:
    """(M, 2) torque(t) [N m] at the times t (M,) [s] since the strike, vectorized
    (the end value held after the profile, as PiecewiseTorque.__call__)."""
    K, h = len(torque.coeffs), torque.h
    k = np.clip(np.floor(t / h).astype(int), 0, K - 1)
    s = np.clip(t - k * h, 0.0, h)
    c = torque.coeffs[k]  # (M, degree + 1, 2)
    return sum(c[:, j] * (s**j)[:, None] for j in range(c.shape[1]))


def integrate_step(p: np.ndarray, x0: np.ndarray, torque: PiecewiseTorque, max_time: float):
    """One swing phase from x0 (4,) under ``torque`` with parameters p, until the
    first foot strike (walker.simulate's rules) or max_time [s].

    Returns (times (M,) [s], states (M, 4), strike time [s] or None, x_minus (4,) or
    None, bad, x_end): bad is None after a strike, else (status, reason) as in
    simulate; x_end (4,) is the state at the end of the profile, K h, integrated
    through any strike (it is a sample of the first integration).
    CVODES failures raise RuntimeError (CasADi's), as in simulate's engines.
    Work: one integration of _FIRST_CHUNK step periods (K h), then one per quarter
    profile held while there is no strike, and one re-integration to the strike
    (rarely two; Brent's method's ten or so where the feet pass at the strike).
    """
    K, h = len(torque.coeffs), float(torque.h)
    c = _coefficients(torque)
    first = max(1, math.ceil(_FIRST_CHUNK * K))  # intervals in the first chunk
    grid, end, _ = _flows(K, first * _SAMPLES_PER_INTERVAL)
    later = max(1, math.ceil(0.25 * K))
    grid_later = _flows(K, later * _SAMPLES_PER_INTERVAL)[0]
    ts, xs = [np.zeros(1)], [np.asarray(x0, dtype=float)[None, :]]
    t_start, x_start, chunk, flow_grid = 0.0, np.asarray(x0, dtype=float).copy(), first * h, grid
    n = first * _SAMPLES_PER_INTERVAL
    x_end = None
    while t_start < max_time:
        duration = min(chunk, max_time - t_start)
        X = flow_grid(x_start, t_start, duration, h, c, p).T
        times = np.r_[t_start, t_start + duration * np.arange(1, n + 1) / n]
        states = np.vstack([x_start, X])
        if x_end is None:
            x_end = states[K * _SAMPLES_PER_INTERVAL].copy() if duration == first * h else np.full(4, np.nan)

        def flow_from(j, states=states, times=times):
            return lambda dt: end(states[j], times[j], dt, h, c, p)

        hit = _scan(times, states, flow_from, p, False, x0[THETA_S], torque, torque_values(torque, times))
        done = _collect(ts, xs, times, states, hit)
        if done is not None:
            return (*done, x_end)
        t_start, x_start = times[-1], states[-1].copy()
        chunk, flow_grid, n = later * h, grid_later, later * _SAMPLES_PER_INTERVAL
    bad = ("fell", f"no foot strike within {max_time:.3g} s")
    return np.concatenate(ts), np.vstack(xs), None, None, bad, x_end


def step_jacobian(
    p: np.ndarray, x0: np.ndarray, torque: PiecewiseTorque, t_strike: float, x_minus: np.ndarray
) -> np.ndarray:
    """(4, 4) Jacobian of the step map x0 -> Delta(x-) under ``torque``, at a step
    from x0 (4,) that strikes at t_strike [s] in state x_minus (4,) (from
    integrate_step): impact Jacobian times saltation matrix times the
    sensitivities of the flow, which one CVODES run from 0 to t_strike gives."""
    K = len(torque.coeffs)
    sens = _flows(K, _SAMPLES_PER_INTERVAL)[2]
    out = sens(np.asarray(x0, dtype=float), 0.0, float(t_strike), float(torque.h), _coefficients(torque), p)
    Phi = out[4:].reshape(4, 4, order="F")
    u = np.asarray(torque(float(t_strike)), dtype=float)
    f = numeric("dynamics")(x_minus, u, p)
    g = np.ravel(numeric("strike_gradient")(x_minus, p))
    saltation = np.eye(4) - np.outer(f, g) / float(g @ f)
    return numeric("impact_jacobian")(x_minus, p) @ saltation @ Phi
