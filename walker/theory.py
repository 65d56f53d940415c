"""The paper's closed-form approximations of passive walking (eqs. 16-20).

These are approximations, kept so that reports can set them beside the numerics
(walker.limit_cycle). They assume the leg masses are negligible against the hip
mass, small angles, and the impact energy factor cos^2(2 theta) of McGeer (1990).

Eqs. 19 and 20 are implemented as printed and also with the sign that makes them
physical. As printed, eq. 19 has theta_i (gamma - theta_i) under the square root,
which is negative for every real gait (step angles exceed the slope: 15.5 deg at
3 deg for mu = beta = 0.5), and eq. 20, gamma = theta^3 / (theta^2 - beta), is
negative for theta^2 < beta. The printed pair is self-consistent: eq. 18 at small
angles (rate^2 = g gamma / (L theta)) with eq. 19 gives eq. 20. With
theta_i (theta_i - gamma) under the root instead, the same steps give
gamma = theta^3 / (theta^2 + beta) (``slope_from_step_angle_corrected``), which is
positive and increasing, as the paper's text says the relation should be.
"""

from __future__ import annotations

import math

from walker.params import WalkerParams


def initial_energy(params: WalkerParams, step_angle: float, rate: float, slope: float) -> float:
    """Eq. 16: E_k = 1/2 M_H L^2 rate^2 + 2 M_H g L sin(theta) sin(gamma) [J]
    (hip mass only; potential measured from the end of the step)."""
    M, L, g = params.hip_mass, params.leg_length, params.gravity
    return 0.5 * M * L**2 * rate**2 + 2.0 * M * g * L * math.sin(step_angle) * math.sin(slope)


def impact_energy_factor(step_angle: float) -> float:
    """cos^2(2 theta): fraction of kinetic energy kept at foot strike for a
    point-mass hip (McGeer 1990; the paper's eqs. 16-18)."""
    return math.cos(2.0 * step_angle) ** 2


def rate_from_energy_balance(params: WalkerParams, step_angle: float, slope: float) -> float:
    """Eq. 18 solved for the post-impact stance rate |theta_dot_i| [rad/s]:
    1/2 L^2 w^2 = (1/2 L^2 w^2 + 2 g L sin(theta) sin(gamma)) cos^2(2 theta)."""
    c2 = impact_energy_factor(step_angle)
    if c2 >= 1.0:
        return 0.0
    L, g = params.leg_length, params.gravity
    return math.sqrt(4.0 * g / L * math.sin(step_angle) * math.sin(slope) * c2 / (1.0 - c2))


def rate_from_step_angle_printed(params: WalkerParams, step_angle: float, slope: float) -> float:
    """Eq. 19 as printed: sqrt(g / (beta L) theta (gamma - theta)) [rad/s]; NaN
    when the radicand is negative (as it is for real gaits)."""
    radicand = params.gravity / (params.mass_distribution * params.leg_length) * step_angle * (slope - step_angle)
    return math.sqrt(radicand) if radicand >= 0 else math.nan


def slope_from_step_angle_printed(params: WalkerParams, step_angle: float) -> float:
    """Eq. 20 as printed: gamma = theta^3 / (theta^2 - beta) [rad]."""
    return step_angle**3 / (step_angle**2 - params.mass_distribution)


def slope_from_step_angle_corrected(params: WalkerParams, step_angle: float) -> float:
    """Eq. 20 with the sign of beta flipped: gamma = theta^3 / (theta^2 + beta) [rad]."""
    return step_angle**3 / (step_angle**2 + params.mass_distribution)


def step_angle_from_slope_corrected(params: WalkerParams, slope: float) -> float:
    """Inverse of ``slope_from_step_angle_corrected`` [rad] (bisection on (0, pi/2))."""
    lo, hi = 0.0, math.pi / 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if slope_from_step_angle_corrected(params, mid) < slope:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def step_period(params: WalkerParams) -> float:
    """Theoretical step period [s]: half the small-oscillation period of the swing
    leg as a simple pendulum of length beta L, pi sqrt(beta L / g) (the paper's
    "pendulum frequency of the swing-leg"; it quotes 784 ms for its walker)."""
    return math.pi * math.sqrt(params.mass_distribution * params.leg_length / params.gravity)
