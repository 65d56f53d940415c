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

    # ------------------------------------------------------------------ n steps
    # Added for the n-step gaits (tests/test_gait.py); the one-step functions above
    # are unchanged. Still plain numpy/scipy: the n-step map is n calls of ``step``.

    def n_step(self, x0: np.ndarray, steps: int, t_max: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
        """The n-step map: (post-impact state (4,) after ``steps`` strikes, step times (n,) [s])."""
        x, periods = np.asarray(x0, dtype=float), []
        for _ in range(steps):
            x, T = self.step(x, t_max)
            periods.append(T)
        return x, np.array(periods)

    def n_step_fixed_point(
        self,
        guess: np.ndarray,
        period_guess: float,
        steps: int,
        xtol: float = 1e-11,
        max_iter: int = 30,
        chord: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fixed point of the n-step map on the section theta_N = -theta_S by a chord
        Newton in z = (theta_S, rate_S, rate_N). The chord matrix is ``chord`` (3, 3),
        an approximation of the residual's Jacobian d(P_n(x(z))[0, 2, 3] - z)/dz, or
        else the central differences (h = 1e-7) at the guess (each evaluation is n
        DOP853 steps at 1e-13, so it is not rebuilt). The chord only sets the rate of
        the (linear) convergence, not the point found: that is this map's own fixed
        point. It stops when a Newton step is below xtol, above the DOP853 round-off
        floor. Returns (post-impact state (4,), step times (n,) [s])."""
        t_max = 1.5 * period_guess

        def residual(z: np.ndarray) -> np.ndarray:
            x0 = np.array([z[0], -z[0], z[1], z[2]])
            return self.n_step(x0, steps, t_max)[0][[0, 2, 3]] - z

        z, h = np.asarray(guess, dtype=float)[[0, 2, 3]], 1e-7
        if chord is not None:
            J = np.asarray(chord, dtype=float)
        else:
            J = np.column_stack([(residual(z + h * e) - residual(z - h * e)) / (2 * h) for e in np.eye(3)])
        for _ in range(max_iter):
            dz = np.linalg.solve(J, -residual(z))
            z = z + dz
            if np.max(np.abs(dz)) < xtol:
                break
        else:
            raise RuntimeError(f"n-step Newton did not converge: last step {np.max(np.abs(dz)):.2e}")
        x = np.array([z[0], -z[0], z[1], z[2]])
        return x, self.n_step(x, steps, t_max)[1]

    def n_step_multipliers(self, x: np.ndarray, period: float, steps: int, h: float = 1e-5) -> np.ndarray:
        """Eigenvalues (4,) of the n-step map's central-difference Jacobian at x."""
        J = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            plus, minus = self.n_step(x + e, steps, 1.5 * period)[0], self.n_step(x - e, steps, 1.5 * period)[0]
            J[:, j] = (plus - minus) / (2 * h)
        return np.linalg.eigvals(J)
