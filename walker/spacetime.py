"""Space-time constraints optimizer: the whole step and its torques solved together.

This is the paper's "Constrained Trajectory Search Model" (Witkin & Kass's
space-time constraints applied to the compass gait), transcribed for CasADi + IPOPT
with the one symbolic model of walker.model. One step is discretized on N equal
intervals of a free time step dt (step period T = N dt); the decision variables are
the states, the torques u = (tau_A, tau_H) and dt.

Transcriptions (``GaitOptions.transcription``):

* ``"paper"``: angles at the N + 1 nodes only; rates and accelerations are central
  finite differences of the angles (what the paper's eqs. 11-12 intend; their
  printed matrices have typos), one-sided second-order differences at the two end
  nodes; the equations of motion hold at the interior nodes. Second order.
* ``"trapezoidal"``: trapezoidal collocation on x = (theta, rate) with node
  torques. Second order.
* ``"hermite_simpson"`` (default): separated Hermite-Simpson collocation with
  midpoint states and torques. Fourth order in the states.

Boundary conditions: periodicity through the exact impact map, x_0 = Delta(x_N)
(legs swapped, rates from angular momentum, paper eq. 4); foot strike at the last
node (model.strike_function = 0 with the swing foot ahead: theta_N = -theta_S,
theta_N > 0); joint angles within +-90 deg.

Early strike (DESIGN.md, Known pitfalls). Constraining the strike only at the last
node admits a zero-torque periodic orbit (T = 0.58 s at 3 deg) whose swing foot
passes the stance foot below the ground and emerges ahead mid-step; by the strike
rule that is a foot strike, so the orbit is not a step. The formulation therefore
keeps the swing foot out of the ground once it is ahead, at every interior node and
midpoint. For equal legs, with sigma = (theta_S + theta_N) / 2 and
delta = (theta_N - theta_S) / 2, the foot is ahead when delta > 0 and then above the
ground when sigma >= 0, so the row is sigma + (sqrt(delta^2 + eps^2) - delta) / 2 >= 0,
a smooth form of "delta <= 0 or sigma >= 0" (behind the stance foot it allows the
scuff). It is written in angles because the invalid orbit's penetration is only
0.07 mm while its sigma is -0.6 deg.
The solve is staged: first with the step period bounded below by the swing leg's
pendulum half period (a long step ends after the swing leg has peaked), then with
the user's bounds, warm-started. ``validate`` re-checks every solution by forward
integration and rejects one that strikes before the last node.

Objectives (torques normalized by M_H L^2, rad/s^2, as in the paper's note):

* ``"effort"``: paper eq. 13, sum of squared torques;
* ``"effort_per_length"``: eq. 14, the same divided by the step length 2 L sin(theta_S+).

With dt free, a sum over the torque samples (``objective_form="sum"``, the paper's
eq. 13 as written, and the default) and a time integral (``"integral"``) are
different objectives: the integral also rewards short steps. Both use the
transcription's quadrature weights (the sum is the integral divided by dt), so that
the Hermite-Simpson midpoint torques are not favoured over the node torques.

The default upper bound on the step period is 2 pi sqrt(L/g), one full swing of a
pendulum of the leg's length: the paper bounds dt so that "the total swing period
[is] less than 2 pi" (in units of sqrt(L/g)), so the swing leg cannot swing back
and forth several times within one step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import casadi as ca
import numpy as np

from walker.limit_cycle import NoLimitCycleError, _swing_half_period, find_limit_cycle
from walker.model import model, numeric
from walker.params import N_PARAMS, AsymmetricWalkerParams, WalkerParams
from walker.simulate import PiecewiseTorque, SimulationOptions, check_slope, flow, raise_if_interrupt, simulate

TRANSCRIPTIONS = ("paper", "trapezoidal", "hermite_simpson")
OBJECTIVES = ("effort", "effort_per_length")
OBJECTIVE_FORMS = ("sum", "integral")
SEEDS = ("paper_small", "paper_large", "passive")
# Constraint groups reported in GaitSolution.violations (and .active for the
# pathologic/user ones).
PATH_GROUPS = ("stance_angle", "swing_angle", "hip_angle", "swing_rate", "ankle_torque", "hip_torque")
_EARLY_STRIKE_EPS = 1e-4  # [rad] smoothing of the early-strike guard where the feet pass
_ANGLE_LIMIT = math.pi / 2  # +-90 deg joint-angle bounds (paper)


# ----------------------------------------------------------------------------- shared checks and interpolants


def check_positive_or_none(owner: object, names: Sequence[str]) -> None:
    """ValueError naming ``Owner.name`` unless each named field is None or a finite number > 0."""
    for name in names:
        v = getattr(owner, name)
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{type(owner).__name__}.{name} must be a positive number or None, got {v!r}")


def check_ranges_or_none(owner: object, names: Sequence[str]) -> None:
    """ValueError naming ``Owner.name`` unless each named field is None or (lo, hi), lo < hi [rad]."""
    for name in names:
        v = getattr(owner, name)
        if v is not None and not (len(v) == 2 and v[0] < v[1]):
            raise ValueError(f"{type(owner).__name__}.{name} must be (lo, hi) with lo < hi [rad], got {v!r}")


# Work bounds of the space-time solves. intervals > 400 is refused: the NLP's size,
# build time and memory grow with N (intervals=2000 took 84 s and 3.4 GB), and 400
# is ten times the default 40. Measured at 400 (3 deg, December 2026, 2 loaded
# cores): 84 s to build the NLP, 9 s to solve, 0.8 GB resident. Each IPOPT call is
# also bounded by max_iter and by a wall-time limit (ipopt max_wall_time); the
# build is not, and is bounded only through intervals.
MAX_INTERVALS = 400
MAX_ITER_LIMIT = 10_000
MAX_SOLVE_TIME_LIMIT = 3600.0  # [s], the largest accepted max_solve_time


def check_intervals(owner: object) -> None:
    """ValueError unless ``owner.intervals`` is an integer in [4, MAX_INTERVALS]."""
    n = owner.intervals  # type: ignore[attr-defined]
    if not isinstance(n, int) or isinstance(n, bool) or not 4 <= n <= MAX_INTERVALS:
        raise ValueError(
            f"{type(owner).__name__}.intervals must be an integer in [4, {MAX_INTERVALS}], got {n!r}"
            + (" (the NLP's build time and memory grow with it)" if isinstance(n, int) and n > MAX_INTERVALS else "")
        )


def check_ipopt_settings(owner: object) -> None:
    """ValueError naming ``Owner.field`` unless tol, max_iter, max_solve_time and
    verbose are settings IPOPT accepts, within the work bounds: 0 < tol <= 1 (IPOPT
    refuses tol <= 0 as an invalid option), max_iter an integer in [0, MAX_ITER_LIMIT],
    0 < max_solve_time <= MAX_SOLVE_TIME_LIMIT [s]."""
    name = type(owner).__name__
    tol, max_iter = owner.tol, owner.max_iter  # type: ignore[attr-defined]
    wall, verbose = owner.max_solve_time, owner.verbose  # type: ignore[attr-defined]
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0.0 < tol <= 1.0:
        raise ValueError(f"{name}.tol must be a number in (0, 1], got {tol!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or not 0 <= max_iter <= MAX_ITER_LIMIT:
        raise ValueError(f"{name}.max_iter must be an integer in [0, {MAX_ITER_LIMIT}], got {max_iter!r}")
    if isinstance(wall, bool) or not isinstance(wall, (int, float)) or not 0.0 < wall <= MAX_SOLVE_TIME_LIMIT:
        raise ValueError(f"{name}.max_solve_time must be a number in (0, {MAX_SOLVE_TIME_LIMIT:g}] s, got {wall!r}")
    if not isinstance(verbose, bool):
        raise ValueError(f"{name}.verbose must be True or False, got {verbose!r}")


def solver_error(err: RuntimeError, w: np.ndarray, n_g: int) -> tuple[dict, dict]:
    """(res, stats) of an IPOPT call that raised instead of returning a status
    (CasADi's RuntimeError): the start point w (n_w,), NaN constraint values (n_g,)
    and a "Solver_Error" status whose error text is CasADi's last line."""
    raise_if_interrupt(err)
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    res = {"x": w, "f": math.nan, "g": np.full(n_g, math.nan), "lam_x": np.zeros(len(w)), "lam_g": np.zeros(n_g)}
    stats = {"success": False, "return_status": "Solver_Error", "iter_count": 0, "error": lines[-1] if lines else ""}
    return res, stats


def constraint_violations(
    groups: dict[str, slice], w: np.ndarray, g: np.ndarray, bounds: tuple[np.ndarray, ...]
) -> dict[str, float]:
    """Largest violation (>= 0) of each constraint group and of the variable bounds
    ("bounds") at the NLP point w with constraint values g; bounds = (lbx, ubx, lbg, ubg)."""
    lbx, ubx, lbg, ubg = bounds
    viol = {}
    for name, sl in groups.items():
        excess = np.maximum(lbg[sl] - g[sl], g[sl] - ubg[sl])
        viol[name] = float(max(0.0, np.max(excess))) if excess.size else 0.0
    viol["bounds"] = float(max(0.0, np.max(np.maximum(lbx - w, w - ubx))))
    return viol


def smooth_behind(d: ca.SX) -> ca.SX:
    """(sqrt(d^2 + eps^2) - d) / 2, eps = 1e-4: about |d| for d < 0 (swing foot
    behind the stance foot) and about 0 for d > 0, the smooth relaxation of the
    early-strike guard."""
    return (ca.sqrt(d**2 + _EARLY_STRIKE_EPS**2) - d) / 2


def equal_leg_guard(x: ca.SX) -> ca.SX:
    """Early-strike guard row (>= 0) at state x for equal legs, in angles:
    sigma + smooth_behind(delta), sigma = (theta_S + theta_N) / 2, delta =
    (theta_N - theta_S) / 2. The foot is ahead when delta > 0 and then above the slope
    when sigma >= 0 (height / lead = tan sigma). Written in angles, not metres,
    because near the feet passing the invalid orbit's penetration is tiny (0.07 mm)
    while its sigma is -0.6 deg, and the height 2 L sin(sigma) sin(delta) has a
    vanishing gradient there."""
    sigma, delta = (x[0] + x[1]) / 2, (x[1] - x[0]) / 2
    return sigma + smooth_behind(delta)


def hermite_simpson_sample(
    x: np.ndarray, xdot: np.ndarray, u: np.ndarray, u_mid: np.ndarray, h: float, t: float
) -> tuple[np.ndarray, np.ndarray]:
    """The Hermite-Simpson interpolants of one phase at time t [s] (clamped to
    [0, N h]): cubic Hermite states through the nodes with the model's node
    derivatives, quadratic torques through node, midpoint and node.

    Args: x (N+1, 4) node states, xdot (N+1, 4) their derivatives, u (N+1, 2) node
    torques [N m], u_mid (N, 2) midpoint torques, h the time step [s].
    Returns: (x (4,), u (2,)).
    """
    N = len(x) - 1
    s = min(max(float(t), 0.0), N * h)
    k = min(int(s // h), N - 1)
    tau = (s - k * h) / h  # in [0, 1]
    h00, h10 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau
    h01, h11 = -2 * tau**3 + 3 * tau**2, tau**3 - tau**2
    xs = h00 * x[k] + h10 * h * xdot[k] + h01 * x[k + 1] + h11 * h * xdot[k + 1]
    us = 2 * (tau - 0.5) * (tau - 1) * u[k] - 4 * tau * (tau - 1) * u_mid[k] + 2 * tau * (tau - 0.5) * u[k + 1]
    return xs, us


def hermite_simpson_torque(u: np.ndarray, u_mid: np.ndarray, h: float) -> PiecewiseTorque:
    """The quadratic torque pieces of hermite_simpson_sample as a PiecewiseTorque
    (u (N+1, 2) node and u_mid (N, 2) midpoint torques [N m], time step h [s])."""
    u0, u1 = u[:-1], u[1:]
    coeffs = np.stack([u0, (4 * u_mid - 3 * u0 - u1) / h, 2 * (u1 - 2 * u_mid + u0) / h**2], axis=1)
    return PiecewiseTorque(h=h, coeffs=coeffs)


def simpson_samples(u: np.ndarray, u_mid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Composite Simpson weights (2N+1,) (unnormalized: 1, 4, 2, ..., 4, 1) and the
    samples (2N+1, 2) node, midpoint, node, ... of one Hermite-Simpson phase."""
    N = len(u_mid)
    w = np.zeros(2 * N + 1)
    w[0:-1:2] += 1.0
    w[2::2] += 1.0
    w[1::2] = 4.0
    samples = np.empty((2 * N + 1, u.shape[1]))
    samples[0::2], samples[1::2] = u, u_mid
    return w, samples


@dataclass(frozen=True)
class GaitOptions:
    """Options of ``optimize_gait``. Angles in rad, rates in rad/s, torques in N m.

    Attributes:
        transcription: "paper", "trapezoidal" or "hermite_simpson".
        intervals: N, number of time intervals of the step (>= 4).
        objective: "effort" (eq. 13) or "effort_per_length" (eq. 14).
        objective_form: "sum" over the torque samples (paper) or "integral" over time.
        seed: initial guess when ``initial`` is None: "paper_small" (linear from
            +-1 deg with -+3 deg/s), "paper_large" (+-30 deg, -+90 deg/s) or
            "passive" (the passive limit cycle at this slope; downhill only).
        max_step_period: upper bound on T [s]; None = 2 pi sqrt(L/g).
        min_step_period: lower bound on T [s]; None = 0.05 sqrt(L/g).
        min_step_lead: the swing foot must be at least this far ahead at strike [m];
            None = 0.01 L (rules out the trivial zero-length step).
        swing_rate_limit: |theta_dot_N| <= limit (hamstring spasticity), or None.
        stance_angle_limits, swing_angle_limits, hip_angle_limits: (lo, hi) ranges of
            theta_S, theta_N and theta_N - theta_S, or None.
        ankle_torque_limit, hip_torque_limit: |tau| <= limit, or None.
        step_period: fixed T [s], or None (free).
        speed: target mean speed step_length / T [m/s], or None.
        early_strike_guard: keep the swing foot out of the ground once it is ahead
            (see the module docstring). Turn off only to reproduce the pitfall.
        staged: solve first with T >= the swing half period, then release it.
        tol: IPOPT tolerance, in (0, 1]. max_iter: IPOPT iteration limit, in
            [0, 10000].
        max_solve_time: wall-time limit of each IPOPT call [s] (ipopt
            max_wall_time), in (0, 3600]; beyond it the solve fails with
            Maximum_WallTime_Exceeded.
        verbose: let IPOPT print.

    Invalid values (an unknown choice, intervals outside [4, 400], tol <= 0, ...)
    are a ValueError naming the field, at construction.
    """

    transcription: str = "hermite_simpson"
    intervals: int = 40
    objective: str = "effort"
    objective_form: str = "sum"
    seed: str = "passive"
    max_step_period: float | None = None
    min_step_period: float | None = None
    min_step_lead: float | None = None
    swing_rate_limit: float | None = None
    stance_angle_limits: tuple[float, float] | None = None
    swing_angle_limits: tuple[float, float] | None = None
    hip_angle_limits: tuple[float, float] | None = None
    ankle_torque_limit: float | None = None
    hip_torque_limit: float | None = None
    step_period: float | None = None
    speed: float | None = None
    early_strike_guard: bool = True
    staged: bool = True
    tol: float = 1e-10
    max_iter: int = 1000
    max_solve_time: float = 300.0
    verbose: bool = False

    def __post_init__(self) -> None:
        def choice(name: str, allowed: Sequence[str]) -> None:
            if getattr(self, name) not in allowed:
                raise ValueError(f"GaitOptions.{name} must be one of {list(allowed)}, got {getattr(self, name)!r}")

        choice("transcription", TRANSCRIPTIONS)
        choice("objective", OBJECTIVES)
        choice("objective_form", OBJECTIVE_FORMS)
        choice("seed", SEEDS)
        check_intervals(self)
        check_ipopt_settings(self)
        check_positive_or_none(
            self,
            (
                "max_step_period",
                "min_step_period",
                "swing_rate_limit",
                "ankle_torque_limit",
                "hip_torque_limit",
                "step_period",
                "speed",
                "min_step_lead",
            ),
        )
        check_ranges_or_none(self, ("stance_angle_limits", "swing_angle_limits", "hip_angle_limits"))


@dataclass(frozen=True)
class GaitSolution:
    """Result of ``optimize_gait``: arrays only, never solver objects.

    Attributes:
        params, slope [rad], options: the problem solved.
        t: (N+1,) node times [s].
        x: (N+1, 4) node states [rad, rad, rad/s, rad/s].
        u: (N+1, 2) node torques (tau_A, tau_H) [N m].
        x_mid, u_mid: (N, 4), (N, 2) interval midpoints (Hermite-Simpson), else empty.
        dt: time step [s].
        success: IPOPT converged to a point that satisfies every constraint.
        status: IPOPT's return status. reason: readable explanation when not success.
        objective: objective value at the solution.
        iterations: IPOPT iterations (all stages). solve_time: wall time of the
            solves [s]. build_time: wall time spent building the NLP this call [s].
        violations: max violation per constraint group (dynamics, impact, strike,
            early_strike, bounds and each path group).
        active: for each pathologic / user constraint that was set, whether it is
            active (at its bound) at the solution.
        stages: description of the solve stages.
    """

    params: WalkerParams
    slope: float
    options: GaitOptions
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_mid: np.ndarray
    u_mid: np.ndarray
    dt: float
    success: bool
    status: str
    reason: str
    objective: float
    iterations: int
    solve_time: float
    build_time: float
    violations: dict[str, float]
    active: dict[str, bool]
    stages: tuple[str, ...]
    warm: dict[str, np.ndarray] = field(repr=False, default_factory=dict)  # x, lam_x, lam_g for warm starts

    @property
    def intervals(self) -> int:
        return len(self.t) - 1

    @property
    def step_period(self) -> float:
        """T = N dt [s] (the paper's "stride period")."""
        return self.intervals * self.dt

    @property
    def step_length(self) -> float:
        """2 L sin(theta_S+) [m] (paper eq. 15, its "stride length")."""
        return 2.0 * self.params.leg_length * math.sin(self.x[0, 0])

    @property
    def speed(self) -> float:
        """step_length / step_period [m/s]."""
        return self.step_length / self.step_period

    @property
    def u_normalized(self) -> np.ndarray:
        """(N+1, 2) torques / (M_H L^2) [rad/s^2]."""
        return self.u / self.params.torque_scale

    @property
    def torque_rms_normalized(self) -> np.ndarray:
        """(2,) RMS over the step of (tau_A, tau_H) / (M_H L^2) [rad/s^2], by the
        transcription's quadrature."""
        w, samples = self._quadrature()
        return np.sqrt(w @ (samples / self.params.torque_scale) ** 2 / w.sum())

    @property
    def torque_rms(self) -> np.ndarray:
        """(2,) RMS of (tau_A, tau_H) over the step [N m]."""
        return self.torque_rms_normalized * self.params.torque_scale

    @property
    def max_defect(self) -> float:
        """Largest dynamics or impact residual reported by the NLP."""
        return max(self.violations.get("dynamics", math.inf), self.violations.get("impact", math.inf))

    def _quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        N = self.intervals
        if self.options.transcription == "hermite_simpson":
            return simpson_samples(self.u, self.u_mid)
        w = np.ones(N + 1)
        w[0] = w[-1] = 0.5
        return w, self.u

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x (4,), u (2,)) at phase time t [s] since the strike, interpolated as the
        transcription implies: Hermite-Simpson, cubic states and quadratic torques
        per interval; trapezoidal, quadratic states and linear torques; paper,
        cubic Hermite states through the node angles and rates, linear torques.
        Outside [0, T] the end values are held."""
        N, h = self.intervals, self.dt
        if self.options.transcription == "hermite_simpson":
            return hermite_simpson_sample(self.x, self._node_rates, self.u, self.u_mid, h, t)
        s = min(max(float(t), 0.0), N * h)
        k = min(int(s // h), N - 1)
        tau = (s - k * h) / h  # in [0, 1]
        x0, x1 = self.x[k], self.x[k + 1]
        f0, f1 = self._rates(k), self._rates(k + 1)
        u = (1 - tau) * self.u[k] + tau * self.u[k + 1]
        if self.options.transcription == "trapezoidal":
            return x0 + h * (f0 * tau + 0.5 * (f1 - f0) * tau**2), u
        # paper: cubic Hermite on [0, 1] with end slopes h f.
        h00, h10 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau
        h01, h11 = -2 * tau**3 + 3 * tau**2, tau**3 - tau**2
        return h00 * x0 + h10 * h * f0 + h01 * x1 + h11 * h * f1, u

    def torque_schedule(self) -> PiecewiseTorque:
        """The torque profile as sample() interpolates it (quadratic pieces through
        node, midpoint and node for Hermite-Simpson, linear otherwise)."""
        if self.options.transcription == "hermite_simpson":
            return hermite_simpson_torque(self.u, self.u_mid, self.dt)
        h, u0, u1 = self.dt, self.u[:-1], self.u[1:]
        return PiecewiseTorque(h=h, coeffs=np.stack([u0, (u1 - u0) / h], axis=1))

    def _rates(self, k: int) -> np.ndarray:
        """State derivative (4,) at node k under the node torque (for a paper
        solution, whose states are angles plus finite-difference rates, the same
        model derivative is used as the Hermite slope)."""
        return self._node_rates[k]

    @cached_property
    def _node_rates(self) -> np.ndarray:
        p = self.params.vector(self.slope)
        dyn = numeric("dynamics")
        return np.array([dyn(xk, uk, p) for xk, uk in zip(self.x, self.u)])

    def metrics(self) -> dict[str, float | str | bool]:
        """DESIGN.md metric names under opt/ (torques normalized, rad/s^2)."""
        rms = self.torque_rms_normalized
        return {
            "opt/success": bool(self.success),
            "opt/status": self.status,
            "opt/iterations": int(self.iterations),
            "opt/solve_time_s": float(self.solve_time),
            "opt/objective": float(self.objective),
            "opt/step_period_s": float(self.step_period),
            "opt/step_length_m": float(self.step_length),
            "opt/speed_m_s": float(self.speed),
            "opt/step_angle_deg": float(np.rad2deg(self.x[0, 0])),
            "opt/torque_rms_ankle": float(rms[0]),
            "opt/torque_rms_hip": float(rms[1]),
            "opt/max_defect": float(self.max_defect),
            "opt/max_swing_rate_deg_s": float(np.rad2deg(np.max(np.abs(self.x[:, 3])))),
        }


# ----------------------------------------------------------------------------- NLP


@dataclass(frozen=True)
class _Layout:
    """Index ranges of the decision vector and constraint rows."""

    n_w: int
    X: np.ndarray  # (4, N+1) indices into w (paper: rows 0-1 only; rates derived)
    U: np.ndarray  # (2, N+1)
    Xc: np.ndarray  # (4, N) midpoint states (HS) or empty
    Uc: np.ndarray  # (2, N)
    dt: int
    groups: dict[str, slice]  # constraint rows per group
    n_g: int


class _Problem:
    """A built NLP for one (transcription, N, objective, form); constraint values
    and bounds are call-time inputs, so one build serves every slope and limit."""

    def __init__(self, transcription: str, N: int, objective: str, form: str) -> None:
        t0 = time.perf_counter()
        self.transcription, self.N = transcription, N
        m = model()
        p = ca.SX.sym("p", N_PARAMS)
        # Call-time parameters beyond the walker: clearance guard on/off (1/0),
        # target speed (NaN-free: weight 0 disables).
        guard_on = ca.SX.sym("guard_on")
        speed_target = ca.SX.sym("speed_target")
        P = ca.vertcat(p, guard_on, speed_target)
        L, torque_scale = p[4], p[0] * p[4] ** 2  # stance leg length, M_H L^2

        dt = ca.SX.sym("dt")
        if transcription == "paper":
            Q = ca.SX.sym("Q", 2, N + 1)
            U = ca.SX.sym("U", 2, N + 1)
            w = ca.vertcat(ca.vec(Q), ca.vec(U), dt)
            V = ca.SX.zeros(2, N + 1)
            A = ca.SX.zeros(2, N + 1)
            for k in range(1, N):
                V[:, k] = (Q[:, k + 1] - Q[:, k - 1]) / (2 * dt)
                A[:, k] = (Q[:, k + 1] - 2 * Q[:, k] + Q[:, k - 1]) / dt**2
            V[:, 0] = (-3 * Q[:, 0] + 4 * Q[:, 1] - Q[:, 2]) / (2 * dt)
            V[:, N] = (3 * Q[:, N] - 4 * Q[:, N - 1] + Q[:, N - 2]) / (2 * dt)
            X = ca.vertcat(Q, V)
            Xc = ca.SX(4, 0)
            Uc = ca.SX(2, 0)
            defects = [
                m.mass_matrix(Q[:, k], p) @ A[:, k] + m.bias(Q[:, k], V[:, k], p) - m.input_map()["B"] @ U[:, k]
                for k in range(1, N)
            ]
            dynamics = ca.vertcat(*defects)
            nq = 2 * (N + 1)
            idx_X = np.full((4, N + 1), -1)
            idx_X[:2] = np.arange(nq).reshape(N + 1, 2).T
            idx_U = nq + np.arange(2 * (N + 1)).reshape(N + 1, 2).T
            idx_Xc = np.zeros((4, 0), dtype=int)
            idx_Uc = np.zeros((2, 0), dtype=int)
        else:
            X = ca.SX.sym("X", 4, N + 1)
            U = ca.SX.sym("U", 2, N + 1)
            nx = 4 * (N + 1)
            nu = 2 * (N + 1)
            idx_X = np.arange(nx).reshape(N + 1, 4).T
            idx_U = nx + np.arange(nu).reshape(N + 1, 2).T
            f = [m.dynamics(X[:, k], U[:, k], p) for k in range(N + 1)]
            if transcription == "trapezoidal":
                Xc = ca.SX(4, 0)
                Uc = ca.SX(2, 0)
                w = ca.vertcat(ca.vec(X), ca.vec(U), dt)
                dynamics = ca.vertcat(*[X[:, k + 1] - X[:, k] - dt / 2 * (f[k] + f[k + 1]) for k in range(N)])
                idx_Xc = np.zeros((4, 0), dtype=int)
                idx_Uc = np.zeros((2, 0), dtype=int)
            else:
                Xc = ca.SX.sym("Xc", 4, N)
                Uc = ca.SX.sym("Uc", 2, N)
                w = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(Xc), ca.vec(Uc), dt)
                idx_Xc = nx + nu + np.arange(4 * N).reshape(N, 4).T
                idx_Uc = nx + nu + 4 * N + np.arange(2 * N).reshape(N, 2).T
                rows = []
                for k in range(N):
                    fc = m.dynamics(Xc[:, k], Uc[:, k], p)
                    rows.append(X[:, k + 1] - X[:, k] - dt / 6 * (f[k] + 4 * fc + f[k + 1]))
                    rows.append(Xc[:, k] - (X[:, k] + X[:, k + 1]) / 2 - dt / 8 * (f[k] - f[k + 1]))
                dynamics = ca.vertcat(*rows)
        n_w = w.numel()

        # Path samples: nodes and (HS) midpoints.
        samples_x = [X[:, k] for k in range(N + 1)] + [Xc[:, k] for k in range(Xc.shape[1])]
        samples_u = [U[:, k] for k in range(N + 1)] + [Uc[:, k] for k in range(Uc.shape[1])]
        interior = [X[:, k] for k in range(1, N)] + [Xc[:, k] for k in range(Xc.shape[1])]

        x_first, x_last = X[:, 0], X[:, N]
        impact = x_first - m.impact(x_last, p)
        strike = ca.vertcat(m.strike_function(x_last, p), m.swing_foot_ahead(x_last, p))
        clearance = []
        for xs in interior:
            # guard_on = 0 relaxes the row to "sigma + 10 >= 0".
            clearance.append(equal_leg_guard(xs) + (1 - guard_on) * 10.0)
        early = ca.vertcat(*clearance)
        path = {
            "stance_angle": ca.vertcat(*[xs[0] for xs in samples_x]),
            "swing_angle": ca.vertcat(*[xs[1] for xs in samples_x]),
            "hip_angle": ca.vertcat(*[xs[1] - xs[0] for xs in samples_x]),
            "swing_rate": ca.vertcat(*[xs[3] for xs in samples_x]),
            "ankle_torque": ca.vertcat(*[us[0] for us in samples_u]),
            "hip_torque": ca.vertcat(*[us[1] for us in samples_u]),
        }
        step_length = 2 * L * ca.sin(x_first[0])
        T = N * dt
        speed = step_length / T - speed_target

        # Objective on normalized torques.
        un = [us / torque_scale for us in samples_u]
        # The transcription's quadrature of |u|^2 in units of dt: Simpson weights
        # (1, 4, 1) / 6 per interval for Hermite-Simpson, (1, 1) / 2 for the
        # trapezoid, and equal node weights for the paper's scheme (its eq. 13).
        # "sum" is this quadrature; "integral" multiplies it by dt. Weighting the
        # midpoint torques as the dynamics do matters: with equal weights the
        # midpoints are 4x as effective per unit of cost, and the torques zig-zag.
        if transcription == "hermite_simpson":
            quad = sum((ca.sumsqr(un[k]) + 4 * ca.sumsqr(un[N + 1 + k]) + ca.sumsqr(un[k + 1])) / 6 for k in range(N))
        elif transcription == "trapezoidal":
            quad = sum((ca.sumsqr(un[k]) + ca.sumsqr(un[k + 1])) / 2 for k in range(N))
        else:
            quad = sum(ca.sumsqr(un[k]) for k in range(N + 1))
        effort = quad if form == "sum" else dt * quad
        J = effort / step_length if objective == "effort_per_length" else effort

        parts = [("dynamics", dynamics), ("impact", impact), ("strike", strike), ("early_strike", early)]
        parts += [(name, path[name]) for name in PATH_GROUPS]
        parts += [("speed", speed)]
        groups, start = {}, 0
        for name, expr in parts:
            groups[name] = slice(start, start + expr.numel())
            start += expr.numel()
        g = ca.vertcat(*[expr for _, expr in parts])
        self.layout = _Layout(n_w, idx_X, idx_U, idx_Xc, idx_Uc, n_w - 1, groups, start)
        self.nlp = {"x": w, "p": P, "f": J, "g": g}
        self._solvers: dict[tuple, ca.Function] = {}
        self.x_fn = ca.Function("states", [w], [X])
        self.build_time = time.perf_counter() - t0

    def solver(self, tol: float, max_iter: int, verbose: bool, warm: bool, max_time: float) -> ca.Function:
        key = (tol, max_iter, verbose, warm, max_time)
        if key not in self._solvers:
            t0 = time.perf_counter()
            opts = ipopt_options(tol, max_iter, verbose, warm, max_time)
            self._solvers[key] = ca.nlpsol("spacetime", "ipopt", self.nlp, opts)
            self.build_time += time.perf_counter() - t0
        return self._solvers[key]


def ipopt_options(tol: float, max_iter: int, verbose: bool, warm: bool, max_time: float) -> dict:
    """nlpsol options shared by the space-time problems: MUMPS, silent unless
    verbose, no 'acceptable' early exit, a wall-time limit max_time [s] per call,
    and the warm-start settings that roughly halve the iterations along a
    continuation (LIBRARY-NOTES)."""
    opts = {
        "ipopt.max_wall_time": float(max_time),
        "print_time": verbose,
        "ipopt.print_level": 5 if verbose else 0,
        "ipopt.sb": "yes",
        "ipopt.linear_solver": "mumps",
        "ipopt.tol": tol,
        "ipopt.max_iter": max_iter,
        "ipopt.acceptable_iter": 0,
    }
    if warm:
        opts.update(
            {
                "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": 1e-6,
                "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9,
            }
        )
    return opts


_PROBLEMS: dict[tuple, _Problem] = {}


def _problem(options: GaitOptions) -> tuple[_Problem, float]:
    """The cached NLP for these options and the build time spent now [s]."""
    key = (options.transcription, options.intervals, options.objective, options.objective_form)
    if key in _PROBLEMS:
        return _PROBLEMS[key], 0.0
    prob = _Problem(*key)
    _PROBLEMS[key] = prob
    return prob, prob.build_time


# ------------------------------------------------------------------ initial guesses


def _linear_seed(params: WalkerParams, N: int, angle: float, rate: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The paper's seed: theta_S from +angle to -angle and theta_N the reverse,
    linearly, with rates -rate and +rate; T = 2 angle / rate; zero torque."""
    T = 2.0 * angle / rate
    s = np.linspace(0.0, 1.0, N + 1)
    x = np.column_stack([angle * (1 - 2 * s), -angle * (1 - 2 * s), -rate * np.ones(N + 1), rate * np.ones(N + 1)])
    return x, np.zeros((N + 1, 2)), T / N


def _passive_seed(params: WalkerParams, slope: float, N: int) -> tuple[np.ndarray, np.ndarray, float]:
    cycle = find_limit_cycle(params, slope)
    return _states_on_grid(params, slope, cycle.state, cycle.step_period, N)


def _states_on_grid(params, slope, x0, T, N) -> tuple[np.ndarray, np.ndarray, float]:
    t = np.linspace(0.0, T, N + 1)
    sim = simulate(params, slope, x0, 1, options=SimulationOptions(engine="scipy", max_step_time=1.5 * T))
    x = np.column_stack([np.interp(t, sim.t, sim.x[:, j]) for j in range(4)])
    return x, np.zeros((N + 1, 2)), T / N


def _initial_vector(
    prob: _Problem, params: WalkerParams, slope: float, x: np.ndarray, u: np.ndarray, dt: float
) -> np.ndarray:
    """Decision vector (n_w,) from node states (N+1, 4), torques (N+1, 2) and dt."""
    lay = prob.layout
    w = np.zeros(lay.n_w)
    if prob.transcription == "paper":
        w[lay.X[:2].T.ravel()] = x[:, :2].ravel()
    else:
        w[lay.X.T.ravel()] = x.ravel()
    w[lay.U.T.ravel()] = u.ravel()
    if lay.Xc.size:
        w[lay.Xc.T.ravel()] = 0.5 * (x[:-1] + x[1:]).ravel()
        w[lay.Uc.T.ravel()] = 0.5 * (u[:-1] + u[1:]).ravel()
    w[lay.dt] = dt
    return w


# ---------------------------------------------------------------------- the solve


def _bounds(
    prob: _Problem, params: WalkerParams, options: GaitOptions, T_lo: float, T_hi: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    lay, N = prob.layout, prob.N
    lbx, ubx = np.full(lay.n_w, -np.inf), np.full(lay.n_w, np.inf)
    ang = lay.X[:2].ravel()
    lbx[ang], ubx[ang] = -_ANGLE_LIMIT, _ANGLE_LIMIT
    if lay.Xc.size:
        lbx[lay.Xc[:2].ravel()], ubx[lay.Xc[:2].ravel()] = -_ANGLE_LIMIT, _ANGLE_LIMIT
    lbx[lay.dt], ubx[lay.dt] = T_lo / N, T_hi / N
    lbg, ubg = np.zeros(lay.n_g), np.zeros(lay.n_g)
    G = lay.groups
    lead = options.min_step_lead if options.min_step_lead is not None else 0.01 * params.leg_length
    lbg[G["strike"].start + 1], ubg[G["strike"].start + 1] = lead, np.inf
    lbg[G["early_strike"]], ubg[G["early_strike"]] = 0.0, np.inf
    limits = {
        "stance_angle": options.stance_angle_limits,
        "swing_angle": options.swing_angle_limits,
        "hip_angle": options.hip_angle_limits,
        "swing_rate": _sym(options.swing_rate_limit),
        "ankle_torque": _sym(options.ankle_torque_limit),
        "hip_torque": _sym(options.hip_torque_limit),
    }
    for name, lim in limits.items():
        lo, hi = lim if lim is not None else (-np.inf, np.inf)
        lbg[G[name]], ubg[G[name]] = lo, hi
    if options.speed is None:
        lbg[G["speed"]], ubg[G["speed"]] = -np.inf, np.inf
    return lbx, ubx, lbg, ubg


def _sym(limit: float | None) -> tuple[float, float] | None:
    return None if limit is None else (-limit, limit)


def step_period_bounds(time_scale: float, lo: float | None, hi: float | None) -> tuple[float, float]:
    """(lo, hi) step-period bounds [s]; None gives the defaults 0.05 sqrt(L/g) and
    2 pi sqrt(L/g) (one full swing) for time_scale = sqrt(L/g) [s]."""
    lo = lo if lo is not None else 0.05 * time_scale
    hi = hi if hi is not None else 2 * math.pi * time_scale
    if lo >= hi:
        raise ValueError(f"min_step_period {lo:.4g} s must be below max_step_period {hi:.4g} s")
    return lo, hi


def _period_bounds(params: WalkerParams, options: GaitOptions) -> tuple[float, float]:
    if options.step_period is not None:
        return options.step_period, options.step_period
    return step_period_bounds(params.time_scale, options.min_step_period, options.max_step_period)


def one_step_walker(params: WalkerParams | AsymmetricWalkerParams) -> WalkerParams:
    """The WalkerParams of a walker with equal legs. AsymmetricWalkerParams with
    two equal legs are converted (the same walker); unequal legs are a ValueError:
    their periodic gait is a two-step stride, whose two steps differ, and a one-step
    gait repeated with the legs swapped is not a gait of that walker (it fell on the
    third step in the report of issue 12)."""
    if isinstance(params, WalkerParams):
        return params
    if isinstance(params, AsymmetricWalkerParams):
        if not params.symmetric:
            raise ValueError(
                f"params has unequal legs (left {params.left}, right {params.right}): optimize_gait solves one "
                "step of a walker with equal legs; use walker.spacetime_stride.optimize_stride for a stride "
                "of two different steps"
            )
        leg = params.left
        return WalkerParams(leg.mass_ratio, leg.mass_distribution, leg.leg_length, params.hip_mass, params.gravity)
    raise TypeError(f"params must be WalkerParams or AsymmetricWalkerParams, got {type(params).__name__}")


def optimize_gait(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    options: GaitOptions | None = None,
    initial: GaitSolution | None = None,
) -> GaitSolution:
    """Solve for one periodic step and its torques together.

    Args:
        params: walker parameters. AsymmetricWalkerParams are accepted only with
            two equal legs, and converted to the same WalkerParams (which is what
            GaitSolution.params then holds); unequal legs are a ValueError that
            points to walker.spacetime_stride.optimize_stride (one_step_walker).
        slope: gamma [rad], > 0 downhill, < 0 uphill.
        options: GaitOptions (transcription, objective, constraints, seed, ...).
        initial: a previous solution to warm-start from (states, torques and IPOPT
            multipliers; same transcription and intervals), for continuation.

    Returns:
        GaitSolution. A failed or infeasible solve returns success=False with the
        solver's status and a reason; it never raises for a solver failure (an
        IPOPT call that raises inside CasADi comes back as status "Solver_Error"
        with CasADi's message). A converged solve whose forward integration is not
        a valid step comes back as status "Invalid_Step".

    Raises:
        ValueError: bad input, named in the message: a non-finite slope or one
            beyond +-90 deg, unequal legs, an ``initial`` of another size,
            seed="passive" where there is no passive gait, inconsistent bounds.

    Work bound: at most four IPOPT calls (two homotopy stages, the final solve
    and a cold retry), each limited to options.max_iter iterations and
    options.max_solve_time seconds, on an NLP of at most 400 intervals.
    """
    opts = options or GaitOptions()
    if not isinstance(opts, GaitOptions):
        raise TypeError(f"options must be a GaitOptions, got {type(opts).__name__}")
    params = one_step_walker(params)
    slope = check_slope(slope)
    prob, build_time = _problem(opts)
    p = params.vector(slope)
    guard = 1.0 if opts.early_strike_guard else 0.0
    P = np.r_[p, guard, opts.speed if opts.speed is not None else 0.0]
    T_lo, T_hi = _period_bounds(params, opts)
    stages: list[str] = []
    iterations, solve_time = 0, 0.0

    warm = None
    if initial is not None:
        if initial.intervals != opts.intervals or initial.options.transcription != opts.transcription:
            raise ValueError("initial must use the same transcription and number of intervals")
        warm = initial.warm
        w0 = warm["x"]
    else:
        try:
            if opts.seed == "passive":
                x, u, dt = _passive_seed(params, slope, opts.intervals)
            elif opts.seed == "paper_small":
                x, u, dt = _linear_seed(params, opts.intervals, math.radians(1.0), math.radians(3.0))
            else:
                x, u, dt = _linear_seed(params, opts.intervals, math.radians(30.0), math.radians(90.0))
        except NoLimitCycleError as err:
            raise ValueError(
                f"seed='passive' needs a passive gait, and there is none here ({err}); "
                "use seed='paper_small' or 'paper_large'"
            ) from err
        w0 = _initial_vector(
            prob, params, slope, x, u, float(np.clip(dt, T_lo / opts.intervals, T_hi / opts.intervals))
        )

    def run(w_init, lam_x, lam_g, T_range, label):
        nonlocal iterations, solve_time, build_time
        lbx, ubx, lbg, ubg = _bounds(prob, params, opts, *T_range)
        w_init = np.clip(w_init, lbx, ubx)
        is_warm = lam_x is not None
        before = prob.build_time
        solver = prob.solver(opts.tol, opts.max_iter, opts.verbose, is_warm, opts.max_solve_time)
        build_time += prob.build_time - before
        args = {"x0": w_init, "p": P, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if is_warm:
            args.update({"lam_x0": lam_x, "lam_g0": lam_g})
        t0 = time.perf_counter()
        try:
            res = solver(**args)
            stats = solver.stats()
        except RuntimeError as err:  # e.g. an evaluation error CasADi raises instead of a status
            res, stats = solver_error(err, w_init, prob.layout.n_g)
        solve_time += time.perf_counter() - t0
        iterations += int(stats.get("iter_count", 0))
        stages.append(f"{label}: T in [{T_range[0]:.4g}, {T_range[1]:.4g}] s, {stats.get('return_status')}")
        return res, stats, (lbx, ubx, lbg, ubg)

    half = _swing_half_period(params)
    lam_x0 = warm["lam_x"] if warm else None
    lam_g0 = warm["lam_g"] if warm else None
    if opts.staged and warm is None and T_lo < half < T_hi:
        # Homotopy on the step period (the paper notes a free dt makes the search
        # nonlinear): stage 0 fixes T near the long step's natural period, stage 1
        # bounds it below by the swing half period (a long step ends after the
        # swing leg has peaked), the final stage releases it. Each stage starts from
        # the previous one's solution; a stage that fails is skipped.
        T_fix = min(1.2 * half, T_hi)
        for label, T_range in (
            ("stage 0 (T fixed)", (T_fix, T_fix)),
            ("stage 1 (T >= swing half period)", (half, T_hi)),
        ):
            res, stats, bnds = run(w0, lam_x0, lam_g0, T_range, label)
            if stats.get("success"):
                w0 = np.array(res["x"]).ravel()
                lam_x0, lam_g0 = np.array(res["lam_x"]).ravel(), np.array(res["lam_g"]).ravel()
                # The stage's bound on T is released: its multiplier must not carry over.
                lam_x0[prob.layout.dt] = 0.0
    res, stats, bnds = run(w0, lam_x0, lam_g0, (T_lo, T_hi), "final")
    if not stats.get("success") and lam_x0 is not None:
        # A warm start that fails is retried cold from the same point.
        res, stats, bnds = run(w0, None, None, (T_lo, T_hi), "final, cold retry")
    sol = _solution(prob, params, slope, opts, res, stats, bnds, iterations, solve_time, build_time, stages)
    if sol.success:
        # A converged NLP is a gait only if forward integration reproduces the
        # step: the pitfall orbits satisfy the constraints at the nodes and strike
        # between them.
        check = validate(sol, multipliers=False)
        if not (math.isfinite(check.strike_time) and not check.early_strike):
            sol = replace(
                sol,
                success=False,
                status="Invalid_Step",
                reason=f"IPOPT converged, but the step is not valid: {check.reason}",
            )
    return sol


def _solution(prob, params, slope, opts, res, stats, bnds, iterations, solve_time, build_time, stages) -> GaitSolution:
    lay, N = prob.layout, prob.N
    w = np.array(res["x"]).ravel()
    g = np.array(res["g"]).ravel()
    _, ubx, lbg, ubg = bnds
    X = np.array(prob.x_fn(w)).T  # (N+1, 4)
    U = w[lay.U.T.ravel()].reshape(N + 1, 2)
    Xc = w[lay.Xc.T.ravel()].reshape(-1, 4) if lay.Xc.size else np.zeros((0, 4))
    Uc = w[lay.Uc.T.ravel()].reshape(-1, 2) if lay.Uc.size else np.zeros((0, 2))
    dt = float(w[lay.dt])
    viol = constraint_violations(lay.groups, w, g, bnds)
    active = {}
    set_limits = {
        "swing_rate": opts.swing_rate_limit,
        "stance_angle": opts.stance_angle_limits,
        "swing_angle": opts.swing_angle_limits,
        "hip_angle": opts.hip_angle_limits,
        "ankle_torque": opts.ankle_torque_limit,
        "hip_torque": opts.hip_torque_limit,
    }
    for name, lim in set_limits.items():
        if lim is not None:
            sl = lay.groups[name]
            margin = np.minimum(g[sl] - lbg[sl], ubg[sl] - g[sl])
            active[name] = bool(
                np.min(margin) < 1e-6 * max(1.0, np.max(np.abs(ubg[sl][np.isfinite(ubg[sl])]), initial=1.0))
            )
    if opts.step_period is None:
        T = N * dt
        active["max_step_period"] = bool(abs(T - (ubx[lay.dt] * N)) < 1e-6 * T)
    if opts.speed is not None:
        active["speed"] = True
    feasible = max(viol.values()) < 1e-6 and np.all(np.isfinite(w))
    success = bool(stats.get("success")) and bool(feasible) and math.isfinite(float(res["f"]))
    status = str(stats.get("return_status"))
    reason = ""
    if stats.get("error"):
        reason = f"IPOPT: {status}: {stats['error']}"
    elif not success:
        worst = max(viol, key=viol.get)
        reason = (
            f"IPOPT: {status}; largest violation {viol[worst]:.3g} in '{worst}'"
            if viol[worst] > 1e-6
            else f"IPOPT: {status}"
        )
        if status in ("Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility"):
            reason += " (the constraints admit no periodic step: relax them)"
    return GaitSolution(
        params=params,
        slope=slope,
        options=opts,
        t=dt * np.arange(N + 1),
        x=X,
        u=U,
        x_mid=Xc,
        u_mid=Uc,
        dt=dt,
        success=success,
        status=status,
        reason=reason,
        objective=float(res["f"]),
        iterations=iterations,
        solve_time=solve_time,
        build_time=build_time,
        violations=viol,
        active=active,
        stages=tuple(stages),
        warm={"x": w, "lam_x": np.array(res["lam_x"]).ravel(), "lam_g": np.array(res["lam_g"]).ravel()},
    )


# ---------------------------------------------------------------- continuation


def continue_gait(
    params: WalkerParams,
    slopes: Sequence[float],
    options: GaitOptions | None = None,
    values: Sequence[GaitOptions] | None = None,
) -> list[GaitSolution]:
    """Continuation along a list of slopes [rad] (or, with ``values``, along a list
    of options that differ in constraint values at one slope): each solve is
    warm-started from the previous successful one, with the built solver reused."""
    opts = options or GaitOptions()
    if values is not None:
        if len(slopes) != 1:
            raise ValueError("with values, give exactly one slope")
        runs = [(float(slopes[0]), v) for v in values]
    else:
        runs = [(float(s), opts) for s in slopes]
    out: list[GaitSolution] = []
    previous: GaitSolution | None = None
    for slope, o in runs:
        sol = optimize_gait(params, slope, o, initial=previous)
        if not sol.success and previous is not None:
            sol = optimize_gait(params, slope, o)
        out.append(sol)
        if sol.success:
            previous = sol
    return out


# ------------------------------------------------------------------ validation


@dataclass(frozen=True)
class Validation:
    """Forward-integration check of a GaitSolution (independent of the NLP).

    Attributes:
        strike_time: first foot strike of the forward integration [s].
        step_period_error: strike_time - T [s].
        early_strike: the integration strikes before the last node (by more than
            2% of T): the solution is not a valid step.
        state_error: max |x_sim(T) - x_N|, the integrated state at the optimizer's
            final time against its final node, pre-impact [rad and rad/s].
        end_state_error: max |Delta(x_sim(strike)) - x_0|, the periodicity error
            of the integrated step.
        multipliers: (4,) eigenvalues of the stride map under the feedforward
            torque profile (central differences), sorted by decreasing modulus.
        max_multiplier, stable.
        max_defect: dynamics and impact residuals recomputed in numpy.
        ok: not early_strike and max_defect < 1e-6.
        reason: why not ok.
    """

    strike_time: float
    step_period_error: float
    early_strike: bool
    state_error: float
    end_state_error: float
    multipliers: np.ndarray
    max_multiplier: float
    stable: bool
    max_defect: float
    ok: bool
    reason: str

    def metrics(self) -> dict[str, float | bool]:
        return {
            "validate/ok": bool(self.ok),
            "validate/early_strike": bool(self.early_strike),
            "validate/state_error": float(self.state_error),
            "validate/end_state_error": float(self.end_state_error),
            "validate/step_period_error_s": float(self.step_period_error),
            "validate/max_multiplier": float(self.max_multiplier),
            "validate/stable": bool(self.stable),
            "validate/max_defect": float(self.max_defect),
        }


def recompute_defects(sol: GaitSolution) -> float:
    """Max dynamics and impact residual of the solution recomputed in numpy from
    its arrays with the compiled model (not the NLP's expression graph)."""
    p = sol.params.vector(sol.slope)
    dyn, impact = numeric("dynamics"), numeric("impact")
    h, N = sol.dt, sol.intervals
    x, u = sol.x, sol.u
    worst = float(np.max(np.abs(x[0] - impact(x[-1], p))))
    tr = sol.options.transcription
    if tr == "paper":
        M, bias = numeric("mass_matrix"), numeric("bias")
        B = np.array([[1.0, -1.0], [0.0, 1.0]])
        q = x[:, :2]
        for k in range(1, N):
            v = (q[k + 1] - q[k - 1]) / (2 * h)
            a = (q[k + 1] - 2 * q[k] + q[k - 1]) / h**2
            worst = max(worst, float(np.max(np.abs(M(q[k], p) @ a + bias(q[k], v, p) - B @ u[k]))))
        return worst
    f = [dyn(x[k], u[k], p) for k in range(N + 1)]
    for k in range(N):
        if tr == "trapezoidal":
            r = x[k + 1] - x[k] - h / 2 * (f[k] + f[k + 1])
        else:
            fc = dyn(sol.x_mid[k], sol.u_mid[k], p)
            r = np.r_[
                x[k + 1] - x[k] - h / 6 * (f[k] + 4 * fc + f[k + 1]),
                sol.x_mid[k] - (x[k] + x[k + 1]) / 2 - h / 8 * (f[k] - f[k + 1]),
            ]
        worst = max(worst, float(np.max(np.abs(r))))
    return worst


def validate(sol: GaitSolution, multipliers: bool = True, fd_step: float = 1e-5) -> Validation:
    """Forward-integrate the optimized step in the analytic model.

    The initial state is sol.x[0] and the torque is sol.sample(t)[1], the
    interpolation the transcription implies, repeated every step. Reports the
    strike time, the state error, the multipliers of the stride map under that
    feedforward torque (for a torque-free downhill solution, the passive
    multipliers) and recomputed defects.

    Never raises for a bad solution: non-finite arrays, a step period beyond the
    forward integration's bound, or an integrator failure give ok=False with a
    reason. Work bound: 1 + 8 (multipliers) one-step integrations of at most 3 T.
    """
    params, slope = sol.params, sol.slope
    T = sol.step_period

    def failed(reason: str, defect: float = math.inf) -> Validation:
        return Validation(
            strike_time=math.nan,
            step_period_error=math.nan,
            early_strike=False,
            state_error=math.inf,
            end_state_error=math.inf,
            multipliers=np.full(4, np.nan + 0j),
            max_multiplier=math.inf,
            stable=False,
            max_defect=defect,
            ok=False,
            reason=reason,
        )

    arrays = (sol.x, sol.u, sol.x_mid, sol.u_mid, np.array([sol.dt]))
    if not (all(np.all(np.isfinite(a)) for a in arrays) and T > 0.0):
        return failed("the solution is not finite (a failed solve's iterate): nothing to integrate")
    torque = sol.torque_schedule()
    try:
        opts = SimulationOptions(max_step_time=3.0 * T)
        sim = simulate(params, slope, sol.x[0], 1, torque=torque, options=opts)
    except ValueError as err:  # 3 T beyond simulate's bound on the step time
        return failed(f"forward integration refused: {err}")
    defect = recompute_defects(sol)
    if not np.isfinite(defect):
        defect = math.inf
    if not sim.ok:
        return failed(f"forward integration: {sim.status}: {sim.reason}", defect)
    t_strike = float(sim.strike_times[0])
    early = t_strike < T - 0.02 * T
    # State at the optimizer's final time T, integrated without events.
    try:
        state_error = float(np.max(np.abs(flow(params, slope, sol.x[0], T, torque) - sol.x[-1])))
    except RuntimeError as err:  # CVODES gave up past the strike
        raise_if_interrupt(err)
        state_error = math.inf
    end_error = float(np.max(np.abs(sim.post_impact_states[1] - sol.x[0])))
    mult = np.full(4, np.nan + 0j)
    if multipliers and not early:
        J = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = fd_step
            xp = simulate(params, slope, sol.x[0] + e, 1, torque=torque, options=opts)
            xm = simulate(params, slope, sol.x[0] - e, 1, torque=torque, options=opts)
            if not (xp.ok and xm.ok):
                J[:] = np.nan
                break
            J[:, j] = (xp.post_impact_states[1] - xm.post_impact_states[1]) / (2 * fd_step)
        if np.all(np.isfinite(J)):
            ev = np.linalg.eigvals(J)
            mult = ev[np.argsort(-np.abs(ev))]
    max_mult = float(np.max(np.abs(mult))) if np.all(np.isfinite(mult)) else math.inf
    reasons = []
    if early:
        reasons.append(
            f"the forward integration strikes at {t_strike:.4f} s, before the last node at {T:.4f} s: not a valid step"
        )
    if defect > 1e-6:
        reasons.append(f"recomputed defect {defect:.3g}")
    return Validation(
        strike_time=t_strike,
        step_period_error=t_strike - T,
        early_strike=early,
        state_error=state_error,
        end_state_error=end_error,
        multipliers=mult,
        max_multiplier=max_mult,
        stable=max_mult < 1.0,
        max_defect=defect,
        ok=not reasons,
        reason="; ".join(reasons),
    )
