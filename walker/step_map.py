"""One step under a feedforward torque schedule, in one integration, and the
Jacobian of its step map from the variational equations.

A ``PiecewiseTorque`` (the optimizer's torque profile: polynomial pieces on K
uniform intervals of length h, the end value held after K h) enters the swing ODE
as a function of time: CVODES looks the current interval up itself (k = floor(t /
h), clipped), so the whole step is one integration, not one per interval. Its dense
output (samples at h / _SAMPLES_PER_INTERVAL) goes through the event scan of
walker.simulate (the same strike and graze rules). With a C compiler the samples
come first from a compiled fixed-step DOP853 (``_fast_flows``, 8x less time), kept
only where its error estimate meets the same tolerances; CVODES runs elsewhere.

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


# The fast path of the forward check (as walker.simulate's passive one): DOP853's
# eighth-order step, fixed, one per dense sample (h / _SAMPLES_PER_INTERVAL), compiled
# once for any K (the torque enters as the coefficients of each sample's interval),
# accepted only where every step's embedded error estimate meets the tolerances and
# every sample lies inside one torque interval (the pieces are smooth there); CVODES
# elsewhere. _FAST_BLOCK samples per compiled call.
_FAST_BLOCK = 16
_FAST_END_SUBSTEPS = 2


def _dop853_step(rtol: float, atol: float) -> ca.Function:
    """(z (6,), h [s], c (6,), p) -> z (6,): one DOP853 step of the swing ODE under
    u(s) = (c0 + s (c1 + s c2), c3 + s (c4 + s c5)), z = (x (4,), largest error norm
    so far, s [s] the time within the torque interval), the norm as in
    walker.simulate._dop853_flows."""
    from scipy.integrate._ivp import dop853_coefficients as dop

    m = model()
    x, sv, c, p = ca.SX.sym("x", 4), ca.SX.sym("s"), ca.SX.sym("c", 6), ca.SX.sym("p", N_PARAMS)
    u = ca.vertcat(c[0] + sv * (c[1] + sv * c[2]), c[3] + sv * (c[4] + sv * c[5]))
    f = ca.Function("schedule_rhs", [x, sv, c, p], [ca.cse(m.dynamics(x, u, p))])
    z, h = ca.SX.sym("z", 6), ca.SX.sym("h")
    xs, s0, k = z[:4], z[5], []
    for i in range(dop.N_STAGES):
        terms = [dop.A[i, j] * k[j] for j in range(i) if dop.A[i, j] != 0.0]
        k.append(f(xs + h * sum(terms) if terms else xs, s0 + dop.C[i] * h, c, p))
    xn = xs + h * sum(dop.B[j] * k[j] for j in range(dop.N_STAGES) if dop.B[j] != 0.0)
    k.append(f(xn, s0 + h, c, p))
    e5 = h * sum(dop.E5[j] * k[j] for j in range(len(k)) if dop.E5[j] != 0.0)
    e3 = h * sum(dop.E3[j] * k[j] for j in range(len(k)) if dop.E3[j] != 0.0)
    err = e5 * e5 / ca.sqrt(e5 * e5 + 0.01 * e3 * e3 + 1e-300)
    norm = ca.mmax(err / (atol + rtol * ca.fmax(ca.fabs(xs), ca.fabs(xn))))
    return ca.Function("schedule_dop853_step", [z, h, c, p], [ca.vertcat(xn, ca.fmax(z[4], norm), s0 + h)])


@cache
def _fast_flows(rtol: float = 1e-12, atol: float = 1e-12):
    """(block, end) compiled, or None when compiling is off or fails.

    block: (z0 (5,), s (1, B) each sample's start time within its torque interval
    [s], d (1, B) each sample's length [s] (0: padding), c (6, B) its interval's
    coefficients, p) -> Z (5, B), B = _FAST_BLOCK, one DOP853 step per sample; end:
    (z0 (5,), s, d, c (6,), p) -> z (5,) after _FAST_END_SUBSTEPS steps. z = (x,
    largest error norm)."""
    from walker import compiled

    if not compiled.enabled():
        return None
    step = _dop853_step(rtol, atol)
    z, sv, d, c, p = ca.SX.sym("z", 5), ca.SX.sym("s"), ca.SX.sym("d"), ca.SX.sym("c", 6), ca.SX.sym("p", N_PARAMS)
    one = ca.Function("schedule_sample", [z, sv, d, c, p], [step(ca.vertcat(z, sv), d, c, p)[:5]])
    zz = ca.vertcat(z, sv)
    for _ in range(_FAST_END_SUBSTEPS):
        zz = step(zz, d / _FAST_END_SUBSTEPS, c, p)
    tag = f"{rtol:.0e}_{atol:.0e}".replace("-", "m").replace("+", "")
    end = ca.Function(f"schedule_dop853_end_{tag}", [z, sv, d, c, p], [zz[:5]])
    acc = one.mapaccum("schedule_samples", _FAST_BLOCK, [0], [0])
    Z, S, Dm, Cm, P = (ca.MX.sym("z0", 5), ca.MX.sym("s", 1, _FAST_BLOCK), ca.MX.sym("d", 1, _FAST_BLOCK),
                       ca.MX.sym("c", 6, _FAST_BLOCK), ca.MX.sym("p", N_PARAMS))
    block = ca.Function(f"schedule_dop853_block_{tag}", [Z, S, Dm, Cm, P],
                        [acc(Z, S, Dm, Cm, ca.repmat(P, 1, _FAST_BLOCK))])
    lib = compiled.library(f"schedule_dop853_{tag}", [block, end])
    loaded = None if lib is None else [compiled.load(f.name(), lib) for f in (block, end)]
    if loaded is None or None in loaded:
        return None
    return NumericFunction(loaded[0]), NumericFunction(loaded[1])


def _pieces(torque: PiecewiseTorque, t: np.ndarray, span: np.ndarray):
    """(s (M,), c (6, M)) for pieces [t, t + span] (M,) [s]: each one's start within its
    torque interval and that interval's coefficients (the held end value after K h),
    or None if some piece crosses an interval's end (then CVODES integrates)."""
    K, h = len(torque.coeffs), float(torque.h)
    c = _coefficients(torque).reshape(K, 6)
    k = np.floor(t / h + 1e-9).astype(int)  # a start on a boundary (to round-off) is in the next interval
    inside = k < K
    if np.any(inside & ((t + span) / h > k + 1 + 1e-9)):
        return None
    kk = np.clip(k, 0, K - 1)
    s = np.where(inside, t - kk * h, 0.0)
    cs = c[kk].copy()
    if not np.all(inside):  # held: the constant end value of the last piece
        last = c[K - 1]
        held = np.zeros(6)
        held[0] = last[0] + h * (last[1] + h * last[2])
        held[3] = last[3] + h * (last[4] + h * last[5])
        cs[~inside] = held
    return s, cs.T


def _fast_grid(fast, x_start: np.ndarray, times: np.ndarray, torque: PiecewiseTorque, p: np.ndarray):
    """(n, 4) states at times[1:] from x_start at times[0] by the compiled DOP853, or
    None where it is not accepted (_fast_flows)."""
    t, d = times[:-1], np.diff(times)
    pieces = _pieces(torque, t, d)
    if pieces is None:
        return None
    s, c = pieces
    n, B = len(t), _FAST_BLOCK
    size = -(-n // B) * B
    S, Dm, C = np.zeros(size), np.zeros(size), np.zeros((6, size))
    S[:n], Dm[:n], C[:, :n] = s, d, c
    z, out = np.r_[x_start, 0.0], []
    for b in range(0, size, B):
        Z = fast[0](z, S[b : b + B], Dm[b : b + B], C[:, b : b + B], p)
        out.append(Z)
        z = Z[:, -1]
    Z = np.hstack(out)[:, :n]
    if not (Z[4, -1] <= 1.0 and np.isfinite(Z).all()):
        return None
    return Z[:4].T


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
    fast = _fast_flows()
    while t_start < max_time:
        duration = min(chunk, max_time - t_start)
        times = np.r_[t_start, t_start + duration * np.arange(1, n + 1) / n]
        X = None if fast is None else _fast_grid(fast, x_start, times, torque, p)
        if X is None:
            X = flow_grid(x_start, t_start, duration, h, c, p).T
        states = np.vstack([x_start, X])
        if x_end is None:
            x_end = states[K * _SAMPLES_PER_INTERVAL].copy() if duration == first * h else np.full(4, np.nan)

        def flow_from(j, states=states, times=times):
            def from_sample(dt: float) -> np.ndarray:
                if fast is not None:
                    pieces = _pieces(torque, times[j : j + 1], np.array([dt]))
                    if pieces is not None:
                        z = fast[1](np.r_[states[j], 0.0], pieces[0][0], dt, pieces[1][:, 0], p)
                        if z[4] <= 1.0 and np.isfinite(z).all():
                            return z[:4]
                return end(states[j], times[j], dt, h, c, p)

            return from_sample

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
