"""CasADi functions compiled to C once, cached on disk, and loaded on later runs (issue 16).

CasADi interprets its functions: a virtual machine runs one instruction per
operation. Compiled to C, the swing flow's right-hand side with its Jacobian runs
about 5x faster and gives bit-identical results (benchmarks/bench_compiled.py).
Compiling costs seconds, so a library is built once per (function, CasADi
version, platform, compiler, flags) and kept in a user cache directory:

- ``cache_dir()``: ``$SPACETIME_GAIT_CACHE``, else ``$XDG_CACHE_HOME/spacetime-gait``,
  else ``~/.cache/spacetime-gait``. Removing it only costs time.
- Each entry is ``<name>-<key>.so`` with a ``.json`` beside it that records what
  built it. The key hashes the function's serialized graph with everything that
  decides the machine code, so a foreign entry (another CasADi version, platform or
  compiler) is never looked up. An entry whose record disagrees, or whose library
  does not load, is ignored and rebuilt.
- Writes are atomic: the library is compiled in a private temporary directory
  inside the cache and moved into place with ``os.replace``. Two processes
  compiling the same entry at once both succeed and leave one whole file.
- The compiler runs in a child process (``subprocess.run``), never through
  ``system()``: CasADi's own ``jit`` and ``Importer`` call ``system()``, which ignores
  SIGINT in the caller for as long as gcc runs, so a Ctrl-C then was lost
  (DESIGN.md, Known pitfalls). Here a KeyboardInterrupt kills gcc and propagates.
- No compiler (``cc`` / ``$CC`` not found), ``SPACETIME_GAIT_COMPILE=0``, or a failed
  compile: the interpreted function is returned, with one log message. Results are
  the same either way, only slower.

The first build logs an INFO message on the ``walker.compiled`` logger, which the
CLI shows ("compiling ... once"), and ``python -m experiments cache warm`` builds
every entry a config needs ahead of time.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from functools import cache
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

CACHE_ENV = "SPACETIME_GAIT_CACHE"
COMPILE_ENV = "SPACETIME_GAIT_COMPILE"  # "0": never compile (the interpreted path, for comparisons)
# -O1: the gait functions at -O2 compile about twice as long for no measurable gain
# (LIBRARY-NOTES, "Compiled functions").
FLAGS = ("-O1", "-shared", "-fPIC")
FORMAT = 1  # bump when the layout of an entry changes
COMPILE_TIMEOUT_S = 900.0  # [s] the whole gait NLP takes about 90 s at -O1; a hung compiler is a failure
DERIVATIVES = ("jacobian", "forward", "reverse")


def cache_dir() -> Path:
    """The cache directory (created on first write, not here)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "spacetime-gait"


def enabled() -> bool:
    """Compiling is allowed (SPACETIME_GAIT_COMPILE is not "0") and a compiler exists."""
    return os.environ.get(COMPILE_ENV, "1") != "0" and compiler() is not None


def compiler() -> str | None:
    """The C compiler's path ($CC, else cc, else gcc), or None."""
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and (path := shutil.which(name)):
            return path
    return None


@cache
def _compiler_identity(path: str) -> str:
    """`cc --version`'s first line: the same path may hold another compiler later."""
    try:
        code, out, _ = _run([path, "--version"], timeout=10.0)
    except (OSError, subprocess.SubprocessError):
        return path
    return out.splitlines()[0] if code == 0 and out else path


def _record(cc: str, flags: Sequence[str] = FLAGS) -> dict[str, object]:
    """What decides an entry's machine code besides the function itself."""
    return {
        "format": FORMAT,
        "casadi": ca.__version__,
        "platform": f"{sys.platform}-{platform.machine()}",
        "compiler": _compiler_identity(cc),
        "flags": list(flags),
    }


def entry_key(source: str, record: dict[str, object]) -> str:
    """The entry's key: a hash of the function's text and the build record."""
    h = hashlib.sha256(source.encode())
    h.update(json.dumps(record, sort_keys=True).encode())
    return h.hexdigest()[:20]


def _matches(meta_path: Path, record: dict[str, object]) -> bool:
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        return False
    return all(meta.get(k) == v for k, v in record.items())


def _run(cmd: list[str], timeout: float) -> tuple[int, str, str]:
    """(return code, stdout, stderr) of cmd, run in a process group of its own. Any
    exception while it runs, a KeyboardInterrupt above all, kills the whole group
    (gcc's cc1 and as too) and propagates: nothing is left running."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except BaseException:
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    return proc.returncode, out, err


def _compile(cc: str, source: Path, target: Path, flags: Sequence[str]) -> None:
    code, _, err = _run([cc, *flags, str(source), "-o", str(target), "-lm"], COMPILE_TIMEOUT_S)
    if code != 0:
        raise RuntimeError(f"{Path(cc).name} failed ({code}): {err.strip()[-500:]}")


def _paths(name: str, key_source: str, flags: Sequence[str]) -> tuple[Path, Path, dict[str, object]] | None:
    """(library, record file, record) of an entry, or None when compiling is off."""
    cc = compiler()
    if os.environ.get(COMPILE_ENV, "1") == "0" or cc is None:
        return None
    record = _record(cc, flags)
    key = entry_key(key_source, record)
    root = cache_dir()
    return root / f"{name}-{key}.so", root / f"{name}-{key}.json", record


def cached(name: str, key_source: str, flags: Sequence[str] = FLAGS,
           attachments: Sequence[str] = ()) -> Path | None:
    """The library of a valid entry (its record matches and its attachment files,
    ``<entry>.<suffix>`` for each suffix, exist), or None; never compiles."""
    found = _paths(name, key_source, flags)
    if found is None:
        return None
    lib, meta, record = found
    if lib.is_file() and _matches(meta, record) and all(lib.with_suffix(f".{a}").is_file() for a in attachments):
        return lib
    return None


def library(name: str, functions: Sequence[ca.Function], key_source: str | None = None,
            flags: Sequence[str] = FLAGS, attachments: dict[str, bytes] | None = None) -> Path | None:
    """The path of a compiled library holding ``functions`` (each under its own
    name), built now if the cache has no valid entry; None if compiling is off or
    failed (the caller then uses the interpreted functions).

    key_source identifies the functions' content; by default their serialized
    graphs (deterministic for the same construction). attachments: files stored
    beside the library, ``<entry>.<suffix>``, written before it (so that a library
    on disk always has them).
    """
    attachments = attachments or {}
    source = key_source if key_source is not None else "\n".join(f.serialize() for f in functions)
    found = cached(name, source, flags, tuple(attachments))
    if found is not None:
        return found
    paths = _paths(name, source, flags)
    if paths is None:
        return None
    lib, meta, record = paths
    cc = compiler()
    assert cc is not None
    root = lib.parent
    t0 = time.perf_counter()
    log.info("compiling %s to C (once; cached in %s)", name, root)
    try:
        root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=root, prefix=f".build-{name}-") as tmp:
            c_file = Path(tmp) / f"{name}.c"
            cg = ca.CodeGenerator(c_file.name, {"with_header": False})
            for f in functions:
                cg.add(f)
            cg.generate(tmp + os.sep)
            built = Path(tmp) / f"{name}.so"
            _compile(cc, c_file, built, flags)
            for suffix, data in attachments.items():
                tmp_file = Path(tmp) / f"attachment.{suffix}"
                tmp_file.write_bytes(data)
                os.replace(tmp_file, lib.with_suffix(f".{suffix}"))
            tmp_meta = Path(tmp) / "meta.json"
            tmp_meta.write_text(json.dumps({**record, "name": name, "built_s": round(time.perf_counter() - t0, 3)}))
            os.replace(built, lib)
            os.replace(tmp_meta, meta)
    except (OSError, RuntimeError, subprocess.SubprocessError) as err:
        log.warning("could not compile %s (%s); using the interpreted functions", name, err)
        return None
    log.info("compiled %s in %.1f s", name, time.perf_counter() - t0)
    return lib


def load(name: str, lib: Path) -> ca.Function | None:
    """``ca.external(name, lib)``, or None if the library does not load (a truncated
    or foreign file)."""
    try:
        return ca.external(name, str(lib))
    except RuntimeError as err:
        log.warning("ignoring the cache entry %s (%s)", lib, str(err).splitlines()[-1] if str(err) else err)
        return None


def load_all(functions: Sequence[ca.Function], lib: Path) -> list[ca.Function] | None:
    """Each of ``functions`` loaded by its name from ``lib`` (``load``), or None if any
    does not load: a library is used whole or not at all."""
    loaded = [load(f.name(), lib) for f in functions]
    return None if any(f is None for f in loaded) else loaded


def compiled_function(fn: ca.Function, derivatives: Sequence[str] = ("jacobian",)) -> ca.Function:
    """``fn`` compiled and loaded from the cache, with the named derivatives
    ("jacobian", "forward", "reverse": first order) compiled beside it so that
    CasADi finds them (an external function looks up ``jac_<name>``,
    ``fwd1_<name>`` and ``adj1_<name>`` in its library); ``fn`` itself when compiling is
    off or fails. Inputs, outputs and their names are those of ``fn``."""
    unknown = set(derivatives) - set(DERIVATIVES)
    if unknown:
        raise ValueError(f"derivatives must be among {DERIVATIVES}, got {sorted(unknown)}")
    extra = {"jacobian": lambda: fn.jacobian(), "forward": lambda: fn.forward(1), "reverse": lambda: fn.reverse(1)}
    functions = [fn] + [extra[d]() for d in DERIVATIVES if d in derivatives]
    for attempt in range(2):
        lib = library(fn.name(), functions)
        if lib is None:
            return fn
        loaded = load(fn.name(), lib)
        if loaded is not None:
            return loaded
        if attempt == 0:  # a bad entry: drop it and build it once more
            with contextlib.suppress(OSError):
                lib.unlink()
    return fn


def compiled_integrator(name: str, dae: dict, t0: float, tout, opts: dict) -> ca.Function:
    """``ca.integrator(name, "cvodes", dae, t0, tout, opts)`` whose right-hand side
    (and its Jacobian, which CVODES's Newton iteration uses) is compiled: the same
    results to round-off (the C code orders the operations otherwise than CasADi's
    virtual machine: 100 passive steps at rtol 1e-12 end 4e-11 apart).
    dae: {"x", "p", "ode", optional "t"}, all SX or all MX (no algebraic states).

    The integrator cannot be differentiated: its sensitivities need second
    derivatives of the right-hand side, which the library does not hold, and
    CasADi then raises "Derivatives cannot be calculated" (it never falls back to
    an approximation). Integrate the variational equations instead, as
    walker.gait does, or use ``ca.integrator`` where derivatives are needed."""
    sym = type(dae["x"])  # ca.SX or ca.MX: a Function takes one kind
    empty = sym(0, 1)
    t = dae.get("t", sym.sym("t"))
    rhs = ca.Function(f"{name}_rhs", [t, dae["x"], empty, dae.get("p", empty), empty],
                      [dae["ode"], empty, empty, empty], ca.dyn_in(), ca.dyn_out())
    oracle = compiled_function(rhs, ("jacobian",))
    if oracle is rhs:
        return ca.integrator(name, "cvodes", dae, t0, tout, opts)
    return ca.integrator(name, "cvodes", oracle, t0, tout, opts)


def clear() -> int:
    """Remove every cache entry; the number of files removed."""
    root = cache_dir()
    if not root.is_dir():
        return 0
    n = 0
    for path in root.iterdir():
        if path.is_file():
            with contextlib.suppress(OSError):
                path.unlink()
                n += 1
        elif path.name.startswith(".build-"):
            shutil.rmtree(path, ignore_errors=True)
    return n


def entries() -> list[dict[str, object]]:
    """The cache's entries: name, file, size [bytes], and the build record."""
    root = cache_dir()
    out = []
    for lib in sorted(root.glob("*.so")) if root.is_dir() else []:
        meta_path = lib.with_suffix(".json")
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            meta = {}
        out.append({"file": str(lib), "bytes": lib.stat().st_size, **meta})
    return out
