"""Tracking PD gains that scale with the walker (the default of ReplayOptions.kp/kd).

The MuJoCo tracking replay (walker.replay) adds PD feedback on the reference to the
feedforward torques: τ_A = u_A + kp_A (θ_S,ref - θ_S) + kd_A (θ̇_S,ref - θ̇_S) at the
ankle and τ_H = u_H + kp_H (φ_ref - φ) + kd_H (φ̇_ref - φ̇) at the hip, φ = θ_N - θ_S.
Fixed gains suit one walker only: torques scale with M_H g L and rates with the
pendulum frequency ω₀ = sqrt(g/L), so a heavier, shorter walker needs stiffer gains
(at M_H = 60 kg, L = 0.8 m the toppling stiffness G_A below is 706 N m/rad, above
the fixed ankle gain of 400 N m/rad that suits the reference walker, and the
tracking replay of the uphill gait fell after 19 steps).

The rule: each feedback loop is a second-order system in the walker's linearization
about the gravity vertical (walker.model's mass matrix and gravity torques at q = 0,
zero slope, u = 0), and its gains place the loop's natural frequency at a multiple of
ω₀ and give it a damping ratio:

* ankle loop: the whole walker tipping about the stance foot as one rigid body (the
  hip loop holding φ), inertia I_A = eᵀ M e with e = (1, 1) and toppling stiffness
  G_A = -eᵀ K e > 0 (K = ∂²V/∂q², negative along e: the inverted pendulum);
  kp_A = G_A + I_A ω_A², kd_A = 2 ζ_A I_A ω_A, ω_A = ANKLE_FREQUENCY ω₀.
* hip loop: the swing leg swinging about the hip (the ankle loop holding θ_S),
  inertia I_H = M_NN and its own restoring stiffness G_H = K_NN > 0;
  kp_H = max(I_H ω_H² - G_H, 0), ω_H = HIP_FREQUENCY ω₀, and kd_H = 2 ζ_H I_H ω
  with ω = sqrt((kp_H + G_H) / I_H) the loop's frequency (ω_H, unless the swing
  leg's own pendulum is faster, which needs β < 1 / HIP_FREQUENCY², 0.11).

For the symmetric walker (m_L = μ M_H, β) these are I_A = (M_H + 2 m_L (1-β)²) L²,
G_A = (M_H + 2 m_L (1-β)) g L, I_H = m_L β² L², G_H = m_L β g L: every gain is
M_H g L (kp) or M_H L² ω₀ (kd) times a number that depends on μ and β only, so the
closed loop is the same in the walker's own units (dimensionless time t ω₀, torque
over M_H g L) for every M_H, L and g, as the gait itself is.

The targets (ω_A, ζ_A) = (1.5 ω₀, 0.5) and (ω_H, ζ_H) = (3 ω₀, 0.4):

* the ankle loop must beat the toppling, kp_A > G_A; at 1.5 ω₀ it is 1.4 times
  faster than the walker topples (sqrt(G_A/I_A) = 1.09 ω₀ at μ = β = 0.5), and it
  decays (ζ_A ω_A = 0.75 ω₀) four times faster than the unstable feedforward-only
  uphill cycle diverges (|multiplier| 1.65 a step of 2.7 time units:
  ln 1.65 / 2.7 = 0.19 ω₀);
* the hip loop is twice as fast as the ankle loop, so that the ankle loop sees a
  held inter-leg angle (the separation the two loops' design assumes), and its
  period (2.1 time units) is shorter than a step (2.3-2.7);
* both are far below the replay's control rate (1 kHz: ω_H Δt = 0.009 at L = 1 m,
  0.013 at L = 0.5 m), so holding the reference for a control interval costs
  little, and the damping ratios 0.4-0.5 settle each loop within a step
  (e-folding times 1/(ζ ω) of 1.3 and 0.8 time units);
* measured on the 2 deg uphill gait (benchmarks/bench_tracking_gains.py, 50 steps,
  the 3x3 grid of M_H 5-80 kg and L 0.5-1.5 m): the RMS tracking error hardly
  depends on the targets (0.0038-0.0051 deg with the ankle loop at 1 ω₀, 0.0030-0.0042
  at 2 ω₀, 0.0028-0.0038 at 3 ω₀ with the hip at 4 ω₀), while the feedback fraction
  grows with the gains (0.011-0.019, 0.020-0.033, 0.038-0.063): the error's floor
  is not the gains' (it is MuJoCo's model against the analytic one). The targets
  sit in the middle, near the gains used before;
* on the reference walker (μ = β = 0.5, M_H = 10 kg, L = 1 m, g = 9.81) they give
  kp = (423, 86) N m/rad, kd = (59, 9.4) N m s/rad, within 15% of the fixed gains
  used before, (400, 100) and (60, 10), which correspond to (1.44 ω₀, 0.53) and
  (3.19 ω₀, 0.40): the same design with rounded targets. They track its uphill
  gait within 0.0045 deg RMS (0.0048 with the fixed gains), the feedback supplying
  1.8% of the torque (1.8%).

The coupled linearized closed loop (both loops at once, with the hip torque's
reaction on the stance leg) is checked in tests/test_gains.py: stable, and at least
half as damped as the less damped loop's target, for μ in [0.05, 2], β in [0.1, 1]
(measured there: damping ratios 0.39-0.61).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from walker.model import numeric
from walker.params import LEGS, AsymmetricWalkerParams, WalkerParams, as_asymmetric

ANKLE_FREQUENCY = 1.5  # ω_A / sqrt(g/L) [-], closed-loop natural frequency of the ankle loop
ANKLE_DAMPING = 0.5  # ζ_A [-]
HIP_FREQUENCY = 3.0  # ω_H / sqrt(g/L) [-]
HIP_DAMPING = 0.4  # ζ_H [-]


@dataclass(frozen=True)
class LoopModel:
    """The walker's linearization about the gravity vertical, as the two feedback
    loops see it (module docstring), for one stance leg.

    Attributes:
        ankle_inertia: I_A, the walker as one body about the stance foot [kg m^2].
        ankle_toppling: G_A, its toppling stiffness (> 0: unstable) [N m/rad].
        hip_inertia: I_H, the swing leg about the hip [kg m^2].
        hip_restoring: G_H, the swing leg's gravity stiffness (> 0: stable) [N m/rad].
        frequency: ω₀ = sqrt(g/L) with the mean leg length [rad/s].
    """

    ankle_inertia: float
    ankle_toppling: float
    hip_inertia: float
    hip_restoring: float
    frequency: float


@dataclass(frozen=True)
class TrackingGains:
    """PD gains of the tracking replay for one stance leg.

    Attributes:
        kp: (ankle on θ_S, hip on θ_N - θ_S) stiffness [N m/rad].
        kd: (ankle, hip) damping [N m s/rad].
    """

    kp: tuple[float, float]
    kd: tuple[float, float]


def loop_model(params: WalkerParams | AsymmetricWalkerParams, stance: str = "left") -> LoopModel:
    """The two loops' inertias and gravity stiffnesses from walker.model (module
    docstring), with the ``stance`` leg ("left" or "right") in stance.

    M is the mass matrix at q = 0 and K = ∂(gravity torque)/∂q there, read from the
    dynamics Jacobian at rest (∂q̈/∂q = -M⁻¹ K), at zero slope: the gains do not
    depend on the slope (cos 10° = 0.985 would change them by 1.5% at most).
    """
    if stance not in LEGS:
        raise ValueError(f"stance must be 'left' or 'right', got {stance!r}")
    walker = as_asymmetric(params)
    p = walker.vector(0.0, stance)
    x0, u0 = np.zeros(4), np.zeros(2)
    M = numeric("mass_matrix")(x0[:2], p)
    K = -M @ numeric("dynamics_jacobian")(x0, u0, p)[2:, :2]
    e = np.ones(2)
    return LoopModel(
        ankle_inertia=float(e @ M @ e),
        ankle_toppling=float(-(e @ K @ e)),
        hip_inertia=float(M[1, 1]),
        hip_restoring=float(K[1, 1]),
        frequency=1.0 / walker.time_scale,
    )


def tracking_gains(
    params: WalkerParams | AsymmetricWalkerParams,
    stance: str = "left",
    *,
    ankle: tuple[float, float] = (ANKLE_FREQUENCY, ANKLE_DAMPING),
    hip: tuple[float, float] = (HIP_FREQUENCY, HIP_DAMPING),
) -> TrackingGains:
    """The scaled default PD gains (module docstring) for steps on the ``stance`` leg.

    Args:
        params: the walker.
        stance: "left" or "right"; the two are equal for equal legs.
        ankle, hip: (closed-loop natural frequency / sqrt(g/L) [-], damping ratio
            [-]) of each loop; the defaults are the module's targets.

    Returns:
        TrackingGains: kp [N m/rad], kd [N m s/rad], each (ankle, hip).
    """
    for name, (a, zeta) in (("ankle", ankle), ("hip", hip)):
        if not (math.isfinite(a) and a > 0.0 and math.isfinite(zeta) and zeta >= 0.0):
            raise ValueError(f"{name} needs a frequency > 0 and a damping ratio >= 0, got {(a, zeta)!r}")
    lm = loop_model(params, stance)
    w_a, w_h = ankle[0] * lm.frequency, hip[0] * lm.frequency
    kp_a = lm.ankle_toppling + lm.ankle_inertia * w_a**2
    kd_a = 2.0 * ankle[1] * lm.ankle_inertia * w_a
    # No negative stiffness: a swing leg whose own pendulum is faster than the
    # target keeps its gravity stiffness alone, damped at its own frequency.
    kp_h = max(lm.hip_inertia * w_h**2 - lm.hip_restoring, 0.0)
    kd_h = 2.0 * hip[1] * lm.hip_inertia * math.sqrt((kp_h + lm.hip_restoring) / lm.hip_inertia)
    return TrackingGains(kp=(kp_a, kp_h), kd=(kd_a, kd_h))
