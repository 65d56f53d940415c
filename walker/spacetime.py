"""Space-time constraints optimizer: the whole gait of n steps and its torques solved together.

This is the paper's "Constrained Trajectory Search Model" (Witkin & Kass's
space-time constraints applied to the compass gait), transcribed for CasADi + IPOPT
with the one symbolic model of walker.model, for a gait of n steps (walker.gait's
conventions): n = 1 is the symmetric one-step gait of the paper, n = 2 a stride
(unequal legs, per-side limits, a period-2 gait), n = 4 a period-4 gait, ...

Phases. Step k = 0 .. n-1 is a phase with the stance leg stance[k] (alternating
from ``first_stance``, walker.gait.stances) and its own parameter vector
p_k = walker.vector(slope, stance[k]). Each phase is discretized on N equal
intervals of its own free time step dt_k (step period T_k = N dt_k); the decision
variables are the states, the torques u = (tau_A, tau_H) and the dt_k. The phases
are linked by the impact maps of their own legs (paper eq. 4, legs swapped, rates
from angular momentum), periodic after n steps:

    X_{k+1}[0] = Delta(X_k[N], p_k),    X_0[0] = Delta(X_{n-1}[N], p_{n-1}).

Transcriptions (``GaitOptions.transcription``), each for every n:

* ``"paper"``: angles at the N + 1 nodes only; rates and accelerations are central
  finite differences of the angles (what the paper's eqs. 11-12 intend; their
  printed matrices have typos), one-sided second-order differences at the two end
  nodes; the equations of motion hold at the interior nodes. Second order.
* ``"trapezoidal"``: trapezoidal collocation on x = (theta, rate) with node
  torques. Second order.
* ``"hermite_simpson"`` (default): separated Hermite-Simpson collocation with
  midpoint states and torques. Fourth order in the states.

Foot strike at the last node of each phase: model.strike_function = 0, the swing
foot ahead by at least ``min_step_lead`` (default 0.01 L), and the foot descending,
d strike_function / dt <= -``min_strike_rate`` (model.strike_rate; a tangential
touchdown is cheap but not robust, and for a longer swing leg it is the foot
emerging after the mid-swing scuff, not a strike). Joint angles within +-90 deg.

Early strike (DESIGN.md, Known pitfalls). Constraining the strike only at the last
node admits a zero-torque periodic orbit (T = 0.58 s at 3 deg) whose swing foot
passes the stance foot below the ground and emerges ahead mid-step; by the strike
rule that is a foot strike, so the orbit is not a step. The formulation therefore
keeps the swing foot out of the ground once it is ahead, at every interior node and
midpoint of every phase, with one of two rows:

* equal legs, no ``guard_margin`` and no ``swing_clearance``: in angles. With
  sigma = (theta_S + theta_N) / 2 and delta = (theta_N - theta_S) / 2 the foot is
  ahead when delta > 0 and then above the ground when sigma >= 0, so the row is
  sigma + (sqrt(delta^2 + eps^2) - delta) / 2 >= 0, a smooth form of "delta <= 0 or
  sigma >= 0" (behind the stance foot it allows the scuff). It is written in angles
  because the invalid orbit's penetration is only 0.07 mm while its sigma is
  -0.6 deg; the height form below costs IPOPT 10-20x the iterations there
  (measured at 3 deg: 379 against 16-36).
* otherwise: in the swing foot's lead a and height h (model.swing_foot_ahead,
  model.guard) of the phase's own legs, h / L_N - need + (sqrt(d^2 + eps^2) - d) / 2
  >= 0 with d = (a - margin) / L_N (once the foot is ahead by more than the margin,
  a fraction ``guard_margin`` of L_N, it is not below the slope) and the required
  mid-swing clearance need = c 4 s (1 - s) tanh(a / (0.05 L_N)) at phase fraction s
  (c = ``swing_clearance``; zero at both strikes and while the foot is behind). For
  equal legs h / L ~ 2 sigma delta and a / L ~ 2 delta: the angle row up to the margin.

For a swing leg LONGER than the stance leg the foot is below the slope when it
passes the stance foot (depth ~ (L_N - L_S) cos theta, 3 cm for a 3 % discrepancy)
and stays below until well ahead (theta_N >~ acos(L_S cos theta_S / L_N), ~14 deg at
3 %): the mid-swing scuff, which walker.simulate ignores. Either row would exclude
every gait there, so the guard is OFF in such a phase; the strike-rate row keeps the
last node a downward crossing, and ``validate`` (forward integration with
walker.simulate's strike rule) rejects a solution that strikes early.

The solve is staged (a homotopy on the step periods; the paper notes that a free dt
makes the search nonlinear): every step period fixed at 1.2 swing half periods (near
a long step's natural period), then bounded below by the half period (a long step
ends after the swing leg has peaked), then released, each stage warm-started from
the last one that converged (the release is skipped when no lower bound binds at the
last stage's optimum, which is then the final problem's: _released_optimum). The
same rule serves every n (measured on the test cases and the committed baselines,
the report of issue 13); the stage with fixed step periods is skipped when the total
period is fixed (the two could conflict).
``validate`` re-checks every solution by forward integration and rejects one that
strikes before the last node of a phase.

Objectives (torques normalized by M_H L^2 with the mean leg length, rad/s^2, as in
the paper's note), summed over the phases:

* ``"effort"``: paper eq. 13, sum of squared torques;
* ``"effort_per_length"``: eq. 14, the same divided by the gait's length, the sum
  of its step lengths: 2 L sin(theta_S+) of each step for equal legs (eq. 15), else
  the swing foot's lead at the strike (the two agree on the feasible set). On level
  ground eq. 14 alone collapses to a zero-length step; give ``speed`` or a fixed
  ``period``.

With dt free, a sum over the torque samples (``objective_form="sum"``, the paper's
eq. 13 as written, and the default) and a time integral (``"integral"``) are
different objectives: the integral also rewards short steps. Both use the
transcription's quadrature weights (the sum is the integral divided by dt), so that
the Hermite-Simpson midpoint torques are not favoured over the node torques.

Limits. The flat limits of GaitOptions act on every phase. Per-side limits
(``GaitOptions.left`` / ``right``, SideLimits) act on the phase in which that leg
plays the role: swing-rate, swing-angle, hip-angle (theta_N - theta_S) and
hip-torque limits on the phase where the leg swings (tau_H drives the swing leg);
stance-angle and ankle-torque limits on the phase where it is the stance leg. A
side's limit is its SideLimits value if set, else the flat limit of the same name.

The default upper bound on each step period is 2 pi sqrt(L/g), one full swing of a
pendulum of the leg's length: the paper bounds dt so that "the total swing period
[is] less than 2 pi" (in units of sqrt(L/g)), so the swing leg cannot swing back
and forth several times within one step.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cache, cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from walker import compiled
from walker.gait import Gait, NoLimitCycleError, _mean_walker, _step_vectors, _swing_half_period, find_gait, stances
from walker.model import NumericFunction, model, numeric
from walker.params import LEGS, N_PARAMS, AsymmetricWalkerParams, WalkerParams, as_asymmetric
from walker.simulate import (
    GRAZE_DEPTH,
    MAX_STEP_TIME_FACTOR,
    PiecewiseTorque,
    SimulationOptions,
    _abnormal,
    _grid_values,
    check_slope,
    flow,
    integrator_message,
    raise_if_interrupt,
    simulate,
)
from walker.stability import FORMS as STABILITY_FORMS
from walker.stability import (
    INTERVAL_VARIABLES,
    RHO_MIN,
    STEIN_DIAG,
    interval_sensitivity_functions,
    interval_variables,
    jury_rows,
    lower_triangular,
    map_jacobian,
    sensitivity_rows,
    sorted_eigenvalues,
    stein_seed,
    step_jacobian,
    tril_indices,
)
from walker.step_map import integrate_step
from walker.step_map import step_jacobian as map_step_jacobian
from walker.stride import TwoStepGait, symmetry_index

TRANSCRIPTIONS = ("paper", "trapezoidal", "hermite_simpson")
OBJECTIVES = ("effort", "effort_per_length")
OBJECTIVE_FORMS = ("sum", "integral")
SEEDS = ("paper_small", "paper_large", "passive")
STRATEGIES = ("auto", "single")
SOLVERS = ("ipopt", "fatrop", "auto")
# Constraint groups reported in GaitSolution.violations (and .active for the
# pathologic/user ones).
PATH_GROUPS = ("stance_angle", "swing_angle", "hip_angle", "swing_rate", "ankle_torque", "hip_torque")
# Every constraint group of an NLP, in the order of its rows (a group may be empty).
# A solution's warm start records its group sizes in this order ("layout"), so that
# its multipliers can start a problem whose rows differ (_warm_lam_g).
GROUP_ORDER = ("dynamics", "impact", "strike", "early_strike", "crossing", *PATH_GROUPS, "speed", "stride_period",
               "sensitivity", "stability", "strike_torque_rate", "torque_rate", "transient_gain")
_EARLY_STRIKE_EPS = 1e-4  # [rad] smoothing of the early-strike guard where the feet pass
_ANGLE_LIMIT = math.pi / 2  # +-90 deg joint-angle bounds (paper)
_CLEARANCE_RAMP = 0.05  # [-] swing-foot lead / L_N over which the clearance ramps in
CROSSING_CURVATURE = 30.0  # [-] kappa of the legs-cross-once row (_crossing_row)
SKIM_MARGIN = 1e-3  # [rad] sigma the swing foot must reach once ahead (_skim_margin)
SKIM_RAMP = 0.02  # [rad] delta over which SKIM_MARGIN ramps in after the feet pass
BOUND_MARGIN = 1e-4  # [-] relative margin of the NLP's rho inside the requested bound (_optimize_stable)
_EFFORT_FLOOR = 1e-9  # effort objective below which a gait is torque-free: no effort ratio (NaN)
MAX_STEPS = 16  # n beyond the period-8 gait of the cascade is refused (NLP size grows with n N)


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


# Plausibility bounds of the options in rad and rad/s, so that a value meant in
# degrees (GaitOptions(swing_rate_limit=50) for 50 deg/s) is refused instead of read
# as a limit that never acts (issue 17).
# - Rates: a compass walker's leg rates scale with sqrt(g/L), and its gaits stay
#   near it: 3.1 rad/s for L = 1 m (measured, December 2026: the largest |rate| of
#   the optimized eq. 13 gaits is 1.4 rad/s at 1 deg downhill, 2.0 at 3 deg, 3.1 at
#   8 deg, 2.1 for the eq. 14 gait 2 deg uphill). A person's swinging thigh peaks
#   near 5 rad/s walking and 12 rad/s sprinting. Above 20 rad/s (1146 deg/s) a limit
#   acts on no walker with legs longer than g / 20^2 = 2.5 cm: not a walking gait.
#   The same bound holds min_strike_rate, the rate of the foot's elevation angle
#   seen from the stance foot, a combination of the leg rates.
# - Angles: the NLP bounds theta_S and theta_N to +-pi/2 (_ANGLE_LIMIT, the paper;
#   beyond it the leg points above the horizontal), so a stance- or swing-angle
#   limit outside [-pi/2, pi/2] never acts, and the inter-leg angle
#   theta_N - theta_S lies in [-pi, pi].
# experiments/config.py holds the same bounds in degrees (a test keeps them equal).
MAX_PLAUSIBLE_RATE = 20.0  # [rad/s]
PLAUSIBLE_ANGLE_BOUNDS = {  # [rad], |lo| and |hi| of a (lo, hi) limit
    "stance_angle_limits": math.pi / 2,
    "swing_angle_limits": math.pi / 2,
    "hip_angle_limits": math.pi,
}


def check_plausible_rates(owner: object, names: Sequence[str]) -> None:
    """ValueError naming ``Owner.name``, its value in rad/s and deg/s, when a named
    rate field (already checked to be a number or None) exceeds MAX_PLAUSIBLE_RATE
    [rad/s]; it suggests math.radians when the value is plausible in deg/s."""
    for name in names:
        v = getattr(owner, name)
        if v is None or v <= MAX_PLAUSIBLE_RATE:
            continue
        hint = (f": did you mean degrees? use math.radians({v:g})" if math.radians(v) <= MAX_PLAUSIBLE_RATE
                else "")
        raise ValueError(
            f"{type(owner).__name__}.{name} = {v:g} rad/s ({math.degrees(v):.0f}°/s){hint} (rates are in rad/s; "
            f"above {MAX_PLAUSIBLE_RATE:g} rad/s ({math.degrees(MAX_PLAUSIBLE_RATE):.0f}°/s) it is not a walking gait)"
        )


def check_plausible_angles(owner: object, names: Sequence[str]) -> None:
    """ValueError naming ``Owner.name``, its value in rad and degrees, when a named
    (lo, hi) angle range (already checked to be ordered or None) reaches beyond
    PLAUSIBLE_ANGLE_BOUNDS[name] [rad]; it suggests math.radians when the range is
    plausible in degrees."""
    for name in names:
        v = getattr(owner, name)
        bound = PLAUSIBLE_ANGLE_BOUNDS[name]
        if v is None or max(abs(v[0]), abs(v[1])) <= bound:
            continue
        lo, hi = v
        hint = (f": did you mean degrees? use (math.radians({lo:g}), math.radians({hi:g}))"
                if max(abs(math.radians(lo)), abs(math.radians(hi))) <= bound else "")
        raise ValueError(
            f"{type(owner).__name__}.{name} = ({lo:g}, {hi:g}) rad ({math.degrees(lo):.0f}°, {math.degrees(hi):.0f}°)"
            f"{hint} (angles are in rad; a limit beyond ±{bound:.4g} rad (±{math.degrees(bound):.0f}°) is not a "
            f"walking gait)"
        )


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


def group_layout(groups: dict[str, slice]) -> np.ndarray:
    """The number of rows of each group of GROUP_ORDER (0: absent), floats (n_groups,)."""
    return np.array([groups[g].stop - groups[g].start if g in groups else 0 for g in GROUP_ORDER], dtype=float)


def _warm_lam_g(groups: dict[str, slice], n_g: int, warm: dict) -> np.ndarray:
    """Constraint multipliers (n_g,) for a problem with these groups, from a warm
    start's: group by group where the sizes agree (zero elsewhere: a row the warm
    start's problem did not have), or its leading n_g entries if it records no
    layout (a stability problem extends its base problem's rows)."""
    lam = np.asarray(warm["lam_g"], dtype=float)
    layout = warm.get("layout")
    out = np.zeros(n_g)
    if layout is None:
        out[: min(n_g, lam.size)] = lam[:n_g]
        return out
    start = 0
    for name, size in zip(GROUP_ORDER, np.asarray(layout, dtype=int)):
        sl = groups.get(name)
        if sl is not None and sl.stop - sl.start == size:
            out[sl] = lam[start:start + size]
        start += size
    return out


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


def _crossing_row(x: ca.SX, p: ca.SX) -> ca.SX:
    """The legs-cross-once row (>= 0) at a sample x of the swing: q'/omega + kappa q^2,
    q = lead / L_N (walker.model.swing_foot_ahead), omega = sqrt(g / L_N), kappa =
    CROSSING_CURVATURE. Near the feet passing (q ~ 0) it requires the swing foot to
    move forwards relative to the stance foot, so it cannot pass back behind it; away
    from it, it leaves the swing leg free (at q = 0.3, about a 17 deg step, it allows
    q'/omega down to -2.7, 8.5 rad/s of retraction at L = 1 m). Held at the samples,
    it still rules out a return between two of them: that needs |q'| / omega >=
    4 / (kappa (omega dt)^2), above 20 at the grid's widest sample spacing (omega dt
    0.08). validate's _back_crossing checks the rule on the forward integration."""
    lead = model().swing_foot_ahead(x, p)
    L_N, g = p[7], p[1]
    rate = ca.dot(ca.gradient(lead, x)[:2], x[2:4]) / L_N
    q = lead / L_N
    return rate / ca.sqrt(g / L_N) + CROSSING_CURVATURE * q**2


def _skim_margin(x: ca.SX, s: float) -> ca.SX:
    """The equal-leg guard's margin in a limited problem at phase fraction s in (0, 1):
    SKIM_MARGIN 4 s (1 - s) tanh(delta+ / SKIM_RAMP), delta+ the smooth positive part
    of delta = (theta_N - theta_S) / 2. Zero as the feet pass and at both strikes (the
    clearance profile of the unequal-leg guard), it asks sigma >= 1e-3 rad in mid-step
    once the legs are a few degrees apart (the foot 2 L sin(sigma) sin(delta) above the
    slope: 35 um at delta = 1 deg, 0.1 mm at 3 deg, for L = 1 m). The phase factor
    keeps it off the strikes, where sigma goes to 0. Without the margin the slow steps
    of a tight swing-rate limit skim the slope at sigma ~ 0 for 0.1 s after the pass
    and dip micrometres below it between two samples: a graze by walker.simulate's
    rule, but a strike for MuJoCo's spheres, which arm the foot once it is above the
    slope (2 deg, eq. 13, 40 deg/s: 3.3 deg RMS tracking; with 3e-4 or 1e-4 rad still
    3.2 deg, with 1e-3 0.0016 deg). A passive gait leaves the pass with sigma' / delta'
    ~ 0.3, far above the 0.05 the ramp asks. It costs effort where a gait passes with
    sigma ~ 0: the 4 deg, 120 deg/s short step 0.0059 -> 0.0063."""
    delta = (x[1] - x[0]) / 2
    ahead = (ca.sqrt(delta**2 + _EARLY_STRIKE_EPS**2) + delta) / 2
    return SKIM_MARGIN * 4.0 * s * (1.0 - s) * ca.tanh(ahead / SKIM_RAMP)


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


def _powers(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tau**2, tau**3) element by element with Python's float power (libm pow), the
    operation hermite_simpson_sample applies to a scalar: numpy's vectorized power
    may use another pow kernel (SIMD) whose last bit differs, and the open-loop
    replay of an unstable gait amplifies a 1e-16 change into another fall step."""
    values = tau.tolist()
    return np.array([v**2 for v in values]), np.array([v**3 for v in values])


def hermite_simpson_samples(
    x: np.ndarray, xdot: np.ndarray, u: np.ndarray, u_mid: np.ndarray, h: float, ts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """hermite_simpson_sample at many times ts (m,) [s]: (x (m, 4), u (m, 2)), equal
    bit for bit to the scalar calls (the same IEEE operations in the same order,
    element by element; tests/test_replay.py checks it), for the replay's control
    tables."""
    N = len(x) - 1
    s = np.minimum(np.maximum(np.asarray(ts, dtype=float), 0.0), N * h)
    # numpy's float floor division is CPython's algorithm (fmod, then the quotient
    # rounded), so k is the scalar's min(int(s // h), N - 1); s >= 0 here
    k = np.minimum(np.floor_divide(s, h).astype(np.int64), N - 1)
    tau = (s - k * h) / h
    t2, t3 = _powers(tau)
    h00, h10 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + tau
    h01, h11 = -2 * t3 + 3 * t2, t3 - t2
    col = np.newaxis
    xs = h00[:, col] * x[k] + (h10 * h)[:, col] * xdot[k] + h01[:, col] * x[k + 1] + (h11 * h)[:, col] * xdot[k + 1]
    us = (
        (2 * (tau - 0.5) * (tau - 1))[:, col] * u[k]
        - (4 * tau * (tau - 1))[:, col] * u_mid[k]
        + (2 * tau * (tau - 0.5))[:, col] * u[k + 1]
    )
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
class StabilityOptions:
    """Open-loop stability of the optimized gait (walker.stability): a bound on, or
    the minimum of, the spectral radius rho of the n-step map's Jacobian under the
    feedforward torques alone.

    The feedforward convention (DESIGN.md): each step's torque is a function of the
    time since its strike, held at its final value after the planned step period;
    validate() and the MuJoCo open-loop replay use the same. The Jacobian is the
    transcription's own (flow sensitivities of the collocation equations, the
    saltation projection at the strike, the impact map's Jacobian), not finite
    differences. The post-impact map's structural zero does not count.

    Attributes:
        max_multiplier: rho: every multiplier |lambda| <= rho, in [0.01, 10]; with
            ``minimize`` an upper cap on rho (None = 10).
        minimize: find the smallest feasible rho (a descent of warm-started bound
            solves, then a bisection to 1 %; optimize_gait's ``_optimize_stable``)
            with the least effort there, instead of the least effort under a bound.
        effort_budget: with ``minimize``, an upper bound on the effort objective
            (eq. 13 or 14, the value GaitSolution.objective reports without a
            stability option), > 0, or None: a rho whose least effort exceeds it
            counts as infeasible.
        max_torque_rate: |d tau / dt| <= this [N m/s] for both torques, at the
            start, middle and end of every interval; None = 0.1 M_H g L / sqrt(L/g)
            (30.7 N m/s for the default walker; the unconstrained 2 deg uphill
            eq. 14 gait peaks at 25.6 N m/s); math.inf = no bound. Without it the
            optimizer buys stability with a torque step of ~500 N m/s in the
            last interval, where a perturbed strike lands: the map's derivative
            is then right (its rho is 0.8) but its linear range is below 0.5 deg,
            and from 0.5 deg off the walk settles on another attractor (measured,
            the report of issue 14). Also, in the stability problem the torque's
            rate at each strike is zero, so that the held torque continues it
            smoothly (C1): without this row the central differences of
            validate() and the NLP's multiplier differ by 2e-3, with it by 1e-7.
        max_gain: an upper bound on the Frobenius norm of the n-step map's Jacobian
            in the scaled state (angles, rates x sqrt(L/g)), >= 1, or None. The
            spectral radius bounds the decay over many steps, not the growth over
            one: the rho <= 0.8 stride of a 3 % shorter leg has a norm of 116 (the
            2 deg uphill gait 11.5, the 3 deg downhill rho <= 0.3 gait 4.3), so
            MuJoCo's 1e-4 per-step noise grows to 1e-2 in a stride and it falls.
        form: "jury" (default) or "stein", the constraint's form (walker.stability).
        steps: with a fixed bound below the unconstrained gait's rho, the bound is
            approached in this many warm-started solves (geometric in rho), >= 1.

    Invalid values are a ValueError naming the field.
    """

    max_multiplier: float | None = None
    minimize: bool = False
    effort_budget: float | None = None
    max_torque_rate: float | None = None
    max_gain: float | None = None
    form: str = "jury"
    steps: int = 3

    def __post_init__(self) -> None:
        r = self.max_multiplier
        if r is not None and not (isinstance(r, (int, float)) and not isinstance(r, bool)
                                  and RHO_MIN <= r <= 10.0):
            raise ValueError(f"StabilityOptions.max_multiplier must be in [{RHO_MIN}, 10] or None, got {r!r}")
        if not isinstance(self.minimize, bool):
            raise ValueError(f"StabilityOptions.minimize must be a bool, got {self.minimize!r}")
        if r is None and not self.minimize:
            raise ValueError("StabilityOptions needs max_multiplier (a bound) or minimize=True")
        b = self.effort_budget
        if b is not None and not (isinstance(b, (int, float)) and math.isfinite(b) and b > 0):
            raise ValueError(f"StabilityOptions.effort_budget must be a number > 0 or None, got {b!r}")
        if b is not None and not self.minimize:
            raise ValueError("StabilityOptions.effort_budget needs minimize=True (with a bound on rho the effort "
                             "is the objective)")
        q = self.max_torque_rate
        if q is not None and not (isinstance(q, (int, float)) and not isinstance(q, bool) and q > 0):
            raise ValueError(f"StabilityOptions.max_torque_rate must be a number > 0 [N m/s] (math.inf: none) or "
                             f"None, got {q!r}")
        gmax = self.max_gain
        if gmax is not None and not (isinstance(gmax, (int, float)) and not isinstance(gmax, bool) and gmax >= 1.0):
            raise ValueError(f"StabilityOptions.max_gain must be a number >= 1 or None, got {gmax!r}")
        if self.form not in STABILITY_FORMS:
            raise ValueError(f"StabilityOptions.form must be one of {list(STABILITY_FORMS)}, got {self.form!r}")
        if isinstance(self.steps, bool) or not isinstance(self.steps, int) or not 1 <= self.steps <= 20:
            raise ValueError(f"StabilityOptions.steps must be an integer in [1, 20], got {self.steps!r}")


_SIDE_FIELDS = (
    "swing_rate_limit",
    "swing_angle_limits",
    "hip_angle_limits",
    "stance_angle_limits",
    "ankle_torque_limit",
    "hip_torque_limit",
)


@dataclass(frozen=True)
class SideLimits:
    """Pathologic limits of one leg (None = the flat GaitOptions limit of the same
    name). Angles [rad], rates [rad/s], torques [N m]; rates above 20 rad/s and
    angles beyond the GaitOptions bounds are refused as values in degrees.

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
        check_plausible_rates(self, ("swing_rate_limit",))
        check_plausible_angles(self, ("swing_angle_limits", "hip_angle_limits", "stance_angle_limits"))


@dataclass(frozen=True)
class GaitOptions:
    """Options of ``optimize_gait``. Angles in rad, rates in rad/s, torques in N m.

    Attributes:
        transcription: "paper", "trapezoidal" or "hermite_simpson".
        intervals: N, number of time intervals of each step (>= 4).
        objective: "effort" (eq. 13) or "effort_per_length" (eq. 14, per the gait's length).
        objective_form: "sum" over the torque samples (paper) or "integral" over time.
        seed: initial guess when ``initial`` is None: "paper_small" (linear from
            +-1 deg with -+3 deg/s, every step), "paper_large" (+-30 deg, -+90 deg/s)
            or "passive" (walker.gait.find_gait with n steps at this slope; for equal
            legs that is the period-one gait repeated n times). Where a downhill slope
            has no passive gait of n steps (unequal legs past the end of their leg
            homotopy) "passive" falls back to "paper_small"; on a level or uphill
            slope, where no passive gait can exist, it is a ValueError.
        max_step_period: upper bound on each step period T_k [s]; None = 2 pi sqrt(L/g).
        min_step_period: lower bound on each T_k [s]; None = 0.05 sqrt(L/g).
        min_step_lead: the swing foot must be at least this far ahead at each strike
            [m]; None = 0.01 L (rules out the trivial zero-length step).
        swing_rate_limit: |theta_dot_N| <= limit [rad/s] (hamstring spasticity), in
            (0, 20], or None; above 20 rad/s it is refused as a value in degrees
            (MAX_PLAUSIBLE_RATE: use math.radians).
        stance_angle_limits, swing_angle_limits, hip_angle_limits: (lo, hi) ranges of
            theta_S, theta_N and theta_N - theta_S [rad], or None; within +-pi/2
            (stance, swing) and +-pi (hip), else refused as degrees
            (PLAUSIBLE_ANGLE_BOUNDS).
        ankle_torque_limit, hip_torque_limit: |tau| <= limit, or None.
        step_period: fixed T_k of every step [s], or None (free).
        period: fixed total period T_0 + .. + T_{n-1} [s] (for n = 2 the stride
            period), or None (free).
        speed: target mean speed, total length / total period [m/s], or None.
        guard_margin: lead beyond which the swing foot must not be below the slope,
            as a fraction of the swing leg's length [-], in [0, 1). 0 (default) is
            the equal-leg guard in angles; a positive margin lets the foot graze the
            slope just ahead of the stance foot, which ``validate`` then rejects
            (measured: equal legs on level ground at 0.3 m/s).
        swing_clearance: least height of the swing foot above the slope in
            mid-swing, as a fraction of the swing leg's length [-], in [0, 0.1),
            required as c 4 s (1 - s) tanh(lead / (0.05 L_N)) at phase fraction s.
            0 = none. The cheap gaits of the compass walker skim the slope: with
            equal legs at 0.3 m/s on level ground a 2 mm clearance raises eq. 14
            from 0.32 to 38.
        min_strike_rate: the strike function (model.strike_function) must be
            falling at least this fast at each strike [rad/s], in [0, 20], or None: 0.1
            for n >= 2, no bound for one step. The one-step default keeps the
            paper's one-step problem and results as they were (measured, December
            2026): with 0.1, eq. 14 on level ground from either paper seed is no
            longer the shuffle that strikes early (Invalid_Step) but a valid 1.09
            deg shuffle with eq. 14 = 2.5e-5; even with 0, IPOPT needs 832
            iterations instead of 43 to detect an infeasible request (T = 0.1 s,
            torques <= 0.01 N m at 3 deg).
        left, right: SideLimits of each leg, or None; a side's limit is its
            SideLimits value where set, else the flat limit of the same name. With
            an odd number of steps the two sides must resolve to the same limits
            (a one-step gait is every step of both legs).
        stability: StabilityOptions (a bound on, or the minimum of, the open-loop
            spectral radius under the feedforward torques), or None. Needs the
            Hermite-Simpson or trapezoidal transcription. The solve first finds the
            gait without it (its objective is GaitSolution.unconstrained_objective,
            "the price of stability" is the ratio), then adds it.
        early_strike_guard: keep the swing foot out of the ground once it is ahead
            (see the module docstring). Turn off only to reproduce the pitfall.
        crossing_rules: the NLP's legs-cross-once rows (_crossing_row) and, for
            equal legs, the skim margin of the guard (_skim_margin): None (default)
            holds them when a pathologic limit is set, where tight limits otherwise
            reach shuffles and skimming steps; True or False forces them. They
            raise a limited gait's cost where they bind (6% of the tiny effort of
            the 4 deg, 120 deg/s short step; 0.7% at 3 deg, +-20 deg), so a
            comparison without the limits should set True.
        staged: the homotopy on the step periods (module docstring).
        strategy: "auto" (default) or "single". "single" is one solve from
            ``seed``. "auto" is that solve and, when a pathologic limit is set (a
            swing-rate, angle or torque limit, flat or per side) or that solve
            fails, also: continuation in the limits from the unconstrained gait
            (tightened in CONTINUATION_STEPS steps, warm-started), past the limit
            and back (OVERSHOOT), the longest step (the period fixed at its bound,
            then free, from the cheapest gait so far); unless two of these reach the
            least objective (to 1e-6 relative), solves from the other seeds; the
            forward-checked success with the least objective wins. With a limit
            set, the NLP also holds the legs-cross-once rows and the skim margin
            (crossing_rules). When none
            succeeds and the default step-period bound (max_step_period None) is
            binding, it is relaxed to 1.5 x 2 pi sqrt(L/g) once, and the result
            says so. GaitSolution.strategy and .attempts report what was done.
        tol: IPOPT tolerance, in (0, 1]. max_iter: IPOPT iteration limit, in
            [0, 10000].
        max_solve_time: wall-time limit of each IPOPT call [s] (ipopt
            max_wall_time), in (0, 3600]; beyond it the solve fails with
            Maximum_WallTime_Exceeded.
        verbose: let IPOPT print.
        solver: "ipopt" (default), "fatrop" or "auto". "fatrop" solves the
            stage-wise form of the NLP (walker.stagewise) with fatrop where that
            form exists (one step, Hermite-Simpson or trapezoidal, no stability
            rows, no total-period row) and with IPOPT elsewhere; "auto" is that,
            and a fatrop call that fails is repeated with IPOPT. Both solve the
            same NLP (its rows, bounds and scaling), from the same start; fatrop
            has no wall-time limit (max_solve_time acts on IPOPT only) and checks
            no signals while it runs. Measured (benchmarks/bench_solver.py,
            December 2026): the same gaits to 1e-10, and fatrop's iterations are
            cheaper (its linear algebra about 40 % of IPOPT's), but it needs more
            of them (26 against 21 on the default solve, 2.3x in the spasticity
            continuation), because CasADi's fatrop interface takes no initial
            multipliers and every warm start is primal only: not faster.

    Invalid values (an unknown choice, intervals outside [4, 400], tol <= 0, a rate
    or angle implausible in rad/s or rad, ...) are a ValueError naming the field, at
    construction.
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
    period: float | None = None
    guard_margin: float = 0.0
    swing_clearance: float = 0.0
    min_strike_rate: float | None = None
    left: SideLimits | None = None
    right: SideLimits | None = None
    stability: StabilityOptions | None = None
    early_strike_guard: bool = True
    crossing_rules: bool | None = None
    staged: bool = True
    strategy: str = "auto"
    tol: float = 1e-10
    max_iter: int = 1000
    max_solve_time: float = 300.0
    verbose: bool = False
    solver: str = "ipopt"

    def __post_init__(self) -> None:
        def choice(name: str, allowed: Sequence[str]) -> None:
            if getattr(self, name) not in allowed:
                raise ValueError(f"GaitOptions.{name} must be one of {list(allowed)}, got {getattr(self, name)!r}")

        choice("transcription", TRANSCRIPTIONS)
        choice("objective", OBJECTIVES)
        choice("objective_form", OBJECTIVE_FORMS)
        choice("seed", SEEDS)
        choice("strategy", STRATEGIES)
        choice("solver", SOLVERS)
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
                "period",
                "speed",
                "min_step_lead",
            ),
        )
        check_ranges_or_none(self, ("stance_angle_limits", "swing_angle_limits", "hip_angle_limits"))
        r = self.min_strike_rate
        if r is not None and not (isinstance(r, (int, float)) and math.isfinite(r) and r >= 0.0):
            raise ValueError(f"GaitOptions.min_strike_rate must be >= 0 [rad/s] or None, got {r!r}")
        check_plausible_rates(self, ("swing_rate_limit", "min_strike_rate"))
        check_plausible_angles(self, ("stance_angle_limits", "swing_angle_limits", "hip_angle_limits"))
        if not 0.0 <= self.swing_clearance < 0.1:
            raise ValueError(f"GaitOptions.swing_clearance must be in [0, 0.1), got {self.swing_clearance!r}")
        if not 0.0 <= self.guard_margin < 1.0:
            raise ValueError(f"GaitOptions.guard_margin must be in [0, 1), got {self.guard_margin!r}")
        if self.crossing_rules not in (None, True, False):
            raise ValueError(f"GaitOptions.crossing_rules must be True, False or None, got {self.crossing_rules!r}")
        if self.stability is not None and not isinstance(self.stability, StabilityOptions):
            raise ValueError(f"GaitOptions.stability must be a StabilityOptions or None, got "
                             f"{type(self.stability).__name__}")
        if self.stability is not None and self.transcription == "paper":
            raise ValueError("GaitOptions.stability needs transcription 'hermite_simpson' or 'trapezoidal': the "
                             "paper's finite-difference scheme has no one-step flow to differentiate")
        for name in ("left", "right"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, SideLimits):
                raise ValueError(f"GaitOptions.{name} must be a SideLimits or None, got {type(v).__name__}")

    def side(self, name: str) -> SideLimits:
        """The limits that act on leg ``name`` ("left" or "right"): its SideLimits
        value where set, else the flat limit of the same name."""
        own = self.left if name == "left" else self.right
        return SideLimits(
            **{f: getattr(own, f) if own is not None and getattr(own, f) is not None else getattr(self, f)
               for f in _SIDE_FIELDS}
        )


def _phase_limits(options: GaitOptions, stance: str) -> dict[str, tuple[float, float] | None]:
    """(lo, hi) of each path group in a phase whose stance leg is ``stance``: the
    stance leg's stance-angle and ankle-torque limits, the swing leg's swing-rate,
    swing-angle, hip-angle and hip-torque limits (None = no limit)."""
    st, sw = options.side(stance), options.side(AsymmetricWalkerParams.other(stance))
    return {
        "stance_angle": st.stance_angle_limits,
        "swing_angle": sw.swing_angle_limits,
        "hip_angle": sw.hip_angle_limits,
        "swing_rate": _sym(sw.swing_rate_limit),
        "ankle_torque": _sym(st.ankle_torque_limit),
        "hip_torque": _sym(sw.hip_torque_limit),
    }


def max_torque_rate(stability: StabilityOptions, walker) -> float:
    """The torque-rate bound of a stability solve [N m/s]: the option, or 0.1 M_H g
    L / sqrt(L/g) = 0.1 torque_scale / time_scale^3."""
    if stability.max_torque_rate is not None:
        return float(stability.max_torque_rate)
    return 0.1 * walker.torque_scale / walker.time_scale**3


def _sym(limit: float | None) -> tuple[float, float] | None:
    return None if limit is None else (-limit, limit)


@dataclass(frozen=True)
class StabilityReport:
    """The stability part of a GaitSolution solved with GaitOptions.stability.

    Attributes:
        bound: the requested bound on rho (StabilityOptions.max_multiplier), or None.
        rho: the NLP's rho variable at the solution (the bound when fixed; the
            minimum found when minimized).
        multipliers: (4,) complex eigenvalues of the NLP's own n-step map Jacobian
            (from its sensitivity variables at the solution), by decreasing modulus.
        max_multiplier: max |multipliers|.
        unconstrained_objective: the objective of the same problem without the
            stability rows (the solve's first stage), NaN if it failed.
        unconstrained_max_multiplier: that gait's max |multiplier|.
        effort: the effort objective at the solution (eq. 13 or 14, as
            unconstrained_objective).
        effort_ratio: effort / unconstrained_objective, "the price of stability";
            NaN when the unconstrained gait is torque-free (objective < 1e-9, a
            passive downhill gait): then ``effort`` itself is the price.
        rho_dual: the Lagrange multiplier of the fixed rho (bound mode): d effort /
            d rho at the bound, negative when a tighter bound costs effort; NaN
            when minimizing.
        path: the rho bounds of the successful warm-started solves, in order.
        infeasible_below: with ``minimize``, the least bound tried that failed
            (the smallest feasible rho lies in [it, rho]); NaN otherwise.
    """

    bound: float | None
    rho: float
    multipliers: np.ndarray
    max_multiplier: float
    unconstrained_objective: float
    unconstrained_max_multiplier: float
    effort: float
    effort_ratio: float
    rho_dual: float
    path: tuple[float, ...]
    infeasible_below: float = math.nan

    def metrics(self, prefix: str = "opt/stability") -> dict[str, float]:
        """DESIGN.md names: max_multiplier (the NLP's own), bound, effort_ratio; and
        rho, unconstrained_objective, unconstrained_max_multiplier, rho_dual."""
        return {
            f"{prefix}/max_multiplier": float(self.max_multiplier),
            f"{prefix}/bound": float(self.bound) if self.bound is not None else math.nan,
            f"{prefix}/rho": float(self.rho),
            f"{prefix}/effort_ratio": float(self.effort_ratio),
            f"{prefix}/unconstrained_objective": float(self.unconstrained_objective),
            f"{prefix}/unconstrained_max_multiplier": float(self.unconstrained_max_multiplier),
            f"{prefix}/rho_dual": float(self.rho_dual),
            f"{prefix}/infeasible_below": float(self.infeasible_below),
        }


@dataclass(frozen=True)
class GaitSolution(TwoStepGait):
    """Result of ``optimize_gait``: arrays only, never solver objects. The leading
    axis is the step k = 0 .. n-1 (the phase; its stance leg is stance[k]).

    Attributes:
        params: the walker (WalkerParams for equal legs, else AsymmetricWalkerParams).
        slope [rad], options: the problem solved.
        stance: (n,) stance leg of each step, "left"/"right", alternating.
        t: (n, N+1) node times since each step's strike [s].
        x: (n, N+1, 4) node states [rad, rad, rad/s, rad/s] in each step's roles.
        u: (n, N+1, 2) node torques (tau_A, tau_H) [N m].
        x_mid, u_mid: (n, N, 4), (n, N, 2) interval midpoints (Hermite-Simpson),
            else (n, 0, 4), (n, 0, 2).
        dt: (n,) time steps [s]. step_periods: (n,) N dt [s] (the paper's "stride
            period" for one step).
        step_lengths: (n,) swing-foot lead at each strike [m] (2 L sin(theta_S+)
            for equal legs, paper eq. 15, its "stride length").
        effort: (n,) each step's normalized effort, its term of the objective
            before the division by the length of eq. 14 [rad^2/s^4 per sample, or
            rad^2/s^3 for the integral form].
        torque_rms: (n, 2) RMS of (tau_A, tau_H) over each step [N m], by the
            transcription's quadrature.
        success: IPOPT converged to a point that satisfies every constraint, and
            its forward integration is a valid gait.
        status: IPOPT's return status (or "Invalid_Step"). reason: readable
            explanation when not success.
        objective: objective value at the solution.
        iterations: IPOPT iterations (all stages). solve_time: wall time of the
            solves [s]. build_time: wall time spent building the NLP this call [s].
        violations: max violation per constraint group (dynamics, impact, strike,
            early_strike, bounds and each path group).
        active: for each pathologic / user constraint that was set, whether it is
            active (at its bound) in some step at the solution; also
            max_step_period and min_step_lead (a step at the shortest lead
            allowed: the degenerate shuffle).
        stages: the seed and the solve stages (of the solve that produced it).
        strategy: which strategy of GaitOptions.strategy produced it, e.g. "one solve from the
            passive limit cycle" or "continuation in swing_rate_limit (4 steps)
            from the unconstrained gait"; attempts: every solve tried, with its
            status and objective ("auto" strategy).
        warm: the solver's primal and dual point ("x", "lam_x", "lam_g", flat
            arrays of the NLP's sizes), for ``GaitOptions``'s warm start of a
            neighbouring problem; empty when the solve produced none.
        stability: a StabilityReport when GaitOptions.stability was set, else None.
    """

    params: WalkerParams | AsymmetricWalkerParams
    slope: float
    options: GaitOptions
    stance: tuple[str, ...]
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
    active: dict[str, bool]
    stages: tuple[str, ...]
    warm: dict[str, np.ndarray] = field(repr=False, default_factory=dict)  # x, lam_x, lam_g for warm starts
    stability: StabilityReport | None = None
    strategy: str = ""
    attempts: tuple[str, ...] = ()

    @cached_property
    def multipliers(self) -> np.ndarray:
        """(4,) complex eigenvalues of the transcription's n-step map Jacobian under
        the feedforward torques (walker.stability.map_jacobian, from the solution's
        arrays), by decreasing modulus; NaN for the paper's scheme or a non-finite
        solution. For a stability solve, StabilityReport.multipliers are the NLP's
        own (from its sensitivity variables)."""
        arrays = (self.x, self.u, self.x_mid, self.u_mid, self.dt)
        if self.options.transcription == "paper" or not all(np.all(np.isfinite(a)) for a in arrays):
            return np.full(4, np.nan + 0j)
        J, _, _ = map_jacobian(self.options.transcription, *arrays, self._vectors)
        return sorted_eigenvalues(J)

    @property
    def max_multiplier(self) -> float:
        """max |multipliers| (the spectral radius of the open-loop n-step map; NaN
        where not computable)."""
        return float(np.max(np.abs(self.multipliers)))

    @property
    def steps(self) -> int:
        """n, the number of steps after which the gait repeats."""
        return len(self.stance)

    @property
    def intervals(self) -> int:
        """N, the intervals of each step."""
        return self.t.shape[1] - 1

    @property
    def period(self) -> float:
        """Total period, the sum of the step periods [s]."""
        return float(np.sum(self.step_periods))

    def _one(self, name: str) -> int:
        if self.steps != 1:
            raise ValueError(f"GaitSolution.{name} is for a one-step gait; this one has {self.steps} steps "
                             f"(use the per-step arrays)")
        return 0

    @property
    def step_period(self) -> float:
        """T [s] of a one-step gait (the paper's "stride period"); ValueError for n > 1."""
        return float(self.step_periods[self._one("step_period")])

    @property
    def step_length(self) -> float:
        """Step length [m] of a one-step gait (paper eq. 15, its "stride length");
        ValueError for n > 1."""
        return float(self.step_lengths[self._one("step_length")])

    @property
    def u_normalized(self) -> np.ndarray:
        """(n, N+1, 2) torques / (M_H L^2) [rad/s^2]."""
        return self.u / self.params.torque_scale

    @property
    def torque_rms_normalized(self) -> np.ndarray:
        """(2,) RMS over the whole gait of (tau_A, tau_H) / (M_H L^2) [rad/s^2]:
        each step's quadrature RMS, weighted by its duration."""
        rms = self.torque_rms / self.params.torque_scale
        return np.sqrt(self.step_periods @ rms**2 / self.period)

    @property
    def max_defect(self) -> float:
        """Largest dynamics or impact residual reported by the NLP."""
        return max(self.violations.get("dynamics", math.inf), self.violations.get("impact", math.inf))

    @property
    def strike_rates(self) -> np.ndarray:
        """(n,) d strike_function / dt at each strike [rad/s] (< 0: the foot
        descends; -min_strike_rate(options, n) where that bound is active)."""
        rate = numeric("strike_rate")
        return np.array([float(np.ravel(rate(self.x[k, -1], self.u[k, -1], p))[0])
                         for k, p in enumerate(self._vectors)])

    # ------------------------------------------------------------- per-side views (a stride, n = 2)

    def stance_phase(self, side: str) -> int:
        """Index of the first step in which leg ``side`` is the stance leg."""
        return self.stance.index(side)

    def effort_of(self, side: str) -> float:
        """Normalized effort of the (first) step on which leg ``side`` swings."""
        return float(self.effort[self._step_of_swing(side)])

    def torque_rms_of(self, side: str) -> dict[str, float]:
        """RMS torques [N m] of leg ``side``: its ankle while it is the stance leg,
        and the hip while it swings (the first such steps)."""
        return {
            "ankle": float(self.torque_rms[self.stance.index(side), 0]),
            "hip": float(self.torque_rms[self._step_of_swing(side), 1]),
        }

    def asymmetry(self) -> dict[str, float]:
        """Asymmetry metrics of a stride (n = 2): per-side step lengths [m], step
        periods [s], efforts, RMS torques [N m] and symmetry indices 2 (L - R) /
        (L + R) [-] (an index is NaN when both sides are zero)."""
        if self.steps != 2:
            raise ValueError(f"asymmetry() is for a stride of two steps; this gait has {self.steps}")

        def si(a: float, b: float) -> float:
            return symmetry_index(a, b) if a + b != 0.0 else math.nan

        out: dict[str, float] = {}
        for s in ("left", "right"):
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

    # ------------------------------------------------------------- interpolation

    @cached_property
    def _vectors(self) -> tuple[np.ndarray, ...]:
        """Parameter vector (N_PARAMS,) of each step, its own stance leg."""
        return _step_vectors(self.params, self.slope, self.stance)

    @cached_property
    def _node_rates(self) -> np.ndarray:
        """(n, N+1, 4) model state derivatives at the nodes under the node torques
        (for a paper solution, whose states are angles plus finite-difference rates,
        the same model derivative is the Hermite slope)."""
        dyn = numeric("dynamics")
        return np.array([[dyn(xi, ui, p) for xi, ui in zip(self.x[k], self.u[k])] for k, p in enumerate(self._vectors)])

    def sample(self, k: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x (4,) in step k's roles, u (2,) [N m]) at time t [s] since step k's
        strike, interpolated as the transcription implies: Hermite-Simpson, cubic
        states and quadratic torques per interval; trapezoidal, quadratic states and
        linear torques; paper, cubic Hermite states through the node angles and
        rates, linear torques. Outside [0, T_k] the end values are held."""
        N, h = self.intervals, float(self.dt[k])
        x, f, u = self.x[k], self._node_rates[k], self.u[k]
        if self.options.transcription == "hermite_simpson":
            return hermite_simpson_sample(x, f, u, self.u_mid[k], h, t)
        s = min(max(float(t), 0.0), N * h)
        j = min(int(s // h), N - 1)
        tau = (s - j * h) / h  # in [0, 1]
        us = (1 - tau) * u[j] + tau * u[j + 1]
        if self.options.transcription == "trapezoidal":
            return x[j] + h * (f[j] * tau + 0.5 * (f[j + 1] - f[j]) * tau**2), us
        # paper: cubic Hermite on [0, 1] with end slopes h f.
        h00, h10 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau
        h01, h11 = -2 * tau**3 + 3 * tau**2, tau**3 - tau**2
        return h00 * x[j] + h10 * h * f[j] + h01 * x[j + 1] + h11 * h * f[j + 1], us

    def sample_many(self, k: int, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """sample(k, t) for every t of ts (m,) [s]: (x (m, 4), u (m, 2)), bit for bit
        the scalar samples; vectorized for Hermite-Simpson (the replay's control
        tables), a loop otherwise."""
        if self.options.transcription == "hermite_simpson":
            return hermite_simpson_samples(self.x[k], self._node_rates[k], self.u[k], self.u_mid[k],
                                           float(self.dt[k]), ts)
        rows = [self.sample(k, t) for t in np.asarray(ts, dtype=float).tolist()]
        return np.array([r[0] for r in rows]).reshape(-1, 4), np.array([r[1] for r in rows]).reshape(-1, 2)

    def torque_schedule(self, k: int) -> PiecewiseTorque:
        """Step k's torque profile as sample() interpolates it (quadratic pieces
        through node, midpoint and node for Hermite-Simpson, linear otherwise)."""
        h = float(self.dt[k])
        if self.options.transcription == "hermite_simpson":
            return hermite_simpson_torque(self.u[k], self.u_mid[k], h)
        u0, u1 = self.u[k, :-1], self.u[k, 1:]
        return PiecewiseTorque(h=h, coeffs=np.stack([u0, (u1 - u0) / h], axis=1))

    def metrics(self) -> dict[str, float | str | bool]:
        """DESIGN.md metric names under opt/ (torques normalized, rad/s^2). For
        n > 1 step_period_s and step_length_m are the means over the steps, and
        each step has its own under opt/step_<k>/."""
        rms = self.torque_rms_normalized
        n = self.steps
        m: dict[str, float | str | bool] = {
            "opt/success": bool(self.success),
            "opt/status": self.status,
            "opt/iterations": int(self.iterations),
            "opt/solve_time_s": float(self.solve_time),
            "opt/objective": float(self.objective),
            "opt/step_period_s": self.period / n,
            "opt/step_length_m": float(np.mean(self.step_lengths)),
            "opt/speed_m_s": float(self.speed),
            "opt/step_angle_deg": float(np.rad2deg(self.x[0, 0, 0])),
            "opt/torque_rms_ankle": float(rms[0]),
            "opt/torque_rms_hip": float(rms[1]),
            "opt/max_defect": float(self.max_defect),
            "opt/max_swing_rate_deg_s": float(np.rad2deg(np.max(np.abs(self.x[..., 3])))),
            "opt/strategy": self.strategy,
        }
        if n > 1:
            m["opt/steps"] = n
            for k in range(n):
                m[f"opt/step_{k}/step_period_s"] = float(self.step_periods[k])
                m[f"opt/step_{k}/step_length_m"] = float(self.step_lengths[k])
                m[f"opt/step_{k}/theta_s_deg"] = float(np.rad2deg(self.x[k, 0, 0]))
        return m


# ----------------------------------------------------------------------------- NLP


@dataclass(frozen=True)
class _Phase:
    """One step's part of the NLP: its symbols and expressions and, relative to the
    phase's offset in w, the indices of its variables (-1 for the paper scheme's
    derived rates)."""

    w: ca.SX  # the phase's variables (without dt)
    X: ca.SX  # (4, N+1) node states
    U: ca.SX  # (2, N+1) node torques
    Xc: ca.SX  # (4, N) midpoint states (Hermite-Simpson) or (4, 0)
    Uc: ca.SX  # (2, N) or (2, 0)
    dynamics: ca.SX  # the transcription's defect rows
    quad: ca.SX  # quadrature of |u / torque_scale|^2 in units of dt
    idx: dict[str, np.ndarray]  # X (N+1, 4), U (N+1, 2), Xc (N, 4) or (0, 4), Uc


def _phase(transcription: str, N: int, p: ca.SX, dt: ca.SX, torque_scale: ca.SX, k: int) -> _Phase:
    """The transcription of one step on N intervals of dt with parameter vector p."""
    m = model()
    no_mid = (ca.SX(4, 0), ca.SX(2, 0), np.zeros((0, 4), dtype=int), np.zeros((0, 2), dtype=int))
    if transcription == "paper":
        Q = ca.SX.sym(f"Q{k}", 2, N + 1)
        U = ca.SX.sym(f"U{k}", 2, N + 1)
        w = ca.vertcat(ca.vec(Q), ca.vec(U))
        V = ca.SX.zeros(2, N + 1)
        A = ca.SX.zeros(2, N + 1)
        for j in range(1, N):
            V[:, j] = (Q[:, j + 1] - Q[:, j - 1]) / (2 * dt)
            A[:, j] = (Q[:, j + 1] - 2 * Q[:, j] + Q[:, j - 1]) / dt**2
        V[:, 0] = (-3 * Q[:, 0] + 4 * Q[:, 1] - Q[:, 2]) / (2 * dt)
        V[:, N] = (3 * Q[:, N] - 4 * Q[:, N - 1] + Q[:, N - 2]) / (2 * dt)
        X = ca.vertcat(Q, V)
        Xc, Uc, idx_Xc, idx_Uc = no_mid
        B = m.input_map()["B"]
        dynamics = ca.vertcat(
            *[m.mass_matrix(Q[:, j], p) @ A[:, j] + m.bias(Q[:, j], V[:, j], p) - B @ U[:, j] for j in range(1, N)]
        )
        nq = 2 * (N + 1)
        idx_X = np.full((N + 1, 4), -1)
        idx_X[:, :2] = np.arange(nq).reshape(N + 1, 2)
        idx_U = nq + np.arange(2 * (N + 1)).reshape(N + 1, 2)
    else:
        X = ca.SX.sym(f"X{k}", 4, N + 1)
        U = ca.SX.sym(f"U{k}", 2, N + 1)
        nx, nu = 4 * (N + 1), 2 * (N + 1)
        idx_X = np.arange(nx).reshape(N + 1, 4)
        idx_U = nx + np.arange(nu).reshape(N + 1, 2)
        f = [m.dynamics(X[:, j], U[:, j], p) for j in range(N + 1)]
        if transcription == "trapezoidal":
            Xc, Uc, idx_Xc, idx_Uc = no_mid
            w = ca.vertcat(ca.vec(X), ca.vec(U))
            dynamics = ca.vertcat(*[X[:, j + 1] - X[:, j] - dt / 2 * (f[j] + f[j + 1]) for j in range(N)])
        else:
            Xc = ca.SX.sym(f"Xc{k}", 4, N)
            Uc = ca.SX.sym(f"Uc{k}", 2, N)
            w = ca.vertcat(ca.vec(X), ca.vec(U), ca.vec(Xc), ca.vec(Uc))
            idx_Xc = nx + nu + np.arange(4 * N).reshape(N, 4)
            idx_Uc = nx + nu + 4 * N + np.arange(2 * N).reshape(N, 2)
            rows = []
            for j in range(N):
                fc = m.dynamics(Xc[:, j], Uc[:, j], p)
                rows.append(X[:, j + 1] - X[:, j] - dt / 6 * (f[j] + 4 * fc + f[j + 1]))
                rows.append(Xc[:, j] - (X[:, j] + X[:, j + 1]) / 2 - dt / 8 * (f[j] - f[j + 1]))
            dynamics = ca.vertcat(*rows)
    # The transcription's quadrature of |u|^2 in units of dt: Simpson weights
    # (1, 4, 1) / 6 per interval for Hermite-Simpson, (1, 1) / 2 for the trapezoid,
    # and equal node weights for the paper's scheme (its eq. 13). Weighting the
    # midpoint torques as the dynamics do matters: with equal weights the midpoints
    # are 4x as effective per unit of cost, and the torques zig-zag.
    un = [U[:, j] / torque_scale for j in range(N + 1)]
    if transcription == "hermite_simpson":
        uc = [Uc[:, j] / torque_scale for j in range(N)]
        quad = sum((ca.sumsqr(un[j]) + 4 * ca.sumsqr(uc[j]) + ca.sumsqr(un[j + 1])) / 6 for j in range(N))
    elif transcription == "trapezoidal":
        quad = sum((ca.sumsqr(un[j]) + ca.sumsqr(un[j + 1])) / 2 for j in range(N))
    else:
        quad = sum(ca.sumsqr(un[j]) for j in range(N + 1))
    return _Phase(w, X, U, Xc, Uc, dynamics, quad, {"X": idx_X, "U": idx_U, "Xc": idx_Xc, "Uc": idx_Uc})


@dataclass(frozen=True)
class _Key:
    """What fixes an NLP's structure: the slope and the limits are call-time inputs,
    so one build serves every slope and limit. Rows whose bounds would be infinite
    are left out (a free row still changes IPOPT's linear algebra: the strike-rate
    row, free, slowed an infeasibility detection from 43 to 832 iterations).

    equal: per step, the walker's legs are equal (the step length for eq. 14 is then
    2 L sin(theta_S+), eq. 15, else the swing foot's lead at the strike). angle: per
    step, the early-strike row in angles (equal legs, no margin, no clearance), else
    in the foot's height. strike_rate: the strike-rate rows are there. period: the
    total-period row is there.
    """

    transcription: str
    intervals: int
    steps: int
    objective: str
    form: str
    equal: tuple[bool, ...]
    angle: tuple[bool, ...]
    strike_rate: bool
    period: bool
    stability: str | None = None  # the bound's form (walker.stability.FORMS), or None: no stability rows
    gain: bool = False  # the transient-gain row (StabilityOptions.max_gain)
    crossing: bool = False  # the legs-cross-once rows (a pathologic limit is set: _crossing_row)
    # The PATH_GROUPS whose rows are there: those with a limit on some side. IPOPT
    # carries a free row in its KKT system all the same: without the 6 (2N + 1) free
    # rows, MUMPS takes half the time on the default problem (14 -> 7 ms in its first
    # stage; benchmarks/bench_compiled.py).
    limits: tuple[str, ...] = ()


class _Problem:
    """A built NLP for one _Key.

    Decision vector w = (phase 0's variables, .., phase n-1's, dt_0 .. dt_{n-1}).
    Parameters P = (p_0 .. p_{n-1}, guard_on (n), speed_target, torque_scale,
    guard_margin, swing_clearance): guard_on = 0 relaxes a phase's early-strike rows
    (a longer swing leg, or the pitfall reproduction).
    """

    def __init__(self, key: _Key) -> None:
        t0 = time.perf_counter()
        m = model()
        transcription, N, n, objective, form = key.transcription, key.intervals, key.steps, key.objective, key.form
        self.transcription, self.N, self.steps = transcription, N, n
        self.strike_rows = 3 if key.strike_rate else 2  # strike function, lead[, strike rate] per step
        ps = [ca.SX.sym(f"p{k}", N_PARAMS) for k in range(n)]
        guard_on = ca.SX.sym("guard_on", n)
        speed_target, torque_scale = ca.SX.sym("speed_target"), ca.SX.sym("torque_scale")
        margin, clearance = ca.SX.sym("guard_margin"), ca.SX.sym("swing_clearance")
        P = ca.vertcat(*ps, guard_on, speed_target, torque_scale, margin, clearance)
        dts = [ca.SX.sym(f"dt{k}") for k in range(n)]
        phases = [_phase(transcription, N, ps[k], dts[k], torque_scale, k) for k in range(n)]
        offset = 0
        self.idx: list[dict[str, np.ndarray | int]] = []
        n_phase_vars = sum(ph.w.numel() for ph in phases)
        for k, ph in enumerate(phases):
            shifted = {key: np.where(a >= 0, a + offset, -1) for key, a in ph.idx.items()}
            self.idx.append({**shifted, "dt": n_phase_vars + k})
            offset += ph.w.numel()
        w = ca.vertcat(*[ph.w for ph in phases], *dts)
        self.n_w = w.numel()

        dyn_rows, strike_rows, early_rows, crossing_rows, impact_rows, efforts, leads, lengths = \
            [], [], [], [], [], [], [], []
        path: dict[str, list] = {name: [] for name in PATH_GROUPS}
        for k, ph in enumerate(phases):
            X, U, Xc, Uc, p = ph.X, ph.U, ph.Xc, ph.Uc, ps[k]
            dyn_rows.append(ph.dynamics)
            xN = X[:, N]
            lead_N = m.swing_foot_ahead(xN, p)
            strike_rows += [m.strike_function(xN, p), lead_N]
            if key.strike_rate:
                strike_rows.append(m.strike_rate(xN, U[:, N], p))
            # The step's length for eq. 14 and the speed. The two forms agree on the
            # feasible set; the equal-leg one keeps the one-step problem of the paper
            # as it was to the last bit (with the lead, IPOPT's result moves by 1e-10,
            # and 1e-15 in the torques moves the fall step of an open-loop MuJoCo
            # replay of the unstable uphill gait from 21 to 17).
            lengths.append(2 * p[4] * ca.sin(X[0, 0]) if key.equal[k] else lead_N)
            leads.append(lead_N)
            impact_rows.append(phases[(k + 1) % n].X[:, 0] - m.impact(xN, p))
            L_N = p[7]
            n_mid = Xc.shape[1]
            interior = [X[:, j] for j in range(1, N)] + [Xc[:, j] for j in range(n_mid)]
            # Phase fraction of each interior sample, for the clearance profile 4 s (1 - s).
            frac = [j / N for j in range(1, N)] + [(j + 0.5) / N for j in range(n_mid)]
            for xs, s in zip(interior, frac):
                if key.angle[k]:
                    row = equal_leg_guard(xs)
                    if key.crossing:
                        row -= _skim_margin(xs, s)
                else:
                    lead = m.swing_foot_ahead(xs, p) / L_N
                    # Required clearance: zero at both strikes, ramped in with the lead
                    # (the equal-leg foot is at the slope as it passes the stance foot).
                    need = clearance * 4.0 * s * (1.0 - s) * ca.tanh(lead / _CLEARANCE_RAMP)
                    row = m.guard(xs, p) / L_N - need + smooth_behind(lead - margin)
                # guard_on = 0 relaxes the row to "row + 10 >= 0".
                early_rows.append(row + (1 - guard_on[k]) * 10.0)
                if key.crossing:
                    crossing_rows.append(_crossing_row(xs, p) + (1 - guard_on[k]) * 10.0)
            samples_x = [X[:, j] for j in range(N + 1)] + [Xc[:, j] for j in range(n_mid)]
            samples_u = [U[:, j] for j in range(N + 1)] + [Uc[:, j] for j in range(n_mid)]
            path["stance_angle"] += [xs[0] for xs in samples_x]
            path["swing_angle"] += [xs[1] for xs in samples_x]
            path["hip_angle"] += [xs[1] - xs[0] for xs in samples_x]
            path["swing_rate"] += [xs[3] for xs in samples_x]
            path["ankle_torque"] += [us[0] for us in samples_u]
            path["hip_torque"] += [us[1] for us in samples_u]
            efforts.append(ph.quad if form == "sum" else dts[k] * ph.quad)
        self.n_samples = N + 1 + phases[0].Xc.shape[1]  # path samples per phase
        length = sum(lengths)
        total_T = N * sum(dts)
        effort = sum(efforts)
        J = effort / length if objective == "effort_per_length" else effort
        J_effort = J  # the effort objective (eq. 13 or 14), before any stability term
        parts = [
            ("dynamics", ca.vertcat(*dyn_rows)),
            ("impact", ca.vertcat(*impact_rows)),
            ("strike", ca.vertcat(*strike_rows)),
            ("early_strike", ca.vertcat(*early_rows)),
            ("crossing", ca.vertcat(*crossing_rows) if crossing_rows else ca.SX(0, 1)),
        ]
        parts += [(name, ca.vertcat(*path[name]) if name in key.limits else ca.SX(0, 1)) for name in PATH_GROUPS]
        parts += [("speed", length / total_T - speed_target)]
        parts += [("stride_period", total_T if key.period else ca.SX(0, 1))]
        self.groups: dict[str, slice] = {}
        start = 0
        assert [name for name, _ in parts] == [g for g in GROUP_ORDER if g in dict(parts)]
        for name, expr in parts:
            self.groups[name] = slice(start, start + expr.numel())
            start += expr.numel()
        self.stab: dict[str, object] = {}
        if key.stability is not None:
            extra_w, stab_parts = self._stability(key, phases, ps, dts)
            w = ca.vertcat(w, extra_w)
            self.n_w = w.numel()
            parts += stab_parts
            for name, expr in stab_parts:
                self.groups[name] = slice(start, start + expr.numel())
                start += expr.numel()
        self.n_g = start
        self.nlp = {"x": w, "p": P, "f": J, "g": ca.vertcat(*[e for _, e in parts])}
        self.split = None  # IPOPT's g, jac_g and hess_lag, if not nlpsol's own (_split_functions)
        if key.stability is not None and key.transcription == "hermite_simpson":
            self.split = self._split_functions(key, phases, ps, dts)
        self.aux = ca.Function("aux", [w, P], [ca.vertcat(*efforts), ca.vertcat(*leads), J_effort])
        if key.stability is not None:
            self.stab["J"] = ca.Function("map_jacobian", [w, P], [self._stab_jacobian_expr])
        self.x_fn = ca.Function("states", [w], [ca.horzcat(*[ph.X for ph in phases])])
        # The symbols and pieces walker.stagewise rebuilds the NLP from, stage by stage.
        self.sym = {"w": w, "P": P, "lengths": lengths, "torque_scale": torque_scale}
        self.key = key
        self._solvers: dict[tuple, ca.Function] = {}
        self.build_time = time.perf_counter() - t0

    def _stability(self, key: _Key, phases: list[_Phase], ps: list[ca.SX], dts: list[ca.SX]
                   ) -> tuple[ca.SX, list[tuple[str, ca.SX]]]:
        """The stability variables (each phase's flow sensitivities, rho, the Stein
        certificate) and their rows ("sensitivity", "stability", "strike_torque_rate",
        "torque_rate"); walker.stability, GaitOptions.stability. rho is a variable
        (fixed by its bounds) so that its multiplier is d effort / d rho."""
        if key.transcription == "paper":
            raise ValueError("GaitOptions.stability needs transcription 'hermite_simpson' or 'trapezoidal': the "
                             "paper's finite-difference scheme has no one-step flow to differentiate")
        N = key.intervals
        hs = key.transcription == "hermite_simpson"
        base = self.n_w
        variables, sens_rows = [], []
        self.stab["S"] = []
        self._sens_syms: list[ca.SX] = []
        Jn = ca.SX.eye(4)
        for k, ph in enumerate(phases):
            S = ca.SX.sym(f"S{k}", 4, 4 * (N + 1))
            offset = base + sum(v.numel() for v in variables)
            # Column-major vec: entry (r, 4 j + c) of S at offset + (4 j + c) * 4 + r.
            self.stab["S"].append(offset + np.arange(16 * (N + 1)).reshape(N + 1, 4, 4).transpose(0, 2, 1))
            variables.append(ca.vec(S))
            self._sens_syms.append(S)
            sens_rows.append(sensitivity_rows(key.transcription, ph.X, ph.U, ph.Xc, ph.Uc, S, dts[k], ps[k]))
            Jn = step_jacobian(ph.X[:, N], ph.U[:, N], ps[k], S[:, 4 * N : 4 * N + 4]) @ Jn
        rho = ca.SX.sym("rho")
        self.stab["rho"] = base + sum(v.numel() for v in variables)
        variables.append(rho)
        if key.stability == "jury":
            rows = ca.vertcat(*jury_rows(Jn, rho))
        else:
            lv, mv = ca.SX.sym("stein_L", 10), ca.SX.sym("stein_M", 10)
            self.stab["L"] = self.stab["rho"] + 1 + np.arange(10)
            self.stab["M"] = self.stab["rho"] + 11 + np.arange(10)
            variables += [lv, mv]
            L, M = lower_triangular(lv), lower_triangular(mv)
            Pm = L @ L.T
            R = rho**2 * Pm - Jn.T @ Pm @ Jn - M @ M.T
            ti = tril_indices()
            rows = ca.vertcat(*[R[int(r), int(c)] for r, c in zip(*ti)], ca.trace(Pm) - 4)
        # The torque's rate at the strike is zero (it is held after T: C1 there).
        ends = []
        for ph in phases:
            if hs:
                ends.append(ph.U[:, N - 1] - 4 * ph.Uc[:, N - 1] + 3 * ph.U[:, N])
            else:
                ends.append(ph.U[:, N] - ph.U[:, N - 1])
        # The torque's rate at the start, middle and end of every interval (its
        # pieces are quadratic, or linear for the trapezoid).
        rates = []
        for k, ph in enumerate(phases):
            for j in range(N):
                u0, u1 = ph.U[:, j], ph.U[:, j + 1]
                if hs:
                    um = ph.Uc[:, j]
                    rates += [(-3 * u0 + 4 * um - u1) / dts[k], (u1 - u0) / dts[k], (u0 - 4 * um + 3 * u1) / dts[k]]
                else:
                    rates.append((u1 - u0) / dts[k])
        parts = [("sensitivity", ca.vertcat(*sens_rows)), ("stability", rows), ("strike_torque_rate",
                                                                                ca.vertcat(*ends)),
                 ("torque_rate", ca.vertcat(*rates))]
        if key.gain:
            # The squared Frobenius norm of the n-step map in the scaled state (angles,
            # rates x sqrt(L/g)): it bounds every transient gain |J^k dx| / |dx| <= ...
            ts = ca.sqrt(ps[0][4] / ps[0][1])  # sqrt(L/g) of step 0's stance leg (p = M_H, g, slope, m_S, L_S, ..)
            W = ca.diag(ca.vertcat(1, 1, ts, ts))
            Wi = ca.diag(ca.vertcat(1, 1, 1 / ts, 1 / ts))
            parts.append(("transient_gain", ca.sumsqr(W @ Jn @ Wi)))
        self._stab_jacobian_expr = Jn
        return ca.vertcat(*variables), parts

    def _split_functions(self, key: _Key, phases: list[_Phase], ps: list[ca.SX], dts: list[ca.SX]
                         ) -> dict[str, ca.Function] | None:
        """The stability NLP's functions for IPOPT in two parts, or None without the
        compiled interval functions (walker.stability.interval_sensitivity_functions):
        each Hermite-Simpson interval's sensitivity rows, with their Jacobian and
        Hessian, from those compiled functions mapped over every interval of every
        phase and scattered into place, plus the functions of the other rows
        (interpreted, or compiled once by `experiments cache warm`: _rest_functions).
        Returns nlpsol's "g" (x, p) -> g, "jac_g" (x, p) -> (g, jac_g_x) and
        "hess_lag" (x, p, lam_f, lam_g) -> the upper triangle. The same values as
        nlpsol's own to round-off (a test compares them). On the 2 deg uphill problem
        at N = 40 this takes an IPOPT iteration's evaluations from 6.9 to 4.1 ms, and
        to 1.8 ms with the other rows compiled."""
        local = interval_sensitivity_functions()
        if local is None:
            return None
        N = key.intervals
        w, P, J, g = self.nlp["x"], self.nlp["p"], self.nlp["f"], self.nlp["g"]
        n_w, n_g = self.n_w, self.n_g
        pos_w = {w[i].element_hash(): i for i in range(n_w)}
        pos_p = {P[i].element_hash(): i for i in range(P.numel())}

        def at(expr: ca.SX, pos: dict) -> list[int]:
            return [pos[expr[i].element_hash()] for i in range(expr.numel())]

        sens = self.groups["sensitivity"]
        z_idx, p_idx, row_idx = [], [], []
        row = sens.start
        for k, ph in enumerate(phases):
            S = self._sens_syms[k]
            row += 16  # the S_0 = I rows: linear, left with the other rows
            pk = at(ps[k], pos_p)
            for j in range(N):
                z_idx.append(at(interval_variables(ph.X, ph.U, ph.Xc, ph.Uc, S, dts[k], j), pos_w))
                p_idx.append(pk)
                row_idx.append(list(range(row, row + 16)))
                row += 16
        if row != sens.stop or len(z_idx[0]) != INTERVAL_VARIABLES:
            raise AssertionError("the sensitivity rows are not laid out as _split_functions assumes")
        inner = set(np.ravel(row_idx).tolist())
        keep = [i for i in range(n_g) if i not in inner]
        # The other rows: interpreted, unless the cache has them compiled.
        sigma, lam = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n_g)
        g_rest = ca.Function("g_rest", [w, P], [g[keep]])
        jac_rest = ca.Function("jac_rest", [w, P], [ca.jacobian(g[keep], w)])
        hess_rest = ca.Function("hess_rest", [w, P, sigma, lam],
                                [ca.triu(ca.hessian(sigma * J + ca.dot(lam[keep], g[keep]), w)[0])])
        g_rest, jac_rest, hess_rest = _rest_functions(key, (g_rest, jac_rest, hess_rest))

        def scatter(fn: ca.Function, shape: tuple[int, int], place, values: ca.MX) -> ca.MX:
            """The mapped interval outputs ``values`` (one column of nonzeros per
            interval) as one sparse matrix of ``shape``: the local (r, c) of interval m
            goes to place(m, r, c)."""
            lr, lc = fn.sparsity_out(0).get_triplet()
            rows_g, cols_g = [], []
            for m in range(len(z_idx)):
                for r, c in zip(lr, lc):
                    a, b = place(m, r, c)
                    rows_g.append(a)
                    cols_g.append(b)
            sp, mapping = ca.Sparsity.triplet(*shape, rows_g, cols_g, True)
            perm = ca.DM(ca.Sparsity.triplet(sp.nnz(), len(mapping), list(mapping), list(range(len(mapping)))), 1.0)
            return ca.MX(sp, ca.mtimes(perm, values.nz[:]))

        def upper(m: int, r: int, c: int) -> tuple[int, int]:
            a, b = z_idx[m][r], z_idx[m][c]
            return min(a, b), max(a, b)

        M = len(z_idx)
        wm, Pm = ca.MX.sym("x", n_w), ca.MX.sym("p", P.numel())
        sm, lm = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        Z = ca.reshape(wm[np.ravel(z_idx).tolist()], INTERVAL_VARIABLES, M)
        Pk = ca.reshape(Pm[np.ravel(p_idx).tolist()], len(p_idx[0]), M)
        Lk = ca.reshape(lm[np.ravel(row_idx).tolist()], 16, M)
        # Rows `keep` of g to their places: a 0/1 matrix (n_g, len(keep)).
        embed = ca.DM(ca.Sparsity.triplet(n_g, len(keep), keep, list(range(len(keep)))), 1.0)
        inner_order = np.ravel(row_idx).tolist()
        rows_all = ca.MX.zeros(n_g, 1)
        rows_all[keep] = g_rest(wm, Pm)
        rows_all[inner_order] = ca.vec(local.rows.map(M)(Z, Pk))
        jac = ca.mtimes(embed, jac_rest(wm, Pm)) + scatter(
            local.jacobian, (n_g, n_w), lambda m, r, c: (row_idx[m][r], z_idx[m][c]), local.jacobian.map(M)(Z, Pk))
        hess = hess_rest(wm, Pm, sm, lm) + scatter(local.hessian, (n_w, n_w), upper, local.hessian.map(M)(Z, Pk, Lk))
        return {
            "g": ca.Function("nlp_g", [wm, Pm], [rows_all], ["x", "p"], ["g"]),
            "jac_g": ca.Function("nlp_jac_g", [wm, Pm], [rows_all, jac], ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [wm, Pm, sm, lm], [hess], ["x", "p", "lam_f", "lam_g"],
                                    ["triu_hess_gamma_x_x"]),
        }

    def solver(self, tol: float, max_iter: int, verbose: bool, warm: bool, max_time: float,
               far: bool = False) -> ca.Function:
        """The IPOPT solver of these options (ipopt_options), built on first use. A
        symbolic problem's later solvers reuse the first one's derivative functions
        (nlpsol's grad_f, jac_g and hess_lag options) instead of generating them
        again: 0.4 s instead of 4.0 s for the stability problem at N = 40."""
        key = (tol, max_iter, verbose, warm, max_time, far)
        if key not in self._solvers:
            t0 = time.perf_counter()
            opts = ipopt_options(tol, max_iter, verbose, warm, max_time, far)
            split = getattr(self, "split", None)  # (a problem loaded compiled has none)
            nlp = self.nlp
            if split is not None:
                # g from the split functions (nlp_g), f and its gradient from the SX.
                w, P = self.nlp["x"], self.nlp["p"]
                wm, Pm = ca.MX.sym("x", w.shape), ca.MX.sym("p", P.shape)
                f = ca.Function("f", [w, P], [self.nlp["f"]])
                nlp = {"x": wm, "p": Pm, "f": f(wm, Pm), "g": split["g"](wm, Pm)}
            if self._solvers and isinstance(self.nlp, dict):
                first = next(iter(self._solvers.values()))
                opts.update({o: first.get_function(f"nlp_{n}") for o, n in
                             (("grad_f", "grad_f"), ("jac_g", "jac_g"), ("hess_lag", "hess_l"))})
            elif split is not None:
                J = self.nlp["f"]
                opts.update({"jac_g": split["jac_g"], "hess_lag": split["hess_lag"], "grad_f": ca.Function(
                    "nlp_grad_f", [w, P], [J, ca.gradient(J, w)], ["x", "p"], ["f", "grad_f_x"])})
            self._solvers[key] = ca.nlpsol("spacetime", "ipopt", nlp, opts)
            self.build_time += time.perf_counter() - t0
        return self._solvers[key]

    def stage_form(self):
        """The stage-wise form of this NLP for fatrop (walker.stagewise.StageNLP),
        built on first use, or None where there is none (it needs one step,
        Hermite-Simpson or trapezoidal, no stability or total-period rows:
        stagewise.unsupported_reason; and the symbolic NLP)."""
        if not hasattr(self, "_stage"):
            from walker.stagewise import StageNLP, unsupported_reason

            t0 = time.perf_counter()
            # A problem without its symbolic NLP (one loaded compiled, on main since
            # issue 16's cache) has no stage form here: IPOPT solves it.
            symbolic = getattr(self, "sym", None) is not None
            self._stage = StageNLP(self) if symbolic and not unsupported_reason(self) else None
            self.build_time += time.perf_counter() - t0
        return self._stage

    def states(self, w: np.ndarray) -> np.ndarray:
        """(n, N+1, 4) node states of the decision vector w (paper: derived rates)."""
        return np.array(self.x_fn(w)).T.reshape(self.steps, self.N + 1, 4)

    def take(self, w: np.ndarray, key: str, width: int) -> np.ndarray:
        """(n, rows, width) of the variables ``key`` ("U", "Xc", "Uc") of every phase."""
        return np.stack([w[ix[key]].reshape(-1, width) for ix in self.idx])


def ipopt_options(tol: float, max_iter: int, verbose: bool, warm: bool, max_time: float, far: bool = False) -> dict:
    """nlpsol options of the space-time problems: MUMPS, silent unless verbose, no
    'acceptable' early exit, a wall-time limit max_time [s] per call, and the
    warm-start settings that roughly halve the iterations along a continuation
    (LIBRARY-NOTES). ``far``: a warm start far from the solution, whose new rows'
    multipliers are only a guess (the first stability solve, from the gait without
    the bound and its Jury rows violated by O(1)): a larger barrier and bound push
    (mu_init 1e-2, pushes 1e-2) and the adaptive barrier update. From mu_init 1e-6,
    IPOPT crept there for 20 iterations at step sizes of 0.01-0.1; on the 2 deg
    uphill gait at rho <= 0.8: 35 iterations from the plain warm start, 20 with the
    larger barrier and monotone updates, 13 with these settings, the same optimum
    to 3e-9 in effort (benchmarks/bench_stability.py)."""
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
        if far:
            opts.update({"ipopt.mu_init": 1e-2, "ipopt.mu_strategy": "adaptive",
                         "ipopt.warm_start_bound_push": 1e-2, "ipopt.warm_start_mult_bound_push": 1e-2})
    return opts


_PROBLEMS: dict[tuple, _Problem] = {}

# ------------------------------------------------------------------ compiled NLPs (issue 16)

NLP_LIBRARY = "spacetime_nlp"
# "1": a problem missing from the cache is compiled now, in the foreground (about 45 s
# at -O0 and 90-130 s at -O1 for N = 40; `python -m experiments cache warm` sets it).
# Otherwise a cached problem is loaded and a missing one is built symbolically, as
# before: a run never waits for the compiler unless asked to.
COMPILE_NLP_ENV = "SPACETIME_GAIT_COMPILE_NLP"
NLP_FLAGS = ("-O1", "-shared", "-fPIC")
# The files whose text decides an NLP's functions: any edit makes a new cache entry.
_NLP_SOURCES = ("model.py", "params.py", "spacetime.py", "stability.py", "compiled.py")


@cache
def _nlp_sources_hash() -> str:
    h = hashlib.sha256()
    for name in _NLP_SOURCES:
        h.update((Path(__file__).parent / name).read_bytes())
    return h.hexdigest()


def _nlp_key_source(key: _Key) -> str:
    return f"{key!r} {_nlp_sources_hash()}"


def _encode(a) -> dict:
    a = np.asarray(a)
    return {"shape": list(a.shape), "data": a.ravel().tolist()}


def _decode(d: dict) -> np.ndarray:
    return np.array(d["data"], dtype=np.int64).reshape(d["shape"])


_PLAIN = ("transcription", "N", "steps", "strike_rows", "n_w", "n_g", "n_samples")


def _problem_record(prob: _Problem) -> bytes:
    """The index bookkeeping of a built problem, as JSON (no pickles in the cache)."""
    stab = {}
    for k, v in prob.stab.items():
        if k == "S":
            stab[k] = [_encode(a) for a in v]
        elif k in ("L", "M"):
            stab[k] = _encode(v)
        elif k == "rho":
            stab[k] = int(v)
    record = {
        **{f: getattr(prob, f) for f in _PLAIN},
        "idx": [{k: (_encode(v) if isinstance(v, np.ndarray) else int(v)) for k, v in ix.items()} for ix in prob.idx],
        "groups": {k: [g.start, g.stop] for k, g in prob.groups.items()},
        "stab": stab,
    }
    return json.dumps(record).encode()


def _from_record(data: bytes) -> _Problem:
    """A _Problem holding only the index bookkeeping of ``_problem_record`` (its
    functions are set by the caller)."""
    record = json.loads(data)
    prob = _Problem.__new__(_Problem)
    for f in _PLAIN:
        setattr(prob, f, record[f])
    prob.idx = [{k: (_decode(v) if isinstance(v, dict) else v) for k, v in ix.items()} for ix in record["idx"]]
    prob.groups = {k: slice(a, b) for k, (a, b) in record["groups"].items()}
    prob.stab = {k: ([_decode(a) for a in v] if k == "S" else _decode(v) if k in ("L", "M") else v)
                 for k, v in record["stab"].items()}
    prob._solvers = {}
    return prob


def _load_problem(key: _Key, lib: Path) -> _Problem | None:
    """A _Problem whose functions are the compiled ones of ``lib`` (no symbolic build:
    a few ms), or None if the entry does not load."""
    t0 = time.perf_counter()
    try:
        prob = _from_record(lib.with_suffix(".problem").read_bytes())
        names = ["aux", "states"] + (["map_jacobian"] if key.stability is not None else [])
        loaded = {n: ca.external(n, str(lib)) for n in names}
    except (OSError, ValueError, KeyError, RuntimeError) as err:
        raise_if_interrupt(err)
        return None
    if key.stability is not None:
        prob.stab["J"] = loaded["map_jacobian"]
    prob.nlp = str(lib)  # nlpsol loads the oracle "nlp" and nlp_f, nlp_g, nlp_jac_g, nlp_hess_l, .. from it
    prob.aux, prob.x_fn = loaded["aux"], loaded["states"]
    prob.build_time = time.perf_counter() - t0
    return prob


def compile_problem(key: _Key, prob: _Problem | None = None) -> Path | None:
    """Compile the NLP of ``key`` (built symbolically now unless ``prob`` is given) into
    the cache (walker.compiled): the functions IPOPT calls and the problem's own
    helpers, with its index bookkeeping attached. Returns the library, or None if
    compiling is off or failed. Takes tens of seconds; a KeyboardInterrupt stops it."""
    prob = prob if prob is not None and not isinstance(prob.nlp, str) else _Problem(key)
    solver = ca.nlpsol("spacetime", "ipopt", prob.nlp, ipopt_options(1e-8, 100, False, False, 60.0))
    functions = [solver.oracle()] + [solver.get_function(n) for n in solver.get_function()]
    functions += [prob.aux, prob.x_fn] + ([prob.stab["J"]] if key.stability is not None else [])
    return compiled.library(NLP_LIBRARY, functions, key_source=_nlp_key_source(key), flags=NLP_FLAGS,
                            attachments={"problem": _problem_record(prob)})


REST_LIBRARY = "spacetime_rest"


def _rest_functions(key: _Key, functions: tuple[ca.Function, ...]) -> tuple[ca.Function, ...]:
    """The stability NLP's rows other than the interval sensitivity rows, their
    Jacobian and their Hessian (_Problem._split_functions): compiled from the cache if
    there, compiled now if SPACETIME_GAIT_COMPILE_NLP=1 (`experiments cache warm`:
    about a minute, like a plain NLP), else ``functions`` as they are. Compiled they
    take an IPOPT iteration's evaluations of the 2 deg uphill problem at N = 40 from
    4.1 to 1.8 ms (benchmarks/bench_stability.py: 3.3x -> 2.8x the plain solve). The
    library also holds the rows' reverse derivative, which nlpsol asks for once (the
    Lagrangian's gradient for the bound multipliers)."""
    source = _nlp_key_source(key) + " rest"
    lib = compiled.cached(REST_LIBRARY, source, NLP_FLAGS)
    if lib is None and os.environ.get(COMPILE_NLP_ENV) == "1":
        lib = compiled.library(REST_LIBRARY, [*functions, functions[0].reverse(1)], key_source=source,
                               flags=NLP_FLAGS)
    loaded = compiled.load_all(functions, lib) if lib is not None else None
    return functions if loaded is None else tuple(loaded)


def _new_problem(key: _Key) -> _Problem:
    """The problem of ``key``: loaded from the compiled cache if it is there, compiled
    first if SPACETIME_GAIT_COMPILE_NLP=1, else built symbolically."""
    source = _nlp_key_source(key)
    lib = compiled.cached(NLP_LIBRARY, source, NLP_FLAGS, ("problem",))
    prob = None
    # A stability NLP is never compiled whole: gcc -O1 ran for more than 12 minutes in
    # 7 GB on it (N = 40). Its costly part, the sensitivity rows' Hessian, is compiled
    # per interval instead (_Problem._split_functions).
    if lib is None and os.environ.get(COMPILE_NLP_ENV) == "1" and key.stability is None:
        prob = _Problem(key)
        lib = compile_problem(key, prob)
    if lib is not None:
        loaded = _load_problem(key, lib)
        if loaded is not None:
            if prob is not None:
                loaded.build_time += prob.build_time
            return loaded
    return prob if prob is not None else _Problem(key)


def _problem(options: GaitOptions, ps: Sequence[np.ndarray]) -> tuple[_Problem, float]:
    """The cached NLP for these options and the steps' parameter vectors ps, and the
    build time spent now [s]."""
    plain = options.guard_margin == 0.0 and options.swing_clearance == 0.0
    equal = tuple(bool(p[7] == p[4]) for p in ps)
    key = _Key(
        options.transcription,
        options.intervals,
        len(ps),
        options.objective,
        options.objective_form,
        equal,
        tuple(e and plain for e in equal),
        math.isfinite(min_strike_rate(options, len(ps))),
        options.period is not None,
        None if options.stability is None else options.stability.form,
        options.stability is not None and options.stability.max_gain is not None,
        bool(_set_limits(options)) if options.crossing_rules is None else options.crossing_rules,
        tuple(name for name in PATH_GROUPS if any(_phase_limits(options, side)[name] is not None for side in LEGS)),
    )
    if key in _PROBLEMS:
        return _PROBLEMS[key], 0.0
    prob = _new_problem(key)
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


def _passive_phase(walker, slope: float, x0: np.ndarray, T: float, N: int, stance: str) -> np.ndarray:
    """Passive states (N+1, 4) on a phase's grid, from x0 for T [s] (walker.simulate,
    its scipy engine: the seed of the paper's one-step runs to the last bit)."""
    t = np.linspace(0.0, T, N + 1)
    opts = SimulationOptions(engine="scipy", max_step_time=1.5 * T)
    sim = simulate(walker, slope, x0, 1, options=opts, first_stance=stance)
    return np.column_stack([np.interp(t, sim.t, sim.x[:, j]) for j in range(4)])


_PASSIVE_NAMES = {1: "passive limit cycle", 2: "passive stride cycle"}


def _seed(walker, slope: float, opts: GaitOptions, stance: tuple[str, ...]) -> tuple[list[tuple], str]:
    """[(x (N+1, 4), u (N+1, 2), dt [s])] of every phase, and the seed's name."""
    N, n = opts.intervals, len(stance)
    if opts.seed == "passive":
        try:
            gait = find_gait(walker, slope, steps=n, first_stance=stance[0])
        except NoLimitCycleError as err:
            if slope <= 0.0:
                raise ValueError(
                    f"seed='passive' needs a passive gait, and there is none here ({err}); "
                    "use seed='paper_small' or 'paper_large'"
                ) from err
        else:
            return _gait_seed(walker, slope, gait, N, stance), _PASSIVE_NAMES.get(n, f"passive {n}-step gait")
    angle, rate = (30.0, 90.0) if opts.seed == "paper_large" else (1.0, 3.0)
    x, u, dt = _linear_seed(_mean_walker(as_asymmetric(walker)), N, math.radians(angle), math.radians(rate))
    return [(x, u, dt)] * n, f"linear seed +-{angle:g} deg"


def _gait_seed(walker, slope: float, gait: Gait, N: int, stance: tuple[str, ...]) -> list[tuple]:
    """[(x (N+1, 4), u = 0, dt)] of every phase from a passive gait whose step count
    divides n (repeated), each step simulated from its post-impact state."""
    n = len(stance)
    if n % gait.steps or gait.stance[0] != stance[0]:
        raise ValueError(f"a passive gait of {gait.steps} steps from {gait.stance[0]} stance does not repeat into "
                         f"{n} steps from {stance[0]} stance")
    phases = []
    for k in range(n):
        T = float(gait.step_periods[k % gait.steps])
        x = _passive_phase(walker, slope, gait.states[k % gait.steps], T, N, stance[k])
        phases.append((x, np.zeros((N + 1, 2)), T / N))
    return phases


def _vector(prob: _Problem, phases: Sequence[tuple]) -> np.ndarray:
    """Decision vector (n_w,) from each phase's (x (N+1, 4), u (N+1, 2), dt[, x_mid
    (N, 4), u_mid (N, 2)]); without midpoints they are the nodes' means."""
    w = np.zeros(prob.n_w)
    for ix, (x, u, dt, *mid) in zip(prob.idx, phases):
        known = ix["X"] >= 0  # the paper scheme's rates are not variables
        w[ix["X"][known]] = x[known]
        w[ix["U"].ravel()] = u.ravel()
        if ix["Xc"].size:
            xm, um = mid if mid else (0.5 * (x[:-1] + x[1:]), 0.5 * (u[:-1] + u[1:]))
            w[ix["Xc"].ravel()] = xm.ravel()
            w[ix["Uc"].ravel()] = um.ravel()
        w[ix["dt"]] = dt
    return w


# ---------------------------------------------------------------------- the solve


def _bounds(
    prob: _Problem, walker, opts: GaitOptions, stance: tuple[str, ...], T_range: tuple[float, float],
    rho_range: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    N, G = prob.N, prob.groups
    lbx, ubx = np.full(prob.n_w, -np.inf), np.full(prob.n_w, np.inf)
    lbg, ubg = np.zeros(prob.n_g), np.zeros(prob.n_g)
    lead = opts.min_step_lead if opts.min_step_lead is not None else 0.01 * walker.leg_length
    ns = prob.n_samples
    strike_rate = min_strike_rate(opts, len(stance))
    for k, side in enumerate(stance):
        ix = prob.idx[k]
        for key in ("X", "Xc"):
            ang = ix[key][:, :2].ravel()
            lbx[ang], ubx[ang] = -_ANGLE_LIMIT, _ANGLE_LIMIT
        lbx[ix["dt"]], ubx[ix["dt"]] = T_range[0] / N, T_range[1] / N
        s = G["strike"].start + prob.strike_rows * k
        lbg[s + 1], ubg[s + 1] = lead, np.inf
        if prob.strike_rows == 3:
            lbg[s + 2], ubg[s + 2] = -np.inf, -strike_rate
        for name, lim in _phase_limits(opts, side).items():
            if G[name].stop == G[name].start:
                if lim is not None:
                    raise ValueError(f"the problem has no rows for the {name} limit (_Key.limits)")
                continue
            lo, hi = lim if lim is not None else (-np.inf, np.inf)
            rows = slice(G[name].start + k * ns, G[name].start + (k + 1) * ns)
            lbg[rows], ubg[rows] = lo, hi
    lbg[G["early_strike"]], ubg[G["early_strike"]] = 0.0, np.inf
    lbg[G["crossing"]], ubg[G["crossing"]] = 0.0, np.inf
    if opts.speed is None:
        lbg[G["speed"]], ubg[G["speed"]] = -np.inf, np.inf
    lbg[G["stride_period"]] = ubg[G["stride_period"]] = opts.period if opts.period is not None else 0.0
    if prob.stab:
        lo, hi = rho_range if rho_range is not None else (RHO_MIN, 10.0)
        lbx[prob.stab["rho"]], ubx[prob.stab["rho"]] = lo, hi
        if "L" in prob.stab:
            diag = prob.stab["L"][[0, 2, 5, 9]]  # the diagonal of L among its 10 row-wise entries
            lbx[diag] = STEIN_DIAG
        else:
            lbg[G["stability"]], ubg[G["stability"]] = 0.0, np.inf
        R = max_torque_rate(opts.stability, walker)
        lbg[G["torque_rate"]], ubg[G["torque_rate"]] = -R, R
        if "transient_gain" in G:
            lbg[G["transient_gain"]], ubg[G["transient_gain"]] = -np.inf, opts.stability.max_gain**2
    return lbx, ubx, lbg, ubg


def min_strike_rate(options: GaitOptions, steps: int) -> float:
    """The least fall rate of the strike function at a strike [rad/s]: the option,
    or its default for ``steps`` (GaitOptions.min_strike_rate; -inf: no bound)."""
    if options.min_strike_rate is not None:
        return float(options.min_strike_rate)
    # The stability Jacobian divides by the strike rate (saltation): keep it away from 0.
    return 0.1 if steps > 1 or options.stability is not None else -math.inf


def step_period_bounds(time_scale: float, lo: float | None, hi: float | None) -> tuple[float, float]:
    """(lo, hi) step-period bounds [s]; None gives the defaults 0.05 sqrt(L/g) and
    2 pi sqrt(L/g) (one full swing) for time_scale = sqrt(L/g) [s]."""
    lo = lo if lo is not None else 0.05 * time_scale
    hi = hi if hi is not None else 2 * math.pi * time_scale
    if lo >= hi:
        raise ValueError(f"min_step_period {lo:.4g} s must be below max_step_period {hi:.4g} s")
    return lo, hi


def _period_bounds(walker, options: GaitOptions) -> tuple[float, float]:
    if options.step_period is not None:
        return options.step_period, options.step_period
    return step_period_bounds(walker.time_scale, options.min_step_period, options.max_step_period)


def _gait_walker(params: WalkerParams | AsymmetricWalkerParams, steps: int) -> WalkerParams | AsymmetricWalkerParams:
    """The walker as GaitSolution holds it: WalkerParams for equal legs (two equal
    AsymmetricWalkerParams legs are converted: the same walker), else the
    AsymmetricWalkerParams. Unequal legs need an even number of steps: a gait of
    theirs repeats after a stride, and a one-step gait repeated with the legs
    swapped is not a gait of that walker (it fell on the third step in the report
    of issue 12)."""
    if isinstance(params, WalkerParams):
        return params
    if isinstance(params, AsymmetricWalkerParams):
        if params.symmetric:
            leg = params.left
            return WalkerParams(leg.mass_ratio, leg.mass_distribution, leg.leg_length, params.hip_mass, params.gravity)
        if steps % 2:
            raise ValueError(
                f"params has unequal legs (left {params.left}, right {params.right}): its gait repeats after an "
                f"even number of steps, got steps={steps}; use steps=2 for a stride of two different steps"
            )
        return params
    raise TypeError(f"params must be WalkerParams or AsymmetricWalkerParams, got {type(params).__name__}")


def optimize_gait(
    params: WalkerParams | AsymmetricWalkerParams,
    slope: float,
    options: GaitOptions | None = None,
    initial: GaitSolution | Gait | None = None,
    *,
    steps: int = 1,
    first_stance: str = "left",
) -> GaitSolution:
    """Solve for one periodic gait of n steps and its torques together.

    Args:
        params: the walker. AsymmetricWalkerParams with two equal legs are
            converted to the same WalkerParams (which GaitSolution.params then
            holds); unequal legs need an even ``steps``.
        slope: gamma [rad], > 0 downhill, < 0 uphill.
        options: GaitOptions (transcription, objective, constraints, seed, ...).
        initial: what to start from instead of ``options.seed``: a previous
            solution with the same transcription and intervals, of the same n steps
            (a warm start with its states, torques and IPOPT multipliers, for
            continuation) or of one step (its step seeds every phase, without
            multipliers); or a passive walker.gait.Gait whose step count divides n
            (repeated; each step simulated from its state, zero torque), solved as
            a warm start with zero multipliers and no homotopy stages.
        steps: n >= 1, the steps after which the gait repeats.
        first_stance: stance leg of step 0, "left" or "right"; the steps alternate.

    Returns:
        GaitSolution. A failed or infeasible solve returns success=False with the
        solver's status and a reason; it never raises for a solver failure (an
        IPOPT call that raises inside CasADi comes back as status "Solver_Error"
        with CasADi's message). A converged solve whose forward integration is not
        a valid gait comes back as status "Invalid_Step".

    Raises:
        ValueError: bad input, named in the message: a non-finite slope or one
            beyond +-90 deg, unequal legs with an odd ``steps``, per-side limits
            that differ with an odd ``steps``, an ``initial`` of another size,
            seed="passive" on a level or uphill slope, inconsistent bounds.

    Work bound: at most four IPOPT calls (two homotopy stages, the final solve
    and a cold retry), each limited to options.max_iter iterations and
    options.max_solve_time seconds, on an NLP of at most MAX_STEPS x 400 intervals.
    """
    opts = options or GaitOptions()
    if not isinstance(opts, GaitOptions):
        raise TypeError(f"options must be a GaitOptions, got {type(opts).__name__}")
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_STEPS:
        raise ValueError(f"steps must be an integer in [1, {MAX_STEPS}], got {steps!r}")
    if opts.stability is not None:
        return _optimize_stable(params, slope, opts, initial, steps, first_stance)
    if opts.strategy == "single" or initial is not None:
        sol = _solve_single(params, slope, opts, initial, steps, first_stance)
        return replace(sol, strategy=sol.stages[0] if sol.stages else "", attempts=(_attempt(sol, "single"),))
    return _solve_auto(params, slope, opts, steps, first_stance)


def _solve_single(params, slope: float, opts: GaitOptions, initial, steps: int, first_stance: str) -> GaitSolution:
    """One solve of optimize_gait from ``initial`` or ``opts.seed`` (the staged
    homotopy, the final solve and a cold retry), forward-checked."""
    stance = stances(first_stance, steps)
    walker = _gait_walker(params, steps)
    slope = check_slope(slope)
    if steps % 2 and opts.side("left") != opts.side("right"):
        raise ValueError(
            f"GaitOptions.left and .right differ, but a gait of {steps} step(s) has each step played by both legs "
            "in turn: use an even number of steps (steps=2) for per-side limits"
        )
    ps = _step_vectors(walker, slope, stance)
    prob, build_time = _problem(opts, ps)
    N = opts.intervals
    # A longer swing leg is below the slope as it passes: no guard in that phase (_parameters).
    P = _parameters(walker, opts, ps)
    T_lo, T_hi = _period_bounds(walker, opts)
    stages: list[str] = []
    iterations, solve_time = 0, 0.0
    lam_x0 = lam_g0 = None
    if isinstance(initial, Gait):
        # A passive gait is a near-solution: started as a warm start (zero
        # multipliers, IPOPT's small initial barrier), without the homotopy stages.
        # The cold start's barrier (mu_init 0.1) moves the iterate far in its first
        # steps: from the exact period-4 gait at 4.95 deg it ends at the period-1 one.
        w0 = _vector(prob, _gait_seed(walker, slope, initial, N, stance))
        lam_x0, lam_g0 = np.zeros(prob.n_w), np.zeros(prob.n_g)
        stages.append(f"seed: passive {initial.steps}-step gait given")
    elif initial is not None:
        if initial.intervals != N or initial.options.transcription != opts.transcription:
            raise ValueError("initial must use the same transcription and number of intervals")
        if len(initial.warm.get("x", ())) >= prob.n_w and getattr(initial, "steps", steps) == steps:
            # (a stability solution's vector extends this problem's: its first n_w entries)
            w0, lam_x0 = initial.warm["x"][: prob.n_w], initial.warm["lam_x"][: prob.n_w]
            lam_g0 = _warm_lam_g(prob.groups, prob.n_g, initial.warm)
            stages.append(f"seed: warm start from a {steps}-step solution")
        elif isinstance(initial, GaitSolution) and initial.steps == 1:
            one = (initial.x[0], initial.u[0], float(initial.dt[0]), initial.x_mid[0], initial.u_mid[0])
            w0 = _vector(prob, [one] * steps)
            stages.append("seed: one-step solution repeated")
        else:
            raise ValueError(f"initial must be a solution of {steps} steps or of one step")
    else:
        phases, name = _seed(walker, slope, opts, stance)
        w0 = _vector(prob, [(x, u, float(np.clip(dt, T_lo / N, T_hi / N))) for x, u, dt in phases])
        stages.append(f"seed: {name}")

    def run(w_init, lam_x, lam_g, T_range, label):
        nonlocal iterations, solve_time, build_time
        bnds = _bounds(prob, walker, opts, stance, T_range)
        res, stats, seconds, built = _call(prob, opts, P, bnds, w_init, lam_x, lam_g)
        build_time += built
        solve_time += seconds
        iterations += int(stats.get("iter_count", 0))
        stages.append(f"{label}: T_k in [{T_range[0]:.4g}, {T_range[1]:.4g}] s, {stats.get('return_status')}")
        return res, stats, bnds

    half = _swing_half_period(_mean_walker(as_asymmetric(walker)))
    released = None  # a stage 1 optimum that is already the final problem's (below)
    if opts.staged and lam_x0 is None and T_lo < half < T_hi:
        # The homotopy on the step periods (module docstring); a stage that fails is skipped.
        T_fix = min(1.2 * half, T_hi)
        for label, T_range in (
            ("stage 0 (T_k fixed)", (T_fix, T_fix)),
            ("stage 1 (T_k >= swing half period)", (half, T_hi)),
        ):
            if opts.period is not None and T_range[0] == T_range[1]:
                continue  # fixed step periods and a fixed total period may conflict
            res, stats, _ = run(w0, lam_x0, lam_g0, T_range, label)
            if stats.get("success"):
                w0 = np.array(res["x"]).ravel()
                lam_x0, lam_g0 = np.array(res["lam_x"]).ravel(), np.array(res["lam_g"]).ravel()
                # A multiplier of a T_k bound that the next problem moves must not carry
                # over where that bound binds (CasADi's sign: < 0 the lower bound, > 0 the
                # upper). Every other one is kept: a bound the final problem shares (T_hi)
                # keeps its real multiplier, and one that does not bind has the barrier's
                # mu / slack, which zeroed left a dual residual (3e-9 on the default
                # problem) that cost the final solve 4 iterations and 87 line-search
                # evaluations to remove, for a step of 1e-11.
                for ix in prob.idx:
                    dt_k, lam_k = w0[ix["dt"]], lam_x0[ix["dt"]]
                    moved_lo = lam_k < 0 and T_range[0] != T_lo and np.isclose(dt_k, T_range[0] / N, rtol=1e-6)
                    moved_hi = lam_k > 0 and T_range[1] != T_hi and np.isclose(dt_k, T_range[1] / N, rtol=1e-6)
                    if moved_lo or moved_hi:
                        lam_x0[ix["dt"]] = 0.0
                if T_range[0] < T_range[1]:
                    # (its lam_x is then res's: only a lower bound moves, and none binds)
                    released = _released_optimum(prob, w0, lam_x0, T_range, T_lo, opts.tol)
    if released is not None:
        stats, bnds = {**stats, "iter_count": 0}, _bounds(prob, walker, opts, stance, (T_lo, T_hi))
        stages.append(f"final: T_k in [{T_lo:.4g}, {T_hi:.4g}] s, the last stage's optimum (its lower T_k bounds "
                      f"inactive; complementarity {released:.1e} <= tol)")
    else:
        res, stats, bnds = run(w0, lam_x0, lam_g0, (T_lo, T_hi), "final")
    if not stats.get("success") and lam_x0 is not None:
        # A warm start that fails is retried cold from the same point.
        res, stats, bnds = run(w0, None, None, (T_lo, T_hi), "final, cold retry")
    sol = _solution(prob, walker, slope, opts, stance, P, res, stats, bnds, iterations, solve_time, build_time,
                    stages)
    if sol.success:
        # A converged NLP is a gait only if forward integration reproduces every
        # step: the pitfall orbits satisfy the constraints at the nodes and strike
        # between them.
        check = validate(sol, multipliers=False)
        if not check.ok:
            sol = replace(sol, success=False, status="Invalid_Step",
                          reason=f"IPOPT converged, but the step is not valid: {check.reason}")
    return sol


def _released_optimum(prob: _Problem, w: np.ndarray, lam_x: np.ndarray, T_range: tuple[float, float],
                      T_lo: float, tol: float) -> float | None:
    """The complementarity that decides whether a staged optimum w (multipliers
    lam_x, CasADi's signs) whose step periods were bounded to T_range [s] is also the
    optimum of the final problem, whose lower bound is T_lo < T_range[0] and whose
    upper bound is the same; None if it is not.

    Every KKT condition is the stage's, except the complementarity of the lower T_k
    bounds, whose slack grows by (T_range[0] - T_lo) / N. If no lower bound binds
    (its multiplier is the barrier's mu / slack), that complementarity z (dt - T_lo
    / N) is computed here: returned if at most tol (IPOPT's own test, unscaled and
    so stricter), else None (the final solve runs). On the default problem this
    saves the final solve's 4 iterations, which moved the state by 1e-11.
    """
    dt = np.array([w[ix["dt"]] for ix in prob.idx])
    z_lo = np.maximum(0.0, -np.array([lam_x[ix["dt"]] for ix in prob.idx]))
    lo = T_range[0] / prob.N
    if np.any(dt <= lo * (1 + 1e-6)):
        return None  # a lower bound binds: its multiplier is real
    complementarity = float(np.max(z_lo * (dt - T_lo / prob.N)))
    return complementarity if complementarity <= tol else None


# ----------------------------------------------------------------- the "auto" strategy

# The pathologic limits (GaitOptions / SideLimits fields), each with the quantity it
# bounds: (group of PATH_GROUPS, a function of the samples x (.., 4), u (.., 2)).
_LIMIT_QUANTITY = {
    "swing_rate_limit": lambda x, u: x[..., 3],
    "ankle_torque_limit": lambda x, u: u[..., 0],
    "hip_torque_limit": lambda x, u: u[..., 1],
    "stance_angle_limits": lambda x, u: x[..., 0],
    "swing_angle_limits": lambda x, u: x[..., 1],
    "hip_angle_limits": lambda x, u: x[..., 1] - x[..., 0],
}
CONTINUATION_STEPS = 4  # limit values between the unconstrained gait and the target (geometric for magnitudes)
OVERSHOOT = (0.85, 0.7)  # limits tightened past the target, each then released back to it (_overshoot)
_FREE_GAITS: dict[tuple, GaitSolution] = {}  # the unconstrained gaits of recent "auto" solves, oldest first
_FREE_GAITS_KEPT = 32
PERIOD_RELAXATION = 1.5  # factor on the default step-period bound 2 pi sqrt(L/g) when it binds a failure


def _attempt(sol: GaitSolution, label: str) -> str:
    return f"{label}: {'ok' if sol.success else sol.status}, objective {sol.objective:.6g}"


def _set_limits(opts: GaitOptions) -> list[str]:
    """The pathologic limit fields that are set, flat or on a side."""
    names = [f for f in _LIMIT_QUANTITY if getattr(opts, f) is not None]
    for side in (opts.left, opts.right):
        if side is not None:
            names += [f for f in _LIMIT_QUANTITY if getattr(side, f) is not None and f not in names]
    return names


def _without_limits(opts: GaitOptions) -> GaitOptions:
    return replace(opts, left=None, right=None, **{f: None for f in _LIMIT_QUANTITY})


def _samples(sol: GaitSolution) -> tuple[np.ndarray, np.ndarray]:
    """Every state (K, 4) and torque (K, 2) sample the NLP bounds: nodes and midpoints of all steps."""
    x = np.concatenate([sol.x.reshape(-1, 4), sol.x_mid.reshape(-1, 4)])
    u = np.concatenate([sol.u.reshape(-1, 2), sol.u_mid.reshape(-1, 2)])
    return x, u


def _between(target, free_extent: tuple[float, float], lam: float, magnitude: bool):
    """A limit value a fraction lam in [0, 1] of the way from the unconstrained
    gait's extent to the target: geometric for a magnitude limit, linear for each
    end of a range (an end the free gait already respects is the target's)."""
    if target is None:
        return None
    if magnitude:
        free = max(abs(free_extent[0]), abs(free_extent[1]))
        return float(target) if free <= target else float(free ** (1 - lam) * target**lam)
    lo, hi = target
    lo_free, hi_free = free_extent
    lo_l = lo if lo_free >= lo else lo_free + lam * (lo - lo_free)
    hi_l = hi if hi_free <= hi else hi_free + lam * (hi - hi_free)
    return (float(lo_l), float(hi_l))


def _limits_at(opts: GaitOptions, free: GaitSolution, lam: float) -> GaitOptions:
    """opts with every set limit moved a fraction lam from the free gait's extent
    (lam = 1: opts itself)."""
    if lam >= 1.0:
        return opts
    x, u = _samples(free)
    extent = {f: (float(np.min(q(x, u))), float(np.max(q(x, u)))) for f, q in _LIMIT_QUANTITY.items()}
    magnitude = {f: f.endswith("_limit") for f in _LIMIT_QUANTITY}

    def moved(owner) -> dict:
        return {f: _between(getattr(owner, f), extent[f], lam, magnitude[f]) for f in _LIMIT_QUANTITY}

    sides = {name: (None if getattr(opts, name) is None else SideLimits(**moved(getattr(opts, name))))
             for name in ("left", "right")}
    return replace(opts, **moved(opts), **sides)


def _continuation(params, slope, opts, free: GaitSolution, steps, first_stance) -> tuple[GaitSolution, str]:
    """Tighten the limits from the unconstrained gait ``free`` to the target in
    CONTINUATION_STEPS warm-started solves; a step that fails is halved (twice at
    most). Returns the last solve (the target's, or the failure) and a label."""
    lam, prev, done, halvings = 0.0, free, 0, 0
    step = 1.0 / CONTINUATION_STEPS
    while lam < 1.0:
        target = min(1.0, lam + step)
        sol = _solve_single(params, slope, _limits_at(opts, free, target), prev, steps, first_stance)
        converged = sol.success or sol.status == "Invalid_Step"  # IPOPT converged: a warm start for the next
        if converged and (target < 1.0 or sol.success):
            lam, prev, done = target, sol, done + 1
            continue
        if (target >= 1.0 and converged) or halvings >= 2:
            return sol, f"continuation in {', '.join(_set_limits(opts))} ({done} steps, then {sol.status})"
        step, halvings = step / 2, halvings + 1
    return prev, f"continuation in {', '.join(_set_limits(opts))} ({done} steps) from the unconstrained gait"


def _tightened(opts: GaitOptions, factor: float) -> GaitOptions:
    """opts with every set limit tightened by ``factor`` in (0, 1): a magnitude
    scaled, a range shrunk towards its middle."""
    def shrink(owner) -> dict:
        out = {}
        for f in _LIMIT_QUANTITY:
            v = getattr(owner, f)
            if v is None:
                out[f] = None
            elif f.endswith("_limit"):
                out[f] = factor * v
            else:
                mid = 0.5 * (v[0] + v[1])
                out[f] = (mid + factor * (v[0] - mid), mid + factor * (v[1] - mid))
        return out

    sides = {name: (None if getattr(opts, name) is None else SideLimits(**shrink(getattr(opts, name))))
             for name in ("left", "right")}
    return replace(opts, **shrink(opts), **sides)


def _overshoot(params, slope, opts, start: GaitSolution, steps, first_stance) -> list[GaitSolution]:
    """Tighten the limits past the target by the OVERSHOOT factors (each solve
    warm-started from the last that converged, from ``start``), and from each of
    them solve the target again, warm-started. A tighter limit's gait is feasible
    at the target, so this reaches a branch that the continuation from above
    misses: at 4 deg, eq. 13, the continuation to 120 deg/s ends on the long-step
    branch (0.0567), while the short-step one (T = 0.58 s, 0.0059) appears below
    112 deg/s. The second factor, 0.7: at 5 deg, 140 deg/s, 0.85 and back stays on
    a long step (0.0068) while 0.7 and back reaches the short one (0.0052, which
    130 deg/s reached with 0.85); 6 deg, 150 deg/s alike (0.021 against 0.0034). The
    deeper factors once reached shuffles and skimming steps at the period bound that
    MuJoCo could not track; the legs-cross-once rows and the skim margin exclude
    those. Returns the target's solves."""
    prev, back = start, []
    for factor in OVERSHOOT:
        sol = _solve_single(params, slope, _tightened(opts, factor), prev, steps, first_stance)
        if not (sol.success or sol.status == "Invalid_Step"):
            break
        prev = sol
        back.append(_solve_single(params, slope, opts, prev, steps, first_stance))
    return back


def _longest_step(params, slope, opts, best: GaitSolution, steps, first_stance) -> GaitSolution | None:
    """The route to the slow branch at the step-period bound: from ``best`` (the
    cheapest success so far), solve with every step period fixed at its upper bound,
    then with the period free again, both warm-started. None where it does not apply:
    a fixed period, a best gait already at the bound, or a torque-free one. The
    branch is not reached by tightening the limit: at 3.5 deg, eq. 13, the
    continuation ends at 45 deg/s on a 0.96 s step (12.44), while 35 deg/s reaches a
    2.006 s one (11.90), which is also feasible at 45 deg/s, where this route finds
    10.23 (a cost that fell as the limit tightened, before the route). Tried where
    the limit does not bind too: 2 deg uphill, eq. 14, the seed's gait (45.8, 0.85 s)
    swings at up to 122 deg/s, so limits of 130-150 deg/s leave it, while 120 deg/s
    binds and reaches the bound's 37.5, whose swing never exceeds 50 deg/s."""
    if opts.step_period is not None or opts.period is not None or not best.objective > 1e-12:
        return None
    T_hi = _period_bounds(_gait_walker(params, steps), opts)[1]
    if float(np.max(best.step_periods)) >= T_hi * (1 - 1e-6):
        return None
    fixed = _solve_single(params, slope, replace(opts, step_period=T_hi), best, steps, first_stance)
    if not (fixed.success or fixed.status == "Invalid_Step"):
        return None
    return _solve_single(params, slope, opts, fixed, steps, first_stance)


def _other_seeds(opts: GaitOptions, slope: float) -> list[str]:
    order = ("passive", "paper_small", "paper_large") if slope > 0 else ("paper_small", "paper_large")
    return [s for s in order if s != opts.seed]


def _solve_auto(params, slope: float, opts: GaitOptions, steps: int, first_stance: str,
                relaxed: str = "") -> GaitSolution:
    """GaitOptions.strategy = "auto" (see there): the seed's solve, then for a
    pathologic limit or a failure the continuation and the other seeds; the best
    forward-checked success, or a failure whose reason names what binds."""
    t0 = time.perf_counter()
    tried: list[tuple[str, GaitSolution]] = []

    def attempt(label: str, o: GaitOptions) -> GaitSolution:
        sol = _solve_single(params, slope, o, None, steps, first_stance)
        tried.append((label, sol))
        return sol

    first = attempt(f"seed {opts.seed}", opts)
    limits = _set_limits(opts)
    if first.success and not limits:
        return _finish(first, f"one solve from the {first.stages[0].removeprefix('seed: ')}", tried, relaxed, t0)
    if limits:
        for seed in [opts.seed, *_other_seeds(opts, slope)]:
            free_opts = replace(_without_limits(opts), seed=seed)
            key = (params, float(slope), free_opts, steps, first_stance)
            free = _FREE_GAITS.get(key)
            if free is None:  # (a limit sweep at one slope shares its unconstrained gait)
                free = attempt(f"unconstrained gait from seed {seed}", free_opts)
                if free.success:
                    _FREE_GAITS[key] = free
                    while len(_FREE_GAITS) > _FREE_GAITS_KEPT:
                        _FREE_GAITS.pop(next(iter(_FREE_GAITS)))
            if free.success:
                break
        if free.success:
            sol, label = _continuation(params, slope, opts, free, steps, first_stance)
            tried.append((label, sol))
            if sol.success or sol.status == "Invalid_Step":
                for factor, back in zip(OVERSHOOT, _overshoot(params, slope, opts, sol, steps, first_stance)):
                    tried.append((f"continuation past the limit (to {factor:g} of it) and back", back))
    # Only solves of the requested problem count (the seed is not part of it).
    def at_target() -> list[tuple[str, GaitSolution]]:
        return [(label, sol) for label, sol in tried if replace(sol.options, seed=opts.seed) == opts]

    if limits:
        done = [sol for _, sol in at_target() if sol.success]
        if done:
            back = _longest_step(params, slope, opts, min(done, key=lambda s: s.objective), steps, first_stance)
            if back is not None:
                tried.append(("the longest step (the period at its bound, then free)", back))

    ok = [sol.objective for _, sol in at_target() if sol.success]
    # Two routes (e.g. the seed and the continuation) to the least optimum are taken
    # as its confirmation; otherwise the other seeds are tried too.
    if not (ok and sum(j <= min(ok) + 1e-6 * max(1.0, abs(min(ok))) for j in ok) >= 2):
        for seed in _other_seeds(opts, slope):
            attempt(f"seed {seed}", replace(opts, seed=seed))
    ok = [(label, sol) for label, sol in at_target() if sol.success]
    if ok:
        # The least objective; among routes that tie with it to 1e-7 (one optimum reached
        # twice), the first, so that round-off does not decide which route is reported.
        least = min(sol.objective for _, sol in ok)
        label, best = next((label, sol) for label, sol in ok
                           if sol.objective <= least + 1e-7 * max(1.0, abs(least)))
        return _finish(best, label, tried, relaxed, t0)
    failures = [sol for _, sol in at_target()] or [sol for _, sol in tried]
    worst = _best_failure(failures)
    reason = (f"no valid gait found ({len(tried)} solves: {'; '.join(label for label, _ in tried)}); "
              f"the closest: {worst.reason}{_binding(worst, opts)}")
    binding = any(sol.active.get("max_step_period") for sol in failures)
    if binding and opts.max_step_period is None and opts.step_period is None and not relaxed:
        T_max = PERIOD_RELAXATION * 2 * math.pi * _gait_walker(params, steps).time_scale
        note = f"max_step_period relaxed from {T_max / PERIOD_RELAXATION:.4g} s to {T_max:.4g} s"
        again = _solve_auto(params, slope, replace(opts, max_step_period=T_max), steps, first_stance, relaxed=note)
        attempts = tuple(_attempt(s, lab) for lab, s in tried) + again.attempts
        if again.success:
            return replace(again, attempts=attempts)
        return replace(again, reason=f"{reason}. Then, with {note}: {again.reason}", attempts=attempts)
    return _finish(replace(worst, reason=reason), "none succeeded", tried, relaxed, t0)


def _best_failure(failures: list[GaitSolution]) -> GaitSolution:
    """The most informative failure: a converged NLP whose step is invalid before an
    infeasible one, the least objective among them."""
    rank = {"Invalid_Step": 0, "Unstable_Solution": 0, "Stability_Not_Met": 0}
    return min(failures, key=lambda s: (rank.get(s.status, 1), s.objective if math.isfinite(s.objective) else 1e300))


def _binding(sol: GaitSolution, opts: GaitOptions) -> str:
    """"; binding: ..." naming each active constraint with its bound and the
    GaitOptions field to change, or ""."""
    parts = []
    if sol.active.get("max_step_period"):
        hi = float(np.max(sol.step_periods))
        parts.append(f"the step period sits at its bound {hi:.4g} s: raise GaitOptions.max_step_period (or lower "
                     f"it, if the long step is the wrong local optimum)")
    for name in _set_limits(opts):
        group = name.removesuffix("_limits").removesuffix("_limit")
        if sol.active.get(group):
            value = getattr(opts, name)
            if value is None:
                shown = "per-side values"
            elif name.endswith("_limit"):
                unit = "deg/s" if name == "swing_rate_limit" else "N m"
                shown = f"{math.degrees(value) if unit == 'deg/s' else value:.4g} {unit}"
            else:
                shown = f"({math.degrees(value[0]):.4g}, {math.degrees(value[1]):.4g}) deg"
            parts.append(f"{group} is at its limit {shown}: relax GaitOptions.{name}")
    return ("; binding: " + "; ".join(parts)) if parts else ""


def _finish(sol: GaitSolution, label: str, tried, relaxed: str, t0: float) -> GaitSolution:
    """The chosen solution with its strategy and every attempt; solve and build
    times and iterations summed over the attempts."""
    strategy = f"{label}; {relaxed}" if relaxed else label
    sols = [s for _, s in tried]
    return replace(
        sol,
        strategy=strategy,
        attempts=tuple(_attempt(s, lab) for lab, s in tried),
        solve_time=sum(s.solve_time for s in sols) if sols else sol.solve_time,
        build_time=sum(s.build_time for s in sols) if sols else sol.build_time,
        iterations=sum(s.iterations for s in sols) if sols else sol.iterations,
    )


def _optimize_stable(params, slope: float, opts: GaitOptions, initial, steps: int, first_stance: str) -> GaitSolution:
    """optimize_gait with GaitOptions.stability.

    The gait without the stability rows first (the same problem, its strike-rate
    bound included: its objective is the price's reference), then the stability
    problem (effort under rho fixed at the bound), warm-started from it, its
    sensitivity variables seeded by walker.stability.map_jacobian. A bound that
    fails straight away is approached in StabilityOptions.steps solves geometric in
    rho. ``minimize`` is a descent of such solves, rho_{i+1} = 0.85 rho_i, each
    warm-started from the last success, until one fails (or the effort exceeds the
    budget), then a bisection in log rho to 1 %: the smallest feasible rho found,
    with the least effort there. (Minimizing rho as the NLP's objective, with the
    effort as a small regularization, was tried first and measured: from the
    2 deg uphill gait IPOPT ends at its iteration limit with rho = 0.099 against
    multipliers of 2.26, and from the passive 3 deg gait in Restoration_Failed.)
    Every solution's multipliers are recomputed (numpy) and a spectral radius above
    the bound is not a success."""
    so = opts.stability
    base_opts = replace(opts, stability=None, min_strike_rate=min_strike_rate(opts, steps))
    warm_stable = isinstance(initial, GaitSolution) and initial.stability is not None and initial.steps == steps
    base = optimize_gait(params, slope, base_opts, initial, steps=steps, first_stance=first_stance)
    rho0 = base.max_multiplier if base.success else math.nan
    if not base.success and not warm_stable:
        return replace(base, reason=f"the gait without the stability bound did not solve, so the bound was not "
                                    f"tried: {base.reason}")
    walker, stance = base.params, base.stance
    ps = _step_vectors(walker, slope, stance)
    prob, build_time = _problem(opts, ps)
    build_time += base.build_time
    P = _parameters(walker, opts, ps)
    cap = so.max_multiplier if so.max_multiplier is not None else 10.0
    from_stable = warm_stable and len(initial.warm["x"]) == prob.n_w
    if from_stable:
        w0, lam_x = initial.warm["x"], initial.warm["lam_x"]
        lam_g = _warm_lam_g(prob.groups, prob.n_g, initial.warm)
        start_rho = initial.stability.rho
        seed = f"warm start from a stability solution (rho {start_rho:.4g})"
    else:
        n_base = len(base.warm["x"])
        w0 = np.zeros(prob.n_w)
        w0[:n_base] = base.warm["x"]
        J, _, sens = map_jacobian(opts.transcription, base.x, base.u, base.x_mid, base.u_mid, base.dt, ps)
        for k, (S, _) in enumerate(sens):
            w0[prob.stab["S"][k]] = S
        start_rho = max(rho0, RHO_MIN)
        if "L" in prob.stab:
            w0[prob.stab["L"]], w0[prob.stab["M"]] = stein_seed(J, min(cap, start_rho))
        lam_x = np.zeros(prob.n_w)
        lam_x[:n_base] = base.warm["lam_x"]
        lam_g = _warm_lam_g(prob.groups, prob.n_g, base.warm)
        seed = f"the gait without the bound (max |multiplier| {rho0:.4g})"
    T_lo, T_hi = _period_bounds(walker, opts)
    stages = [*base.stages, f"stability seed: {seed}"]
    iterations, solve_time = base.iterations, base.solve_time

    def solve(target: float, start: tuple) -> tuple[dict, dict, tuple, bool]:
        """One solve with rho fixed at ``target`` (less BOUND_MARGIN: the rows hold to
        IPOPT's tolerance, and at a multiple root, where the optimum tends to put
        them, that moves the roots by its square root), warm-started from ``start``
        (w, lam_x, lam_g), retried cold from the same point if it fails."""
        nonlocal iterations, solve_time, build_time
        w, lx, lg = start
        hi = target * (1 - BOUND_MARGIN)
        bnds = _bounds(prob, walker, opts, stance, (T_lo, T_hi), (hi, hi))
        # From the gait without the bound, the new rows' multipliers are zeros: far.
        res, stats, seconds, built = _call(prob, opts, P, bnds, w, lx, lg, far=start is seeded)
        if not stats.get("success") and lx is not None:
            res, stats, s2, b2 = _call(prob, opts, P, bnds, w, None, None)
            seconds, built = seconds + s2, built + b2
        solve_time += seconds
        build_time += built
        iterations += int(stats.get("iter_count", 0))
        ok = bool(stats.get("success"))
        note = ""
        if ok:
            w = np.array(res["x"]).ravel()
            radius = float(np.max(np.abs(np.linalg.eigvals(np.array(prob.stab["J"](w, P))))))
            if not radius <= target + 1e-12:  # a spurious point of the closed Jury rows (walker.stability)
                ok, note = False, f", but max |multiplier| {radius:.4g}: a degenerate point of the rows"
            elif so.effort_budget is not None and float(prob.aux(w, P)[2]) > so.effort_budget:
                ok, note = False, ", over the effort budget"
        stages.append(f"stability (rho = {target:.4g}): {stats.get('return_status')}{note}")
        return res, stats, bnds, ok

    def after(res: dict) -> tuple:
        return np.array(res["x"]).ravel(), np.array(res["lam_x"]).ravel(), np.array(res["lam_g"]).ravel()

    start = (w0, lam_x, lam_g)
    seeded = None if from_stable else start  # the start whose new multipliers are zeros
    done: list[float] = []  # the bounds solved, in order
    failed_at = math.nan
    best = None  # (res, stats, bnds) of the last success
    # Reach the cap (the bound, or with minimize the cap if it binds): straight, then in steps.
    if start_rho > cap or not so.minimize:
        res, stats, bnds, ok = solve(cap, start)
        if not ok and start_rho > cap and so.steps > 1:
            path = [float(start_rho * (cap / start_rho) ** (i / so.steps)) for i in range(1, so.steps + 1)]
            for target in path:
                res, stats, bnds, ok = solve(target, start)
                if not ok:
                    break
                done.append(target)
                start = after(res)
        elif ok:
            done.append(cap)
        if ok:
            best, start = (res, stats, bnds), after(res)
        else:
            failed_at = path[len(done)] if start_rho > cap and so.steps > 1 else cap
    else:
        res, stats, bnds, ok = solve(start_rho, start)  # the unconstrained gait, now with the NLP's rows
        if ok:
            done.append(start_rho)
            best, start = (res, stats, bnds), after(res)
    if so.minimize and best is not None:
        lo_fail, hi_ok = math.nan, done[-1]
        for _ in range(30):  # descend
            target = 0.85 * hi_ok
            if target < RHO_MIN:
                break
            res, stats, bnds, ok = solve(target, start)
            if not ok:
                lo_fail = target
                break
            done.append(target)
            hi_ok, best, start = target, (res, stats, bnds), after(res)
        while math.isfinite(lo_fail) and hi_ok / lo_fail > 1.01:  # bisect in log rho
            target = math.sqrt(lo_fail * hi_ok)
            res, stats, bnds, ok = solve(target, start)
            if ok:
                done.append(target)
                hi_ok, best, start = target, (res, stats, bnds), after(res)
            else:
                lo_fail = target
        failed_at = lo_fail
    if best is not None:
        res, stats, bnds = best
    sol = _solution(prob, walker, slope, opts, stance, P, res, stats, bnds, iterations, solve_time, build_time,
                    stages)
    w = np.array(res["x"]).ravel()
    own = sorted_eigenvalues(np.array(prob.stab["J"](w, P)))
    _, _, effort = (np.array(v).ravel() for v in prob.aux(w, P))
    unc = base.objective if base.success else math.nan
    rho = done[-1] if done else float(w[prob.stab["rho"]])
    report = StabilityReport(
        bound=so.max_multiplier,
        rho=rho,
        multipliers=own,
        max_multiplier=float(np.max(np.abs(own))),
        unconstrained_objective=unc,
        unconstrained_max_multiplier=rho0,
        effort=float(effort[0]),
        effort_ratio=float(effort[0]) / unc if unc > _EFFORT_FLOOR else math.nan,
        # CasADi: grad f + J_g^T lam_g + lam_x = 0, so d f / d rho = -lam_x of the fixed rho.
        rho_dual=-float(np.array(res["lam_x"]).ravel()[prob.stab["rho"]]),
        path=tuple(done),
        infeasible_below=failed_at if so.minimize else math.nan,
    )
    sol = replace(sol, stability=report)
    if best is None:
        why = "" if stats.get("success") else f" (IPOPT: {sol.status})"
        # IPOPT converged, yet the bound is not met (a degenerate point of the rows, or
        # over the effort budget): a status of its own, not IPOPT's success.
        status = "Stability_Not_Met" if stats.get("success") else sol.status
        return replace(sol, success=False, status=status, reason=(
            f"the stability constraint max |multiplier| <= {failed_at:.4g} could not be met{why}; the gait without "
            f"it has {rho0:.4g}" + (f", {done[-1]:.4g} was reached" if done else "")
            + (": raise optimizer.stability.max_multiplier" if not so.minimize else "")
            + (f". {sol.reason}" if sol.reason else "")))
    if not sol.success:
        return sol
    # Never a silent acceptance: recompute the spectral radius from the arrays.
    recomputed = sol.max_multiplier
    if not recomputed <= rho + 1e-12:
        return replace(sol, success=False, status="Unstable_Solution",
                       reason=f"the stability rows hold, but the recomputed max |multiplier| {recomputed:.6g} exceeds "
                              f"the bound {rho:.6g} (a degenerate boundary point of the stability constraint)")
    check = validate(sol, multipliers=False)
    if not check.ok:
        return replace(sol, success=False, status="Invalid_Step",
                       reason=f"IPOPT converged, but the step is not valid: {check.reason}")
    return sol


def _parameters(walker, opts: GaitOptions, ps: Sequence[np.ndarray]) -> np.ndarray:
    """The NLP's parameter vector P (without the stability problem's effort weight)."""
    guard = [1.0 if opts.early_strike_guard and not p[7] > p[4] * (1 + 1e-12) else 0.0 for p in ps]
    return np.r_[np.concatenate(ps), guard, opts.speed or 0.0, walker.torque_scale, opts.guard_margin,
                 opts.swing_clearance]


def _call(prob: _Problem, opts: GaitOptions, P: np.ndarray, bnds: tuple, w_init: np.ndarray,
          lam_x: np.ndarray | None, lam_g: np.ndarray | None, far: bool = False) -> tuple[dict, dict, float, float]:
    """One solver call (opts.solver: IPOPT, or fatrop on the stage-wise form with
    IPOPT as its fallback): (result, stats, solve time [s], build time spent [s]);
    a warm start when multipliers are given, ``far`` from the solution if so
    (ipopt_options)."""
    if opts.solver != "ipopt" and prob.stage_form() is not None:
        res, stats, seconds, built = _call_fatrop(prob, opts, P, bnds, w_init, lam_x, lam_g)
        if stats.get("success") or opts.solver == "fatrop":
            return res, stats, seconds, built
        failed = stats
        # "auto": IPOPT is the fallback of a fatrop call that fails.
        res, stats, more, built2 = _call_ipopt(prob, opts, P, bnds, w_init, lam_x, lam_g, far)
        stats = {**stats, "fallback": f"fatrop: {failed.get('return_status')}"}
        return res, stats, seconds + more, built + built2
    return _call_ipopt(prob, opts, P, bnds, w_init, lam_x, lam_g, far)


def _call_fatrop(prob: _Problem, opts: GaitOptions, P: np.ndarray, bnds: tuple, w_init: np.ndarray,
                 lam_x: np.ndarray | None, lam_g: np.ndarray | None) -> tuple[dict, dict, float, float]:
    """One fatrop call on the stage-wise form of prob (walker.stagewise), returned in
    prob's layout: (result {x, f, g, lam_x, lam_g}, stats, solve time [s], build time
    spent [s]). A warm start (multipliers given) starts from a small barrier (mu_init
    1e-6, as IPOPT's warm start); fatrop takes no initial multipliers."""
    lbx, ubx, lbg, ubg = bnds
    t0 = time.perf_counter()
    sp = prob.stage_form()
    lbz, ubz, lbgz, ubgz = sp.bounds(lbx, ubx, lbg, ubg)
    fopts = {"tol": opts.tol, "max_iter": opts.max_iter, "print_level": 5 if opts.verbose else 0}
    if lam_x is not None:
        fopts["mu_init"] = 1e-6
    solver = sp.solver((lbz, ubz, lbgz, ubgz), {"fatrop": fopts, "print_time": opts.verbose})
    built = time.perf_counter() - t0
    prob.build_time += built
    x0 = np.clip(w_init, lbx, ubx)
    z0 = np.clip(sp.to_stage(x0, P), lbz, ubz)
    t0 = time.perf_counter()
    try:
        r = solver(x0=z0, p=P, lbx=lbz, ubx=ubz, lbg=lbgz, ubg=ubgz)
        stats = dict(solver.stats())
    except RuntimeError as err:
        res, stats = solver_error(err, x0, prob.n_g)
        return res, stats, time.perf_counter() - t0, built
    seconds = time.perf_counter() - t0
    w = sp.from_stage(np.array(r["x"]).ravel())
    lx, lg = sp.multipliers_from_stage(np.array(r["lam_x"]).ravel(), np.array(r["lam_g"]).ravel())
    f, g = (np.array(v).ravel() for v in sp.original(w, P))  # the original NLP's values at w
    res = {"x": w, "f": float(f[0]), "g": g, "lam_x": lx, "lam_g": lg}
    stats["return_status"] = "Solve_Succeeded" if stats.get("success") else f"fatrop_{stats.get('return_status')}"
    stats["solver"] = "fatrop"
    return res, stats, seconds, built


def _call_ipopt(prob: _Problem, opts: GaitOptions, P: np.ndarray, bnds: tuple, w_init: np.ndarray,
                lam_x: np.ndarray | None, lam_g: np.ndarray | None, far: bool = False
                ) -> tuple[dict, dict, float, float]:
    """One IPOPT call (see _call)."""
    lbx, ubx, lbg, ubg = bnds
    before = prob.build_time
    solver = prob.solver(opts.tol, opts.max_iter, opts.verbose, lam_x is not None, opts.max_solve_time,
                         far and lam_x is not None)
    built = prob.build_time - before
    args = {"x0": np.clip(w_init, lbx, ubx), "p": P, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
    if lam_x is not None:
        args.update({"lam_x0": lam_x, "lam_g0": lam_g})
    t0 = time.perf_counter()
    try:
        res = solver(**args)
        stats = solver.stats()
    except RuntimeError as err:  # e.g. an evaluation error CasADi raises instead of a status
        res, stats = solver_error(err, args["x0"], prob.n_g)
    return res, stats, time.perf_counter() - t0, built


def _solution(prob, walker, slope, opts, stance, P, res, stats, bnds, iterations, solve_time, build_time,
              stages) -> GaitSolution:
    N, n = prob.N, prob.steps
    w = np.array(res["x"]).ravel()
    g = np.array(res["g"]).ravel()
    _, ubx, lbg, ubg = bnds
    x = prob.states(w)
    u = prob.take(w, "U", 2)
    xm, um = prob.take(w, "Xc", 4), prob.take(w, "Uc", 2)
    dt = np.array([w[ix["dt"]] for ix in prob.idx])
    effort, lengths, _ = (np.array(v).ravel() for v in prob.aux(w, P))
    rms = np.zeros((n, 2))
    for k in range(n):
        wq, samples = _quadrature(opts.transcription, u[k], um[k])
        rms[k] = np.sqrt(wq @ samples**2 / wq.sum())
    viol = constraint_violations(prob.groups, w, g, bnds)
    active = {}
    for name in PATH_GROUPS:
        lims = [_phase_limits(opts, s)[name] for s in stance]
        if any(lim is not None for lim in lims):
            sl = prob.groups[name]
            margin = np.minimum(g[sl] - lbg[sl], ubg[sl] - g[sl])
            scale = max(1.0, np.max(np.abs(ubg[sl][np.isfinite(ubg[sl])]), initial=1.0))
            active[name] = bool(np.min(margin) < 1e-6 * scale)
    if opts.step_period is None:
        dt_hi = ubx[[ix["dt"] for ix in prob.idx]]
        active["max_step_period"] = bool(np.any(np.abs(dt - dt_hi) < 1e-6 * dt))
    lead_lo = opts.min_step_lead if opts.min_step_lead is not None else 0.01 * walker.leg_length
    active["min_step_lead"] = bool(np.any(lengths <= lead_lo * (1 + 1e-6)))  # the degenerate shuffle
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
        reason = f"IPOPT: {status}" + (f"; largest violation {viol[worst]:.3g} in '{worst}'" if viol[worst] > 1e-6
                                       else "")
        if status in ("Infeasible_Problem_Detected", "Restoration_Failed", "Local_Infeasibility"):
            reason += " (the constraints admit no periodic step: relax them)"
    return GaitSolution(
        params=walker,
        slope=slope,
        options=opts,
        stance=stance,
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
        active=active,
        stages=tuple(stages),
        warm={"x": w, "lam_x": np.array(res["lam_x"]).ravel(), "lam_g": np.array(res["lam_g"]).ravel(),
              "layout": group_layout(prob.groups)},
    )


def _quadrature(transcription: str, u: np.ndarray, u_mid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(weights, samples (K, 2)) of one step's torques by the transcription's
    quadrature: Simpson over nodes and midpoints, else the trapezoid over the nodes."""
    if transcription == "hermite_simpson":
        return simpson_samples(u, u_mid)
    w = np.ones(len(u))
    w[0] = w[-1] = 0.5
    return w, u


# ---------------------------------------------------------------- continuation


def continue_gait(
    params: WalkerParams | AsymmetricWalkerParams,
    slopes: Sequence[float],
    options: GaitOptions | None = None,
    values: Sequence[GaitOptions] | None = None,
    *,
    steps: int = 1,
) -> list[GaitSolution]:
    """Continuation along a list of slopes (or, with ``values``, along a list of
    options that differ in constraint values at one slope): each solve is
    warm-started from the previous successful one (along slopes, moved on the
    polynomial through the last few: ``_predicted_start``), with the built solver
    reused.
    A warm-started solve that fails is retried cold.

    Args:
        params: the walker.
        slopes: (m,) slopes gamma [rad], positive downhill, solved in the order
            given; with ``values`` exactly one slope.
        options: the GaitOptions of every solve (default GaitOptions()).
        values: (m,) GaitOptions to solve in turn at the one slope, e.g. a
            swing_rate_limit [rad/s] tightened step by step.
        steps: steps per gait n (1, or 2 for a stride).

    Returns:
        (m,) GaitSolution, one per slope or per options.
    """
    opts = options or GaitOptions()
    if values is not None:
        if len(slopes) != 1:
            raise ValueError("with values, give exactly one slope")
        runs = [(float(slopes[0]), v) for v in values]
    else:
        runs = [(float(s), opts) for s in slopes]
    out: list[GaitSolution] = []
    successes: list[GaitSolution] = []  # the last few successes, oldest first
    for slope, o in runs:
        start = _predicted_start(successes, slope, values is None)
        sol = optimize_gait(params, slope, o, initial=start, steps=steps)
        if not sol.success and successes:
            sol = optimize_gait(params, slope, o, steps=steps)
        out.append(sol)
        if sol.success:
            successes = [*successes[-(PREDICTOR_POINTS - 1):], sol]
    return out


PREDICTOR_POINTS = 4  # successes the slope continuation's predictor extrapolates through


def _predicted_start(successes: Sequence[GaitSolution], slope: float, along_slope: bool):
    """The warm start of a slope continuation's next solve: the last success's
    solution moved to ``slope`` [rad] along the polynomial through the last (up to
    PREDICTOR_POINTS) successes' primal variables, against the slope (Lagrange
    extrapolation; their multipliers kept: a sign change of an extrapolated bound
    multiplier would mislead IPOPT); the last success itself when there is no such
    polynomial (one success, a continuation in option values) and None before the
    first. Points with another NLP size or a repeated slope are left out. Measured
    on the 32-slope eq. 14 sweep (0.25-8 deg): 187 IPOPT iterations from the last
    success, 163 along the secant (2 points), 149 with 4 points (the same gaits to
    2e-15); a failed warm-started solve is retried cold anyway."""
    if not successes:
        return None
    last = successes[-1]
    wb = last.warm.get("x")
    if not along_slope or wb is None:
        return last
    pts = [last]
    for s in reversed(successes[:-1]):
        w = s.warm.get("x")
        if w is not None and len(w) == len(wb) and all(s.slope != p.slope for p in pts):
            pts.append(s)
    if len(pts) < 2:
        return last
    x = np.zeros_like(wb)
    for i, pi in enumerate(pts):
        weight = math.prod((slope - pj.slope) / (pi.slope - pj.slope) for j, pj in enumerate(pts) if j != i)
        x = x + weight * pi.warm["x"]
    return replace(last, warm={**last.warm, "x": x})


# ------------------------------------------------------------------ validation


@dataclass(frozen=True)
class Validation:
    """Forward-integration check of a GaitSolution (independent of the NLP), step by step.

    Attributes:
        strike_times: (n,) first foot strike of each step's forward integration
            from its first node, under its own torque schedule [s] (NaN where the
            integration did not strike).
        step_period_errors: (n,) strike_times - T_k [s].
        early_strike: some step strikes before its last node (by more than
            ``tol`` T_k): the solution is not a valid gait. (A late strike is the
            discretization error of a coarse grid, reported in step_period_errors:
            2 % at N = 10 with the paper's scheme.)
        state_errors: (n,) max |x_sim(T_k) - x_k[N]|, each step integrated without
            events to the optimizer's final time against its final node,
            pre-impact [rad and rad/s].
        end_state_errors: (n,) max |Delta(x_sim(strike)) - x_{k+1}[0]|: the link
            of each integrated step to the next step's first node.
        impact_link: max |x_{k+1}[0] - Delta(x_k[N])| of the solution's own nodes,
            with the compiled model.
        multipliers: (4,) eigenvalues of the n-step return map under the
            feedforward torque profiles (variational equations with the saltation
            matrix, or central differences: validate's ``method``), sorted by
            decreasing modulus; NaN when not computed.
        max_multiplier, stable.
        max_defect: dynamics and impact residuals recomputed in numpy.
        grazes: (n,) depth [m] of the deepest graze each step's forward integration
            came through (GRAZE_DEPTH), 0 where none.
        ok: every step strikes, none early, and max_defect < 1e-6.
        reason: why not ok.
    """

    strike_times: np.ndarray
    step_period_errors: np.ndarray
    early_strike: bool
    state_errors: np.ndarray
    end_state_errors: np.ndarray
    impact_link: float
    multipliers: np.ndarray
    max_multiplier: float
    stable: bool
    max_defect: float
    ok: bool
    reason: str
    grazes: np.ndarray = field(default_factory=lambda: np.zeros(1))

    @property
    def strike_time(self) -> float:
        """Strike time of the first step [s] (of the only one, for a one-step gait)."""
        return float(self.strike_times[0])

    @property
    def step_period_error(self) -> float:
        """The step period error of largest magnitude [s] (NaN if a step did not strike)."""
        e = self.step_period_errors
        return float(e[np.argmax(np.abs(e))]) if np.all(np.isfinite(e)) else math.nan

    @property
    def state_error(self) -> float:
        """Largest of state_errors."""
        return float(np.max(self.state_errors))

    @property
    def end_state_error(self) -> float:
        """Largest of end_state_errors."""
        return float(np.max(self.end_state_errors))

    @property
    def errors(self) -> dict[str, float]:
        """Per step k: strike_time_error_k [s] and end_state_error_k [rad, rad/s];
        and impact_link."""
        out: dict[str, float] = {}
        for k in range(len(self.strike_times)):
            out[f"strike_time_error_{k}"] = float(self.step_period_errors[k])
            out[f"end_state_error_{k}"] = float(self.end_state_errors[k])
        out["impact_link"] = float(self.impact_link)
        return out

    def metrics(self) -> dict[str, float | bool]:
        return {
            "validate/ok": bool(self.ok),
            "validate/early_strike": bool(self.early_strike),
            "validate/state_error": self.state_error,
            "validate/end_state_error": self.end_state_error,
            "validate/step_period_error_s": self.step_period_error,
            "validate/max_multiplier": float(self.max_multiplier),
            "validate/stable": bool(self.stable),
            "validate/max_defect": float(self.max_defect),
            "validate/max_graze_mm": float(np.max(self.grazes)) * 1e3,
        }




def _graze_depth(sol: GaitSolution, k: int, side: str, t_strike: float, tol: float) -> float | None:
    """Depth [m] of the graze that step k's forward integration (without events)
    goes through around an early strike at ``t_strike`` [s], if it is one: from
    0.05 T_k before it to the end of the tolerance, the swing foot, where ahead of
    the stance foot, is never deeper than GRAZE_DEPTH below the slope, and it is
    above the slope again after its deepest sample. None if it is a strike.
    Sampled at the torque nodes and three points in each interval, integrated node
    to node (N one-interval flows, three more per interval in the window)."""
    T = float(sol.step_periods[k])
    torque, p = sol.torque_schedule(k), sol._vectors[k]
    height, lead = numeric("guard"), numeric("swing_foot_ahead")
    lo, hi = t_strike - 0.05 * T, T * (1 - tol)
    x, samples = np.asarray(sol.x[k, 0], dtype=float), []
    try:
        for j, coeffs in enumerate(torque.coeffs):
            piece, t0 = PiecewiseTorque(h=torque.h, coeffs=coeffs[None]), j * torque.h
            if t0 + torque.h >= lo and t0 <= hi:
                samples += [(t0 + f * torque.h, flow(sol.params, sol.slope, x, f * torque.h, piece, stance=side))
                            for f in (0.25, 0.5, 0.75)]
            x = flow(sol.params, sol.slope, x, torque.h, piece, stance=side)
            samples.append((t0 + torque.h, x))
    except RuntimeError as err:  # CVODES gave up
        raise_if_interrupt(err)
        return None
    window = sorted((t, float(height(xs, p))) for t, xs in samples if lo <= t <= hi and float(lead(xs, p)) > 0.0)
    if not window:
        return None
    heights = np.array([h for _, h in window])
    deepest = int(np.argmin(heights))
    depth = max(0.0, -float(heights[deepest]))
    if depth > GRAZE_DEPTH or not np.any(heights[deepest:] > 0.0):
        return None
    return depth


def _back_crossing(times: np.ndarray, states: np.ndarray, p: np.ndarray, t_strike: float) -> float | None:
    """The first time [s] before the strike at which the swing foot, after it has
    been ahead of the stance foot and above the slope, is behind it again, or None.

    The rule "a step's legs cross once". A swing leg that swings back past the
    stance leg meets the slope at the stance foot (both feet are at one point when
    the legs cross), so any foot of nonzero size strikes there: MuJoCo's spheres do,
    and the step ends with the feet together. The point-foot strike rule (a downward
    crossing of the slope ahead) misses it, because the foot's height and lead vanish
    together. Found on the constrained "shuffle" optima, e.g. 3.5 deg, eq. 13, a
    35 deg/s swing-rate limit: the swing leg goes ahead, back behind at 1.04 s and
    ahead again, at the 2.006 s period bound.

    Args: times (M,) [s] and states (M, 4) of one forward-integrated step (its dense
    samples, integrate_step), p the step's parameter vector, t_strike [s].
    Sampled at the samples only: a back crossing shorter than one sample interval
    (a quarter of a torque interval) is not seen. "Above the slope" is the strike
    function's sign (walker.simulate's scan values, one mapped call).
    """
    before = np.asarray(times) < t_strike
    if not np.any(before):
        return None
    lead, elev, _ = _grid_values(np.asarray(states)[before], p)
    armed = np.cumsum((lead > 0.0) & (elev > 0.0)) > 0  # ahead and above at this sample or before
    back = np.flatnonzero(armed[:-1] & (lead[1:] < 0.0))
    return float(np.asarray(times)[back[0] + 1]) if back.size else None


def recompute_defects(sol: GaitSolution) -> float:
    """Max dynamics and impact residual of the solution recomputed in numpy from
    its arrays with the compiled model (not the NLP's expression graph)."""
    impact = numeric("impact")
    N, n, tr = sol.intervals, sol.steps, sol.options.transcription
    M, bias = numeric("mass_matrix"), numeric("bias")
    B = np.array([[1.0, -1.0], [0.0, 1.0]])
    worst = 0.0
    for k, p in enumerate(sol._vectors):
        h, x, u = float(sol.dt[k]), sol.x[k], sol.u[k]
        worst = max(worst, float(np.max(np.abs(sol.x[(k + 1) % n, 0] - impact(x[-1], p)))))
        if tr == "paper":
            q = x[:, :2]
            for j in range(1, N):
                v = (q[j + 1] - q[j - 1]) / (2 * h)
                a = (q[j + 1] - 2 * q[j] + q[j - 1]) / h**2
                worst = max(worst, float(np.max(np.abs(M(q[j], p) @ a + bias(q[j], v, p) - B @ u[j]))))
            continue
        f = _dynamics_at(x, u, p)  # (N + 1, 4), one call for all nodes
        if tr == "trapezoidal":
            r = x[1:] - x[:-1] - h / 2 * (f[:-1] + f[1:])
        else:
            fc = _dynamics_at(sol.x_mid[k], sol.u_mid[k], p)
            r = np.concatenate([
                x[1:] - x[:-1] - h / 6 * (f[:-1] + 4 * fc + f[1:]),
                sol.x_mid[k] - (x[:-1] + x[1:]) / 2 - h / 8 * (f[:-1] - f[1:]),
            ])
        worst = max(worst, float(np.max(np.abs(r))))
    return worst


@cache
def _mapped_dynamics(count: int) -> NumericFunction:
    """model.dynamics mapped over ``count`` (state, torque) pairs: (X (4, count),
    U (2, count), p) -> (4, count)."""
    X, U, p = ca.SX.sym("X", 4, count), ca.SX.sym("U", 2, count), ca.SX.sym("p", N_PARAMS)
    return NumericFunction(ca.Function("dynamics_map", [X, U, p],
                                       [model().dynamics.map(count)(X, U, ca.repmat(p, 1, count))]))


def _dynamics_at(x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(M, 4) model dynamics at the states x (M, 4) under torques u (M, 2)."""
    return _mapped_dynamics(len(x))(x.T, u.T, p).T


def _open_loop_map(sol: GaitSolution, x0: np.ndarray) -> np.ndarray | None:
    """Post-impact state (4,) after the n steps of ``sol`` from x0, each step under
    its own feedforward torque schedule and stance leg; None if a step does not strike."""
    x = np.asarray(x0, dtype=float)
    for k, side in enumerate(sol.stance):
        opts = SimulationOptions(max_step_time=3.0 * float(sol.step_periods[k]))
        sim = simulate(sol.params, sol.slope, x, 1, torque=sol.torque_schedule(k), options=opts, first_stance=side)
        if not sim.ok:
            return None
        x = sim.post_impact_states[1]
    return x


def _fd_map_jacobian(sol: GaitSolution, fd_step: float) -> np.ndarray:
    """(4, 4) central differences (step fd_step) of the n-step open-loop map at
    sol.x[0, 0] (simulate, step by step); NaN if a perturbed map does not strike.
    The independent check of _sensitivity_map_jacobian."""
    J = np.zeros((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = fd_step
        xp, xm = _open_loop_map(sol, sol.x[0, 0] + e), _open_loop_map(sol, sol.x[0, 0] - e)
        if xp is None or xm is None:
            return np.full((4, 4), np.nan)
        J[:, j] = (xp - xm) / (2 * fd_step)
    return J


def _sensitivity_map_jacobian(sol: GaitSolution, first: tuple | None = None) -> np.ndarray:
    """(4, 4) Jacobian of the n-step open-loop map at sol.x[0, 0], the product of
    the steps' Jacobians (walker.step_map: variational equations, saltation matrix
    and impact Jacobian) along the open-loop trajectory from sol.x[0, 0]. ``first``:
    (t_strike, x_minus) of step 0's forward integration from sol.x[0, 0], if done.
    NaN if a step does not strike."""
    impact = numeric("impact")
    J, x = np.eye(4), np.asarray(sol.x[0, 0], dtype=float)
    for k in range(sol.steps):
        T, torque, p = float(sol.step_periods[k]), sol.torque_schedule(k), sol._vectors[k]
        if k == 0 and first is not None:
            t_strike, x_minus = first
        else:
            _, _, t_strike, x_minus, bad, _ = integrate_step(p, x, torque, 3.0 * T)
            if bad is not None:
                return np.full((4, 4), np.nan)
        J = map_step_jacobian(p, x, torque, t_strike, x_minus) @ J
        x = impact(x_minus, p)
    return J


def validate(
    sol: GaitSolution,
    multipliers: bool = True,
    fd_step: float = 1e-5,
    tol: float = 0.02,
    method: str = "sensitivity",
) -> Validation:
    """Forward-integrate every optimized step in the analytic model.

    Step k starts at sol.x[k, 0] with its own stance leg, under the torque
    sol.sample(k, t)[1] (the interpolation the transcription implies, held after
    T_k), in one CVODES integration (walker.step_map.integrate_step, simulate's
    strike and graze rules). Reports each step's strike time against its last node
    (earlier by more than tol T_k is not a valid gait), its state error, the link
    of its post-impact state to the next step's first node, the multipliers of the
    n-step return map under those feedforward torques (for a torque-free downhill
    solution, the passive multipliers) and recomputed defects.

    The multipliers come from ``method``: "sensitivity" (default), the variational
    equations with the saltation matrix at each strike and the impact Jacobian; or
    "finite_difference", central differences with step fd_step of the map
    integrated step by step with simulate (8 n one-step integrations; the
    independent check of the first, and the old path). A gait with torques strikes
    at the end of its profile, where the torque's slope jumps to the hold's zero:
    the map is C1 there with a jump in its second derivative, so central
    differences err by O(fd_step) (about 2e-4 in the Jacobian at 1e-5 on the
    2 deg uphill gait), the sensitivities by the integration tolerance.

    Args:
        sol: the GaitSolution of optimize_gait (n steps, N intervals each).
        multipliers: also compute the n-step map's multipliers (else NaN).
        fd_step: central-difference step of the post-impact state [rad, rad/s]
            (method "finite_difference" only).
        tol: an early strike is one before (1 - tol) T_k [-, fraction of the
            step period].
        method: "sensitivity" or "finite_difference", as above.

    Returns:
        Validation, with (n,) arrays per step and (4,) multipliers.

    Never raises for a bad solution: non-finite arrays, a step period beyond the
    forward integration's bound, or an integrator failure give ok=False with a
    reason. Work bound: n one-step integrations of at most 3 T_k each, and for the
    multipliers one variational integration per step (plus n - 1 integrations of
    the open-loop steps), or 8 n one-step integrations with finite differences.
    """
    if method not in ("sensitivity", "finite_difference"):
        raise ValueError(f"method must be 'sensitivity' or 'finite_difference', got {method!r}")
    n = sol.steps
    nan_n = np.full(n, math.nan)

    def failed(reason: str, defect: float = math.inf) -> Validation:
        return Validation(
            strike_times=nan_n,
            step_period_errors=nan_n,
            early_strike=False,
            state_errors=np.full(n, math.inf),
            end_state_errors=np.full(n, math.inf),
            impact_link=math.nan,
            multipliers=np.full(4, np.nan + 0j),
            max_multiplier=math.inf,
            stable=False,
            max_defect=defect,
            ok=False,
            reason=reason,
            grazes=np.zeros(n),
        )

    arrays = (sol.x, sol.u, sol.x_mid, sol.u_mid, sol.dt)
    if not (all(np.all(np.isfinite(a)) for a in arrays) and np.all(sol.step_periods > 0.0)):
        return failed("the solution is not finite (a failed solve's iterate): nothing to integrate")
    defect = recompute_defects(sol)
    if not np.isfinite(defect):
        defect = math.inf
    impact = numeric("impact")
    link = float(max(np.max(np.abs(sol.x[(k + 1) % n, 0] - impact(sol.x[k, -1], p))) for k, p in
                     enumerate(sol._vectors)))
    strikes, state_err, end_err = nan_n.copy(), np.full(n, math.inf), np.full(n, math.inf)
    grazes = np.zeros(n)
    reasons: list[str] = []
    early = False
    first = None  # step 0's (t_strike, x_minus), for the multipliers
    bound = MAX_STEP_TIME_FACTOR * sol.params.time_scale
    for k, side in enumerate(sol.stance):
        T = float(sol.step_periods[k])
        which = f"step {k} ({side} stance) " if n > 1 else ""
        torque, p = sol.torque_schedule(k), sol._vectors[k]
        max_time = 3.0 * T
        if max_time > bound:  # simulate's bound on the step time
            reasons.append(f"{which}forward integration refused: SimulationOptions.max_step_time {max_time:.4g} s "
                           f"is above the bound {MAX_STEP_TIME_FACTOR:g} sqrt(L/g) = {bound:.4g} s")
            continue
        x0 = np.asarray(sol.x[k, 0], dtype=float)
        bad = _abnormal(x0, x0[0])
        x_end = np.full(4, np.nan)
        if bad is None:
            try:
                times, states, t_strike, x_minus, bad, x_end = integrate_step(p, x0, torque, max_time)
            except RuntimeError as err:  # CVODES gave up
                bad = ("error", f"{integrator_message(err)} in step 1")
        if bad is not None:
            reasons.append(f"{which}forward integration: {bad[0]}: {bad[1]}")
            continue
        if k == 0:
            first = (t_strike, x_minus)
        strikes[k] = t_strike
        end_err[k] = float(np.max(np.abs(impact(x_minus, p) - sol.x[(k + 1) % n, 0])))
        # State at the optimizer's final time T, integrated without events (a sample).
        if np.all(np.isfinite(x_end)):
            state_err[k] = float(np.max(np.abs(x_end - sol.x[k, -1])))
        if t_strike < T - tol * T and (graze := _graze_depth(sol, k, side, t_strike, tol)) is not None:
            # a graze, not a strike (GRAZE_DEPTH): the step goes on to its last node
            grazes[k] = graze
            strikes[k] = t_strike = T
            end_err[k] = float(np.max(np.abs(impact(x_end, p) - sol.x[(k + 1) % n, 0])))
        if (t_back := _back_crossing(times, states, p, t_strike)) is not None:
            early = True
            reasons.append(f"{which}the swing foot passes back behind the stance foot at {t_back:.4f} s, after it "
                           "was ahead: the legs cross again, where the feet meet (a strike for any foot of nonzero "
                           "size); a step's legs cross once")
        elif t_strike < T - tol * T:
            early = True
            reasons.append(f"{which}the forward integration strikes at {t_strike:.4f} s, before the last node at "
                           f"{T:.4f} s: not a valid step")
    mult = np.full(4, np.nan + 0j)
    if multipliers and not reasons:
        try:
            J = _fd_map_jacobian(sol, fd_step) if method == "finite_difference" else \
                _sensitivity_map_jacobian(sol, first)
        except RuntimeError as err:  # CVODES gave up on a perturbed or variational integration
            raise_if_interrupt(err)
            J = np.full((4, 4), np.nan)
        if np.all(np.isfinite(J)):
            ev = np.linalg.eigvals(J)
            mult = ev[np.argsort(-np.abs(ev), kind="stable")]
    max_mult = float(np.max(np.abs(mult))) if np.all(np.isfinite(mult)) else math.inf
    if defect > 1e-6:
        reasons.append(f"recomputed defect {defect:.3g}")
    return Validation(
        strike_times=strikes,
        step_period_errors=strikes - sol.step_periods,
        early_strike=early,
        state_errors=state_err,
        end_state_errors=end_err,
        impact_link=link,
        multipliers=mult,
        max_multiplier=max_mult,
        stable=max_mult < 1.0,
        max_defect=defect,
        ok=not reasons,
        reason="; ".join(reasons),
        grazes=grazes,
    )
