"""The documented Python API (README, "Python API"; issue 17): the names walker
exports, the unit checks of GaitOptions, replay's refusal of a failed solution,
and the README's script, run as written."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import re
import subprocess
import sys

import pytest

import walker
from walker.spacetime import GaitOptions, SideLimits

MAIN = {
    "WalkerParams": "walker.params",
    "find_limit_cycle": "walker.limit_cycle",
    "find_gait": "walker.gait",
    "optimize_gait": "walker.spacetime",
    "GaitOptions": "walker.spacetime",
    "validate": "walker.spacetime",
    "replay": "walker.replay",
    "ReplayOptions": "walker.replay",
}


def test_walker_exports_the_main_entry_points():
    for name, module in MAIN.items():
        assert name in walker.__all__, name
        assert getattr(walker, name) is getattr(importlib.import_module(module), name), name
    assert callable(walker.replay)  # the function, not the module walker/replay.py, once that is loaded
    assert walker.replay.__module__ == "walker.replay"


def test_every_listed_name_resolves():
    for name in walker.__all__:
        assert getattr(walker, name) is not None, name


# Words that carry a unit in these docstrings ("[rad]", "[N m]", "rad/s", "[-]", ...).
UNIT = re.compile(r"\[(rad|s|m|N m|-|kg|deg)[^\]]*\]|\brad/s\b|\bN m\b")


def _documented_names(obj) -> list[str]:
    """The names a user passes or reads: a dataclass's fields, else the parameters."""
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj)]
    return [p for p in inspect.signature(obj).parameters if p != "self"]


@pytest.mark.parametrize("name", [n for n in walker.__all__ if callable(getattr(walker, n))
                                  and not (inspect.isclass(getattr(walker, n))
                                           and issubclass(getattr(walker, n), Exception))])
def test_every_exported_name_documents_each_argument_and_field_with_units(name):
    """Each exported function and result type names every parameter or field in its
    docstring (or, for a subclass, its base's), and gives units somewhere."""
    obj = getattr(walker, name)
    docs = [inspect.getdoc(obj) or ""]
    if inspect.isclass(obj):
        docs += [inspect.getdoc(base) or "" for base in obj.__mro__[1:] if base.__module__.startswith("walker")]
    text = "\n".join(docs)
    missing = [p for p in _documented_names(obj) if not re.search(rf"\b{re.escape(p)}\b", text)]
    assert not missing, f"{name}'s docstring does not mention {missing}"
    assert UNIT.search(text), f"{name}'s docstring gives no unit"


def test_import_walker_loads_neither_casadi_nor_mujoco():
    """The exports are lazy: ``import walker`` (and reading WalkerParams) loads no
    solver; asking for replay loads MuJoCo then."""
    code = ("import sys, walker\nwalker.WalkerParams\n"
            "print(','.join(m for m in ('casadi', 'mujoco') if m in sys.modules))\n"
            "walker.replay\nprint('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True"], out


# ----------------------------------------------------------------------------- units of the options


@pytest.mark.parametrize("owner", [GaitOptions, SideLimits])
def test_a_swing_rate_in_degrees_is_refused_with_the_unit_and_the_fix(owner):
    with pytest.raises(ValueError) as err:
        owner(swing_rate_limit=50)
    msg = str(err.value)
    assert msg.startswith(f"{owner.__name__}.swing_rate_limit = 50 rad/s (2865°/s): did you mean degrees? "
                          "use math.radians(50)"), msg
    owner(swing_rate_limit=math.radians(50))  # 50 deg/s, the spasticity configs' value
    owner(swing_rate_limit=20.0)  # the bound itself
    with pytest.raises(ValueError, match=r"20\.01 rad/s"):
        owner(swing_rate_limit=20.01)


def test_a_rate_implausible_in_degrees_too_gets_no_degree_hint():
    with pytest.raises(ValueError) as err:
        GaitOptions(swing_rate_limit=5000.0)  # 87 rad/s even in deg/s
    assert "rad/s" in str(err.value) and "did you mean degrees" not in str(err.value)


def test_min_strike_rate_is_a_rate_too():
    with pytest.raises(ValueError, match=r"GaitOptions.min_strike_rate = 30 rad/s \(1719°/s\)"):
        GaitOptions(min_strike_rate=30.0)
    GaitOptions(min_strike_rate=0.1)


@pytest.mark.parametrize("owner", [GaitOptions, SideLimits])
@pytest.mark.parametrize("name,bound_deg", [("stance_angle_limits", 90), ("swing_angle_limits", 90),
                                            ("hip_angle_limits", 180)])
def test_an_angle_range_in_degrees_is_refused_with_the_unit_and_the_fix(owner, name, bound_deg):
    with pytest.raises(ValueError) as err:
        owner(**{name: (-20.0, 30.0)})
    msg = str(err.value)
    assert msg.startswith(f"{owner.__name__}.{name} = (-20, 30) rad (-1146°, 1719°): did you mean degrees? "
                          "use (math.radians(-20), math.radians(30))"), msg
    assert f"±{bound_deg}°" in msg
    b = math.radians(bound_deg)
    owner(**{name: (-b, b)})  # the bounds themselves pass
    with pytest.raises(ValueError, match=name):
        owner(**{name: (-b, b * 1.01)})
    owner(**{name: (math.radians(-20), math.radians(30))})  # the suggested fix passes


def test_the_config_bounds_are_the_walker_bounds():
    """experiments.config holds the rate bound without importing walker.spacetime; the
    widest config values (its deg bounds) pass GaitOptions after conversion."""
    from experiments.config import MAX_PLAUSIBLE_RATE_RAD_S, from_dict
    from experiments.options import optimizer_options
    from walker.spacetime import MAX_PLAUSIBLE_RATE, PLAUSIBLE_ANGLE_BOUNDS

    assert MAX_PLAUSIBLE_RATE_RAD_S == MAX_PLAUSIBLE_RATE
    widest = {"swing_rate_limit_deg_s": math.degrees(MAX_PLAUSIBLE_RATE),
              "stance_angle_limits_deg": [-90.0, 90.0], "swing_angle_limits_deg": [-90.0, 90.0],
              "hip_angle_limits_deg": [-180.0, 180.0]}
    opts = optimizer_options(from_dict({"optimizer": {"constraints": widest}}))
    assert opts.hip_angle_limits[1] == pytest.approx(PLAUSIBLE_ANGLE_BOUNDS["hip_angle_limits"])
    assert opts.swing_rate_limit == pytest.approx(MAX_PLAUSIBLE_RATE)


# ----------------------------------------------------------------------------- replay of a failed solution


def test_replay_refuses_a_failed_solution_unless_allowed():
    """A GaitSolution the optimizer rejected (here: IPOPT stopped after 2 iterations)
    is not replayed silently; allow_failed=True replays it."""
    from walker import ReplayOptions, WalkerParams, optimize_gait, replay

    params = WalkerParams()
    failed = optimize_gait(params, math.radians(3), GaitOptions(intervals=10, max_iter=2, strategy="single"))
    assert not failed.success
    with pytest.raises(ValueError, match=r"success = False \(IPOPT: Maximum_Iterations_Exceeded.*allow_failed=True"):
        replay(params, failed.slope, "open_loop", reference=failed, options=ReplayOptions(n_steps=1))
    res = replay(params, failed.slope, "open_loop", reference=failed, options=ReplayOptions(n_steps=1),
                 allow_failed=True)
    assert res.status  # it ran and reported (walked or fell), not raised


# ----------------------------------------------------------------------------- the README's script


def readme_api_script() -> str:
    """The first ```python block of the README's "Python API" section."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    section = readme.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    return section.split("```python\n", 1)[1].split("\n```", 1)[0]


def test_readme_api_script_runs_as_written(tmp_path):
    """The script as a user pastes it, in a fresh interpreter: it optimizes, validates
    and replays, and says what the README says it says (about 2 s)."""
    import os

    script = readme_api_script()
    assert 8 <= len([line for line in script.splitlines() if line.strip()]) <= 12  # "a ten-line script"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "passive: step period 0.734 s, max |multiplier| 0.580" in out, out  # the README's numbers
    assert "step 0.270 m in 0.853 s, valid: True" in out, out
    assert "MuJoCo: completed after 10 steps" in out, out
