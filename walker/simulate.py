"""Hybrid forward integration of the compass gait (paper: Forward-Integration Model).

A step is a swing phase (the ODE of walker.model, integrated from the post-impact
state) that ends at foot strike, followed by the impact map. Foot strike is the
first moment the swing foot, ahead of the stance foot, is at the level of the slope
(model.strike_function crosses zero, in either direction): for equal legs,
theta_N = -theta_S with theta_N > 0 (DESIGN.md). Crossings of the ground behind the
stance foot and the mid-swing scuff theta_N = theta_S, where the feet pass each
other (a real walker clears it with a little knee or foot lift), are ignored, as
in the paper. A swing foot that passes the stance foot and is below the ground
when it emerges ahead has struck; this rules out the invalid early-strike orbit of
DESIGN.md's Known pitfalls. Unless it grazed: a foot that emerges ahead without
having been deeper than GRAZE_DEPTH = 0.01 mm below the slope (sampled between the
passing and the emergence) has not struck; nor has one (equal legs) that touches
the slope ahead and rises above it again without having been deeper
(_touch_down_graze: the skimming steps of slow swing-rate limits). The torque
engine scans each torque interval with the next appended, so that such a dip
across two intervals is seen whole.

Two integration engines share that event logic:

* ``engine="casadi"`` (default without torque): CVODES (Adams, rtol = atol = 1e-12)
  on a time-scaled ODE, through low-overhead buffers. Passive swings first try a
  compiled fixed-step DOP853 (``_dop853_flows``: 10x faster, and closer to a
  rtol 1e-14 reference than CVODES), accepted only where its embedded error
  estimate meets the same rtol and atol at every step; CVODES runs elsewhere (falls,
  huge rates, no C compiler). The strike function, the
  swing foot's lead and the elevation's rate are evaluated on the whole dense output
  grid in one vectorized call; only the intervals where a strike or a fall can
  happen are examined. A passive strike is first located on the cubic Hermite
  interpolant of the samples and their derivatives, then refined to full accuracy
  by one short re-integration from the grid point before it (rarely two) and Newton
  steps on the flow's Taylor polynomial there.
* ``engine="scipy"``: ``scipy.integrate.solve_ivp`` (DOP853) on the same scan.
  It takes any torque law ``u(t, x)`` and serves as an independent integrator in the
  tests. It is about 50x slower.
* ``engine="rk4"`` (passive only): the classical fixed-step Runge-Kutta method,
  ``rk4_substeps`` steps between dense samples, its one step compiled to C by
  CasADi's JIT (gcc; the interpreted step is the fallback). About 4x faster than
  CVODES, for long runs such as a bifurcation diagram (thousands of steps per slope);
  its global error is O(h^4), and halving h (``rk4_substeps`` doubled) estimates it
  (Richardson: error of h ~ 16/15 |x_h - x_{h/2}|): about 6e-9 rad per step at the
  default 8 substeps (h ~ T/170) at 4 deg, against 1e-12 for CVODES.

A ``PiecewiseTorque`` (the optimizer's torque profiles) is integrated by CVODES
interval by interval, where it is smooth.

The torque law ``u(t, x)`` receives the time since the last foot strike [s] and the
state (4,), and returns (tau_A, tau_H) [N m]; it is applied afresh on every step
(the legs swap roles at each strike, so a one-step torque profile repeats).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from walker.compiled import compiled_integrator
from walker.model import RATE_S, THETA_N, THETA_S, NumericFunction, model, numeric
from walker.params import LEGS, N_PARAMS, AsymmetricWalkerParams, WalkerParams

TorqueLaw = Callable[[float, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PiecewiseTorque:
    """A torque profile u(t) that is polynomial on uniform intervals of length h.

    On interval k, [k h, (k+1) h], u(t) = sum_j coeffs[k, j] (t - k h)^j; after the
    last interval the end value is held. t is the time since the last foot strike
    [s], so the profile repeats every step. It is a TorqueLaw (callable as
    u(t, x)) and the CVODES engine integrates it exactly, interval by interval,
    which is much faster than a Python callback.

    Attributes:
        h: interval length [s].
        coeffs: (K, degree + 1, 2) polynomial coefficients [N m / s^j].
    """

    h: float
    coeffs: np.ndarray

    @property
    def duration(self) -> float:
        return self.h * len(self.coeffs)

    def local(self, t: float) -> tuple[int, float]:
        """(interval index, time within it [s]) with the hold after the end."""
        K = len(self.coeffs)
        if t >= K * self.h:
            return K - 1, self.h
        k = max(min(int(t // self.h), K - 1), 0)
        return k, max(t - k * self.h, 0.0)

    def __call__(self, t: float, x: np.ndarray | None = None) -> np.ndarray:
        k, s = self.local(t)
        c = self.coeffs[k]
        return sum(c[j] * s**j for j in range(c.shape[0]))

    def held(self) -> np.ndarray:
        """(degree + 1, 2) coefficients of the constant hold after the end."""
        c = np.zeros_like(self.coeffs[0])
        c[0] = self(self.duration)
        return c


_GRID_POINTS = 24  # dense-output points per integration chunk

# Work bounds of ``simulate`` (so that no call can run for hours): at most
# MAX_STEPS foot strikes, each integrated for at most MAX_STEP_TIME_FACTOR sqrt(L/g)
# of simulated time. CVODES itself gives up after 10,000 internal steps per output
# interval (CV_TOO_MUCH_WORK), which then comes back as status "error".
MAX_STEPS = 10_000
MAX_STEP_TIME_FACTOR = 100.0
TOLERANCE_RANGE = (1e-14, 1e-2)  # accepted rtol and atol; tighter than 1e-14 is below round-off
ENGINES = ("casadi", "scipy", "rk4")


@dataclass(frozen=True)
class SimulationOptions:
    """Options of ``simulate``.

    Attributes:
        max_step_time: a step with no foot strike within this time is a fall [s];
            None means 6 sqrt(L/g), about 2.6 passive step periods. Finite and
            > 0, and ``simulate`` refuses more than MAX_STEP_TIME_FACTOR sqrt(L/g).
        rtol, atol: integrator tolerances (CVODES or DOP853), in TOLERANCE_RANGE
            (the fixed-step rk4 engine has none: its error is set by rk4_substeps).
        engine: "casadi", "scipy" or "rk4" (passive only); None picks casadi without
            torque, scipy with.
        rk4_substeps: rk4 steps between two dense samples (1 / _GRID_POINTS of a
            chunk of about 1.15 step periods), an integer in [1, 256].
    """

    max_step_time: float | None = None
    rtol: float = 1e-12
    atol: float = 1e-12
    engine: str | None = None
    rk4_substeps: int = 8

    def __post_init__(self) -> None:
        t = self.max_step_time
        if t is not None and not (_is_real(t) and math.isfinite(t) and t > 0.0):
            raise ValueError(f"SimulationOptions.max_step_time must be a finite number > 0 [s] or None, got {t!r}")
        lo, hi = TOLERANCE_RANGE
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if not (_is_real(v) and lo <= v <= hi):
                raise ValueError(f"SimulationOptions.{name} must be in [{lo:g}, {hi:g}], got {v!r}")
        if self.engine not in (None, *ENGINES):
            raise ValueError(f"SimulationOptions.engine must be 'casadi', 'scipy', 'rk4' or None, got {self.engine!r}")
        n = self.rk4_substeps
        if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and 1 <= n <= 256):
            raise ValueError(f"SimulationOptions.rk4_substeps must be an integer in [1, 256], got {n!r}")


def _is_real(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def check_finite(value: object, name: str, unit: str = "rad") -> float:
    """value as a float, or a ValueError naming ``name`` unless it is a finite real number."""
    if not _is_real(value) or not math.isfinite(float(value)):  # type: ignore[arg-type]
        raise ValueError(f"{name} must be a finite number [{unit}], got {value!r}")
    return float(value)  # type: ignore[arg-type]


def check_slope(slope: object, name: str = "slope") -> float:
    """slope as a float [rad], or a ValueError naming ``name`` unless it is a finite
    real number within +-90 deg."""
    value = check_finite(slope, name)
    if not abs(value) < math.pi / 2:
        raise ValueError(f"{name} must be within +-90 deg, got {math.degrees(value):.4g} deg")
    return value


def check_state(x: object, name: str = "x0") -> np.ndarray:
    """x as a (4,) float array, or a ValueError naming ``name`` unless it is four
    finite numbers (theta_S, theta_N, rate_S, rate_N) [rad, rad/s]."""
    try:
        arr = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 4 finite numbers (theta_S, theta_N, rate_S, rate_N), got {x!r}") from None
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 4 finite numbers (theta_S, theta_N, rate_S, rate_N), got {x!r}")
    return arr.copy()


def raise_if_interrupt(err: BaseException) -> None:
    """Raise KeyboardInterrupt again if CasADi turned one into an ordinary error
    (DESIGN.md, Known pitfalls), so that catching solver failures never hides Ctrl-C."""
    if "KeyboardInterrupt" in str(err):
        raise KeyboardInterrupt from err


def integrator_message(err: BaseException) -> str:
    """The integrator's own words from a CasADi error (e.g. 'CVode returned
    "CV_TOO_MUCH_WORK"'), for a failure status (see raise_if_interrupt)."""
    raise_if_interrupt(err)
    text = str(err)
    found = re.search(r'CVode returned "?(\w+)"?', text) or re.search(r"(CV_\w+)", text)
    if found:
        return f"CVODES failed: {found.group(1)}"
    lines = [line for line in text.splitlines() if line.strip()]
    return f"integrator failed: {lines[-1].strip() if lines else type(err).__name__}"


@dataclass(frozen=True)
class SimulationResult:
    """Result of ``simulate``; arrays only. n = steps completed.

    Attributes:
        t: (K,) time of each dense sample [s], absolute.
        x: (K, 4) state in stance/swing roles at each sample [rad, rad, rad/s, rad/s].
        stance_leg: (K,) int, which physical leg (0 or 1) is the stance leg.
        step_index: (K,) int, step number of each sample.
        post_impact_states: (n + 1, 4), the initial state then each post-impact state.
        pre_impact_states: (n, 4), the state just before each strike.
        strike_times: (n,) absolute time of each strike [s].
        step_lengths: (n,) distance between the feet at each strike, along the
            slope [m]; 2 L sin(theta_S+) for the symmetric walker (paper eq. 15,
            its "stride length").
        status: "completed", "fell", "stopped", or "error" (the integrator gave up;
            the reason carries its message, e.g. CVODES's CV_TOO_MUCH_WORK).
        reason: human-readable reason when status is not "completed".
    """

    t: np.ndarray
    x: np.ndarray
    stance_leg: np.ndarray
    step_index: np.ndarray
    post_impact_states: np.ndarray
    pre_impact_states: np.ndarray
    strike_times: np.ndarray
    step_lengths: np.ndarray
    status: str
    reason: str

    @property
    def steps_completed(self) -> int:
        return len(self.strike_times)

    @property
    def step_periods(self) -> np.ndarray:
        """(n,) time between consecutive strikes (the paper's "stride period") [s]."""
        return np.diff(np.concatenate([[self.t[0]], self.strike_times]))

    @property
    def ok(self) -> bool:
        return self.status == "completed"


@cache
def _casadi_flows(rtol: float = 1e-12, atol: float = 1e-12) -> tuple[NumericFunction, NumericFunction]:
    """(grid flow, end flow) of the passive swing phase, built once.

    grid flow: (x0 (4,), duration [s], p) -> X (4, _GRID_POINTS) at
    duration * k / _GRID_POINTS, k = 1.._GRID_POINTS. end flow: (x0, duration, p) -> x (4,).
    """
    m = model()
    x = ca.SX.sym("x", 4)
    T = ca.SX.sym("T")
    p = ca.SX.sym("p", N_PARAMS)
    # Common subexpressions merged: 209 instead of 300 instructions for CasADi's
    # virtual machine, whose evaluations take about half of CVODES's time here.
    dae = {"x": x, "p": ca.vertcat(T, p), "ode": T * ca.cse(m.dynamics(x, ca.DM.zeros(2), p))}
    opts = {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams", "disable_internal_warnings": True}
    grid = np.linspace(0.0, 1.0, _GRID_POINTS + 1)[1:]
    # The right-hand side compiled (walker.compiled): 15 % less CPU for 100 steps.
    G = compiled_integrator("swing_grid", dae, 0.0, grid, opts)
    # The end flow mostly runs short re-integrations to a strike (a grid interval at
    # most), where functional iteration saves CVODES's Jacobian set-up: 25 % of such
    # a call (0.29 against 0.38 ms CPU for 0.03 s, measured); on whole chunks the two
    # cost the same. Same tolerances; the results differ by about 1e-10.
    F = compiled_integrator("swing_end", dae, 0.0, 1.0, {**opts, "nonlinear_solver_iteration": "functional"})
    xs, Ts, ps = ca.MX.sym("x0", 4), ca.MX.sym("T"), ca.MX.sym("p", N_PARAMS)
    grid_fn = ca.Function("grid", [xs, Ts, ps], [G(x0=xs, p=ca.vertcat(Ts, ps))["xf"]])
    end_fn = ca.Function("end", [xs, Ts, ps], [F(x0=xs, p=ca.vertcat(Ts, ps))["xf"]])
    return NumericFunction(grid_fn), NumericFunction(end_fn)


# The fast path of the CVODES engine: DOP853's eighth-order step with a fixed step
# size, _DOP853_SUBSTEPS steps per dense sample, compiled to C (walker.compiled) with
# its embedded error estimate. On the default gait (3 deg) it is 10x faster than
# CVODES for a whole chunk (0.08 against 0.86 ms) and more accurate (5e-14 against
# 6e-11 rad from a rtol 1e-14 reference): at a 4-dimensional state CVODES's cost is
# its per-step bookkeeping, not the right-hand side. It is accepted only where the
# error estimate of every step meets rtol and atol (the test of an adaptive DOP853);
# elsewhere (wild states, falls, long chunks), and without a C compiler, CVODES runs.
_DOP853_SUBSTEPS = 3


@cache
def _dop853_flows(rtol: float, atol: float) -> tuple[NumericFunction, NumericFunction] | None:
    """(grid flow, end flow) of the passive swing phase by fixed-step DOP853, compiled,
    or None when compiling is off or fails (its interpreted form is slower than CVODES).

    Both take z0 = (x0 (4,), 0) and (duration [s], p). grid -> Z (5, _GRID_POINTS) at
    duration * k / _GRID_POINTS, k = 1.._GRID_POINTS; end -> z (5,) at duration, by
    _DOP853_SUBSTEPS steps. Row 4 is the largest error norm so far: max over steps and
    components of |err| / (atol + rtol max(|x|, |x_new|)), with DOP853's estimate
    (err5 |err5| / hypot(err5, 0.1 err3), as scipy's); <= 1 is an accepted step."""
    from scipy.integrate._ivp import dop853_coefficients as dop

    from walker import compiled

    if not compiled.enabled():
        return None
    m = model()
    x, p = ca.SX.sym("x", 4), ca.SX.sym("p", N_PARAMS)
    f = ca.Function("dop853_rhs", [x, p], [ca.cse(m.dynamics(x, ca.DM.zeros(2), p))])
    z, h = ca.SX.sym("z", 5), ca.SX.sym("h")
    xs, k = z[:4], []
    for s in range(dop.N_STAGES):
        terms = [dop.A[s, j] * k[j] for j in range(s) if dop.A[s, j] != 0.0]
        k.append(f(xs + h * sum(terms) if terms else xs, p))
    xn = xs + h * sum(dop.B[j] * k[j] for j in range(dop.N_STAGES) if dop.B[j] != 0.0)
    k.append(f(xn, p))  # first same as last: the estimate uses f at the new state
    e5 = h * sum(dop.E5[j] * k[j] for j in range(len(k)) if dop.E5[j] != 0.0)
    e3 = h * sum(dop.E3[j] * k[j] for j in range(len(k)) if dop.E3[j] != 0.0)
    err = e5 * e5 / ca.sqrt(e5 * e5 + 0.01 * e3 * e3 + 1e-300)  # |err5| |err5| / hypot(err5, 0.1 err3)
    norm = ca.mmax(err / (atol + rtol * ca.fmax(ca.fabs(xs), ca.fabs(xn))))
    step = ca.Function("dop853_step", [z, h, p], [ca.vertcat(xn, ca.fmax(z[4], norm))])
    steps = step.fold(_DOP853_SUBSTEPS)
    zs, D, ps = ca.MX.sym("z0", 5), ca.MX.sym("D"), ca.MX.sym("p", N_PARAMS)
    samples = steps.mapaccum("dop853_samples", _GRID_POINTS, [0], [0])
    tag = f"{rtol:.0e}_{atol:.0e}".replace("-", "m").replace("+", "")
    grid_fn = ca.Function(f"dop853_grid_{tag}", [zs, D, ps], [samples(zs, D / (_GRID_POINTS * _DOP853_SUBSTEPS), ps)])
    end_fn = ca.Function(f"dop853_end_{tag}", [zs, D, ps], [steps(zs, D / _DOP853_SUBSTEPS, ps)])
    lib = compiled.library(f"dop853_flows_{tag}", [grid_fn, end_fn])  # one library: one compile (~0.5 s)
    loaded = None if lib is None else [compiled.load(f.name(), lib) for f in (grid_fn, end_fn)]
    if loaded is None or None in loaded:  # not compiled, or a bad entry: CVODES
        return None
    return NumericFunction(loaded[0]), NumericFunction(loaded[1])


@cache
def _rk4_flows(substeps: int) -> tuple[NumericFunction, NumericFunction]:
    """(grid flow, end flow) of the passive swing phase by fixed-step RK4, with the
    signatures of ``_casadi_flows``: grid (x0 (4,), duration [s], p) -> X (4,
    _GRID_POINTS), ``substeps`` RK4 steps between samples; end (x0, duration, p)
    -> x (4,) after ``substeps`` steps of duration / substeps. Built once per process."""
    m = model()
    x, h, p = ca.SX.sym("x", 4), ca.SX.sym("h"), ca.SX.sym("p", N_PARAMS)

    def f(state):
        return m.dynamics(state, ca.DM.zeros(2), p)

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    out = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    try:  # one step as C (about 0.5 s to compile): 10x faster than CasADi's interpreter
        step = ca.Function("rk4_step", [x, h, p], [out], {
            "jit": True, "compiler": "shell", "jit_temp_suffix": True,
            "jit_options": {"flags": ["-O1"], "verbose": False, "directory": tempfile.gettempdir() + os.sep}})
    except RuntimeError:  # no C compiler: the same step, interpreted
        step = ca.Function("rk4_step", [x, h, p], [out])
    steps = step.fold(substeps)  # x after `substeps` steps of the same h
    xs, D, ps = ca.MX.sym("x0", 4), ca.MX.sym("D"), ca.MX.sym("p", N_PARAMS)
    samples = steps.mapaccum("rk4_grid", _GRID_POINTS, [0], [0])
    grid_fn = ca.Function("rk4_grid", [xs, D, ps], [samples(xs, D / (_GRID_POINTS * substeps), ps)])
    end_fn = ca.Function("rk4_end", [xs, D, ps], [steps(xs, D / substeps, ps)])
    return NumericFunction(grid_fn), NumericFunction(end_fn)


_POLY_DEGREE = 2  # the schedule flows take quadratic torque pieces (linear ones pad with 0)
_POLY_GRID = 4  # dense-output points per torque interval


@cache
def _poly_flows(rtol: float = 1e-12, atol: float = 1e-12) -> tuple[NumericFunction, NumericFunction]:
    """Swing flows under u(s) = sum_j c_j (s0 + s)^j, s the time since the start of
    the integration: (grid, end), inputs (x0 (4,), duration [s], s0 [s], c (3*2,), p).
    grid returns the states (4, _POLY_GRID) at duration * k / _POLY_GRID."""
    m = model()
    x, T, s0 = ca.SX.sym("x", 4), ca.SX.sym("T"), ca.SX.sym("s0")
    c = ca.SX.sym("c", _POLY_DEGREE + 1, 2)
    p = ca.SX.sym("p", N_PARAMS)
    tau = ca.SX.sym("tau")  # scaled time in [0, 1]
    local = s0 + tau * T
    u = sum(c[j, :].T * local**j for j in range(_POLY_DEGREE + 1))
    dae = {"x": x, "t": tau, "p": ca.vertcat(T, s0, ca.vec(c), p), "ode": T * m.dynamics(x, u, p)}
    opts = {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams", "disable_internal_warnings": True}
    grid = np.linspace(0.0, 1.0, _POLY_GRID + 1)[1:]
    G = ca.integrator("poly_grid", "cvodes", dae, 0.0, grid, opts)
    F = ca.integrator("poly_end", "cvodes", dae, 0.0, 1.0, opts)
    xs, Ts, ss, cs, ps = (
        ca.MX.sym("x0", 4),
        ca.MX.sym("T"),
        ca.MX.sym("s0"),
        ca.MX.sym("c", 6),
        ca.MX.sym("p", N_PARAMS),
    )
    P = ca.vertcat(Ts, ss, cs, ps)
    return (
        NumericFunction(ca.Function("poly_grid", [xs, Ts, ss, cs, ps], [G(x0=xs, p=P)["xf"]])),
        NumericFunction(ca.Function("poly_end", [xs, Ts, ss, cs, ps], [F(x0=xs, p=P)["xf"]])),
    )


def _pad(c: np.ndarray) -> np.ndarray:
    """Coefficients (deg+1, 2) padded to (_POLY_DEGREE+1, 2), flattened column-major."""
    out = np.zeros((_POLY_DEGREE + 1, 2))
    out[: c.shape[0]] = c
    return out.ravel(order="F")


def _abnormal(x: np.ndarray, theta_s0: float) -> tuple[str, str] | None:
    """(status, reason) if the walker has fallen or stopped at state x, else None.

    theta_s0 is the stance angle at the start of the step [rad]. A stance leg that
    rotates back beyond it has given up the step (the walker rocks back onto the
    slope); a momentary backward rotation, which heavy swinging legs can cause, is
    not a stop.
    """
    if not np.all(np.isfinite(x)):
        return "fell", "state is not finite"
    if abs(x[THETA_S]) >= np.pi / 2:
        return "fell", f"stance leg reached {np.rad2deg(x[THETA_S]):.1f} deg: the hip is on the ground"
    if abs(x[THETA_N]) >= np.pi / 2:
        return "fell", f"swing leg reached {np.rad2deg(x[THETA_N]):.1f} deg from the slope normal"
    if x[RATE_S] > 0.0 and x[THETA_S] > theta_s0 + 1e-3:
        return "stopped", "the stance leg rotated back past its starting angle: the walker fell back"
    return None


Flow = Callable[[float], np.ndarray]  # tau [s] after a sample -> state (4,)


def _root(
    fun: Callable[[float], float],
    lo: float,
    hi: float,
    f_lo: float,
    f_hi: float,
    with_rate: Callable[[float], tuple[float, float]] | None,
) -> float:
    """Zero of fun on [lo, hi], where it changes sign (f_lo, f_hi the end values).

    With ``with_rate`` (value and exact time derivative from one integration),
    Newton steps from the linear interpolant converge in two or three integrations;
    Brent's method is the fallback and the method without it.
    """
    if f_hi == 0.0:
        return hi
    if with_rate is not None:
        tau = lo + (hi - lo) * f_lo / (f_lo - f_hi)
        for _ in range(8):
            value, rate = with_rate(tau)
            step = value / rate
            if not np.isfinite(step) or not lo <= tau - step <= hi:
                break
            tau -= step
            if abs(step) < 1e-14:
                return tau
    return _safe_brentq(fun, lo, hi, xtol=1e-14)


def _safe_brentq(fun: Callable[[float], float], lo: float, hi: float, xtol: float) -> float:
    """Brent's method on [lo, hi]. The bracket's signs come from samples of one
    integration and the function from re-integrations, which can differ by
    round-off at an end; then the end with the smaller |fun| is the root."""
    f_lo, f_hi = fun(lo), fun(hi)
    if f_lo == 0.0 or f_hi == 0.0 or (f_lo > 0.0) == (f_hi > 0.0):
        return lo if abs(f_lo) <= abs(f_hi) else hi
    from scipy.optimize import brentq  # here, not at import: scipy.optimize alone takes 0.1 s to import

    return brentq(fun, lo, hi, xtol=xtol, rtol=1e-15, maxiter=200)


# A swing foot that has passed the stance foot a hair below the slope and emerges
# ahead of it without ever being deeper than this has grazed the slope, not struck
# it [m]: 0.01 mm, far below any foot's compliance or a contact model's resolution.
# For equal legs the feet pass at the level of the slope, and where sigma = (theta_S
# + theta_N) / 2 reaches zero just after the pass the foot emerges micrometres below
# (5 nm at 2 deg with a 60 deg/s swing-rate limit, up to 0.2 um in the grid of issue
# 15); it is not a foot strike.
GRAZE_DEPTH = 1e-5
_GRAZE_PROBES = 6  # samples of the foot's height between the passing and the end of the interval


def _emergence_depth(flow: Flow, lo: float, span: float, p: np.ndarray) -> float:
    """Deepest point [m] of the swing foot below the slope, ahead of the stance foot,
    on _GRAZE_PROBES samples of the flow in [lo, span]."""
    height, ahead = numeric("guard"), numeric("swing_foot_ahead")
    depth = 0.0
    for tau in np.linspace(lo, span, _GRAZE_PROBES):
        x = flow(float(tau))
        if ahead(x, p) > 0.0:
            depth = max(depth, -float(height(x, p)))
    return depth


def _strike_in_interval(
    x_a: np.ndarray,
    x_b: np.ndarray,
    span: float,
    flow: Flow,
    p: np.ndarray,
    passive: bool,
    grid: tuple[float, float, float, float, float, float] | None = None,
    u_at: Callable[[float], np.ndarray] | None = None,
) -> tuple[float, np.ndarray | None] | None:
    """(tau, x_minus) of the first foot strike, tau in (0, span] after sample x_a,
    or None. x_minus is the state at the strike when the root finder already has
    it, else None (the caller integrates to tau).

    A strike is a zero of the strike function (the swing foot's elevation) with
    the swing foot ahead of the stance foot, in either direction; for a swing leg
    longer than the stance leg (unequal legs) only a downward zero counts, the
    upward one being the end of its mid-swing scuff. If the foot
    passes the stance foot inside the interval, the elevation is taken from just
    after the passing, so that a foot that passes below the ground and emerges
    ahead in the same interval is still caught. ``grid``: (lead, lead, elevation,
    elevation, rate, rate) at x_a and x_b, already computed for the whole output
    grid (_grid_values); the rates (along the passive dynamics, or under the
    torque u_at(tau) [N m], tau [s] after x_a) let the strike start from the dense
    output (``_newton_from_hermite``).
    """
    ahead, strike = numeric("swing_foot_ahead"), numeric("strike_function")
    if grid is None:
        lead_a, lead_b, elev_a, elev_b = ahead(x_a, p), ahead(x_b, p), strike(x_a, p), strike(x_b, p)
    else:
        lead_a, lead_b, elev_a, elev_b = grid[:4]
    if lead_b <= 0.0:
        return None
    lo = 0.0
    if lead_a <= 0.0:
        # Shortcut for the common case: for equal legs the elevation just after the
        # feet pass is theta_S at that moment; when theta_S is clearly of the same
        # sign as the elevation at x_b, there is no strike in this interval.
        frac = lead_a / (lead_a - lead_b)
        theta_s_pass = (1.0 - frac) * x_a[THETA_S] + frac * x_b[THETA_S]
        e_b = elev_b
        if p[4] == p[7] and abs(theta_s_pass) > 0.03 and (theta_s_pass > 0.0) == (e_b > 0.0):
            return None
        passing = _safe_brentq(lambda tau: ahead(flow(tau), p), 0.0, span, xtol=1e-13)
        if passing >= span:  # the feet pass at the very end: the next interval decides
            return None
        lo = passing + min(1e-9 * span + 1e-12, 0.5 * (span - passing))
        e_lo = strike(flow(lo), p)
    else:
        e_lo = elev_a
    e_b = elev_b
    if p[7] > p[4]:
        # Unequal legs, swing leg longer than the stance leg: its foot is below the
        # slope when it passes the stance foot (the scuff, ignored as in the paper)
        # and emerges ahead through an upward crossing. A foot ahead and below the
        # slope is therefore still in its scuff (a downward crossing ahead would have
        # ended the step), and only a downward crossing ahead is a strike.
        if not (e_lo > 0.0 and e_b <= 0.0):
            return None
    elif (e_lo > 0.0) == (e_b > 0.0) and e_b != 0.0:
        return None
    elif e_lo < 0.0 < e_b and _emergence_depth(flow, lo, span, p) < GRAZE_DEPTH:
        return None  # the foot emerges ahead from a graze, not a strike (GRAZE_DEPTH)

    def elevation(tau: float) -> float:
        return strike(flow(tau), p)

    if (passive or u_at is not None) and grid is not None and lo == 0.0:
        # Dense output: the strike from the Hermite interpolant of the samples, then
        # Newton on an exact re-integration (rarely more) to full accuracy.
        found = _newton_from_hermite(flow, p, span, e_lo, e_b, grid[4], grid[5], None if passive else u_at)
        if found is not None:
            return found
    with_rate = None
    if passive:  # the exact time derivative along the passive dynamics

        def with_rate(tau: float) -> tuple[float, float]:
            x = flow(tau)
            return strike(x, p), numeric("strike_rate")(x, np.zeros(2), p)

    return _root(elevation, lo, span, e_lo, e_b, with_rate), None


# The strike from the dense output: the Hermite interpolant's root is off by up to
# about 2e-7 s on the default grid (h = T / 21), and one re-integration to it gives
# the exact state x there. The last correction delta to the strike time is then
# found on the Taylor polynomial x + f delta + (A f) delta^2 / 2 (f the passive
# dynamics, A their Jacobian), whose error |d3x/dt3| |delta|^3 / 6 is below 1e-16
# for |delta| <= _TAYLOR_REACH and |d3x/dt3| up to 600 rad/s^3 (about 10 on the
# default gait); farther off, Newton re-integrates from the sample again.
_TAYLOR_REACH = 1e-6  # [s]
# Under a torque the polynomial is x + f delta, whose error |d2x/dt2| delta^2 / 2 is
# below 5e-15 for |delta| <= 1e-8 s and |d2x/dt2| up to 100 rad/s^2; the Hermite
# root on a schedule's grid (4 samples per torque interval) is closer than that.
_TAYLOR_REACH_FIRST_ORDER = 1e-8  # [s]


def _hermite_root(span: float, e_a: float, e_b: float, r_a: float, r_b: float) -> float:
    """Zero in [0, span] [s] of the cubic Hermite interpolant of the elevation
    (values e_a, e_b [rad] and time derivatives r_a, r_b [rad/s] at the interval's
    ends), where e_a and e_b differ in sign: a bracketed Newton iteration."""
    d, lo, hi = e_b - e_a, 0.0, 1.0  # on s = tau / span in [0, 1]
    ma, mb = r_a * span, r_b * span
    c2, c3 = 3.0 * d - 2.0 * ma - mb, ma + mb - 2.0 * d
    s = e_a / (e_a - e_b)
    for _ in range(40):
        val = e_a + s * (ma + s * (c2 + s * c3))
        der = ma + s * (2.0 * c2 + 3.0 * s * c3)
        if (val > 0.0) == (e_a > 0.0):
            lo = s
        else:
            hi = s
        s_new = s - val / der if der != 0.0 else math.nan
        if not lo < s_new < hi:  # out of the bracket (or flat): bisect
            s_new = 0.5 * (lo + hi)
        if abs(s_new - s) < 1e-15:
            return s_new * span
        s = s_new
    return s * span


def _newton_from_hermite(
    flow: Flow,
    p: np.ndarray,
    span: float,
    e_a: float,
    e_b: float,
    r_a: float,
    r_b: float,
    u_at: Callable[[float], np.ndarray] | None = None,
) -> tuple[float, np.ndarray] | None:
    """(tau [s], x_minus (4,)) of the strike in (0, span]: the root of the dense
    output's Hermite interpolant, one exact re-integration from the sample to it
    (rarely more), and the last Newton steps on the Taylor polynomial of the flow
    there (see _TAYLOR_REACH). Passive, or under the torque u_at(tau) [N m]: then
    the polynomial is of first order (the model has no derivative in u for the
    second), which reaches _TAYLOR_REACH_FIRST_ORDER. None if Newton leaves the
    interval (then the caller's bracketed root finder decides)."""
    strike, gradient = numeric("strike_function"), numeric("strike_gradient")
    dyn, jac = numeric("dynamics"), numeric("dynamics_jacobian")
    zero = np.zeros(2)
    reach = _TAYLOR_REACH if u_at is None else _TAYLOR_REACH_FIRST_ORDER
    tau = _hermite_root(span, e_a, e_b, r_a, r_b)
    for _ in range(6):
        x = flow(tau)
        u = zero if u_at is None else np.asarray(u_at(tau), dtype=float)
        f = dyn(x, u, p)
        a = jac(x, u, p) @ f if u_at is None else np.zeros(4)
        delta = 0.0
        for _ in range(8):  # Newton on g(x + f d + a d^2 / 2)
            xt = x + f * delta + 0.5 * a * delta * delta
            step = strike(xt, p) / float(np.ravel(gradient(xt, p)) @ (f + a * delta))
            if not np.isfinite(step):
                return None
            delta -= step
            if abs(step) < 1e-9:  # the next step, about |g''/(2 g')| step^2, is below 1e-17 s
                break
        if not 0.0 <= tau + delta <= span:
            return None
        if abs(delta) <= reach:
            return tau + delta, x + f * delta + 0.5 * a * delta * delta
        tau += delta
    return None


@cache
def _scan_function(k: int) -> NumericFunction:
    """(X (4, k), U (2, k), p) -> (3, k): per state and torque [N m], the swing
    foot's lead along the slope [m], its elevation (strike function) [rad] and the
    elevation's rate [rad/s], in one call for a whole output grid."""
    m = model()
    x, u, p = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("p", N_PARAMS)
    rows = [m.swing_foot_ahead(x, p), m.strike_function(x, p), m.strike_rate(x, u, p)]
    one = ca.Function("scan_one", [x, u, p], [ca.vertcat(*rows)])
    X, U, P = ca.SX.sym("X", 4, k), ca.SX.sym("U", 2, k), ca.SX.sym("p", N_PARAMS)
    return NumericFunction(ca.Function("scan_grid", [X, U, P], [one.map(k)(X, U, ca.repmat(P, 1, k))]))


def _grid_values(states: np.ndarray, p: np.ndarray, controls: np.ndarray | None = None) -> np.ndarray:
    """(3, K) lead [m], elevation [rad] and elevation rate [rad/s] of states (K, 4)
    under controls (K, 2) [N m] (None: passive), the grid padded to a multiple of 8
    (few mapped functions)."""
    K = len(states)
    size = -(-K // 8) * 8
    U = np.zeros((size, 2))
    if controls is not None:
        U[:K] = controls
    padded = states if size == K else np.vstack([states, np.repeat(states[-1:], size - K, axis=0)])
    return _scan_function(size)(padded.T, U.T, p)[:, :K]


def _abnormal_mask(states: np.ndarray, theta_s0: float) -> np.ndarray:
    """(K,) bool: whether _abnormal(states[k], theta_s0) is not None, for all k at once."""
    th_s, th_n, rate_s = states[:, THETA_S], states[:, THETA_N], states[:, RATE_S]
    finite = np.all(np.isfinite(states), axis=1)
    with np.errstate(invalid="ignore"):
        fallen = (np.abs(th_s) >= np.pi / 2) | (np.abs(th_n) >= np.pi / 2)
        return ~finite | fallen | ((rate_s > 0.0) & (th_s > theta_s0 + 1e-3))


def _touch_down_graze(i: int, lead: np.ndarray, elev: np.ndarray, times: np.ndarray, flow_from, p: np.ndarray) -> bool:
    """Whether the downward crossing of the slope ahead in interval i (samples i, i + 1)
    is a graze: equal legs, the foot ahead from sample i on, above the slope again at
    a later sample of this grid, and never deeper than GRAZE_DEPTH in between
    (_GRAZE_PROBES samples of each interval of the dip). The graze rule for a foot
    that touches down, as for one that emerges ahead (_strike_in_interval): creeping
    steps at a slow swing-rate limit skim the slope with sigma ~ 0 for 0.1 s, and dip
    micrometres below it between two NLP samples (2.5 um at 1.5 deg, 35 deg/s, eq. 14)."""
    if p[7] != p[4] or not (lead[i] > 0.0 and elev[i] > 0.0):
        return False
    later = np.flatnonzero(elev[i + 1 :] > 0.0)
    if later.size == 0:
        return False
    j = i + 1 + int(later[0])
    if not np.all(lead[i : j + 1] > 0.0):
        return False
    return all(_emergence_depth(flow_from(m), 0.0, float(times[m + 1] - times[m]), p) < GRAZE_DEPTH
               for m in range(i, j))


def _scan_ahead(chunks, p: np.ndarray, theta_s0: float):
    """_scan over consecutive chunks (times (K,), states (K, 4), flow_from) of one
    swing. Where a chunk's strike is a touch-down ahead (equal legs) with no sample
    above the slope after it in the chunk, the chunk is scanned again with the next
    one appended, so that a graze that touches down in one chunk and rises in the
    next is seen whole (_touch_down_graze); an event in the appended part is left to
    its own turn. Yields (times, states, hit) per chunk, and stops after a hit. (With
    a torque law, that next chunk calls it past the strike.)"""
    it = iter(chunks)
    cur = next(it, None)
    while cur is not None:
        times, states, flow_from = cur
        hit = _scan(times, states, flow_from, p, False, theta_s0)
        nxt = None
        if hit is not None and hit[1] is not None and _touches_down_for_good(hit[0], states, p):
            nxt = next(it, None)
            if nxt is not None:
                G = len(times) - 1

                def both(j, flow_from=flow_from, later=nxt[2], G=G):
                    return flow_from(j) if j < G else later(j - G)

                hit = _scan(np.r_[times, nxt[0][1:]], np.vstack([states, nxt[1][1:]]), both, p, False, theta_s0)
                if hit is not None and (hit[0] >= G if hit[1] is not None else hit[0] > G):
                    hit = None  # in the next chunk: decided on its own turn
        yield times, states, hit
        if hit is not None:
            return
        cur = nxt if nxt is not None else next(it, None)


def _touches_down_for_good(i: int, states: np.ndarray, p: np.ndarray) -> bool:
    """Whether the strike in interval i of these samples may still be a graze that
    rises after the chunk: a touch-down ahead (equal legs), no sample of the chunk
    above the slope after it, and the foot still ahead and less than GRAZE_DEPTH deep
    at the chunk's end (a strike at a walking pace is that deep within microseconds,
    so the next chunk is rarely needed)."""
    if p[7] != p[4]:
        return False
    lead, elev, _ = _grid_values(states, p)
    if not (lead[i] > 0.0 and elev[i] > 0.0 and not np.any(elev[i + 1 :] > 0.0) and lead[-1] > 0.0):
        return False
    return -float(numeric("guard")(states[-1], p)) < GRAZE_DEPTH


def _scan(
    times: np.ndarray,
    states: np.ndarray,
    flow_from,
    p: np.ndarray,
    passive: bool,
    theta_s0: float,
    torque_at: Callable[[float], np.ndarray] | None = None,
    controls: np.ndarray | None = None,
):
    """First strike on consecutive samples (times (K,), states (K, 4)).

    flow_from(k) gives the flow from sample k. Returns (index k of the sample
    before the strike, tau, x_minus) or (k, None, bad) at the first abnormal
    sample, or None if nothing happens. With a torque, torque_at(t) [N m] at the
    time t [s] of the samples' clock and controls (K, 2), its values at the
    samples, let the strike start from the dense output as a passive one does
    (without them, Brent's method on re-integrations).

    The grid's leads, elevations and rates come from one vectorized model call,
    and only the intervals where _strike_in_interval can find a strike (the swing
    foot ahead at the end, and the feet passing or the elevation crossing zero
    in the interval) or whose end sample is abnormal are examined, in order.
    """
    lead, elev, rate = _grid_values(states, p, controls)
    la, lb, ea, eb = lead[:-1], lead[1:], elev[:-1], elev[1:]
    with np.errstate(invalid="ignore"):
        if p[7] > p[4]:  # unequal legs, longer swing leg: downward crossings only
            crossing = (ea > 0.0) & (eb <= 0.0)
        else:
            crossing = ~(((ea > 0.0) == (eb > 0.0)) & (eb != 0.0))
        # Exactly the intervals for which _strike_in_interval does not return None
        # at once (NaN leads and elevations included, as there).
        candidate = ~(lb <= 0.0) & ((la <= 0.0) | crossing)
    look = candidate | _abnormal_mask(states[1:], theta_s0)
    for i in np.flatnonzero(look):
        k = int(i) + 1
        if candidate[i]:
            flow = flow_from(k - 1)
            span = times[k] - times[k - 1]
            values = (lead[k - 1], lead[k], elev[k - 1], elev[k], rate[k - 1], rate[k])
            u_at = None if torque_at is None else (lambda tau, t0=times[k - 1]: torque_at(t0 + tau))
            found = _strike_in_interval(
                states[k - 1], states[k], span, flow, p, passive, tuple(map(float, values)), u_at
            )
            if found is not None and _touch_down_graze(k - 1, lead, elev, times, flow_from, p):
                continue  # the foot dips ahead and rises again, never GRAZE_DEPTH deep: a graze
            if found is not None:
                tau, x_minus = found
                if x_minus is None:
                    x_minus = flow(tau) if tau > 0 else states[k - 1].copy()
                return k - 1, tau, x_minus
        bad = _abnormal(states[k], theta_s0)
        if bad:
            return k, None, bad
    return None


def _collect(ts: list, xs: list, times: np.ndarray, states: np.ndarray, hit):
    """Append a scanned segment's samples up to its event; the step's outcome
    (times, states, strike time, pre-impact state, bad) if the step ended in it."""
    if hit is None:
        ts.append(times[1:])
        xs.append(states[1:])
        return None
    k, tau, out = hit
    if tau is None:  # abnormal sample: stop there
        ts.append(times[1 : k + 1])
        xs.append(states[1 : k + 1])
        return np.concatenate(ts), np.vstack(xs), None, None, out
    ts.append(np.r_[times[1 : k + 1], times[k] + tau])
    xs.append(np.vstack([states[1 : k + 1], out]))
    return np.concatenate(ts), np.vstack(xs), times[k] + tau, out, None


def _checked_end_flow(fast_end: NumericFunction, cvodes_end: NumericFunction) -> Callable:
    """The end flow (x0 (4,), duration [s], p) -> x (4,) by compiled DOP853 where its
    error estimate meets the tolerances, else by CVODES (see _dop853_flows)."""

    def end(x0: np.ndarray, duration: float, p: np.ndarray) -> np.ndarray:
        z = fast_end(np.r_[x0, 0.0], duration, p)
        return z[:4] if z[4] <= 1.0 and np.isfinite(z).all() else cvodes_end(x0, duration, p)

    return end


def _step_casadi(x0: np.ndarray, p: np.ndarray, max_time: float, chunk: float, opts: SimulationOptions):
    """One swing phase with CVODES (or fixed-step RK4 with engine "rk4"). Returns
    (times, states, strike_time, x_minus, bad)."""
    fast = None
    if opts.engine == "rk4":
        grid_flow, end_flow = _rk4_flows(int(opts.rk4_substeps))
    else:
        grid_flow, end_flow = _casadi_flows(opts.rtol, opts.atol)
        fast = _dop853_flows(opts.rtol, opts.atol)
        if fast is not None:
            end_flow = _checked_end_flow(fast[1], end_flow)
    ts, xs = [np.zeros(1)], [x0[None, :]]
    t_start, x_start = 0.0, x0.copy()
    while t_start < max_time:
        duration = min(chunk, max_time - t_start)
        X = None
        if fast is not None:
            Z = fast[0](np.r_[x_start, 0.0], duration, p)  # (5, G)
            # Every step's error estimate within the tolerances, and every sample finite
            # (C's fmax drops a NaN estimate): a NaN or overflow is CVODES's to report.
            if Z[4, -1] <= 1.0 and np.isfinite(Z).all():
                X = Z[:4].T
        if X is None:
            X = grid_flow(x_start, duration, p).T  # (G, 4)
        times = np.r_[t_start, t_start + duration * np.arange(1, _GRID_POINTS + 1) / _GRID_POINTS]
        states = np.vstack([x_start, X])
        hit = _scan(times, states, lambda k, states=states: lambda dt: end_flow(states[k], dt, p), p, True, x0[THETA_S])
        done = _collect(ts, xs, times, states, hit)
        if done is not None:
            return done
        t_start, x_start = times[-1], states[-1].copy()
    return np.concatenate(ts), np.vstack(xs), None, None, ("fell", f"no foot strike within {max_time:.3g} s")


def _step_schedule(x0: np.ndarray, p: np.ndarray, max_time: float, torque: PiecewiseTorque, opts: SimulationOptions):
    """One swing phase under a PiecewiseTorque with CVODES, interval by interval
    (the torque is smooth inside each), then with the end torque held."""
    if torque.coeffs.shape[1] > _POLY_DEGREE + 1:
        raise ValueError(f"PiecewiseTorque pieces of degree > {_POLY_DEGREE} are not supported by the CVODES engine")
    grid_flow, end_flow = _poly_flows(opts.rtol, opts.atol)
    ts, xs = [np.zeros(1)], [x0[None, :]]
    x_start = x0.copy()
    # Segments: each torque interval (k h, (k+1) h], then holds of a quarter profile.
    n_hold = math.ceil(max(max_time - torque.duration, 0.0) / (0.25 * torque.duration))
    segments = [(k * torque.h, torque.h, _pad(torque.coeffs[k])) for k in range(len(torque.coeffs))]
    segments += [
        (torque.duration + i * 0.25 * torque.duration, 0.25 * torque.duration, _pad(torque.held()))
        for i in range(n_hold)
    ]
    segments = [(t0, min(d, max_time - t0), c) for t0, d, c in segments if t0 < max_time]

    def integrated(i: int, x_first: np.ndarray):
        """Segment i's samples from x_first: (times, states, flow_from)."""
        t_start, duration, c = segments[i]
        X = grid_flow(x_first, duration, 0.0, c, p).T
        times = np.r_[t_start, t_start + duration * np.arange(1, _POLY_GRID + 1) / _POLY_GRID]
        states = np.vstack([x_first, X])

        def flow_from(j, states=states, times=times, c=c, t_start=t_start):
            return lambda dt: end_flow(states[j], dt, times[j] - t_start, c, p)

        return times, states, flow_from

    def chunks():
        x = x_start
        for i in range(len(segments)):
            chunk = integrated(i, x)
            yield chunk
            x = chunk[1][-1].copy()

    for times, states, hit in _scan_ahead(chunks(), p, x0[THETA_S]):
        done = _collect(ts, xs, times, states, hit)
        if done is not None:
            return done
    return np.concatenate(ts), np.vstack(xs), None, None, ("fell", f"no foot strike within {max_time:.3g} s")


def _step_scipy(
    x0: np.ndarray, p: np.ndarray, max_time: float, chunk: float, torque: TorqueLaw | None, opts: SimulationOptions
):
    """One swing phase with DOP853, in chunks; the same scan runs on its dense output."""
    dyn = numeric("dynamics")
    zero = np.zeros(2)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        u = zero if torque is None else np.asarray(torque(t, x), dtype=float)
        return dyn(x, u, p)

    from scipy.integrate import solve_ivp  # only this engine needs it (0.2 s to import)

    spacing = chunk / _GRID_POINTS
    ts, xs = [np.zeros(1)], [x0[None, :]]
    failure: list[str] = []

    def chunks():
        t_start, x_start = 0.0, x0.copy()
        while t_start < max_time:
            t_end = min(t_start + chunk, max_time)
            sol = solve_ivp(
                rhs, (t_start, t_end), x_start, method="DOP853", rtol=opts.rtol, atol=opts.atol, dense_output=True
            )
            if sol.status < 0:
                failure.append(sol.message)
                return
            # Sample at least as finely as the CVODES path, and at every solver step.
            n = max(math.ceil((t_end - t_start) / spacing), 1)
            times = np.union1d(sol.t, np.linspace(t_start, t_end, n + 1))
            states = sol.sol(times).T
            states[0] = x_start
            yield times, states, lambda k, times=times, sol=sol: lambda dt: sol.sol(times[k] + dt)
            t_start, x_start = t_end, states[-1].copy()

    for times, states, hit in _scan_ahead(chunks(), p, x0[THETA_S]):
        done = _collect(ts, xs, times, states, hit)
        if done is not None:
            return done
    if failure:  # (after the chunks before the failed one were scanned, as before)
        return np.concatenate(ts), np.vstack(xs), None, None, ("error", f"integrator failed: {failure[0]}")
    return np.concatenate(ts), np.vstack(xs), None, None, ("fell", f"no foot strike within {max_time:.3g} s")


def flow(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    x0: np.ndarray,
    duration: float,
    torque: PiecewiseTorque | None = None,
    options: SimulationOptions | None = None,
    *,
    stance: str = "left",
) -> np.ndarray:
    """State (4,) after integrating the swing ODE for duration [s] from x0, with no
    foot-strike events (CVODES; a PiecewiseTorque is followed interval by interval).
    ``stance`` names the stance leg of AsymmetricWalkerParams ("left" or "right").

    Raises ValueError for a non-finite x0, slope or duration, and RuntimeError
    (CasADi's) when CVODES gives up; ``simulate`` is the entry point that turns
    integrator failures into a status."""
    opts = options or SimulationOptions()
    check_state(x0)
    slope = check_slope(slope)
    if not (_is_real(duration) and math.isfinite(duration) and duration >= 0.0):
        raise ValueError(f"duration must be a finite number >= 0 [s], got {duration!r}")
    p = params.vector(slope, stance) if isinstance(params, AsymmetricWalkerParams) else params.vector(slope)
    x = np.asarray(x0, dtype=float).reshape(4).copy()
    if torque is None:
        return _casadi_flows(opts.rtol, opts.atol)[1](x, float(duration), p)
    end_flow = _poly_flows(opts.rtol, opts.atol)[1]
    t = 0.0
    for k in range(len(torque.coeffs)):
        step = min(torque.h, duration - t)
        if step <= 0:
            return x
        x = end_flow(x, step, 0.0, _pad(torque.coeffs[k]), p)
        t += step
    if duration > t:
        x = end_flow(x, duration - t, 0.0, _pad(torque.held()), p)
    return x


def simulate(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    x0: np.ndarray,
    n_steps: int,
    torque: TorqueLaw | None = None,
    options: SimulationOptions | None = None,
    *,
    first_stance: str = "left",
) -> SimulationResult:
    """Integrate the hybrid compass gait for up to n_steps foot strikes.

    Args:
        params: walker parameters. With AsymmetricWalkerParams the parameter
            vector alternates with the stance leg, ``first_stance`` first, and
            ``stance_leg`` reports 0 for the left leg and 1 for the right one.
        slope: gamma [rad], > 0 downhill.
        x0: (4,) initial state (theta_S, theta_N, rate_S, rate_N) [rad, rad/s],
            finite.
        n_steps: number of foot strikes to simulate, an integer in [1, MAX_STEPS].
        torque: optional law u(t_since_strike [s], x (4,)) -> (tau_A, tau_H) [N m];
            a PiecewiseTorque is integrated by CVODES, any other callable by scipy.
        options: SimulationOptions.
        first_stance: "left" or "right", the stance leg of the first step (only
            AsymmetricWalkerParams tell the legs apart).

    Returns:
        SimulationResult. A fall or stop ends the run early with status "fell" or
        "stopped" and a reason; an integrator failure (CVODES or DOP853 giving up,
        e.g. on a huge rate) with status "error" and the integrator's message. It
        never raises for these.

    Raises:
        ValueError: bad input, named in the message: a non-finite or misshapen x0,
            a non-finite slope or one beyond +-90 deg, n_steps outside
            [1, MAX_STEPS], a max_step_time above MAX_STEP_TIME_FACTOR sqrt(L/g).

    Work bound: at most n_steps swing phases of at most max_step_time each (so
    n_steps * max_step_time of simulated time), and CVODES stops itself after
    10,000 internal steps per output interval; a state that is already fallen
    (|theta| >= 90 deg) returns at once.
    """
    opts = options or SimulationOptions()
    if not isinstance(n_steps, (int, np.integer)) or isinstance(n_steps, bool) or not 1 <= n_steps <= MAX_STEPS:
        raise ValueError(f"n_steps must be an integer in [1, {MAX_STEPS}], got {n_steps!r}")
    x0 = check_state(x0)
    slope = check_slope(slope)
    if first_stance not in LEGS:
        raise ValueError(f"first_stance must be 'left' or 'right', got {first_stance!r}")
    if isinstance(params, AsymmetricWalkerParams):
        # Unequal legs: the stance and swing triples follow the physical legs.
        leg_vectors = [params.vector(slope, side) for side in LEGS]
    else:
        leg_vectors = [params.vector(slope)] * 2
    p = leg_vectors[LEGS.index(first_stance)]
    schedule = isinstance(torque, PiecewiseTorque)
    engine = opts.engine or ("casadi" if torque is None or schedule else "scipy")
    if engine not in ENGINES:
        raise ValueError(f"engine must be 'casadi', 'scipy' or 'rk4', got {engine!r}")
    if engine == "rk4" and torque is not None:
        raise ValueError("engine='rk4' integrates the passive walker only; use 'casadi' or 'scipy' with a torque")
    if engine == "casadi" and torque is not None and not schedule:
        raise ValueError(
            "engine='casadi' integrates the passive walker or a PiecewiseTorque; use engine='scipy' "
            "for a general torque law"
        )
    max_time = opts.max_step_time or 6.0 * params.time_scale
    if max_time > MAX_STEP_TIME_FACTOR * params.time_scale:
        raise ValueError(
            f"SimulationOptions.max_step_time {max_time:.4g} s is above the bound {MAX_STEP_TIME_FACTOR:g} sqrt(L/g) "
            f"= {MAX_STEP_TIME_FACTOR * params.time_scale:.4g} s"
        )
    impact = numeric("impact")
    ts, xs, legs, idx = [], [], [], []
    post, pre, strikes = [x0.copy()], [], []
    status, reason = "completed", ""
    t_abs, x, leg = 0.0, x0.copy(), LEGS.index(first_stance)
    step_vectors = []
    chunk = 2.5 * params.time_scale
    for k in range(n_steps):
        bad = _abnormal(x, x[THETA_S])  # a start (or post-impact state) that has already fallen
        if bad is not None:
            st, sx, t_strike, x_minus = np.zeros(1), x[None, :].copy(), None, None
        else:
            try:
                if engine == "casadi" and schedule:
                    st, sx, t_strike, x_minus, bad = _step_schedule(x, p, max_time, torque, opts)
                elif engine in ("casadi", "rk4"):
                    st, sx, t_strike, x_minus, bad = _step_casadi(x, p, max_time, chunk, opts)
                else:
                    st, sx, t_strike, x_minus, bad = _step_scipy(x, p, max_time, chunk, torque, opts)
            except RuntimeError as err:  # CasADi's wrapper of a CVODES failure
                st, sx, t_strike, x_minus = np.zeros(1), x[None, :].copy(), None, None
                bad = ("error", f"{integrator_message(err)} in step {k + 1}")
        ts.append(st + t_abs)
        xs.append(sx)
        legs.append(np.full(len(st), leg))
        idx.append(np.full(len(st), k))
        if bad is not None:
            status, reason = bad
            break
        t_abs += t_strike
        strikes.append(t_abs)
        pre.append(x_minus)
        step_vectors.append(p)
        x = impact(x_minus, p)
        post.append(x)
        leg = 1 - leg
        p = leg_vectors[leg]
        chunk = 1.15 * t_strike
    points = numeric("points")
    pre_states = np.array(pre).reshape(-1, 4)
    step_lengths = np.array([points(xm[:2], pk)[3][0] for xm, pk in zip(pre_states, step_vectors)])
    return SimulationResult(
        t=np.concatenate(ts),
        x=np.concatenate(xs),
        stance_leg=np.concatenate(legs),
        step_index=np.concatenate(idx),
        post_impact_states=np.array(post),
        pre_impact_states=pre_states,
        strike_times=np.array(strikes),
        step_lengths=step_lengths,
        status=status,
        reason=reason,
    )
