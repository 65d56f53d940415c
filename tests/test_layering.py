"""walker's math modules import without mujoco, rerun or yaml (DESIGN.md layering)."""

import subprocess
import sys

CODE = """
import sys
import walker, walker.model, walker.simulate, walker.limit_cycle, walker.theory
try:
    import walker.spacetime
except ModuleNotFoundError as err:
    if err.name != "walker.spacetime":
        raise
leaked = sorted(m for m in ("mujoco", "rerun", "yaml") if m in sys.modules)
print(",".join(leaked))
"""


def test_math_layers_do_not_import_io_or_mujoco():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"walker imported {out.stdout.strip()}"


def test_config_checking_does_not_load_the_solvers():
    """A config is checked (and a bad one refused) without importing CasADi, MuJoCo or
    Rerun: walker's package names load lazily, so experiments.config only needs
    walker.params."""
    code = ("import sys, experiments.config, experiments.cli\n"
            "print(','.join(sorted(m for m in ('casadi', 'mujoco', 'rerun') if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"config checking imported {out.stdout.strip()}"
