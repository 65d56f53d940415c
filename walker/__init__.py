"""Compass-gait walking: analytic model, passive n-step gaits, space-time optimization.

Pure math (numpy, casadi, scipy). MuJoCo lives in ``walker.replay`` only, and
nothing here touches files, YAML or Rerun.
"""

from walker.gait import Gait, find_gait, period_doubling_slope
from walker.limit_cycle import LimitCycle, NoLimitCycleError, SlopeSweep, continue_slope, find_limit_cycle
from walker.params import AsymmetricWalkerParams, LegParams, WalkerParams
from walker.simulate import SimulationOptions, SimulationResult, simulate

__all__ = [
    "AsymmetricWalkerParams",
    "Gait",
    "LegParams",
    "LimitCycle",
    "NoLimitCycleError",
    "SimulationOptions",
    "SimulationResult",
    "SlopeSweep",
    "WalkerParams",
    "continue_slope",
    "find_gait",
    "find_limit_cycle",
    "period_doubling_slope",
    "simulate",
]
