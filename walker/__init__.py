"""Compass-gait walking: analytic model, passive limit cycles, space-time optimization.

Pure math (numpy, casadi, scipy). MuJoCo lives in ``walker.replay`` only, and
nothing here touches files, YAML or Rerun.
"""

from walker.limit_cycle import LimitCycle, NoLimitCycleError, SlopeSweep, continue_slope, find_limit_cycle
from walker.params import AsymmetricWalkerParams, LegParams, WalkerParams
from walker.simulate import SimulationOptions, SimulationResult, simulate

__all__ = [
    "AsymmetricWalkerParams",
    "LegParams",
    "LimitCycle",
    "NoLimitCycleError",
    "SimulationOptions",
    "SimulationResult",
    "SlopeSweep",
    "WalkerParams",
    "continue_slope",
    "find_limit_cycle",
    "simulate",
]
