"""Two-step (stride) space-time optimizer for walkers with unequal legs.

The one-step optimizer of walker.spacetime assumes left-right symmetry: one step,
periodic through the impact map. Here a stride is two Hermite-Simpson phases,

* phase 0: left stance (the right leg swings and strikes: the "right step"),
* phase 1: right stance (the left leg swings and strikes: the "left step"),

each on N equal intervals of its own free time step dt_k, with its own parameter
vector ``params.vector(slope, stance=...)`` (walker.model, the one copy of the
dynamics). The phases are linked by the impact maps of the appropriate legs,

    X1[0] = Delta(X0[N], p0),    X0[0] = Delta(X1[N], p1)

(periodicity over the stride). Each phase ends in a foot strike at its last node:
model.strike_function = 0, swing foot ahead by at least ``min_step_lead``
(default 0.01 L), and the foot descending (model.strike_rate <= 0, which is what
walker.simulate counts as a strike for a longer swing leg, and holds for the
passive gait of any walker). Joint angles are within +-90 deg.

Early-strike guard for unequal legs (phases with equal legs, no margin and no
clearance use walker.spacetime's row in angles, which IPOPT handles far better where
the feet pass). walker.spacetime writes the guard in the
equal-leg angles sigma, delta; here it is written in the swing foot's lead a and
height h (model.swing_foot_ahead, model.guard) of the phase's own legs: at every
interior node and midpoint,

    h / L_N + (sqrt(d^2 + eps^2) - d) / 2 >= 0,   d = (a - margin) / L_N,

a smooth form of "a <= margin or h >= 0" (once the foot is ahead by more than the
margin, 0.005 L_N by default, it is not below the slope; behind, the relaxation
grows like |d| and the scuff is allowed). For equal legs h / L ~ 2 sigma delta and
a / L ~ 2 delta, so it is the spacetime guard up to the margin. The passive stride
cycle satisfies it (checked in tests/test_spacetime_stride.py).

For a swing leg LONGER than the stance leg the foot is below the slope when it
passes the stance foot (depth ~ (L_N - L_S) cos theta, 3 cm for a 3 % discrepancy)
and stays below until well ahead (theta_N >~ acos(L_S cos theta_S / L_N), ~14 deg at
3 %): the mid-swing scuff, which walker.simulate ignores (only a downward crossing
ahead is a strike). The row above would exclude every gait there, so the guard is
switched OFF in such a phase; the strike-rate row keeps the last node a downward
crossing, and ``validate_stride`` (forward integration with walker.simulate's strike
rule) rejects a solution that strikes early. A converged NLP is returned as a
success only if that check passes.

Objective (torques normalized by M_H L^2 with the mean leg length, rad/s^2):
"effort" is paper eq. 13 summed over both phases with the Simpson quadrature
weights of walker.spacetime; "effort_per_length" (eq. 14) divides it by the stride
length (sum of the two step lengths). On level ground eq. 14 alone collapses to a
zero-length step; give ``speed`` (stride length / stride period) or
``stride_period``.

Per-side limits (``SideLimits``, one for each leg) apply to the phase in which
that leg plays the role: swing-rate, swing-angle and hip-angle (theta_N - theta_S)
limits and the hip-torque limit act on the phase where the leg swings (tau_H drives
the swing leg); the stance-angle and ankle-torque limits on the phase where it is
the stance leg.

The solve is staged as in walker.spacetime: both step periods fixed at 1.2 swing
half periods, then bounded below by the half period, then released; each stage is
warm-started from the last one that converged.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import casadi as ca
import numpy as np

from walker.limit_cycle import NoLimitCycleError, _swing_half_period
from walker.model import model, numeric
from walker.params import N_PARAMS, AsymmetricWalkerParams, WalkerParams, as_asymmetric
from walker.simulate import PiecewiseTorque, SimulationOptions, check_slope, simulate
from walker.spacetime import (
    GaitSolution,
    _linear_seed,
    check_intervals,
    check_ipopt_settings,
    check_positive_or_none,
    check_ranges_or_none,
    constraint_violations,
    equal_leg_guard,
    hermite_simpson_sample,
    hermite_simpson_torque,
    ipopt_options,
    simpson_samples,
    smooth_behind,
    solver_error,
    step_period_bounds,
)
from walker.stride import TwoStepGait, _mean_walker, find_stride_cycle, symmetry_index

STANCE: tuple[str, str] = ("left", "right")  # stance leg of phase 0 and phase 1
OBJECTIVES = ("effort", "effort_per_length")
OBJECTIVE_FORMS = ("sum", "integral")
SEEDS = ("passive", "paper_small", "paper_large")
_ANGLE_LIMIT = math.pi / 2
_CLEARANCE_RAMP = 0.05  # [-] swing-foot lead / L_N over which the clearance ramps in
_PATH = ("stance_angle", "swing_angle", "hip_angle", "swing_rate", "ankle_torque", "hip_torque")


@dataclass(frozen=True)
class SideLimits:
    """Pathologic limits of one leg (None = no limit). Angles [rad], rates [rad/s],
    torques [N m].

    Attributes:
        swing_rate_limit: |theta_dot_N| <= limit while this leg swings (spasticity).
        swing_angle_limits: (lo, hi) of theta_N while this leg swings.
        hip_angle_limits: (lo, hi) of theta_N - theta_S while this leg swings.
        stance_angle_limits: (lo, hi) of theta_S while this leg is the stance leg.
        ankle_torque_limit: |tau_A| <= limit while this leg is the stance leg.
        hip_torque_limit: |tau_H| <= limit while this leg swings.
    """

    swing_rate_limit: float | None = None
    swing_angle_limits: tuple[float, float] | None = None
    hip_angle_limits: tuple[float, float] | None = None
    stance_angle_limits: tuple[float, float] | None = None
    ankle_torque_limit: float | None = None
    hip_torque_limit: float | None = None

    def __post_init__(self) -> None:
        check_positive_or_none(self, ("swing_rate_limit", "ankle_torque_limit", "hip_torque_limit"))
        check_ranges_or_none(self, ("swing_angle_limits", "hip_angle_limits", "stance_angle_limits"))


@dataclass(frozen=True)
class StrideOptions:
    """Options of ``optimize_stride``.

    Attributes:
        intervals: N per phase (>= 4).
        objective: "effort" (eq. 13) or "effort_per_length" (eq. 14, per stride length).
        objective_form: "sum" over torque samples (paper) or "integral" over time.
        seed: when ``initial`` is None: "passive" (walker.stride.find_stride_cycle;
            falls back to "paper_small" when there is no passive stride cycle),
            "paper_small" or "paper_large" (walker.spacetime._linear_seed, both phases).
        max_step_period, min_step_period: bounds on each phase's period [s]; None =
            2 pi sqrt(L/g) and 0.05 sqrt(L/g) (mean leg length).
        min_step_lead: swing-foot lead at strike [m]; None = 0.01 L.
        guard_margin: lead beyond which the swing foot must not be below the slope,
            as a fraction of the swing leg's length [-]. 0 (default) is the
            equal-leg guard of walker.spacetime; a positive margin lets the foot
            graze the slope just ahead of the stance foot, which the forward check
            then rejects (measured: equal legs on level ground at 0.3 m/s).
        swing_clearance: least height of the swing foot above the slope in
            mid-swing, as a fraction of the swing leg's length [-], required as
            c 4 s (1 - s) tanh(lead / (0.05 L_N)) at phase fraction s (zero at both
            strikes and while the foot is behind). 0 = none. The cheap gaits of the
            compass walker skim the slope: with equal legs at 0.3 m/s on level
            ground a 2 mm clearance raises eq. 14 from 0.32 to 38.
        min_strike_rate: the strike function (model.strike_function) must be
            falling at least this fast at each strike [rad/s]. A tangential
            touchdown (rate 0) is cheap and the optimizer finds it, but it is not
            robust (a perturbation misses the floor) and, for a longer swing leg
            whose foot comes up through the slope after the mid-swing scuff, it is
            the foot emerging, not a strike.
        speed: target stride speed, stride length / stride period [m/s], or None.
        stride_period: fixed T0 + T1 [s], or None.
        left, right: SideLimits of each leg.
        early_strike_guard: see the module docstring.
        staged: homotopy on the step periods (module docstring).
        tol, max_iter, verbose: IPOPT settings: 0 < tol <= 1, max_iter in
            [0, 10000].
        max_solve_time: wall-time limit of each IPOPT call [s] (ipopt
            max_wall_time), in (0, 3600].

    Invalid values (intervals outside [4, 400], tol <= 0, ...) are a ValueError
    naming the field, at construction.
    """

    intervals: int = 40
    objective: str = "effort"
    objective_form: str = "sum"
    seed: str = "passive"
    max_step_period: float | None = None
    min_step_period: float | None = None
    min_step_lead: float | None = None
    guard_margin: float = 0.0
    swing_clearance: float = 0.0
    min_strike_rate: float = 0.1
    speed: float | None = None
    stride_period: float | None = None
    left: SideLimits = SideLimits()
    right: SideLimits = SideLimits()
    early_strike_guard: bool = True
    staged: bool = True
    tol: float = 1e-10
    max_iter: int = 1000
    max_solve_time: float = 300.0
    verbose: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (("objective", OBJECTIVES), ("objective_form", OBJECTIVE_FORMS), ("seed", SEEDS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"StrideOptions.{name} must be one of {list(allowed)}, got {getattr(self, name)!r}")
        check_intervals(self)
        check_ipopt_settings(self)
        check_positive_or_none(self, ("max_step_period", "min_step_period", "min_step_lead", "speed", "stride_period"))
        if not (math.isfinite(self.min_strike_rate) and self.min_strike_rate >= 0.0):
            raise ValueError(f"StrideOptions.min_strike_rate must be >= 0 [rad/s], got {self.min_strike_rate!r}")
        if not 0.0 <= self.swing_clearance < 0.1:
            raise ValueError(f"StrideOptions.swing_clearance must be in [0, 0.1), got {self.swing_clearance!r}")
        if not 0.0 <= self.guard_margin < 1.0:
            raise ValueError(f"StrideOptions.guard_margin must be in [0, 1), got {self.guard_margin!r}")

    def side(self, name: str) -> SideLimits:
        """SideLimits of leg ``name`` ("left" or "right")."""
        return self.left if name == "left" else self.right


@dataclass(frozen=True)
class StrideSolution(TwoStepGait):
    """Result of ``optimize_stride``: arrays only. Index k = phase (0: left stance,
    1: right stance).

    Attributes:
        params, slope [rad], options: the problem solved.
        t: (2, N+1) node times of each phase since its strike [s].
        x: (2, N+1, 4) node states [rad, rad, rad/s, rad/s] in each phase's roles.
        u: (2, N+1, 2) node torques (tau_A, tau_H) [N m].
        x_mid, u_mid: (2, N, 4), (2, N, 2) Hermite-Simpson midpoints.
        dt: (2,) time steps [s]. step_periods: (2,) N dt [s].
        step_lengths: (2,) swing-foot lead at each phase's strike [m].
        effort: (2,) each phase's normalized effort (its objective term) [rad^2/s^4].
        torque_rms: (2, 2) RMS of (tau_A, tau_H) per phase [N m].
        success, status, reason: converged and feasible and forward-checked.
        objective, iterations, solve_time [s], build_time [s], stages.
        violations: max violation per constraint group.
        validation_errors: forward-integration errors (see ``validate_stride``).
    """

    params: AsymmetricWalkerParams
    slope: float
    options: StrideOptions
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_mid: np.ndarray
    u_mid: np.ndarray
    dt: np.ndarray
    step_periods: np.ndarray
    step_lengths: np.ndarray
    effort: np.ndarray
    torque_rms: np.ndarray
    success: bool
    status: str
    reason: str
    objective: float
    iterations: int
    solve_time: float
    build_time: float
    violations: dict[str, float]
    stages: tuple[str, ...]
    validation_errors: dict[str, float] = field(default_factory=dict)
    warm: dict[str, np.ndarray] = field(repr=False, default_factory=dict)

    @property
    def stance(self) -> tuple[str, str]:
        """Stance leg of each phase."""
        return STANCE

    def effort_of(self, side: str) -> float:
        """Normalized effort of the step on which leg ``side`` swings [rad^2/s^4]."""
        return float(self.effort[self._step_of_swing(side)])

    def torque_rms_of(self, side: str) -> dict[str, float]:
        """RMS torques [N m] of leg ``side``: its ankle while it is the stance leg,
        and the hip while it swings."""
        return {
            "ankle": float(self.torque_rms[STANCE.index(side), 0]),
            "hip": float(self.torque_rms[self._step_of_swing(side), 1]),
        }

    def asymmetry(self) -> dict[str, float]:
        """Asymmetry metrics: per-side step lengths [m], step periods [s], efforts,
        RMS torques [N m] and symmetry indices 2 (L - R) / (L + R) [-] (an index is
        NaN when both sides are zero)."""

        def si(a: float, b: float) -> float:
            return symmetry_index(a, b) if a + b != 0.0 else math.nan

        out: dict[str, float] = {}
        for s in STANCE:
            out[f"step_length_{s}_m"] = self.step_length_of(s)
            out[f"step_period_{s}_s"] = self.step_period_of(s)
            out[f"effort_{s}"] = self.effort_of(s)
            rms = self.torque_rms_of(s)
            out[f"torque_rms_ankle_{s}_Nm"] = rms["ankle"]
            out[f"torque_rms_hip_{s}_Nm"] = rms["hip"]
        out["step_length_symmetry_index"] = si(self.step_length_of("left"), self.step_length_of("right"))
        out["step_period_symmetry_index"] = si(self.step_period_of("left"), self.step_period_of("right"))
        out["effort_symmetry_index"] = si(self.effort_of("left"), self.effort_of("right"))
        return out

    @property
    def strike_rates(self) -> np.ndarray:
        """(2,) d strike_function / dt at each phase's strike [rad/s] (< 0: the foot
        descends; equal to -options.min_strike_rate when that bound is active)."""
        rate = numeric("strike_rate")
        return np.array(
            [
                float(np.ravel(rate(self.x[k, -1], self.u[k, -1], self.params.vector(self.slope, s)))[0])
                for k, s in enumerate(STANCE)
            ]
        )

    def stance_phase(self, side: str) -> int:
        """Index of the phase in which leg ``side`` ("left" or "right") is the stance leg."""
        return STANCE.index(side)

    def sample(self, k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x (4,) [rad, rad, rad/s, rad/s] in phase k's roles, u (2,) = (tau_A,
        tau_H) [N m]) at time t [s] since phase k's strike: the Hermite-Simpson
        interpolants (cubic states with the model's node derivatives, quadratic
        torques through node, midpoint and node). Outside [0, T_k] the end values
        are held."""
        return hermite_simpson_sample(self.x[k], self._node_rates[k], self.u[k], self.u_mid[k], float(self.dt[k]), t)

    @cached_property
    def _node_rates(self) -> np.ndarray:
        """(2, N+1, 4) model state derivatives at the nodes under the node torques."""
        dyn = numeric("dynamics")
        out = np.empty_like(self.x)
        for k, stance in enumerate(STANCE):
            p = self.params.vector(self.slope, stance)
            out[k] = [dyn(xi, ui, p) for xi, ui in zip(self.x[k], self.u[k])]
        return out

    def torque_schedule(self, k: int) -> PiecewiseTorque:
        """Phase k's torque profile, quadratic through node, midpoint and node."""
        return hermite_simpson_torque(self.u[k], self.u_mid[k], float(self.dt[k]))


# ----------------------------------------------------------------------------- NLP


class _StrideProblem:
    """The NLP for one (N, objective, form); walker and limits are call-time inputs."""

    def __init__(self, N: int, objective: str, form: str) -> None:
        t0 = time.perf_counter()
        m = model()
        self.N = N
        ps = [ca.SX.sym(f"p{k}", N_PARAMS) for k in range(2)]
        guard_on = ca.SX.sym("guard_on", 2)
        equal_legs = ca.SX.sym("equal_legs", 2)
        margin, clearance = ca.SX.sym("guard_margin"), ca.SX.sym("swing_clearance")
        speed_target = ca.SX.sym("speed_target")
        torque_scale = ca.SX.sym("torque_scale")
        P = ca.vertcat(*ps, guard_on, equal_legs, speed_target, torque_scale)
        self.n_p = P.numel()
        Xs, Us, Xcs, Ucs, dts = [], [], [], [], []
        for k in range(2):
            Xs.append(ca.SX.sym(f"X{k}", 4, N + 1))
            Us.append(ca.SX.sym(f"U{k}", 2, N + 1))
            Xcs.append(ca.SX.sym(f"Xc{k}", 4, N))
            Ucs.append(ca.SX.sym(f"Uc{k}", 2, N))
            dts.append(ca.SX.sym(f"dt{k}"))
        w = ca.vertcat(*[ca.vertcat(ca.vec(Xs[k]), ca.vec(Us[k]), ca.vec(Xcs[k]), ca.vec(Ucs[k])) for k in range(2)])
        w = ca.vertcat(w, dts[0], dts[1])
        # Index layout.
        nx, nu, nxc, nuc = 4 * (N + 1), 2 * (N + 1), 4 * N, 2 * N
        per = nx + nu + nxc + nuc
        self.idx = []
        for k in range(2):
            o = k * per
            self.idx.append(
                {
                    "X": o + np.arange(nx).reshape(N + 1, 4),
                    "U": o + nx + np.arange(nu).reshape(N + 1, 2),
                    "Xc": o + nx + nu + np.arange(nxc).reshape(N, 4),
                    "Uc": o + nx + nu + nxc + np.arange(nuc).reshape(N, 2),
                    "dt": 2 * per + k,
                }
            )
        self.n_w = w.numel()

        parts: list[tuple[str, ca.SX]] = []
        dyn_rows, strike_rows, early_rows = [], [], []
        path: dict[str, list] = {name: [] for name in _PATH}
        effort, lengths = [], []
        for k in range(2):
            X, U, Xc, Uc, dt, p = Xs[k], Us[k], Xcs[k], Ucs[k], dts[k], ps[k]
            f = [m.dynamics(X[:, j], U[:, j], p) for j in range(N + 1)]
            for j in range(N):
                fc = m.dynamics(Xc[:, j], Uc[:, j], p)
                dyn_rows.append(X[:, j + 1] - X[:, j] - dt / 6 * (f[j] + 4 * fc + f[j + 1]))
                dyn_rows.append(Xc[:, j] - (X[:, j] + X[:, j + 1]) / 2 - dt / 8 * (f[j] - f[j + 1]))
            xN = X[:, N]
            lead_N = m.swing_foot_ahead(xN, p)
            strike_rows += [m.strike_function(xN, p), lead_N, m.strike_rate(xN, U[:, N], p)]
            lengths.append(lead_N)
            L_N = p[7]
            interior = [X[:, j] for j in range(1, N)] + [Xc[:, j] for j in range(N)]
            # Phase fraction of each interior sample, for the clearance profile 4 s (1 - s).
            frac = [j / N for j in range(1, N)] + [(j + 0.5) / N for j in range(N)]
            for xs, s in zip(interior, frac):
                lead = m.swing_foot_ahead(xs, p) / L_N
                # Required clearance: zero at both strikes, ramped in with the lead
                # (the equal-leg foot is at the slope as it passes the stance foot).
                need = clearance * 4.0 * s * (1.0 - s) * ca.tanh(lead / _CLEARANCE_RAMP)
                h = m.guard(xs, p) / L_N - need
                by_height = h + smooth_behind(lead - margin)
                # Equal legs (no margin, no clearance): walker.spacetime's row in angles;
                # the height form's vanishing gradient where the feet pass costs IPOPT
                # 10-20x the iterations (measured at 3 deg: 379 against 16-36).
                row = equal_legs[k] * equal_leg_guard(xs) + (1 - equal_legs[k]) * by_height
                early_rows.append(row + (1 - guard_on[k]) * 10.0)
            samples_x = [X[:, j] for j in range(N + 1)] + [Xc[:, j] for j in range(N)]
            samples_u = [U[:, j] for j in range(N + 1)] + [Uc[:, j] for j in range(N)]
            path["stance_angle"] += [xs[0] for xs in samples_x]
            path["swing_angle"] += [xs[1] for xs in samples_x]
            path["hip_angle"] += [xs[1] - xs[0] for xs in samples_x]
            path["swing_rate"] += [xs[3] for xs in samples_x]
            path["ankle_torque"] += [us[0] for us in samples_u]
            path["hip_torque"] += [us[1] for us in samples_u]
            un = [us / torque_scale for us in samples_u]
            quad = sum((ca.sumsqr(un[j]) + 4 * ca.sumsqr(un[N + 1 + j]) + ca.sumsqr(un[j + 1])) / 6 for j in range(N))
            effort.append(quad if form == "sum" else dt * quad)
        impact = ca.vertcat(Xs[1][:, 0] - m.impact(Xs[0][:, N], ps[0]), Xs[0][:, 0] - m.impact(Xs[1][:, N], ps[1]))
        stride_length = lengths[0] + lengths[1]
        stride_T = N * (dts[0] + dts[1])
        total = effort[0] + effort[1]
        J = total / stride_length if objective == "effort_per_length" else total
        parts = [
            ("dynamics", ca.vertcat(*dyn_rows)),
            ("impact", impact),
            ("strike", ca.vertcat(*strike_rows)),
            ("early_strike", ca.vertcat(*early_rows)),
        ]
        parts += [(name, ca.vertcat(*path[name])) for name in _PATH]
        parts += [("speed", stride_length / stride_T - speed_target), ("stride_period", stride_T)]
        self.groups: dict[str, slice] = {}
        start = 0
        for name, expr in parts:
            self.groups[name] = slice(start, start + expr.numel())
            start += expr.numel()
        self.n_g = start
        self.n_samples = 2 * N + 1  # path samples per phase
        g = ca.vertcat(*[e for _, e in parts])
        self.nlp = {"x": w, "p": ca.vertcat(P, margin, clearance), "f": J, "g": g}
        self.aux = ca.Function("aux", [w, self.nlp["p"]], [ca.vertcat(*effort), ca.vertcat(*lengths)])
        self._solvers: dict[tuple, ca.Function] = {}
        self.build_time = time.perf_counter() - t0

    def solver(self, tol: float, max_iter: int, verbose: bool, warm: bool, max_time: float) -> ca.Function:
        key = (tol, max_iter, verbose, warm, max_time)
        if key not in self._solvers:
            opts = ipopt_options(tol, max_iter, verbose, warm, max_time)
            t0 = time.perf_counter()
            self._solvers[key] = ca.nlpsol("spacetime_stride", "ipopt", self.nlp, opts)
            self.build_time += time.perf_counter() - t0
        return self._solvers[key]


_PROBLEMS: dict[tuple, _StrideProblem] = {}


def _problem(opts: StrideOptions) -> tuple[_StrideProblem, float]:
    key = (opts.intervals, opts.objective, opts.objective_form)
    if key in _PROBLEMS:
        return _PROBLEMS[key], 0.0
    prob = _StrideProblem(*key)
    _PROBLEMS[key] = prob
    return prob, prob.build_time


def _sym(v: float | None) -> tuple[float, float]:
    return (-math.inf, math.inf) if v is None else (-v, v)


def _bounds(prob: _StrideProblem, walker: AsymmetricWalkerParams, opts: StrideOptions, T_range: tuple[float, float]):
    N, G = prob.N, prob.groups
    lbx, ubx = np.full(prob.n_w, -np.inf), np.full(prob.n_w, np.inf)
    lbg, ubg = np.zeros(prob.n_g), np.zeros(prob.n_g)
    lead = opts.min_step_lead if opts.min_step_lead is not None else 0.01 * walker.leg_length
    ns = prob.n_samples
    for k, stance in enumerate(STANCE):
        ix = prob.idx[k]
        for key in ("X", "Xc"):
            ang = ix[key][:, :2].ravel()
            lbx[ang], ubx[ang] = -_ANGLE_LIMIT, _ANGLE_LIMIT
        lbx[ix["dt"]], ubx[ix["dt"]] = T_range[0] / N, T_range[1] / N
        s = G["strike"].start + 3 * k
        lbg[s + 1], ubg[s + 1] = lead, np.inf
        lbg[s + 2], ubg[s + 2] = -np.inf, -opts.min_strike_rate
        st, sw = opts.side(stance), opts.side(AsymmetricWalkerParams.other(stance))
        limits = {
            "stance_angle": st.stance_angle_limits or (-math.inf, math.inf),
            "ankle_torque": _sym(st.ankle_torque_limit),
            "swing_angle": sw.swing_angle_limits or (-math.inf, math.inf),
            "hip_angle": sw.hip_angle_limits or (-math.inf, math.inf),
            "swing_rate": _sym(sw.swing_rate_limit),
            "hip_torque": _sym(sw.hip_torque_limit),
        }
        for name, (lo, hi) in limits.items():
            rows = slice(G[name].start + k * ns, G[name].start + (k + 1) * ns)
            lbg[rows], ubg[rows] = lo, hi
    lbg[G["early_strike"]], ubg[G["early_strike"]] = 0.0, np.inf
    if opts.speed is None:
        lbg[G["speed"]], ubg[G["speed"]] = -np.inf, np.inf
    if opts.stride_period is None:
        lbg[G["stride_period"]], ubg[G["stride_period"]] = -np.inf, np.inf
    else:
        lbg[G["stride_period"]] = ubg[G["stride_period"]] = opts.stride_period
    return lbx, ubx, lbg, ubg


def _period_bounds(walker: AsymmetricWalkerParams, opts: StrideOptions) -> tuple[float, float]:
    return step_period_bounds(walker.time_scale, opts.min_step_period, opts.max_step_period)


# ------------------------------------------------------------------ seeds


def _phase_grid(walker: AsymmetricWalkerParams, slope: float, x0: np.ndarray, T: float, N: int, stance: str):
    """Passive states (N+1, 4) on the phase's grid from x0 for T [s]."""
    t = np.linspace(0.0, T, N + 1)
    sim = simulate(walker, slope, x0, 1, options=SimulationOptions(max_step_time=1.5 * T), first_stance=stance)
    return np.column_stack([np.interp(t, sim.t, sim.x[:, j]) for j in range(4)])


def _seed(walker: AsymmetricWalkerParams, slope: float, opts: StrideOptions):
    """[(x (N+1, 4), u (N+1, 2), dt)] for both phases, and the seed's name."""
    N = opts.intervals
    if opts.seed == "passive":
        try:
            cyc = find_stride_cycle(walker, slope, first_stance=STANCE[0])
            out = []
            for k in range(2):
                T = float(cyc.step_periods[k])
                out.append((_phase_grid(walker, slope, cyc.states[k], T, N, STANCE[k]), np.zeros((N + 1, 2)), T / N))
            return out, "passive stride cycle"
        except NoLimitCycleError:
            pass
    angle, rate = (30.0, 90.0) if opts.seed == "paper_large" else (1.0, 3.0)
    x, u, dt = _linear_seed(_mean_walker(walker), N, math.radians(angle), math.radians(rate))
    return [(x, u, dt), (x.copy(), u.copy(), dt)], f"linear seed +-{angle:g} deg"


def _vector(prob: _StrideProblem, phases) -> np.ndarray:
    w = np.zeros(prob.n_w)
    for k, (x, u, dt) in enumerate(phases):
        ix = prob.idx[k]
        w[ix["X"].ravel()] = x.ravel()
        w[ix["U"].ravel()] = u.ravel()
        w[ix["Xc"].ravel()] = (0.5 * (x[:-1] + x[1:])).ravel()
        w[ix["Uc"].ravel()] = (0.5 * (u[:-1] + u[1:])).ravel()
        w[ix["dt"]] = dt
    return w


# ------------------------------------------------------------------ solve


def optimize_stride(
    params: AsymmetricWalkerParams | WalkerParams,
    slope: float,
    options: StrideOptions | None = None,
    initial: StrideSolution | GaitSolution | None = None,
) -> StrideSolution:
    """Solve for one periodic stride (left-stance step, then right-stance step) and
    its torques together.

    Args:
        params: the walker; WalkerParams is the walker with equal legs.
        slope: gamma [rad], > 0 downhill.
        options: StrideOptions.
        initial: a StrideSolution to warm-start from (same intervals; states,
            torques and IPOPT multipliers), or a one-step GaitSolution
            (Hermite-Simpson, same intervals) whose step seeds both phases.

    Returns:
        StrideSolution; a solver failure or an invalid step gives success=False
        with a reason, never an exception (an IPOPT call that raises inside
        CasADi comes back as status "Solver_Error" with CasADi's message).

    Raises:
        ValueError: bad input, named in the message: a non-finite slope or one
            beyond +-90 deg, an ``initial`` of another size, inconsistent bounds.

    Work bound: at most four IPOPT calls (two homotopy stages, the final solve
    and a cold retry), each limited to options.max_iter iterations and
    options.max_solve_time seconds, on an NLP of at most 2 x 400 intervals.
    """
    opts = options or StrideOptions()
    if not isinstance(opts, StrideOptions):
        raise TypeError(f"options must be a StrideOptions, got {type(opts).__name__}")
    slope = check_slope(slope)
    walker = as_asymmetric(params)
    prob, build_time = _problem(opts)
    N = opts.intervals
    ps = [walker.vector(slope, s) for s in STANCE]
    guard = [1.0 if opts.early_strike_guard and not ps[k][7] > ps[k][4] * (1 + 1e-12) else 0.0 for k in range(2)]
    plain = opts.guard_margin == 0.0 and opts.swing_clearance == 0.0
    equal = [1.0 if ps[k][7] == ps[k][4] and plain else 0.0 for k in range(2)]
    P = np.r_[
        ps[0], ps[1], guard, equal, opts.speed or 0.0, walker.torque_scale, opts.guard_margin, opts.swing_clearance
    ]
    T_lo, T_hi = _period_bounds(walker, opts)
    stages: list[str] = []
    iterations, solve_time = 0, 0.0
    lam_x0 = lam_g0 = None
    if isinstance(initial, StrideSolution):
        if initial.x.shape[1] != N + 1:
            raise ValueError("initial must use the same number of intervals")
        w0, lam_x0, lam_g0 = initial.warm["x"], initial.warm["lam_x"], initial.warm["lam_g"]
        stages.append("warm start from a StrideSolution")
    elif isinstance(initial, GaitSolution):
        if initial.intervals != N or initial.options.transcription != "hermite_simpson":
            raise ValueError("initial GaitSolution must be Hermite-Simpson with the same intervals")
        w0 = _vector(prob, [(initial.x, initial.u, initial.dt)] * 2)
        for k in range(2):
            w0[prob.idx[k]["Xc"].ravel()] = initial.x_mid.ravel()
            w0[prob.idx[k]["Uc"].ravel()] = initial.u_mid.ravel()
        stages.append("seed: one-step GaitSolution")
    else:
        phases, name = _seed(walker, slope, opts)
        phases = [(x, u, float(np.clip(dt, T_lo / N, T_hi / N))) for x, u, dt in phases]
        w0 = _vector(prob, phases)
        stages.append(f"seed: {name}")

    def run(w_init, lam_x, lam_g, T_range, label):
        nonlocal iterations, solve_time, build_time
        lbx, ubx, lbg, ubg = _bounds(prob, walker, opts, T_range)
        before = prob.build_time
        solver = prob.solver(opts.tol, opts.max_iter, opts.verbose, lam_x is not None, opts.max_solve_time)
        build_time += prob.build_time - before
        args = {"x0": np.clip(w_init, lbx, ubx), "p": P, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        if lam_x is not None:
            args.update({"lam_x0": lam_x, "lam_g0": lam_g})
        t0 = time.perf_counter()
        try:
            res = solver(**args)
            stats = solver.stats()
        except RuntimeError as err:  # an error CasADi raises instead of a status
            res, stats = solver_error(err, args["x0"], prob.n_g)
        solve_time += time.perf_counter() - t0
        iterations += int(stats.get("iter_count", 0))
        stages.append(f"{label}: T_k in [{T_range[0]:.4g}, {T_range[1]:.4g}] s, {stats.get('return_status')}")
        return res, stats, (lbx, ubx, lbg, ubg)

    half = max(_swing_half_period(_mean_walker(walker)), 0.0)
    if opts.staged and lam_x0 is None and T_lo < half < T_hi:
        T_fix = min(1.2 * half, T_hi)
        for label, T_range in (("stage 0 (T fixed)", (T_fix, T_fix)), ("stage 1 (T >= half period)", (half, T_hi))):
            if opts.stride_period is not None and label.startswith("stage 0"):
                continue  # a fixed stride period and fixed step periods may conflict
            res, stats, _ = run(w0, lam_x0, lam_g0, T_range, label)
            if stats.get("success"):
                w0 = np.array(res["x"]).ravel()
                lam_x0, lam_g0 = np.array(res["lam_x"]).ravel(), np.array(res["lam_g"]).ravel()
                for k in range(2):
                    lam_x0[prob.idx[k]["dt"]] = 0.0
    res, stats, bnds = run(w0, lam_x0, lam_g0, (T_lo, T_hi), "final")
    if not stats.get("success") and lam_x0 is not None:
        res, stats, bnds = run(w0, None, None, (T_lo, T_hi), "final, cold retry")
    sol = _solution(prob, walker, slope, opts, P, res, stats, bnds, iterations, solve_time, build_time, stages)
    if sol.success:
        ok, errors, why = validate_stride(sol)
        sol = replace(sol, validation_errors=errors)
        if not ok:
            sol = replace(sol, success=False, status="Invalid_Step", reason=f"IPOPT converged, but {why}")
    return sol


def _solution(prob, walker, slope, opts, P, res, stats, bnds, iterations, solve_time, build_time, stages):
    N = prob.N
    w = np.array(res["x"]).ravel()
    g = np.array(res["g"]).ravel()
    viol = constraint_violations(prob.groups, w, g, bnds)
    x = np.stack([w[prob.idx[k]["X"]] for k in range(2)])
    u = np.stack([w[prob.idx[k]["U"]] for k in range(2)])
    xm = np.stack([w[prob.idx[k]["Xc"]] for k in range(2)])
    um = np.stack([w[prob.idx[k]["Uc"]] for k in range(2)])
    dt = np.array([w[prob.idx[k]["dt"]] for k in range(2)])
    effort, lengths = (np.array(v).ravel() for v in prob.aux(w, P))
    # RMS per phase by Simpson quadrature of the node and midpoint torques.
    rms = np.zeros((2, 2))
    for k in range(2):
        wq, samples = simpson_samples(u[k], um[k])
        rms[k] = np.sqrt(wq @ samples**2 / wq.sum())
    finite = bool(np.all(np.isfinite(w))) and math.isfinite(float(res["f"]))
    success = bool(stats.get("success")) and max(viol.values()) < 1e-6 and finite
    status = str(stats.get("return_status"))
    reason = ""
    if stats.get("error"):
        reason = f"IPOPT: {status}: {stats['error']}"
    elif not success:
        worst = max(viol, key=viol.get)
        reason = f"IPOPT: {status}" + (
            f"; largest violation {viol[worst]:.3g} in '{worst}'" if viol[worst] > 1e-6 else ""
        )
    return StrideSolution(
        params=walker,
        slope=slope,
        options=opts,
        t=dt[:, None] * np.arange(N + 1)[None, :],
        x=x,
        u=u,
        x_mid=xm,
        u_mid=um,
        dt=dt,
        step_periods=N * dt,
        step_lengths=lengths,
        effort=effort,
        torque_rms=rms,
        success=success,
        status=status,
        reason=reason,
        objective=float(res["f"]),
        iterations=iterations,
        solve_time=solve_time,
        build_time=build_time,
        violations=viol,
        stages=tuple(stages),
        warm={"x": w, "lam_x": np.array(res["lam_x"]).ravel(), "lam_g": np.array(res["lam_g"]).ravel()},
    )


def validate_stride(sol: StrideSolution, tol: float = 0.02) -> tuple[bool, dict[str, float], str]:
    """Forward-integrate each phase with walker.simulate (n_steps=1, its own
    stance leg and PiecewiseTorque), from the optimizer's first node.

    Returns (ok, errors, reason). errors: per phase k, ``strike_time_error_k``
    (strike time - T_k [s]) and ``end_state_error_k`` (max |post-impact state -
    next phase's first node| [rad, rad/s]). ok: every phase strikes within
    tol T_k of its last node (not early) and the errors are finite.

    Never raises for a bad solution: non-finite arrays, a step period beyond
    simulate's bound or an integrator failure give ok=False with a reason.
    """
    errors: dict[str, float] = {}
    arrays = (sol.x, sol.u, sol.x_mid, sol.u_mid, sol.dt)
    if not (all(np.all(np.isfinite(a)) for a in arrays) and np.all(sol.step_periods > 0.0)):
        nan = {f"{name}_{k}": math.nan for k in range(2) for name in ("strike_time_error", "end_state_error")}
        return False, {**nan, "impact_link": math.nan}, "the solution is not finite: nothing to integrate"
    reasons = []
    for k, stance in enumerate(STANCE):
        T = float(sol.step_periods[k])
        try:
            sim = simulate(
                sol.params,
                sol.slope,
                sol.x[k, 0],
                1,
                torque=sol.torque_schedule(k),
                options=SimulationOptions(max_step_time=3.0 * T),
                first_stance=stance,
            )
        except ValueError as err:  # 3 T beyond simulate's bound on the step time
            errors[f"strike_time_error_{k}"] = math.nan
            errors[f"end_state_error_{k}"] = math.inf
            reasons.append(f"phase {k} ({stance} stance) cannot be integrated: {err}")
            continue
        if not sim.ok:
            errors[f"strike_time_error_{k}"] = math.nan
            errors[f"end_state_error_{k}"] = math.inf
            reasons.append(f"phase {k} ({stance} stance) does not strike: {sim.reason}")
            continue
        t_strike = float(sim.strike_times[0])
        errors[f"strike_time_error_{k}"] = t_strike - T
        errors[f"end_state_error_{k}"] = float(np.max(np.abs(sim.post_impact_states[1] - sol.x[1 - k, 0])))
        if abs(t_strike - T) > tol * T:
            reasons.append(f"phase {k} ({stance} stance) strikes at {t_strike:.4f} s, not at its last node {T:.4f} s")
    # Numerical check of the impact links with the compiled model.
    impact = numeric("impact")
    ps = [sol.params.vector(sol.slope, s) for s in STANCE]
    errors["impact_link"] = float(max(np.max(np.abs(sol.x[1 - k, 0] - impact(sol.x[k, -1], ps[k]))) for k in range(2)))
    return not reasons, errors, "; ".join(reasons)
