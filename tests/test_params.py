import dataclasses
import math

import numpy as np
import pytest

from walker import AsymmetricWalkerParams, LegParams, WalkerParams
from walker.params import PARAM_NAMES, PLAUSIBLE_RANGES


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("mass_ratio", 0.0, "mass_ratio must be > 0, got 0.0"),
        ("mass_ratio", -1.0, "mass_ratio must be > 0, got -1.0"),
        ("leg_length", 0.0, "leg_length must be > 0"),
        ("hip_mass", -2.0, "hip_mass must be > 0, got -2.0"),
        ("gravity", 0.0, "gravity must be > 0"),
        ("mass_distribution", 0.0, r"mass_distribution must be in \(0, 1\], got 0.0"),
        ("mass_distribution", 1.5, r"mass_distribution must be in \(0, 1\], got 1.5"),
        ("leg_length", math.nan, "leg_length must be finite, got nan"),
        ("hip_mass", math.inf, "hip_mass must be finite"),
        ("gravity", "9.81", "gravity must be a real number, got '9.81'"),
        ("mass_ratio", True, "mass_ratio must be a real number"),
    ],
)
def test_invalid_values_are_refused_with_field_and_value(field, value, pattern):
    with pytest.raises(ValueError, match=pattern):
        WalkerParams(**{field: value})


def test_beta_one_is_allowed_and_vector_layout():
    p = WalkerParams(mass_distribution=1.0, mass_ratio=0.25, hip_mass=8.0)
    v = p.vector(0.1)
    assert v.shape == (len(PARAM_NAMES),)
    assert v[PARAM_NAMES.index("slope")] == 0.1
    assert v[PARAM_NAMES.index("stance_leg_mass")] == pytest.approx(2.0)
    assert v[PARAM_NAMES.index("swing_mass_distribution")] == 1.0
    assert p.torque_scale == pytest.approx(8.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass_ratio = 0.3  # type: ignore[misc]
    assert np.isclose(p.total_mass, 12.0)


@pytest.mark.parametrize("name", sorted(PLAUSIBLE_RANGES))
def test_plausible_ranges_are_closed_and_enforced(name):
    lo, hi, _ = PLAUSIBLE_RANGES[name]
    for value in (lo, hi):  # both ends are accepted, for both kinds of walker
        assert getattr(WalkerParams(**{name: value}), name) == value
        if name in ("mass_ratio", "leg_length"):
            assert getattr(LegParams(**{name: value}), name) == value
    for value in (lo / 2, hi * 2):
        with pytest.raises(ValueError, match=f"WalkerParams.{name} = .* outside the physically plausible range"):
            WalkerParams(**{name: value})
        if name in ("hip_mass", "gravity"):
            with pytest.raises(ValueError, match=f"AsymmetricWalkerParams.{name}"):
                AsymmetricWalkerParams(**{name: value})
