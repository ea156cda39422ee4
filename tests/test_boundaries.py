"""Package boundaries: the layers of ``[tool.importlinter]`` in pyproject.toml hold.

The contracts are defined once, in pyproject.toml; ``make test`` runs ``lint-imports``
and this test runs it too, so the suite alone also checks them.  A lazy import inside a
function counts (only imports under ``TYPE_CHECKING`` are excluded, by the
configuration).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports() -> str:
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.skip("import-linter is not installed (the test extra)")
    return exe


def test_the_layer_contracts_are_kept():
    proc = subprocess.run(
        [_lint_imports(), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout


def test_the_contracts_forbid_the_cycles_that_were_cut():
    """The cuts stay cut: each former cycle is an upward import in the layers."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = next(c for c in cfg["contracts"] if c["type"] == "layers")["layers"]
    rank = {}
    for i, row in enumerate(layers):
        for name in row.split("|"):
            rank[name.strip()] = i  # 0 is the top
    below = [  # (module, what it must not import): the lower one first
        ("cooplift.sim", "cooplift.capacity"),
        ("cooplift.requirements", "cooplift.sim"),
        ("cooplift.scenarios", "cooplift.capacity"),
        ("cooplift.plugins", "cooplift.scenarios"),
        ("cooplift.plants", "cooplift.allocation"),
        ("cooplift.capacity", "cooplift.sweeps"),
        ("cooplift.parallel", "cooplift.sweeps"),
        ("cooplift.parallel", "cooplift.capacity"),
        ("cooplift.sim", "cooplift.report"),
    ]
    for low, high in below:
        assert rank[low] > rank[high], (low, high)


def test_a_lazy_import_upwards_breaks_a_contract(tmp_path):
    """The checker sees an import inside a function: a copy of the package with one
    upward lazy import is refused."""
    import cooplift

    src = Path(cooplift.__file__).parent
    pkg = tmp_path / "src" / "cooplift"
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    parallel = pkg / "parallel.py"
    parallel.write_text(
        parallel.read_text() + "\n\ndef _g():\n    from cooplift.sweeps import executors\n"
    )
    cfg = (ROOT / "pyproject.toml").read_text()
    cfg = cfg.replace(
        'root_packages = ["cooplift", "cooplift_studies"]', 'root_packages = ["cooplift"]'
    )
    (tmp_path / "pyproject.toml").write_text(cfg)
    env = {"PYTHONPATH": str(tmp_path / "src"), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run(
        [_lint_imports(), "--no-cache", "--config", "pyproject.toml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode != 0, proc.stdout[-3000:]
    assert "cooplift.parallel -> cooplift.sweeps.executors" in proc.stdout, proc.stdout[-3000:]


def test_sweeps_and_capacity_share_one_pool():
    from cooplift import parallel
    from cooplift.sweeps import executors

    assert executors.spawn_pool is parallel.spawn_pool
