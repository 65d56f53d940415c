"""The compass-gait walker, written once, symbolically, in CasADi.

Everything else (simulator, limit cycle, optimizer, MuJoCo checks, tests) calls the
CasADi Functions built here; there is no second copy of the dynamics.

Geometry (slope frame). x runs along the slope in the walking direction, y along the
slope normal; the stance foot is the origin. A leg at angle theta (from the slope
normal, positive when its foot is ahead of the hip) points from hip to foot along
e(theta) = (sin theta, -cos theta). Gravity in this frame is g (sin gamma, -cos gamma),
so gamma > 0 is downhill.

    hip           p_H = -L_S e(theta_S)
    stance mass   p_S = p_H + beta_S L_S e(theta_S)
    swing mass    p_N = p_H + beta_N L_N e(theta_N)
    swing foot    p_F = p_H + L_N e(theta_N)

Swing phase: Lagrange's equations of the three point masses, M(q) q'' + h(q, q') = B u
(paper eq. 5; its printed eqs. 6-8 have typos and are not used). The generalized forces
follow from virtual work with u = (tau_A, tau_H): Q = (tau_A - tau_H, tau_H).

Foot strike: the legs swap and the rates follow from conservation of angular momentum
of the whole walker about the striking foot and of the trailing leg about the hip
(paper eqs. 1-4, derived here from the momenta rather than typed in).

Every Function takes the parameter vector ``p`` of ``walker.params.PARAM_NAMES``
(which carries per-leg values, so that the same code serves unequal legs).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca

from walker.params import N_PARAMS

STATE_NAMES: tuple[str, ...] = ("theta_stance", "theta_swing", "rate_stance", "rate_swing")
STATE_UNITS: tuple[str, ...] = ("rad", "rad", "rad/s", "rad/s")
INPUT_NAMES: tuple[str, ...] = ("tau_ankle", "tau_hip")
THETA_S, THETA_N, RATE_S, RATE_N = range(4)
ANKLE, HIP = range(2)


def _cross2(a: ca.SX, b: ca.SX) -> ca.SX:
    """z component of the planar cross product a x b."""
    return a[0] * b[1] - a[1] * b[0]


def _unpack(p: ca.SX) -> dict[str, ca.SX]:
    return {
        "M_H": p[0],
        "g": p[1],
        "gamma": p[2],
        "m_S": p[3],
        "L_S": p[4],
        "b_S": p[5],
        "m_N": p[6],
        "L_N": p[7],
        "b_N": p[8],
    }


def swap_legs_params(p: ca.SX | ca.DM) -> ca.SX | ca.DM:
    """Parameter vector after foot strike: the stance and swing leg triples swap."""
    return ca.vertcat(p[0:3], p[6:9], p[3:6])


def _points(q: ca.SX, P: dict[str, ca.SX]) -> dict[str, ca.SX]:
    """Positions (2,) of the hip, both leg masses and both feet in the slope frame."""

    def e(th: ca.SX) -> ca.SX:
        return ca.vertcat(ca.sin(th), -ca.cos(th))

    hip = -P["L_S"] * e(q[0])
    return {
        "stance_foot": ca.DM.zeros(2),
        "hip": hip,
        "stance_mass": hip + P["b_S"] * P["L_S"] * e(q[0]),
        "swing_mass": hip + P["b_N"] * P["L_N"] * e(q[1]),
        "swing_foot": hip + P["L_N"] * e(q[1]),
    }


@dataclass(frozen=True)
class CompassGaitModel:
    """Compiled CasADi Functions of the compass gait (build once with ``model()``).

    Shapes: q (2,) [rad], qd (2,) [rad/s], x = (q, qd) (4,), u (2,) [N m],
    p (N_PARAMS,) as in walker.params.PARAM_NAMES. All Functions accept floats
    (numpy / DM) and CasADi symbols alike.
    """

    mass_matrix: ca.Function  # (q, p) -> M (2, 2) [kg m^2]
    bias: ca.Function  # (q, qd, p) -> h (2,) Coriolis + gravity [N m]
    input_map: ca.Function  # () -> B (2, 2): generalized force = B u
    accelerations: ca.Function  # (x, u, p) -> qdd (2,) [rad/s^2]
    dynamics: ca.Function  # (x, u, p) -> xdot (4,)
    dynamics_jacobian: ca.Function  # (x, u, p) -> d xdot / dx (4, 4)
    guard: ca.Function  # (x, p) -> swing-foot height above the slope [m]
    swing_foot_ahead: ca.Function  # (x, p) -> swing foot's lead over the stance foot, along the slope [m]
    strike_function: ca.Function  # (x, p) -> elevation of the swing foot seen from the stance foot [rad]
    strike_rate: ca.Function  # (x, u, p) -> d strike_function / dt along the dynamics [rad/s]
    strike_gradient: ca.Function  # (x, p) -> d strike_function / dx (1, 4) [rad per unit state]
    impact: ca.Function  # (x_minus, p) -> x_plus (4,), in the new stance roles
    impact_jacobian: ca.Function  # (x_minus, p) -> d x_plus / d x_minus (4, 4)
    kinetic_energy: ca.Function  # (x, p) -> T [J]
    potential_energy: ca.Function  # (x, p) -> V [J], zero at the stance foot
    energy: ca.Function  # (x, p) -> T + V [J]
    momentum_about_swing_foot: ca.Function  # (x, p) -> whole walker [kg m^2/s]
    momentum_about_stance_foot: ca.Function  # (x, p) -> whole walker [kg m^2/s]
    stance_leg_momentum_about_hip: ca.Function  # (x, p) -> [kg m^2/s]
    swing_leg_momentum_about_hip: ca.Function  # (x, p) -> [kg m^2/s]
    points: ca.Function  # (q, p) -> hip, stance_mass, swing_mass, swing_foot (2,) [m]
    center_of_mass: ca.Function  # (q, p) -> (2,) [m]
    inverse_dynamics: ca.Function  # (q, qd, qdd, p) -> u (2,) [N m]


def _build() -> CompassGaitModel:
    q = ca.SX.sym("q", 2)
    qd = ca.SX.sym("qd", 2)
    qdd = ca.SX.sym("qdd", 2)
    u = ca.SX.sym("u", 2)
    p = ca.SX.sym("p", N_PARAMS)
    x = ca.vertcat(q, qd)
    P = _unpack(p)
    pts = _points(q, P)
    gvec = P["g"] * ca.vertcat(ca.sin(P["gamma"]), -ca.cos(P["gamma"]))

    masses = [(P["M_H"], pts["hip"]), (P["m_S"], pts["stance_mass"]), (P["m_N"], pts["swing_mass"])]
    vel = {name: ca.jtimes(r, q, qd) for name, r in pts.items() if name != "stance_foot"}
    vels = [vel["hip"], vel["stance_mass"], vel["swing_mass"]]

    # Lagrangian of three point masses.
    T = 0.0
    V = 0.0
    M = ca.SX.zeros(2, 2)
    for (m, r), v in zip(masses, vels):
        J = ca.jacobian(r, q)
        M += m * (J.T @ J)
        T += 0.5 * m * ca.dot(v, v)
        V += -m * ca.dot(gvec, r)
    M = ca.simplify(M)
    G = ca.gradient(V, q)
    # Coriolis/centrifugal: d/dt(dT/dqd) - dT/dq with the qdd part removed.
    coriolis = ca.jtimes(M @ qd, q, qd) - ca.gradient(T, q)
    h = coriolis + G
    B = ca.DM([[1.0, -1.0], [0.0, 1.0]])
    acc = ca.solve(M, B @ u - h)
    xdot = ca.vertcat(qd, acc)

    # Angular momenta (z) about fixed points: sum m (r - c) x v.
    def momentum_about(c: ca.SX, items: list[tuple[ca.SX, ca.SX, ca.SX]]) -> ca.SX:
        return sum(m * _cross2(r - c, v) for m, r, v in items)

    all_items = [(m, r, v) for (m, r), v in zip(masses, vels)]
    H_swing_foot = momentum_about(pts["swing_foot"], all_items)
    H_stance_foot = momentum_about(ca.DM.zeros(2), all_items)
    # A leg's momentum about the hip point uses absolute velocities: across the
    # impact the trailing leg's only impulse acts at the hip, so this is conserved
    # (with relative velocities it would not be, since the hip velocity jumps).
    H_stance_leg_hip = P["m_S"] * _cross2(pts["stance_mass"] - pts["hip"], vel["stance_mass"])
    H_swing_leg_hip = P["m_N"] * _cross2(pts["swing_mass"] - pts["hip"], vel["swing_mass"])

    # Impact (plastic, no slip, instantaneous). Before: roles (S, N) with x_minus.
    # After: the old swing leg is the stance leg, positions unchanged, so
    # q_plus = (theta_N, theta_S). The post-impact momenta, written in the new
    # roles with parameters swapped, are linear in qd_plus: Q_plus qd_plus = rhs.
    x_minus = ca.SX.sym("x_minus", 4)
    qd_plus = ca.SX.sym("qd_plus", 2)
    q_plus = ca.vertcat(x_minus[1], x_minus[0])
    p_plus = swap_legs_params(p)
    subs_minus = [x, p]
    rhs = ca.vertcat(
        ca.substitute(H_swing_foot, ca.vertcat(*subs_minus), ca.vertcat(x_minus, p)),
        ca.substitute(H_stance_leg_hip, ca.vertcat(*subs_minus), ca.vertcat(x_minus, p)),
    )
    x_plus_sym = ca.vertcat(q_plus, qd_plus)
    lhs = ca.vertcat(
        ca.substitute(H_stance_foot, ca.vertcat(*subs_minus), ca.vertcat(x_plus_sym, p_plus)),
        ca.substitute(H_swing_leg_hip, ca.vertcat(*subs_minus), ca.vertcat(x_plus_sym, p_plus)),
    )
    Q_plus = ca.jacobian(lhs, qd_plus)  # lhs is linear in qd_plus with no constant term
    qd_plus_val = ca.solve(Q_plus, rhs)
    x_plus = ca.vertcat(q_plus, qd_plus_val)

    guard = pts["swing_foot"][1]
    # Foot strike is a zero of the swing foot's elevation angle seen from the
    # stance foot, while the swing foot is ahead. For equal legs it equals
    # (theta_S + theta_N) / 2 there, so its zeros are exactly theta_N = -theta_S,
    # theta_N > 0 (DESIGN.md), and the mid-swing scuff theta_N = theta_S, where the
    # feet meet, is not among them.
    elevation = ca.atan2(guard, pts["swing_foot"][0])
    com = sum(m * r for m, r in masses) / (P["M_H"] + P["m_S"] + P["m_N"])

    def fn(name: str, ins: list, outs: list, in_names: list[str], out_names: list[str]) -> ca.Function:
        return ca.Function(name, ins, outs, in_names, out_names)

    return CompassGaitModel(
        mass_matrix=fn("mass_matrix", [q, p], [M], ["q", "p"], ["M"]),
        bias=fn("bias", [q, qd, p], [h], ["q", "qd", "p"], ["h"]),
        input_map=fn("input_map", [], [B], [], ["B"]),
        accelerations=fn("accelerations", [x, u, p], [acc], ["x", "u", "p"], ["qdd"]),
        dynamics=fn("dynamics", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"]),
        dynamics_jacobian=fn("dynamics_jacobian", [x, u, p], [ca.jacobian(xdot, x)], ["x", "u", "p"], ["A"]),
        guard=fn("guard", [x, p], [guard], ["x", "p"], ["height"]),
        swing_foot_ahead=fn("swing_foot_ahead", [x, p], [pts["swing_foot"][0]], ["x", "p"], ["lead"]),
        strike_function=fn("strike_function", [x, p], [elevation], ["x", "p"], ["elevation"]),
        strike_rate=fn("strike_rate", [x, u, p], [ca.jtimes(elevation, x, xdot)], ["x", "u", "p"], ["rate"]),
        strike_gradient=fn("strike_gradient", [x, p], [ca.jacobian(elevation, x)], ["x", "p"], ["dg_dx"]),
        impact=fn("impact", [x_minus, p], [x_plus], ["x_minus", "p"], ["x_plus"]),
        impact_jacobian=fn("impact_jacobian", [x_minus, p], [ca.jacobian(x_plus, x_minus)], ["x_minus", "p"], ["D"]),
        kinetic_energy=fn("kinetic_energy", [x, p], [T], ["x", "p"], ["T"]),
        potential_energy=fn("potential_energy", [x, p], [V], ["x", "p"], ["V"]),
        energy=fn("energy", [x, p], [T + V], ["x", "p"], ["E"]),
        momentum_about_swing_foot=fn("momentum_about_swing_foot", [x, p], [H_swing_foot], ["x", "p"], ["H"]),
        momentum_about_stance_foot=fn("momentum_about_stance_foot", [x, p], [H_stance_foot], ["x", "p"], ["H"]),
        stance_leg_momentum_about_hip=fn(
            "stance_leg_momentum_about_hip", [x, p], [H_stance_leg_hip], ["x", "p"], ["H"]
        ),
        swing_leg_momentum_about_hip=fn("swing_leg_momentum_about_hip", [x, p], [H_swing_leg_hip], ["x", "p"], ["H"]),
        points=fn(
            "points",
            [q, p],
            [pts["hip"], pts["stance_mass"], pts["swing_mass"], pts["swing_foot"]],
            ["q", "p"],
            ["hip", "stance_mass", "swing_mass", "swing_foot"],
        ),
        center_of_mass=fn("center_of_mass", [q, p], [com], ["q", "p"], ["com"]),
        inverse_dynamics=fn(
            "inverse_dynamics",
            [q, qd, qdd, p],
            [ca.solve(B, M @ qdd + h)],
            ["q", "qd", "qdd", "p"],
            ["u"],
        ),
    )


@cache
def model() -> CompassGaitModel:
    """The compass-gait model, built on first use and shared by every caller."""
    return _build()


class NumericFunction:
    """Low-overhead numeric evaluation of a CasADi Function (about 3 us a call,
    against about 100 us for ``f(numpy...)``): inputs are copied into fixed
    buffers and the compiled function is called through CasADi's buffer API.

    ``__call__`` takes array-likes in the Function's input order and returns fresh
    outputs: a float for a scalar, a (n,) array for a column, a 2-D array for a
    matrix; one output alone, several as a tuple. Not thread-safe.
    """

    def __init__(self, function: ca.Function) -> None:
        import numpy as np

        if not all(function.sparsity_out(i).is_dense() for i in range(function.n_out())):
            # The buffer API needs dense outputs; structural zeros are written out.
            ins = function.mx_in()
            function = ca.Function(function.name(), ins, [ca.densify(o) for o in function.call(ins)])
        self.function = function
        self._np = np
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._res = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._shapes = [function.size_out(i) for i in range(function.n_out())]
        self._buffer, self._eval = function.buffer()
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self, *args):
        for buf, a in zip(self._args, args):
            buf[:] = self._np.ravel(a, order="F") if self._np.ndim(a) > 1 else a
        self._eval()
        out = tuple(
            float(r[0]) if shape == (1, 1) else r.reshape(shape, order="F").copy() if shape[1] > 1 else r.copy()
            for r, shape in zip(self._res, self._shapes)
        )
        return out[0] if len(out) == 1 else out


@cache
def numeric(name: str) -> NumericFunction:
    """The fast numeric evaluator of ``model().<name>``, built once per process and
    shared by every module (``numeric("dynamics")(x, u, p)``)."""
    return NumericFunction(getattr(model(), name))
