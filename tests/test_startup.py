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

LAZY_PACKAGES = ("cooplift.capacity", "cooplift.controllers", "cooplift.disturbances",
                 "cooplift.trajectories")  # fmt: skip

_PROBE = """
import json, sys
from cooplift.cli import main
code = main(["run", "single-arm-line", "--no-plots", "--timeseries", "none", "-q",
             "--out", sys.argv[1]])
mods = ["numba.np.arraymath", "scipy.linalg", "matplotlib", "pandas", "dask",
        "cooplift.plants.quad_team", "cooplift.disturbances.dryden", "cooplift.sweeps",
        "cooplift.sim.plots"]
print(json.dumps({"code": code, "loaded": [m for m in mods if m in sys.modules]}))
"""


def _probe(tmp_path, name: str, **env: str) -> tuple[dict, dict]:
    out = tmp_path / name
    e = dict(os.environ, MPLBACKEND="Agg", **env)
    p = subprocess.run([sys.executable, "-c", _PROBE, str(out)], env=e, check=True,
                       capture_output=True, text=True)  # fmt: skip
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
    assert metrics2 == metrics


def test_the_lean_loader_is_installed_and_can_be_switched_off(monkeypatch):
    from numba.core import caching

    from cooplift import _kernelcache

    assert caching.Cache.load_overload is _kernelcache._load_overload_without_refresh
    assert _kernelcache.fast_cache_loads() is True  # idempotent
    monkeypatch.setenv("COOPLIFT_NUMBA_REFRESH", "1")
    assert _kernelcache.fast_cache_loads() is False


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
