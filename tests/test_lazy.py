"""A command imports what it uses: lazy package namespaces and numba's cached code loaded lean.

No timings here (bench/bench_startup.py measures them): these check *what* a
fresh process imports for a single-arm run, and that loading cached kernels
without numba's registry refresh gives the same result as numba's own loader.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys

import pytest

LAZY_PACKAGES = (
    "cooplift.capacity",
    "cooplift.controllers",
    "cooplift.disturbances",
    "cooplift.trajectories",
)

_PROBE = """
import json, sys
from cooplift.cli import main
code = main(["run", "single-arm-line", "--no-plots", "--timeseries", "none", "-q",
             "--out", sys.argv[1]])
mods = ["numba.np.arraymath", "numba.np.arrayobj", "scipy.linalg", "matplotlib", "pandas", "dask",
        "cooplift.plants.quad_team", "cooplift.disturbances.dryden", "cooplift.sweeps",
        "cooplift.sim.plots"]
print(json.dumps({"code": code, "loaded": [m for m in mods if m in sys.modules]}))
"""


def _probe(tmp_path, name: str, **env: str) -> tuple[dict, dict]:
    out = tmp_path / name
    e = dict(os.environ, MPLBACKEND="Agg", **env)
    p = subprocess.run(
        [sys.executable, "-c", _PROBE, str(out)], env=e, check=True, capture_output=True, text=True
    )
    info = json.loads(p.stdout.strip().splitlines()[-1])
    metrics = json.loads((out / "metrics.json").read_text())
    return info, metrics


def test_a_single_arm_run_imports_only_what_it_uses(tmp_path):
    info, metrics = _probe(tmp_path, "lean")
    assert info["code"] == 0 and metrics["status"] == "completed"
    assert info["loaded"] == []  # no SciPy linalg, plotting, other kinds, sweeps
    # numba's own loader (which refreshes every registry first) gives the same result
    info2, metrics2 = _probe(tmp_path, "refresh", COOPLIFT_NUMBA_REFRESH="1")
    assert "numba.np.arraymath" in info2["loaded"] and "scipy.linalg" in info2["loaded"]
    assert "numba.np.arrayobj" in info2["loaded"]
    from cooplift.sim.period import TIMING_KEYS

    for m in (metrics, metrics2):  # the loop's wall time differs from run to run
        for key in (*TIMING_KEYS, "loop_module"):
            m["metadata"].pop(key, None)
    assert metrics2 == metrics


def test_the_lean_loader_is_given_to_cooplifts_kernels_and_can_be_switched_off(monkeypatch):
    from numba.core import caching

    from cooplift import _kernelcache
    from cooplift.plants import _arm_kernels

    assert _kernelcache.fast_cache_loads() is True
    lean = type(_arm_kernels.mass_matrix_terms._cache)
    assert lean.__name__ == "LeanFunctionCache" and issubclass(lean, caching.FunctionCache)
    assert lean.load_overload is not caching.Cache.load_overload
    assert _kernelcache.adopt(vars(_arm_kernels)) > 0  # idempotent: counts those adopted
    monkeypatch.setenv("COOPLIFT_NUMBA_REFRESH", "1")
    assert _kernelcache.fast_cache_loads() is False
    assert _kernelcache.adopt(vars(_arm_kernels)) == 0


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_lazy_namespaces_resolve_every_public_name(package):
    mod = importlib.import_module(package)
    for name in mod.__all__:
        value = getattr(mod, name)
        assert getattr(mod, name) is value  # cached in the namespace after the first use
        assert name in dir(mod)
    assert sorted(mod.__all__) == sorted(mod._EXPORTS)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        mod.nope  # noqa: B018
    # `from package import submodule` still imports the submodule
    sub = next(iter(mod._EXPORTS.values()))
    if "." not in sub:
        exec(f"from {package} import {sub} as _m", {})


def test_the_cold_solve_loads_lapack_without_scipy_linalg_and_shares_it_later():
    code = """
import sys
from cooplift.riccati import care
flapack = care._lapack()
print("scipy.linalg" in sys.modules)
from scipy.linalg import lapack
print(lapack.dgees is flapack.dgees and lapack.dtrsyl is flapack.dtrsyl)
"""
    p = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    assert p.stdout.split() == ["False", "True"]


_RUNTIME_PROBE = """
import sys
import numpy as np
from cooplift import _kernelcache
if len(sys.argv) > 1:  # another cache file (missing or unreadable): numba's compile is kept
    from pathlib import Path
    _kernelcache._runtime_cache_file = lambda codegen: Path(sys.argv[1])
from cooplift.riccati import kernels as RK
from numba.core.runtime import rtsys
M = np.array([[4.0, 1.0], [1.0, 3.0]])
piv = np.zeros(2, dtype=np.int64)
RK.lu_factor(M, piv, 2)  # a cached kernel: the runtime is initialised to load it
lib = rtsys.library
names = ("NRT_incref", "NRT_decref", "nrt_atomic_add", "nrt_unresolved_abort")
print(all(lib.get_pointer_to_function(n) for n in names), bool(lib._disable_inspection),
      M.tolist() == [[4.0, 1.0], [0.25, 2.75]], np.zeros(3).sum() == 0.0)
"""


def test_numbas_runtime_functions_load_from_their_cache_and_fall_back_to_a_compile(tmp_path):
    def probe(*args: str, **env: str) -> list[str]:
        e = dict(os.environ, **env)
        p = subprocess.run(
            [sys.executable, "-c", _RUNTIME_PROBE, *args],
            env=e,
            check=True,
            capture_output=True,
            text=True,
        )
        return p.stdout.split()

    # loaded object code (no LLVM module to inspect), every runtime function resolved
    assert probe() == ["True", "True", "True", "True"]
    # numba's own initialisation: compiled in the process
    assert probe(COOPLIFT_NUMBA_REFRESH="1") == ["True", "False", "True", "True"]
    # no cache file yet: compiled, then written whole; the next process loads it
    cache = tmp_path / "numba_runtime.nrt"
    assert probe(str(cache)) == ["True", "False", "True", "True"]
    assert cache.stat().st_size > 0 and not list(tmp_path.glob(".*.tmp"))
    assert probe(str(cache)) == ["True", "True", "True", "True"]
    cache.write_bytes(b"not a pickle")  # unreadable: compiled again, as numba would
    assert probe(str(cache)) == ["True", "False", "True", "True"]


_NAMES_PROBE = """
import json, sys
from llvmlite import binding as ll
from cooplift import _kernelcache
seen = []
lazy = _kernelcache._unserialize_lazily
def checked(cg, state):
    name, kind, (obj, bitcode) = state
    mod = ll.parse_bitcode(bitcode)
    parsed = {g.name for gs in (mod.functions, mod.global_variables) for g in gs
              if not g.is_declaration}
    seen.append([name, len(parsed), _kernelcache._elf_defined_symbols(obj) == parsed])
    return lazy(cg, state)
_kernelcache._unserialize_lazily = checked
from cooplift.scenarios import load_scenario
res = load_scenario(sys.argv[1]).run()
print(json.dumps({"status": res.status.value, "seen": seen}))
"""


@pytest.mark.parametrize("scenario", ["single-arm-line", "paper-b-cooperative"])
def test_names_read_from_a_cached_object_equal_those_of_its_llvm_module(scenario):
    """What numba learns by parsing a cached library's bitcode, read from its ELF symbols."""
    p = subprocess.run(
        [sys.executable, "-c", _NAMES_PROBE, scenario], check=True, capture_output=True, text=True
    )
    info = json.loads(p.stdout.strip().splitlines()[-1])
    assert info["status"] == "completed"
    names = {name for name, _, _ in info["seen"]}
    assert {"loop", "cold_solve", "nrt"} <= names  # the loop, the Riccati solve, the runtime
    assert all(same and n > 3 for _, n, same in info["seen"])


def test_not_an_elf_object_is_left_to_numba():
    from cooplift import _kernelcache

    assert _kernelcache._elf_defined_symbols(b"not an object file") is None
    assert _kernelcache._elf_defined_symbols(b"\x7fELF\x02\x01" + b"\0" * 10) is None


_LINK_PROBE = """
import numpy as np
from numba import njit
from cooplift.riccati import kernels as RK
M = np.array([[4.0, 1.0], [1.0, 3.0]])
piv = np.zeros(2, dtype=np.int64)
direct = RK.lu_factor(M.copy(), piv, 2)  # loaded from the cache, its bitcode not parsed
@njit
def calls_it(M, piv, n):
    W = M.copy()
    return W, RK.lu_factor(W, piv, n)
W, linked = calls_it(M, piv, 2)  # a new compile that links the loaded library
W0 = M.copy(); RK.lu_factor(W0, piv, 2)
lib = RK.lu_factor.overloads[RK.lu_factor.signatures[0]].library
print(direct == linked, np.array_equal(W, W0), lib._shared_module is not None)
"""


def test_a_kernel_loaded_without_its_llvm_module_still_links_into_a_new_compile():
    p = subprocess.run(
        [sys.executable, "-c", _LINK_PROBE], check=True, capture_output=True, text=True
    )
    assert p.stdout.split() == ["True", "True", "True"]


_ENV_PROBE = """
import sys
import numpy as np
from numba.core.environment import Environment
from cooplift.scenarios import load_scenario
assert load_scenario("single-arm-line").run().status.value == "completed"
envs = [e for e in list(Environment._memo.values())
        if e.globals.get("__name__") == "numba.np.arrayobj"]
before = "numba.np.arrayobj" in sys.modules, all(len(e.globals) == 1 for e in envs)
import numba.np.arrayobj as mod  # as numba's compiler does before a compile
after = all(e.globals["__name__"] == mod.__name__ and e.globals["make_array"] is mod.make_array
            and e.can_cache() for e in envs)
print(len(envs) > 0, *before, after)
"""


def test_environments_of_numbas_own_modules_get_their_globals_when_those_are_imported():
    """A cached kernel's environments of numba's modules wait for their import (object mode
    reads them), instead of importing numba.np.arrayobj on every load."""
    p = subprocess.run(
        [sys.executable, "-c", _ENV_PROBE], check=True, capture_output=True, text=True
    )
    assert p.stdout.split() == ["True", "False", "True", "True"]


_CACHE_PROBE = """
import sys
import numpy as np
from numba import njit
from numba.core import caching
import cooplift._kernelcache as kc

@njit(cache=True)
def scaled(x, s):
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = s * x[i]
    return out

kc.adopt(globals())  # as a cooplift kernel module: lean unless COOPLIFT_NUMBA_REFRESH=1
lean = type(scaled._cache).__name__ == "LeanFunctionCache"
print(lean, float(scaled(np.arange(3.0), 2.0).sum()), len(scaled.stats.cache_hits))
"""


def test_a_cache_file_written_under_either_loader_loads_under_the_other(tmp_path):
    """A kernel given the lean loader and numba's own loader (COOPLIFT_NUMBA_REFRESH=1)
    read each other's cache files (an environment pickled under either names numba's
    own rebuild function)."""
    probe = tmp_path / "user_kernel.py"
    probe.write_text(_CACHE_PROBE)
    base = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    base.pop("COOPLIFT_NUMBA_REFRESH", None)
    order = [("lean", "own", "lean"), ("own", "lean", "own")]
    for k, modes in enumerate(order):
        env = dict(base, NUMBA_CACHE_DIR=str(tmp_path / f"cache{k}"))
        seen = []
        for mode in modes:
            e = dict(env, COOPLIFT_NUMBA_REFRESH="1") if mode == "own" else env
            p = subprocess.run([sys.executable, str(probe)], env=e, capture_output=True, text=True)
            assert p.returncode == 0, p.stderr
            seen.append(p.stdout.split())
        lean = [str(mode == "lean") for mode in modes]
        want = [[lean[0], "6.0", "0"], [lean[1], "6.0", "1"], [lean[2], "6.0", "1"]]
        assert seen == want, (modes, seen)
