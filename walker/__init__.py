"""Compass-gait walking: analytic model, passive n-step gaits, space-time optimization.

Pure math (numpy, casadi, scipy). MuJoCo lives in ``walker.replay`` only, and
nothing here touches files, YAML or Rerun.

The main entry points (README, "Python API"): ``WalkerParams``,
``find_limit_cycle`` / ``find_gait`` (passive gaits), ``optimize_gait`` with
``GaitOptions`` and ``validate`` (walker.spacetime), ``replay`` with
``ReplayOptions`` (walker.replay, MuJoCo; imported only when used).

The names below are imported on first use (PEP 562), so that ``walker.params``
(needed to check a config) loads without CasADi: a bad config is refused in a
fraction of the time.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

_EXPORTS = {
    "Gait": "walker.gait",
    "find_gait": "walker.gait",
    "period_doubling_slope": "walker.gait",
    "AsymmetricWalkerParams": "walker.params",
    "LegParams": "walker.params",
    "WalkerParams": "walker.params",
    "LimitCycle": "walker.limit_cycle",
    "NoLimitCycleError": "walker.limit_cycle",
    "SlopeSweep": "walker.limit_cycle",
    "continue_slope": "walker.limit_cycle",
    "find_limit_cycle": "walker.limit_cycle",
    "SimulationOptions": "walker.simulate",
    "SimulationResult": "walker.simulate",
    "simulate": "walker.simulate",
    "GaitOptions": "walker.spacetime",
    "GaitSolution": "walker.spacetime",
    "SideLimits": "walker.spacetime",
    "StabilityOptions": "walker.spacetime",
    "Validation": "walker.spacetime",
    "continue_gait": "walker.spacetime",
    "optimize_gait": "walker.spacetime",
    "validate": "walker.spacetime",
    "ReplayOptions": "walker.replay",
    "ReplayResult": "walker.replay",
    "replay": "walker.replay",
}

__all__ = [
    "AsymmetricWalkerParams",
    "Gait",
    "GaitOptions",
    "GaitSolution",
    "LegParams",
    "LimitCycle",
    "NoLimitCycleError",
    "ReplayOptions",
    "ReplayResult",
    "SideLimits",
    "SimulationOptions",
    "SimulationResult",
    "SlopeSweep",
    "StabilityOptions",
    "Validation",
    "WalkerParams",
    "continue_gait",
    "continue_slope",
    "find_gait",
    "find_limit_cycle",
    "optimize_gait",
    "period_doubling_slope",
    "replay",
    "simulate",
    "validate",
]

if TYPE_CHECKING:  # for type checkers and IDEs: the same names, eagerly
    from walker.gait import Gait, find_gait, period_doubling_slope
    from walker.limit_cycle import LimitCycle, NoLimitCycleError, SlopeSweep, continue_slope, find_limit_cycle
    from walker.params import AsymmetricWalkerParams, LegParams, WalkerParams
    from walker.replay import ReplayOptions, ReplayResult, replay
    from walker.simulate import SimulationOptions, SimulationResult, simulate
    from walker.spacetime import (
        GaitOptions,
        GaitSolution,
        SideLimits,
        StabilityOptions,
        Validation,
        continue_gait,
        optimize_gait,
        validate,
    )


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value  # once
        return value
    raise AttributeError(f"module 'walker' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


class _Package(types.ModuleType):
    """The import system binds a submodule to its package's attribute once it is
    loaded; ``walker.simulate`` and ``walker.replay`` must stay the functions (as
    with eager imports), not the modules walker/simulate.py and walker/replay.py."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _EXPORTS and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
