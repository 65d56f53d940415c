"""An independent compass-gait implementation in plain numpy + scipy.

It shares no code with ``walker``: the equations are written out by hand (the
closed forms below were derived on paper from the same three point masses), the
swing phase is integrated with scipy's DOP853 and its event location, the fixed
point is found with ``scipy.optimize.fsolve`` and the multipliers by central
differences. The tests compare ``walker`` against it, and ``benchmarks/`` uses it
as the plain-scipy speed baseline.

Coordinates as in DESIGN.md: angles from the slope normal, positive with the foot
ahead of the hip; the stance foot at the origin; gravity g (sin gamma, -cos gamma).
With m = mu M_H, b = beta L and delta = theta_S - theta_N:

    M = [[M_H L^2 + m (1 - beta)^2 L^2 + m L^2,  -m b L cos(delta)],
         [-m b L cos(delta),                      m b^2           ]]
    C qd = [-m b L sin(delta) w_N^2,  m b L sin(delta) w_S^2]
    G = [-g L (M_H + m (2 - beta)) sin(theta_S - gamma),  m g b sin(theta_N - gamma)]
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve


class ReferenceWalker:
    def __init__(
        self, mu: float, beta: float, L: float, M_H: float, g: float, slope: float, rtol: float = 1e-13
    ) -> None:
        self.rtol = rtol
        self.m, self.M_H, self.L, self.g, self.beta, self.gamma = mu * M_H, M_H, L, g, beta, slope
        self.b = beta * L

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        thS, thN, wS, wN = x
        m, M_H, L, g, b, be, ga = self.m, self.M_H, self.L, self.g, self.b, self.beta, self.gamma
        d = thS - thN
        M = np.array(
            [
                [M_H * L**2 + m * (1 - be) ** 2 * L**2 + m * L**2, -m * b * L * math.cos(d)],
                [-m * b * L * math.cos(d), m * b**2],
            ]
        )
        h = np.array(
            [
                -m * b * L * math.sin(d) * wN**2 - g * L * (M_H + m * (2 - be)) * math.sin(thS - ga),
                m * b * L * math.sin(d) * wS**2 + m * g * b * math.sin(thN - ga),
            ]
        )
        Q = np.zeros(2) if u is None else np.array([u[0] - u[1], u[1]])
        acc = np.linalg.solve(M, Q - h)
        return np.array([wS, wN, acc[0], acc[1]])

    def impact(self, x: np.ndarray) -> np.ndarray:
        """Momentum of all masses about the striking foot and of the trailing leg
        about the hip, with explicit positions and velocities."""
        thS, thN, wS, wN = x
        m, M_H, L, b = self.m, self.M_H, self.L, self.b

        def e(th: float) -> np.ndarray:
            return np.array([math.sin(th), -math.cos(th)])

        def de(th: float) -> np.ndarray:
            return np.array([math.cos(th), math.sin(th)])

        def cross(a: np.ndarray, c: np.ndarray) -> float:
            return a[0] * c[1] - a[1] * c[0]

        hip = -L * e(thS)
        foot_new = hip + L * e(thN)
        v_hip = -L * de(thS) * wS
        r_S, v_S = hip + b * e(thS), v_hip + b * de(thS) * wS
        r_N, v_N = hip + b * e(thN), v_hip + b * de(thN) * wN
        H_total = sum(mass * cross(r - foot_new, v) for mass, r, v in ((M_H, hip, v_hip), (m, r_S, v_S), (m, r_N, v_N)))
        H_trail = m * cross(r_S - hip, v_S)
        # After: stance angle a = thN about foot_new, swing angle c = thS.
        a, c = thN, thS

        def momenta(wa: float, wc: float) -> np.ndarray:
            hip2 = foot_new - L * e(a)
            v_hip2 = -L * de(a) * wa
            rS2, vS2 = hip2 + b * e(a), v_hip2 + b * de(a) * wa
            rN2, vN2 = hip2 + b * e(c), v_hip2 + b * de(c) * wc
            Ht = sum(
                mass * cross(r - foot_new, v) for mass, r, v in ((M_H, hip2, v_hip2), (m, rS2, vS2), (m, rN2, vN2))
            )
            return np.array([Ht, m * cross(rN2 - hip2, vN2)])

        # Linear in (wa, wc): assemble by unit vectors.
        A = np.column_stack([momenta(1.0, 0.0), momenta(0.0, 1.0)])
        w = np.linalg.solve(A, np.array([H_total, H_trail]))
        return np.array([a, c, w[0], w[1]])

    def step(self, x0: np.ndarray, t_max: float = 3.0) -> tuple[np.ndarray, float]:
        """One step: integrate to the first theta_S + theta_N = 0 with theta_N > 0,
        then the impact. Returns (post-impact state, step time)."""

        def strike(t: float, x: np.ndarray) -> float:
            return x[0] + x[1]

        sol = solve_ivp(self.rhs, (0.0, t_max), x0, method="DOP853", rtol=self.rtol, atol=self.rtol, events=strike)
        for te, ye in zip(sol.t_events[0], sol.y_events[0]):
            if te > 1e-6 and ye[1] > 0:
                return self.impact(ye), float(te)
        raise RuntimeError("no strike")

    def fixed_point(self, guess: np.ndarray, period_guess: float) -> tuple[np.ndarray, float]:
        t_max = 1.5 * period_guess

        def residual(z: np.ndarray) -> np.ndarray:
            x0 = np.array([z[0], -z[0], z[1], z[2]])
            x1, _ = self.step(x0, t_max)
            return x1[[0, 2, 3]] - x0[[0, 2, 3]]

        z = fsolve(residual, guess[[0, 2, 3]], xtol=1e-13)
        x = np.array([z[0], -z[0], z[1], z[2]])
        _, T = self.step(x, t_max)
        return x, T

    def jacobian(self, x: np.ndarray, period: float, h: float = 1e-5) -> np.ndarray:
        """(4, 4) central-difference Jacobian of the step map at x, step h."""
        J = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            J[:, j] = (self.step(x + e, 1.5 * period)[0] - self.step(x - e, 1.5 * period)[0]) / (2 * h)
        return J

    def multipliers(self, x: np.ndarray, period: float, h: float = 1e-5) -> np.ndarray:
        return np.linalg.eigvals(self.jacobian(x, period, h))
