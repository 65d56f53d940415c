"""walker's math modules import without mujoco, rerun or yaml (DESIGN.md layering)."""

import subprocess
import sys

CODE = """
import sys
import walker, walker.model, walker.simulate, walker.limit_cycle, walker.theory, walker.basin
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


def _imports(path, modules: set[str]) -> set[str]:
    """The modules of ``modules`` that the file imports anywhere (a function-level
    import is a dependency too): ``import a.b``, ``from a.b import c`` and ``from a
    import b`` for a submodule b."""
    import ast

    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names}
    return found & modules


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """An import cycle of the graph (module -> modules it imports), or None: a
    depth-first search that meets a module still open on its path."""
    state: dict[str, str] = {}

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = "open"
        for d in sorted(graph[m]):
            if state.get(d) == "open":
                return [*path, d]
            found = None if d in state else visit(d, [*path, d])
            if found:
                return found
        state[m] = "done"
        return None

    for m in sorted(graph):
        found = None if m in state else visit(m, [m])
        if found:
            return found
    return None


def graph_of(package_dir) -> dict[str, set[str]]:
    """Import graph of the modules of a package directory (``__init__`` left out)."""
    package = package_dir.name
    files = {f"{package}.{p.stem}": p for p in package_dir.glob("*.py") if p.stem != "__init__"}
    return {m: _imports(p, set(files)) - {m} for m, p in files.items()}


def test_no_import_cycles_in_walker_or_experiments():
    """DESIGN.md: no module imports another in a circle (issue 13: pipeline and
    two_step did, and the recording imported the pipeline that writes it)."""
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]  # the search finds one
    for package in ("walker", "experiments"):
        cycle = _cycle(graph_of(root / package))
        assert cycle is None, f"import cycle in {package}/: {' -> '.join(cycle)}"
