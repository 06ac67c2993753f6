"""The compile cache: a second objective loads what the first compiled and computes the same values;
a damaged or unusable cache only warns; --no-cache writes nothing; processes filling it at once agree."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scenarios import write_scenario

from strelc import cache
from strelc.agents import load_scenario
from strelc.cli import main
from strelc.synth.problem import Objective

jax = pytest.importorskip("jax")
ROOT = Path(__file__).resolve().parents[1]
SPEC = "signal x, y; spec reach_x = F[0, 3] (x > 0.5) & G[0, 3] (y < 1);"
U = np.array([[[0.3, 0.1]], [[0.2, -0.4]], [[0.1, 0.2]]])  # (H, n_controlled, 2)
Q0 = np.array([[0.0, 0.0], [1.0, 0.0]])


def _scenario(tmp_path: Path, gamma: float = 0.0) -> Path:
    return write_scenario(tmp_path, SPEC, horizon=3, beta=20.0, extra=f"[cost]\ngamma = {gamma}\n")


def _values(path: Path) -> tuple[np.ndarray, float, np.ndarray]:
    obj = Objective(load_scenario(path), "jax")
    batch = obj.values(np.stack([U, -U]), Q0)
    v, g = obj.value_and_grad(U, Q0)
    return batch, v, g


def _reference(path: Path) -> tuple[np.ndarray, float, np.ndarray]:
    """The same objective on torch: no cache involved."""
    obj = Objective(load_scenario(path), "torch")
    v, g = obj.value_and_grad(U, Q0)
    return obj.values(np.stack([U, -U]), Q0), v, g


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "cache"
    monkeypatch.setenv(cache.ENV_DIR, str(d))
    monkeypatch.delenv(cache.ENV_OFF, raising=False)
    monkeypatch.setattr(cache, "_warned", set())
    cache._usable.cache_clear()
    return d


def _close(a: tuple[np.ndarray, float, np.ndarray], b: tuple[np.ndarray, float, np.ndarray]) -> None:
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-12)
    assert a[1] == pytest.approx(b[1], abs=1e-12)
    np.testing.assert_allclose(a[2], b[2], rtol=1e-10, atol=1e-12)


def test_a_second_objective_loads_the_executables_and_agrees(tmp_path: Path, cache_dir: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    f = _scenario(tmp_path)
    first = _values(f)
    assert len(list((cache_dir / "exec").iterdir())) == 2  # the batched value and the value+gradient
    assert not any((cache_dir / "jax").glob("*-cache"))  # compiled afresh, not through jax's own cache

    def no_compiling(*a: object, **k: object) -> None:
        raise AssertionError("compiled again despite the cache")

    monkeypatch.setattr(jax.stages.Traced, "lower", no_compiling)
    monkeypatch.setattr(jax.stages.Lowered, "compile", no_compiling)
    second = _values(f)
    _close(second, first)
    _close(first, _reference(f))


def test_the_key_follows_the_scenario(tmp_path: Path, cache_dir: Path) -> None:
    """A changed cost weight is a different program: never served the old one."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    fa, fb = _scenario(a), _scenario(b, gamma=0.5)
    va = _values(fa)
    vb = _values(fb)
    assert len(list((cache_dir / "exec").iterdir())) == 4
    _close(vb, _reference(fb))
    assert va[1] - vb[1] > 0.05  # the cost term, not the old program
    assert cache.digest("x", load_scenario(fa)) == cache.digest("x", load_scenario(fa))
    assert cache.digest("x", lambda: 0) is None  # a function cannot be keyed: not cached at all


def test_damaged_entries_warn_once_and_compile_afresh(tmp_path: Path, cache_dir: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    f = _scenario(tmp_path)
    first = _values(f)
    for entry in (cache_dir / "exec").iterdir():
        entry.write_bytes(entry.read_bytes()[:-7] + b"garbage")
    capsys.readouterr()
    _close(_values(f), first)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("strelc: warning: cache entry ") and "is corrupt" in line
                                 for line in err)
    capsys.readouterr()
    _close(_values(f), first)  # rewritten: no warning the next time
    assert capsys.readouterr().err == ""


def test_an_unusable_cache_directory_warns_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv(cache.ENV_DIR, str(blocker / "cache"))
    monkeypatch.delenv(cache.ENV_OFF, raising=False)
    monkeypatch.setattr(cache, "_warned", set())
    cache._usable.cache_clear()
    f = _scenario(tmp_path)
    got = _values(f)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"strelc: warning: cache directory {blocker / 'cache'} is not usable")
    _close(got, _reference(f))


def test_no_cache_leaves_nothing_on_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    home = tmp_path / "home"
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_CACHE_HOME", str(home / ".cache"))
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "cache"))
    monkeypatch.delenv(cache.ENV_OFF, raising=False)
    cache._usable.cache_clear()
    f = _scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["synth", str(f), "--no-cache", "--method", "pso", "--particles", "4", "--iterations", "2",
                 "--quiet", "--no-plot", "--out", str(out)]) == 0
    assert os.environ[cache.ENV_OFF] == "1"  # what worker processes inherit
    assert not (tmp_path / "cache").exists() and not home.exists()
    assert jax.config.jax_compilation_cache_dir is None


WORKER = """
import json, sys
import numpy as np
from strelc.agents import load_scenario
from strelc.synth.problem import Objective
obj = Objective(load_scenario(sys.argv[1]), "jax")
U = np.array({u})
v, g = obj.value_and_grad(U, np.array({q0}))
print(json.dumps([obj.values(np.stack([U, -U]), np.array({q0})).tolist(), v, g.tolist()]))
"""


def test_processes_filling_the_cache_at_once_agree(tmp_path: Path, cache_dir: Path) -> None:
    f = _scenario(tmp_path)
    env = os.environ | {"PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                        "OMP_NUM_THREADS": "1", "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false"}
    code = WORKER.format(u=U.tolist(), q0=Q0.tolist())

    def start() -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, "-c", code, str(f)], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)

    def read(p: subprocess.Popen[str]) -> tuple[np.ndarray, float, np.ndarray]:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0 and "warning" not in err, err
        batch, v, g = json.loads(out)
        return np.asarray(batch), v, np.asarray(g)

    both = [start(), start()]
    got = [read(p) for p in both]
    warm = read(start())  # loads what the two wrote
    ref = _reference(f)
    for r in (*got, warm):
        _close(r, ref)


PLAIN_JIT = """
import argparse, sys
import jax, numpy as np
from strelc.agents import load_scenario
from strelc.backends.jax_cache import use_compile_cache
from strelc.cli._cache import configure
from strelc.synth.problem import Objective
configure(argparse.Namespace())  # what the command line does: jax's cache warnings as one line
use_compile_cache()
obj = Objective(load_scenario(sys.argv[1]), "jax")
with jax.enable_x64(True):
    print(float(jax.jit(obj._value)(np.array({u}), np.array({q0}))))
"""


def test_damaged_jax_entries_warn_one_line_and_are_written_anew(tmp_path: Path, cache_dir: Path) -> None:
    """jax's own cache (the programs of a process other than the objectives, which strelc keeps itself)."""
    from jax._src.compilation_cache import decompress_executable

    f = _scenario(tmp_path)
    env = os.environ | {"PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                        "OMP_NUM_THREADS": "1"}

    def run() -> subprocess.CompletedProcess[str]:
        done = subprocess.run([sys.executable, "-c", PLAIN_JIT.format(u=U.tolist(), q0=Q0.tolist()), str(f)], env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return done

    first = run()  # fills jax's cache
    entries = sorted((cache_dir / "jax").glob("*-cache"))
    assert entries and first.stderr == ""
    for e in entries:
        e.write_bytes(b"garbage")
    again = run()
    lines = again.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("strelc: warning: Error reading persistent compilation cache"), lines
    assert float(again.stdout) == float(first.stdout)
    for e in sorted((cache_dir / "jax").glob("*-cache")):
        decompress_executable(e.read_bytes())  # every entry is whole again


JAX_FILL = """
import sys
import jax, numpy as np
from strelc.agents import load_scenario
from strelc.backends.jax_cache import use_compile_cache
from strelc.synth.problem import Objective
use_compile_cache()
obj = Objective(load_scenario(sys.argv[1]), "jax")
U, q0 = np.array({u}), np.array({q0})
with jax.enable_x64(True):
    jax.jit(obj._value)(np.stack([U, -U]), q0)
    jax.jit(jax.value_and_grad(obj._value))(U, q0)
"""


def test_objectives_in_jax_cache_already_are_compiled_afresh_for_ours(tmp_path: Path, cache_dir: Path) -> None:
    """A cache where jax's own entries hold the objective's programs (as an earlier strelc left it): an
    executable jax loads from there serialises without its kernels, so strelc compiles its own, and the
    process after it loads one that runs and agrees."""
    f = _scenario(tmp_path)
    env = os.environ | {"PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                        "OMP_NUM_THREADS": "1"}
    fill = subprocess.run([sys.executable, "-c", JAX_FILL.format(u=U.tolist(), q0=Q0.tolist()), str(f)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert fill.returncode == 0, fill.stderr
    assert len(list((cache_dir / "jax").glob("*-cache"))) == 2
    code = WORKER.format(u=U.tolist(), q0=Q0.tolist())
    ref = _reference(f)
    for _ in range(2):  # writes ours, then loads it
        run = subprocess.run([sys.executable, "-c", code, str(f)], env=env, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        batch, v, g = json.loads(run.stdout)
        _close((np.asarray(batch), v, np.asarray(g)), ref)
    assert len(list((cache_dir / "exec").iterdir())) == 2


def test_a_program_calling_back_into_python_is_compiled_but_not_kept(cache_dir: Path) -> None:
    """jax.pure_callback (the Voronoi graph, the ball's overflow check) is a pointer into this process."""
    from strelc.backends.jax_cache import jit_cached

    def double(x: np.ndarray) -> np.ndarray:
        return np.asarray(x) * 2.0

    def f(x: object) -> object:
        return jax.pure_callback(double, jax.ShapeDtypeStruct((3,), np.float32), x) + 1.0

    run = jit_cached(f, cache.digest("test-callback"))
    np.testing.assert_array_equal(np.asarray(run(np.arange(3, dtype=np.float32))), [1.0, 3.0, 5.0])
    assert not (cache_dir / "exec").exists() or not any((cache_dir / "exec").iterdir())
