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

# Accepted ranges [lo, hi] of the physical parameters, in their units. They span
# every walker from a toy (1 mg, 1 mm) to a large machine (1000 t, 1 km) and any
# planetary gravity, and keep the model's products (masses x L^2 x g, their
# squares in the mass-matrix determinant) far inside double range: hip_mass=1e300
# overflows the mass matrix and CVODES then fails on its first right-hand side.
# mass_ratio reaches down to 1e-12 for the light-leg limit (tests/test_limit_cycle.py
# uses 1e-9).
PLAUSIBLE_RANGES: dict[str, tuple[float, float, str]] = {
    "mass_ratio": (1e-12, 1e3, "-"),
    "leg_length": (1e-3, 1e3, "m"),
    "hip_mass": (1e-6, 1e6, "kg"),
    "gravity": (1e-3, 1e3, "m/s^2"),
}


def _check_plausible(owner: str, name: str, value: float) -> None:
    """ValueError naming owner.name unless value is > 0 and inside PLAUSIBLE_RANGES[name]."""
    if value <= 0.0:
        raise ValueError(f"{owner}.{name} must be > 0, got {value!r}")
    lo, hi, unit = PLAUSIBLE_RANGES[name]
    if not lo <= value <= hi:
        raise ValueError(
            f"{owner}.{name} = {value:.6g} {unit} is outside the physically plausible range [{lo:g}, {hi:g}] {unit}"
        )


@dataclass(frozen=True)
class WalkerParams:
    """Symmetric compass-gait walker.

    Attributes:
        mass_ratio: mu = m_L / M_H, leg mass over hip mass [-], in [1e-12, 1e3].
        mass_distribution: beta = d_CM / L, distance of each leg's point mass from
            the hip as a fraction of the leg length [-], in (0, 1].
        leg_length: L, hip-to-foot length [m], in [1e-3, 1e3].
        hip_mass: M_H [kg], in [1e-6, 1e6].
        gravity: g [m/s^2], in [1e-3, 1e3].

    Every value must be a finite real number in its range (PLAUSIBLE_RANGES);
    anything else is a ValueError naming the field.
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
            _check_plausible("WalkerParams", name, getattr(self, name))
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

    def as_asymmetric(self) -> AsymmetricWalkerParams:
        """The same walker as an AsymmetricWalkerParams with two equal legs."""
        return AsymmetricWalkerParams.from_symmetric(self)


LEGS: tuple[str, ...] = ("left", "right")


def _check_real(owner: str, name: str, value: object) -> float:
    """value as a finite float, or a ValueError naming owner.name and the value."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{owner}.{name} must be a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    return out


@dataclass(frozen=True)
class LegParams:
    """One leg of a compass-gait walker: a point mass on a massless rod.

    Attributes:
        mass_ratio: mu = m_L / M_H, this leg's mass over the hip mass [-], in [1e-12, 1e3].
        mass_distribution: beta = d_CM / L, distance of the leg's point mass from
            the hip as a fraction of this leg's length [-], in (0, 1].
        leg_length: L, hip-to-foot length of this leg [m], in [1e-3, 1e3].
    """

    mass_ratio: float = 0.5
    mass_distribution: float = 0.5
    leg_length: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _check_real("LegParams", f.name, getattr(self, f.name)))
        for name in ("mass_ratio", "leg_length"):
            _check_plausible("LegParams", name, getattr(self, name))
        if not 0.0 < self.mass_distribution <= 1.0:
            raise ValueError(f"LegParams.mass_distribution must be in (0, 1], got {self.mass_distribution!r}")


@dataclass(frozen=True)
class AsymmetricWalkerParams:
    """Compass-gait walker whose left and right legs may differ.

    The symmetric walker is the case left == right (``from_symmetric``). Every
    walker.model Function already takes per-leg values, so the only new thing is
    which leg fills the stance triple of the PARAM_NAMES vector: ``vector(slope,
    stance="left")`` for a step on the left leg (the right leg swings).

    Attributes:
        left, right: the two legs.
        hip_mass: M_H [kg], in [1e-6, 1e6].
        gravity: g [m/s^2], in [1e-3, 1e3].
    """

    left: LegParams = LegParams()
    right: LegParams = LegParams()
    hip_mass: float = 10.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for name in ("left", "right"):
            if not isinstance(getattr(self, name), LegParams):
                raise ValueError(f"AsymmetricWalkerParams.{name} must be a LegParams, got {getattr(self, name)!r}")
        for name in ("hip_mass", "gravity"):
            value = _check_real("AsymmetricWalkerParams", name, getattr(self, name))
            _check_plausible("AsymmetricWalkerParams", name, value)
            object.__setattr__(self, name, value)

    @classmethod
    def from_symmetric(cls, params: WalkerParams) -> AsymmetricWalkerParams:
        """Two equal legs with the parameters of a symmetric walker."""
        leg = LegParams(params.mass_ratio, params.mass_distribution, params.leg_length)
        return cls(left=leg, right=leg, hip_mass=params.hip_mass, gravity=params.gravity)

    def leg(self, side: str) -> LegParams:
        """The leg on side "left" or "right"."""
        if side not in LEGS:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        return self.left if side == "left" else self.right

    @staticmethod
    def other(side: str) -> str:
        """ "right" for "left" and vice versa."""
        if side not in LEGS:
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        return "right" if side == "left" else "left"

    @property
    def symmetric(self) -> bool:
        """True when both legs are equal."""
        return self.left == self.right

    def leg_mass(self, side: str) -> float:
        """m_L of one leg, mass_ratio * hip_mass [kg]."""
        return self.leg(side).mass_ratio * self.hip_mass

    @property
    def total_mass(self) -> float:
        """M_H + m_left + m_right [kg]."""
        return self.hip_mass + self.leg_mass("left") + self.leg_mass("right")

    @property
    def leg_length(self) -> float:
        """Mean leg length (L_left + L_right) / 2 [m], the length scale."""
        return 0.5 * (self.left.leg_length + self.right.leg_length)

    @property
    def torque_scale(self) -> float:
        """M_H L^2 with the mean leg length [kg m^2] (normalized torque = tau / it)."""
        return self.hip_mass * self.leg_length**2

    @property
    def time_scale(self) -> float:
        """sqrt(L / g) with the mean leg length [s]."""
        return math.sqrt(self.leg_length / self.gravity)

    @property
    def leg_length_discrepancy(self) -> float:
        """(L_left - L_right) / mean leg length [-]; > 0 when the right leg is shorter."""
        return (self.left.leg_length - self.right.leg_length) / self.leg_length

    def vector(self, slope: float, stance: str = "left") -> np.ndarray:
        """Parameter vector (N_PARAMS,) in the PARAM_NAMES layout for slope [rad],
        with the ``stance`` leg ("left" or "right") in the stance triple."""
        legs = []
        for side in (stance, self.other(stance)):
            leg = self.leg(side)
            legs += [leg.mass_ratio * self.hip_mass, leg.leg_length, leg.mass_distribution]
        return np.array([self.hip_mass, self.gravity, float(slope), *legs])


def as_asymmetric(params: WalkerParams | AsymmetricWalkerParams) -> AsymmetricWalkerParams:
    """Either kind of walker as an AsymmetricWalkerParams (equal legs for WalkerParams)."""
    if isinstance(params, WalkerParams):
        return params.as_asymmetric()
    if isinstance(params, AsymmetricWalkerParams):
        return params
    raise TypeError(f"params must be WalkerParams or AsymmetricWalkerParams, got {type(params).__name__}")
