"""Shared fixtures: the paper's reference walker (mu = beta = 0.5, L = 1 m) on 3 deg."""

from __future__ import annotations

import numpy as np
import pytest

from walker import WalkerParams, find_limit_cycle


@pytest.fixture(scope="session")
def params() -> WalkerParams:
    return WalkerParams(mass_ratio=0.5, mass_distribution=0.5, leg_length=1.0, hip_mass=10.0, gravity=9.81)


@pytest.fixture(scope="session")
def slope() -> float:
    return float(np.deg2rad(3.0))


@pytest.fixture(scope="session")
def cycle(params, slope):
    return find_limit_cycle(params, slope)
