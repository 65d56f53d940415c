"""walker.compiled: compiled functions equal the interpreted ones, and the disk cache
is safe (issue 16): concurrent builds, stale or foreign entries, a removed cache,
no compiler, and Ctrl-C during a compile."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from walker import compiled
from walker.model import model
from walker.params import WalkerParams

needs_cc = pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    root = tmp_path / "cache"
    monkeypatch.setenv(compiled.CACHE_ENV, str(root))
    monkeypatch.delenv(compiled.COMPILE_ENV, raising=False)
    return root


def _dynamics() -> ca.Function:
    """The walker's swing dynamics as a plain SX function (a real model function, so
    that the comparison covers its trigonometry and its 9 parameters)."""
    m = model()
    x, p = ca.SX.sym("x", 4), ca.SX.sym("p", 9)
    return ca.Function("test_dynamics", [x, p], [m.dynamics(x, ca.DM.zeros(2), p)], ["x", "p"], ["xdot"])


P = WalkerParams().vector(np.radians(3.0))
X = np.array([0.27, -0.27, -1.09, -0.38])


def _entries(root: Path) -> list[str]:
    return sorted(p.name for p in root.iterdir()) if root.is_dir() else []


@needs_cc
def test_a_compiled_function_is_the_interpreted_one(cache):
    """C evaluates the same operations as CasADi's virtual machine; only the order of
    a few floating-point operations may differ, so values agree to a few ulps
    (1e-14 relative on accelerations of order 10), and so does the compiled Jacobian."""
    f = _dynamics()
    g = compiled.compiled_function(f)
    assert g is not f and g.name_in() == f.name_in() and g.name_out() == f.name_out()
    np.testing.assert_allclose(np.array(g(X, P)), np.array(f(X, P)), rtol=1e-14, atol=1e-14)
    Jf, Jg = f.jacobian(), g.jacobian()
    out_f, out_g = Jf(X, P, f(X, P)), Jg(X, P, g(X, P))
    for a, b in zip(out_f, out_g):
        np.testing.assert_allclose(np.array(b), np.array(a), rtol=1e-13, atol=1e-13)


@needs_cc
def test_a_warm_entry_loads_without_compiling(cache, monkeypatch):
    compiled.compiled_function(_dynamics())
    built = _entries(cache)

    def refuse(*args, **kwargs):
        raise AssertionError("compiled again although the cache holds the entry")

    monkeypatch.setattr(compiled, "_compile", refuse)
    g = compiled.compiled_function(_dynamics())
    assert _entries(cache) == built
    np.testing.assert_allclose(np.array(g(X, P)), np.array(_dynamics()(X, P)), rtol=1e-14, atol=1e-14)


@needs_cc
def test_a_compiled_integrator_is_the_interpreted_one(cache):
    """CVODES at 1e-12 on the compiled right-hand side. A round-off difference in a
    Newton solve can flip one step-size decision, after which the two runs differ by
    their global errors; so they must agree within the interpreted run's own error,
    estimated by the same integration at a 10x tighter tolerance (x 10 margin on the
    estimate, as the error does not scale exactly with the tolerance)."""
    m = model()
    x, T, p = ca.SX.sym("x", 4), ca.SX.sym("T"), ca.SX.sym("p", 9)
    dae = {"x": x, "p": ca.vertcat(T, p), "ode": T * m.dynamics(x, ca.DM.zeros(2), p)}
    opts = {"abstol": 1e-12, "reltol": 1e-12, "disable_internal_warnings": True}
    tight = {**opts, "abstol": 1e-13, "reltol": 1e-13}
    args = {"x0": X, "p": np.r_[0.7, P]}
    a = np.array(ca.integrator("test_swing", "cvodes", dae, 0.0, 1.0, opts)(**args)["xf"]).ravel()
    ref = np.array(ca.integrator("test_swing", "cvodes", dae, 0.0, 1.0, tight)(**args)["xf"]).ravel()
    fast = compiled.compiled_integrator("test_swing", dae, 0.0, 1.0, opts)
    assert any(n.startswith("test_swing_rhs-") for n in _entries(cache))
    b = np.array(fast(**args)["xf"]).ravel()
    error = np.max(np.abs(a - ref))
    assert np.max(np.abs(b - a)) <= 10 * error + 1e-14, (np.max(np.abs(b - a)), error)
    assert np.max(np.abs(b - a)) < 1e-8  # and the estimate itself is of a 1e-12 integration's order


@needs_cc
@pytest.mark.parametrize("damage", ["foreign_record", "truncated_library", "garbage_record"])
def test_a_stale_or_foreign_entry_is_ignored_and_rebuilt(cache, damage):
    compiled.compiled_function(_dynamics())
    (lib,) = cache.glob("*.so")
    meta = lib.with_suffix(".json")
    if damage == "foreign_record":  # another CasADi version wrote this file name
        record = json.loads(meta.read_text())
        meta.write_text(json.dumps({**record, "casadi": "0.0.1", "platform": "other-arch"}))
    elif damage == "truncated_library":  # a half-written file from a killed process
        lib.write_bytes(lib.read_bytes()[:100])
    else:
        meta.write_text("{not json")
    g = compiled.compiled_function(_dynamics())
    assert g.class_name() == "External"
    assert json.loads(meta.read_text())["casadi"] == ca.__version__
    np.testing.assert_allclose(np.array(g(X, P)), np.array(_dynamics()(X, P)), rtol=1e-14, atol=1e-14)


@needs_cc
def test_removing_the_cache_only_costs_time(cache):
    compiled.compiled_function(_dynamics())
    assert compiled.clear() == 2 and not list(cache.glob("*.so"))
    g = compiled.compiled_function(_dynamics())
    assert g.class_name() == "External" and len(list(cache.glob("*.so"))) == 1


def test_without_a_compiler_the_interpreted_function_is_used(cache, monkeypatch):
    f = _dynamics()
    monkeypatch.setattr(compiled, "compiler", lambda: None)
    assert compiled.compiled_function(f) is f and not compiled.enabled()
    monkeypatch.undo()
    monkeypatch.setenv(compiled.CACHE_ENV, str(cache))
    monkeypatch.setenv(compiled.COMPILE_ENV, "0")
    assert compiled.compiled_function(f) is f
    assert _entries(cache) == []


def test_a_failing_compiler_falls_back_to_the_interpreted_function(cache, monkeypatch, tmp_path):
    bad = tmp_path / "badcc"
    bad.write_text("#!/bin/sh\necho 'no such thing' >&2\nexit 1\n")
    bad.chmod(0o755)
    monkeypatch.setenv("CC", str(bad))
    f = _dynamics()
    assert compiled.compiled_function(f) is f
    assert not list(cache.glob("*.so")) and not list(cache.glob(".build-*"))


_BUILD = textwrap.dedent(
    """
    import sys, casadi as ca
    sys.path.insert(0, {repo!r})
    from walker import compiled
    x = ca.SX.sym("x", 3)
    f = ca.Function("test_race", [x], [ca.mtimes(ca.sin(x), ca.cos(x).T)])
    g = compiled.compiled_function(f)
    print(g.class_name(), float(g([0.1, 0.2, 0.3])[0, 1]))
    """
)


@needs_cc
def test_two_processes_compiling_at_once_leave_one_whole_entry(cache):
    """Each process compiles in its own temporary directory and moves its library into
    place atomically: both succeed, and the cache holds one loadable entry."""
    code = _BUILD.format(repo=str(Path(__file__).resolve().parents[1]))
    env = {**os.environ, compiled.CACHE_ENV: str(cache)}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=120)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    expected = np.sin(0.1) * np.cos(0.2)
    for name, value in outs:
        assert name == "External" and abs(float(value) - expected) < 1e-15
    assert [n.rsplit(".", 1)[1] for n in _entries(cache)] == ["json", "so"]  # no temporary directory left
    code_again = code.replace("compiled.compiled_function(f)", "compiled.load('test_race', "
                              "next(compiled.cache_dir().glob('*.so')))")
    again = subprocess.run([sys.executable, "-c", code_again], env=env, capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and again.stdout.split()[0] == "External"


@needs_cc
def test_ctrl_c_during_a_compile_stops_it_at_once(cache, tmp_path):
    """The compiler runs as a child process that a KeyboardInterrupt kills; CasADi's own
    jit runs it through system(), which ignores SIGINT in the caller (DESIGN.md).
    A compiler that takes 60 s stands in for gcc on a big NLP."""
    slow = tmp_path / "slowcc"
    slow.write_text('#!/bin/sh\n[ "$1" = --version ] && { echo slowcc 1.0; exit 0; }\nsleep 60\n')
    slow.chmod(0o755)
    code = _BUILD.format(repo=str(Path(__file__).resolve().parents[1]))
    env = {**os.environ, compiled.CACHE_ENV: str(cache), "CC": str(slow)}
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 60
    while not list(cache.glob(".build-*")) and time.monotonic() < deadline:  # the compile has started
        time.sleep(0.05)
    time.sleep(0.3)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 5.0, "the interrupt waited for the compiler"
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    assert not list(cache.glob("*.so")) and not list(cache.glob(".build-*"))
    psutil = pytest.importorskip("psutil")
    left = [p for p in psutil.process_iter(["cmdline"]) if str(slow) in " ".join(p.info["cmdline"] or [])]
    assert not left, "the compiler outlived the interrupt"


# ------------------------------------------------------------------ compiled NLPs (walker.spacetime)


def _solve(intervals: int, **kw):
    import math

    from walker.spacetime import GaitOptions, optimize_gait

    return optimize_gait(WalkerParams(), math.radians(3.0), GaitOptions(intervals=intervals, **kw))


def test_the_problem_record_round_trips():
    """The index bookkeeping that a cached NLP carries (JSON, not pickle) gives back
    every index of the built problem, including the stability variables'."""
    from walker.spacetime import GaitOptions, StabilityOptions, _from_record, _problem, _problem_record

    opts = GaitOptions(intervals=6, stability=StabilityOptions(max_multiplier=0.9))
    ps = [WalkerParams().vector(0.03)]
    prob, _ = _problem(opts, ps)
    back = _from_record(_problem_record(prob))
    for f in ("transcription", "N", "steps", "strike_rows", "n_w", "n_g", "n_samples"):
        assert getattr(back, f) == getattr(prob, f)
    assert back.groups == prob.groups
    for a, b in zip(prob.idx, back.idx):
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]))
    assert set(back.stab) == set(prob.stab) - {"J"}
    for k in back.stab:
        for a, b in zip(np.atleast_1d(prob.stab[k]) if k != "S" else prob.stab[k],
                        np.atleast_1d(back.stab[k]) if k != "S" else back.stab[k]):
            np.testing.assert_array_equal(a, b)


def test_an_edit_of_the_model_makes_a_new_nlp_entry(monkeypatch):
    """The key hashes the source of the modules that define the NLP: an entry built by
    other code is never loaded."""
    import walker.spacetime as st

    key = st._Key("hermite_simpson", 6, 1, "effort", "sum", (True,), (True,), False, False)
    before = st._nlp_key_source(key)
    monkeypatch.setattr(st, "_nlp_sources_hash", lambda: "edited")
    assert st._nlp_key_source(key) != before


@needs_cc
@pytest.mark.slow  # one compile of the smallest NLP, about 10 s
def test_a_compiled_nlp_gives_the_interpreted_gait(cache, monkeypatch):
    """IPOPT on the compiled NLP takes the same iterations as on CasADi's interpreter:
    the functions agree to round-off (1e-15 relative), so the converged states agree
    far inside the solver's tolerance; 1e-9 allows the KKT system's conditioning to
    amplify round-off by up to 1e6. The warm load builds nothing symbolically."""
    import walker.spacetime as st

    monkeypatch.setattr(st, "NLP_FLAGS", ("-O0", "-shared", "-fPIC"))  # this test is about the wiring, not speed
    monkeypatch.setenv(compiled.COMPILE_ENV, "0")
    monkeypatch.setattr(st, "_PROBLEMS", {})
    reference = _solve(6)
    monkeypatch.setenv(compiled.COMPILE_ENV, "1")
    monkeypatch.setenv(st.COMPILE_NLP_ENV, "1")
    monkeypatch.setattr(st, "_PROBLEMS", {})
    first = _solve(6)  # compiles, then solves on the compiled functions
    assert any(p.name.startswith(st.NLP_LIBRARY) for p in cache.glob("*.so"))
    monkeypatch.delenv(st.COMPILE_NLP_ENV)
    monkeypatch.setattr(st, "_PROBLEMS", {})
    monkeypatch.setattr(st._Problem, "__init__", lambda self, key: pytest.fail("built symbolically"))
    warm = _solve(6)
    (prob,) = st._PROBLEMS.values()
    assert isinstance(prob.nlp, str)
    for sol in (first, warm):
        assert sol.success and sol.iterations == reference.iterations
        np.testing.assert_allclose(sol.x, reference.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sol.u, reference.u, rtol=0, atol=1e-9)


def test_the_cache_command(cache, tmp_path):
    """`cache info` and `clear` report on the cache directory; a bad config given to
    `warm` is bad input (exit 2) before anything compiles."""
    repo = Path(__file__).resolve().parents[1]
    env = {**os.environ, compiled.CACHE_ENV: str(cache)}

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "experiments", "cache", *args], env=env, capture_output=True,
                              text=True, cwd=repo, timeout=120)

    info = cli("info")
    assert info.returncode == 0 and f"{cache}: 0 entries" in info.stdout
    bad = cli("warm", str(tmp_path / "missing.yaml"))
    assert bad.returncode == 2 and "missing.yaml" in bad.stderr and "Traceback" not in bad.stderr
    typo = tmp_path / "typo.yaml"
    typo.write_text("optimizer: {intervls: 20}\n")
    bad = cli("warm", str(typo))
    assert bad.returncode == 2 and "intervls" in bad.stderr
    assert not cache.exists() or not list(cache.glob("*.so"))
    cleared = cli("clear")
    assert cleared.returncode == 0 and "removed 0 files" in cleared.stdout


@needs_cc
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_cache_warm_exits_130_and_leaves_nothing(cache, tmp_path, sig):
    """`cache warm` stopped while the compiler runs (a 60 s stand-in) ends at once with
    exit 130, kills the compiler and leaves no entry and no temporary directory."""
    slow = tmp_path / "slowcc"
    slow.write_text('#!/bin/sh\n[ "$1" = --version ] && { echo slowcc 1.0; exit 0; }\nsleep 60\n')
    slow.chmod(0o755)
    repo = Path(__file__).resolve().parents[1]
    env = {**os.environ, compiled.CACHE_ENV: str(cache), "CC": str(slow)}
    proc = subprocess.Popen([sys.executable, "-m", "experiments", "cache", "warm", "configs/uphill.yaml",
                             "--set", "optimizer.intervals=6"], env=env, cwd=repo, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not list(cache.glob(".build-*/*.c")) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # the C file is written; the compiler runs
    t0 = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 5.0
    assert proc.returncode == 130, err[-500:]
    assert f"interrupted ({signal.Signals(sig).name})" in err
    assert not list(cache.glob("*.so")) and not list(cache.glob(".build-*"))
