"""Compass-gait walking: analytic model, passive n-step gaits, space-time optimization.

Pure math (numpy, casadi, scipy). MuJoCo lives in ``walker.replay`` only, and
nothing here touches files, YAML or Rerun.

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
}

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

if TYPE_CHECKING:  # for type checkers and IDEs: the same names, eagerly
    from walker.gait import Gait, find_gait, period_doubling_slope
    from walker.limit_cycle import LimitCycle, NoLimitCycleError, SlopeSweep, continue_slope, find_limit_cycle
    from walker.params import AsymmetricWalkerParams, LegParams, WalkerParams
    from walker.simulate import SimulationOptions, SimulationResult, simulate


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
    loaded; ``walker.simulate`` must stay the function (as with eager imports), not
    the module walker/simulate.py."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _EXPORTS and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
