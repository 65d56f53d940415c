"""Physical parameters of the compass-gait walker.

The walker is three point masses: the hip (head-arms-trunk) mass ``M_H`` and one
point mass ``m_L = mass_ratio * M_H`` on each massless leg, at a distance
``mass_distribution * leg_length`` from the hip (paper, Methods). The feet are
points. All values are SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

# Layout of the parameter vector that every CasADi function of walker.model takes.
# "stance" and "swing" are the roles of the two legs during one step; the impact
# map swaps them, so an asymmetric walker only needs the two leg triples swapped.
PARAM_NAMES: tuple[str, ...] = (
    "hip_mass",  # M_H [kg]
    "gravity",  # g [m/s^2]
    "slope",  # gamma [rad], > 0 downhill
    "stance_leg_mass",  # m_L of the stance leg [kg]
    "stance_leg_length",  # L of the stance leg [m]
    "stance_mass_distribution",  # beta of the stance leg [-]
    "swing_leg_mass",  # [kg]
    "swing_leg_length",  # [m]
    "swing_mass_distribution",  # [-]
)
N_PARAMS = len(PARAM_NAMES)


@dataclass(frozen=True)
class WalkerParams:
    """Symmetric compass-gait walker.

    Attributes:
        mass_ratio: mu = m_L / M_H, leg mass over hip mass [-], > 0.
        mass_distribution: beta = d_CM / L, distance of each leg's point mass from
            the hip as a fraction of the leg length [-], in (0, 1].
        leg_length: L, hip-to-foot length [m], > 0.
        hip_mass: M_H [kg], > 0.
        gravity: g [m/s^2], > 0.
    """

    mass_ratio: float = 0.5
    mass_distribution: float = 0.5
    leg_length: float = 1.0
    hip_mass: float = 10.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"WalkerParams.{f.name} must be a real number, got {value!r}")
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"WalkerParams.{f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, value)
        for name in ("mass_ratio", "leg_length", "hip_mass", "gravity"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"WalkerParams.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 < self.mass_distribution <= 1.0:
            raise ValueError(f"WalkerParams.mass_distribution must be in (0, 1], got {self.mass_distribution!r}")

    @property
    def leg_mass(self) -> float:
        """m_L = mass_ratio * hip_mass [kg]."""
        return self.mass_ratio * self.hip_mass

    @property
    def total_mass(self) -> float:
        """M_H + 2 m_L [kg]."""
        return self.hip_mass + 2.0 * self.leg_mass

    @property
    def torque_scale(self) -> float:
        """M_H L^2 [kg m^2]: divide a torque [N m] by it to get the paper's
        normalized torque [rad/s^2]."""
        return self.hip_mass * self.leg_length**2

    @property
    def time_scale(self) -> float:
        """sqrt(L / g) [s], the pendulum time unit."""
        return math.sqrt(self.leg_length / self.gravity)

    def vector(self, slope: float) -> np.ndarray:
        """Parameter vector (N_PARAMS,) in the PARAM_NAMES layout, for slope [rad]."""
        leg = (self.leg_mass, self.leg_length, self.mass_distribution)
        return np.array([self.hip_mass, self.gravity, float(slope), *leg, *leg])
