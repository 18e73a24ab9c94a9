"""Stored kernels (hrcmap._aot): the values of the jit, one file per program, a key that
changes with everything that makes the program, and a fall-back for everything else."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import numpy as np
import pytest

from hrcmap import _aot
from hrcmap.analysis import analyze, linear_analysis
from hrcmap.sim import CoupledParams, SwitchRules, simulate
from hrcmap.sim._linear import simulate_linear

ROOT = Path(__file__).resolve().parents[1]

_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from hrcmap.analysis import analyze
    from hrcmap.sim import CoupledParams, simulate

    g = np.linspace(1.0, 2.0, 9000)  # more points than one tile: the tiled root finder
    a = analyze(CoupledParams.create(K_Rp=g, K_Rf=g[::-1] - 1.5, K_Hp=g + 9.0))
    s, _ = simulate(CoupledParams.create(K_Rp=g[:64], K_Rf=-g[:64], K_Hp=g[:64] + 9.0),
                    duration=0.01, dt=0.001)
    np.savez(sys.argv[1], **{"a." + k: v for k, v in a.items()},
             **{"s." + k: v for k, v in s.items()})
""")


def _run(tmp_path, name, **env):
    out = tmp_path / f"{name}.npz"
    done = subprocess.run([sys.executable, "-c", _SCRIPT, str(out)], cwd=ROOT, check=True,
                          env={**os.environ, "JAX_LOG_COMPILES": "1", **env},
                          capture_output=True, text=True)
    compiled = [line for line in done.stderr.splitlines() if "Compiling " in line]
    return dict(np.load(out)), compiled


def test_a_second_process_runs_the_stored_kernels_and_compiles_nothing(tmp_path):
    """The first process compiles each kernel and stores it; the next one traces, lowers
    and compiles nothing (not even the compile-options probe) and computes the same bits
    as a process without any cache."""
    cache = tmp_path / "cache"
    env = {"JAX_COMPILATION_CACHE_DIR": str(cache),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    first, compiled_first = _run(tmp_path, "first", **env)
    assert compiled_first  # the kernels, compiled
    assert len(list((cache / _aot.FOLDER).glob("*.bin"))) == 2
    # The fresh compile is not written to JAX's own cache (its entry would serialize
    # broken when read back; hrcmap._aot._compile_uncached).
    assert not [f for f in cache.iterdir()
                if f.name.startswith(("jit__analyze_jit-", "jit__simulate_batch_impl-"))]
    second, compiled_second = _run(tmp_path, "second", **env)
    assert compiled_second == []
    plain, _ = _run(tmp_path, "plain", JAX_COMPILATION_CACHE_DIR="")
    assert first.keys() == second.keys() == plain.keys()
    for k in plain:
        assert np.array_equal(first[k], plain[k], equal_nan=True), k
        assert np.array_equal(second[k], plain[k], equal_nan=True), k


_DEVICES = textwrap.dedent("""
    import sys
    import jax
    jax.config.update("jax_num_cpu_devices", 2)
    import numpy as np
    from hrcmap.analysis import linear_analysis

    A = np.random.default_rng(3).normal(size=(4096, 3, 3))
    out = linear_analysis(A, chunk=1024)  # chunks sent to both devices in turn
    np.savez(sys.argv[1], **out)
""")


def test_a_kernel_is_stored_for_each_device_it_runs_on(tmp_path):
    """With two CPU devices each chunk runs where its arguments are: one executable per
    device, loaded for that device, the same values as without stored kernels."""
    cache = tmp_path / "cache"
    results = []
    for i, env in enumerate(({"JAX_COMPILATION_CACHE_DIR": str(cache)},
                             {"JAX_COMPILATION_CACHE_DIR": str(cache)},
                             {"JAX_COMPILATION_CACHE_DIR": ""})):
        out = tmp_path / f"{i}.npz"
        done = subprocess.run([sys.executable, "-c", _DEVICES, str(out)], cwd=ROOT,
                              check=True, env={**os.environ, "JAX_LOG_COMPILES": "1", **env},
                              capture_output=True, text=True)
        results.append((dict(np.load(out)), done.stderr.count("Compiling jit(_linear_jit)")))
        if i == 0:
            assert len(list((cache / _aot.FOLDER).glob("*.bin"))) == 2
    assert results[0][1] >= 1 and results[1][1] == 0 and results[2][1] >= 1
    for k, v in results[2][0].items():
        assert np.array_equal(results[0][0][k], v, equal_nan=True), k
        assert np.array_equal(results[1][0][k], v, equal_nan=True), k


def test_kernels_already_in_jaxs_cache_are_stored_too(tmp_path):
    """A user's JAX cache holds the kernels from runs before the stored kernels (or with
    HRCMAP_AOT=0): the kernel is still compiled afresh for storing (a copy of JAX's cached
    executable serializes broken), so the next process compiles nothing."""
    cache = tmp_path / "cache"
    env = {"JAX_COMPILATION_CACHE_DIR": str(cache),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}
    plain, _ = _run(tmp_path, "jax-cache-only", HRCMAP_AOT="0", **env)
    assert [f for f in cache.iterdir() if f.name.startswith("jit__analyze_jit-")]
    first, _ = _run(tmp_path, "first", **env)
    assert len(list((cache / _aot.FOLDER).glob("*.bin"))) == 2
    assert not list((cache / _aot.FOLDER).glob("*.jit"))
    second, compiled = _run(tmp_path, "second", **env)
    assert compiled == []
    for k in plain:
        assert np.array_equal(first[k], plain[k], equal_nan=True), k
        assert np.array_equal(second[k], plain[k], equal_nan=True), k


def test_hrcmap_aot_0_turns_the_stored_kernels_off(tmp_path):
    cache = tmp_path / "cache"
    _run(tmp_path, "off", JAX_COMPILATION_CACHE_DIR=str(cache), HRCMAP_AOT="0")
    assert not (cache / _aot.FOLDER).exists()


@pytest.fixture
def stored(tmp_path, monkeypatch):
    """The stored kernels in a folder of the test's own, none loaded yet."""
    folder = tmp_path / _aot.FOLDER
    monkeypatch.setattr(_aot, "_folder", lambda: folder)
    monkeypatch.setattr(_aot, "_LOADED", {})
    return folder


def _points(n, seed):
    rng = np.random.default_rng(seed)
    return CoupledParams.create(K_Rp=rng.uniform(0.5, 10, n), K_Rf=rng.uniform(-5, 10, n),
                                K_Hp=10.0, K_Hd=50.0, K_Hf=10.0, K_HR=30.0)


def _linear_kind():
    import tomllib

    from helpers import LINEAR_MODEL

    from hrcmap.kinds.linear import Linear

    kind, _ = Linear().bind(tomllib.loads(LINEAR_MODEL)["model"])
    return kind


def _random_A(n, seed):
    return np.random.default_rng(seed).normal(size=(n, 3, 3))


_CASES = [
    ("analysis", lambda: analyze(_points(300, 1))),
    ("analysis, spring, no abscissa",
     lambda: analyze(_points(300, 2), environment="spring", abscissa=False)),
    ("analysis, two tiles", lambda: analyze(_points(9000, 3), environment="wall")),
    ("simulation, exact", lambda: simulate(_points(50, 4), duration=0.05, dt=0.001,
                                           trajectory=True)),
    ("simulation, switched RK4 at a wall",
     lambda: simulate(_points(40, 5), SwitchRules.create(workspace_on=1.0), duration=0.05,
                      dt=0.001, environment="wall", switched=True)),
    ("linear kind, its matrices",
     lambda: _linear_kind().matrices({"k": np.linspace(50.0, 150.0, 7), "c": 4.0})),
    ("linear analysis", lambda: linear_analysis(_random_A(200, 8))),
    ("linear simulation", lambda: simulate_linear(_random_A(20, 9), np.ones((20, 3)),
                                                  np.zeros(3), duration=0.1, dt=0.01)),
]


def _equal(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _equal(a[k], b[k])
    elif isinstance(a, tuple):
        for x, y in zip(a, b, strict=True):
            _equal(x, y)
    elif a is None:
        assert b is None
    else:
        assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize("case", [c[1] for c in _CASES], ids=[c[0] for c in _CASES])
def test_a_stored_kernel_gives_the_values_of_the_jit(stored, monkeypatch, case):
    made = case()  # compiled afresh and stored
    files = list(stored.glob("*.bin"))
    assert len(files) == 1
    monkeypatch.setattr(_aot, "_LOADED", {})  # as a new process: read the file back

    def no_compile(*args):
        raise AssertionError("compiled although the kernel is stored")

    monkeypatch.setattr(_aot, "_compile", no_compile)
    loaded = case()
    monkeypatch.setattr(_aot, "_folder", lambda: None)
    plain = case()  # the kernel's jit
    _equal(made, plain)
    _equal(loaded, plain)


def test_a_damaged_file_is_compiled_again(stored, monkeypatch):
    p = _points(100, 6)
    ref = analyze(p)
    (path,) = stored.glob("*.bin")
    for damage in (b"", b"not a kernel", path.read_bytes()[:1000]):
        path.write_bytes(damage)
        monkeypatch.setattr(_aot, "_LOADED", {})
        _equal(analyze(p), ref)
        assert path.read_bytes().startswith(_aot._MAGIC) and path.stat().st_size > 1000


def test_a_kernel_that_cannot_be_stored_runs_its_jit_and_is_not_tried_again(
        stored, monkeypatch):
    from jax.experimental import serialize_executable

    tries = []

    def fails(compiled):
        tries.append(1)
        raise ValueError("Compilation does not support serialization")

    monkeypatch.setattr(serialize_executable, "serialize", fails)
    p = _points(100, 7)
    a, b = analyze(p), analyze(p)
    monkeypatch.setattr(_aot, "_folder", lambda: None)
    _equal(a, analyze(p))
    _equal(b, a)
    assert tries == [1]
    assert not list(stored.glob("*.bin"))
    (marker,) = stored.glob("*.jit")  # later processes go to the jit at once
    monkeypatch.setattr(_aot, "_LOADED", {})
    _equal(analyze(p), a)
    assert tries == [1]


def test_a_static_argument_without_a_stable_key_runs_the_jit(stored):
    calls = []

    def jitted():
        calls.append(1)
        return lambda x, *, how: x + 1.0

    with pytest.raises(_aot._UnkeyableError):
        _aot._canon(object())
    x = jax.device_put(np.arange(3.0))
    assert np.array_equal(_aot.kernel_call(jitted, "k", x, how=object()), np.arange(3.0) + 1)
    assert calls == [1] and not stored.exists()


def _static(**kw):
    base = dict(environment="none", abscissa=True, batched=frozenset({"K_Rp", "K_Rf"}),
                size=128)
    return base | kw


def test_a_key_changes_with_what_makes_the_program_and_nothing_else():
    with jax.enable_x64(True):
        x = jax.device_put(np.zeros(128))
        s = jax.device_put(np.float64(1.0))
        key = _aot._key("analyze", (x, s), _static())
        assert key == _aot._key("analyze", (jax.device_put(np.ones(128)), s), _static())
        assert key == _aot._key("analyze", (x, s),
                                _static(batched=frozenset(["K_Rf", "K_Rp"])))
        # A NumPy float64 is the same argument to jit as a float64 JAX scalar.
        assert key == _aot._key("analyze", (x, np.float64(1.0)), _static())
        others = [
            _aot._key("simulate", (x, s), _static()),
            _aot._key("analyze", (x, s), _static(size=256)),
            _aot._key("analyze", (x, s), _static(batched=frozenset({"K_Rp"}))),
            _aot._key("analyze", (x, s), _static(environment="wall")),
            _aot._key("analyze", (jax.device_put(np.zeros(64)), s), _static()),
            _aot._key("analyze", (x, 1.0), _static()),  # a weakly typed Python float
            _aot._key("analyze", ((x,), s), _static()),  # another tree
        ]
        with jax.default_matmul_precision("highest"):  # a context of JAX's configuration
            others.append(_aot._key("analyze", (x, s), _static()))
    with jax.enable_x64(False):
        others.append(_aot._key("analyze", (jax.device_put(np.zeros(128, np.float32)),
                                             jax.device_put(np.float32(1.0))), _static()))
        others.append(_aot._key("analyze", (x, s), _static()))  # float64 arrays, x64 off
    assert len({key, *others}) == len(others) + 1


def test_the_source_digest_follows_every_byte(tmp_path):
    tree = tmp_path / "pkg"
    (tree / "sub").mkdir(parents=True)
    (tree / "a.py").write_text("x = 1\n")
    (tree / "sub" / "b.py").write_text("y = 2\n")
    assert _aot._changed_since(_aot._sources(tree), 0.0)  # changed since then
    assert not _aot._changed_since(_aot._sources(tree), 2.0 ** 40)
    first = _aot._source_digest(tree)
    assert _aot._source_digest(tree) == first
    (tree / "sub" / "b.py").write_text("y = 3\n")
    assert _aot._source_digest(tree) != first
    (tree / "sub" / "b.py").write_text("y = 2\n")
    assert _aot._source_digest(tree) == first
    (tree / "sub" / "b.py").rename(tree / "sub" / "c.py")  # a moved module
    assert _aot._source_digest(tree) != first


def test_a_source_changed_since_the_import_turns_the_stored_kernels_off(stored, monkeypatch):
    """The key holds hrcmap's source as it is on disk; a file changed after this process
    imported hrcmap may not be the code running, so nothing is loaded or stored."""
    import hrcmap

    monkeypatch.setattr(hrcmap, "_IMPORTED_AT", 0.0)  # every file is newer
    _aot._environment.cache_clear()
    try:
        p = _points(100, 10)
        a = analyze(p)
        assert not stored.exists()
        monkeypatch.setattr(_aot, "_folder", lambda: None)
        _equal(a, analyze(p))
    finally:
        monkeypatch.undo()
        _aot._environment.cache_clear()
    assert _aot._environment() is not None


def test_a_source_changed_after_the_first_kernel_is_seen_at_the_next_key(stored, monkeypatch):
    """A module reloaded or first imported after an edit: the next new key checks the
    files again and runs the jit."""
    import hrcmap

    analyze(_points(100, 11))  # the environment's digest is taken
    monkeypatch.setattr(hrcmap, "_IMPORTED_AT", 0.0)
    p = _points(200, 12)  # another kernel size: a new key
    a = analyze(p)
    assert len(list(stored.glob("*.bin"))) == 1
    assert _aot._JIT in _aot._LOADED.values()
    monkeypatch.setattr(_aot, "_folder", lambda: None)
    _equal(a, analyze(p))


def test_a_global_read_while_tracing_is_part_of_the_key(stored, monkeypatch):
    """A tile size changed at run time (as tests of the tiling do) is another program."""
    from hrcmap.sim import _simulate

    p = _points(300, 13)
    simulate(p, duration=0.02, dt=0.001)
    monkeypatch.setattr(_simulate, "TILE_EXACT", 64)
    _simulate._batch_kernel.cache_clear()
    try:
        patched = simulate(p, duration=0.02, dt=0.001)
        assert len(list(stored.glob("*.bin"))) == 2
        monkeypatch.setattr(_aot, "_folder", lambda: None)
        _equal(patched, simulate(p, duration=0.02, dt=0.001))
    finally:
        monkeypatch.undo()
        _simulate._batch_kernel.cache_clear()


def test_a_stored_file_that_does_not_run_is_replaced(stored, monkeypatch):
    p = _points(100, 14)
    ref = analyze(p)
    (path,) = stored.glob("*.bin")
    monkeypatch.setattr(_aot, "_LOADED", {})
    real_load = _aot._load

    def broken(path, device):
        assert real_load(path, device) is not None

        def run(*args):
            raise RuntimeError("NOT_FOUND: Function wrapped_multiply not found")
        return run

    monkeypatch.setattr(_aot, "_load", broken)
    _equal(analyze(p), ref)
    monkeypatch.setattr(_aot, "_load", real_load)
    assert path.read_bytes().startswith(_aot._MAGIC)
    (loaded,) = _aot._LOADED.values()
    assert loaded is not _aot._JIT


def test_a_file_others_may_write_is_not_loaded(stored, monkeypatch):
    p = _points(100, 15)
    ref = analyze(p)
    (path,) = stored.glob("*.bin")
    assert path.stat().st_mode & 0o777 == 0o600  # whatever the umask
    device = jax.local_devices()[0]
    assert _aot._load(path, device) is not None
    path.chmod(0o666)
    assert _aot._load(path, device) is None
    monkeypatch.setattr(_aot, "_LOADED", {})
    _equal(analyze(p), ref)  # compiled again, stored as this user's own
    assert path.stat().st_mode & 0o777 == 0o600


def test_threads_with_their_own_configuration_get_their_own_keys():
    import threading

    with jax.enable_x64(True):
        x = jax.device_put(np.zeros(128))
    keys = {"highest": set(), "default": set()}

    def make(precision):
        with jax.enable_x64(True):
            for _ in range(300):
                if precision == "highest":
                    with jax.default_matmul_precision("highest"):
                        keys[precision].add(_aot._key("analyze", (x,), _static()))
                else:
                    keys[precision].add(_aot._key("analyze", (x,), _static()))

    threads = [threading.Thread(target=make, args=(k,)) for k in keys]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(keys["highest"]) == len(keys["default"]) == 1
    assert keys["highest"] != keys["default"]


def test_the_folder_keeps_the_newest_files(tmp_path, monkeypatch):
    monkeypatch.setattr(_aot, "KEEP", 2)
    for i in range(4):
        f = tmp_path / f"{i}.bin"
        f.write_bytes(b"x")
        os.utime(f, (1000 + i, 1000 + i))
    (tmp_path / "other.txt").write_text("not ours")
    (tmp_path / ".5.abc.tmp").write_bytes(b"being written")
    _aot._prune(tmp_path)
    assert sorted(f.name for f in tmp_path.iterdir()) == [".5.abc.tmp", "2.bin", "3.bin",
                                                          "other.txt"]
