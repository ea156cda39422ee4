"""cooplift.sim.output: result files written apart from the result type.

The result type (:mod:`cooplift.sim.result`) neither writes nor draws itself; an
import-linter contract in pyproject.toml forbids it importing the figure code.  Its old
methods are deprecated forwards that give the same files.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import cooplift
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.output import save_result, write_csv, write_npz, write_result
from cooplift.sim.plots import plot_run

ROOT = Path(__file__).resolve().parents[2]
CONTRACT = "the result type neither draws nor writes itself"


@pytest.fixture(scope="module")
def result():
    sc = with_overrides(
        load_scenario("single-arm-line"), {"sim.t_final": 0.3, "requirements.error_after": 0.0}
    )
    return sc.run()


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


def test_the_deprecated_methods_warn_and_write_the_same_files(result, tmp_path):
    new = save_result(result, tmp_path / "new", plots=False, timeseries="csv")
    with pytest.warns(DeprecationWarning, match=r"cooplift\.sim\.output\.save_result"):
        old = result.save(tmp_path / "old", plots=False, timeseries="csv")
    assert _files(new) == _files(old)
    assert {"metrics.json", "timeseries.csv"} <= set(_files(new))
    with pytest.warns(DeprecationWarning, match=r"cooplift\.sim\.output\.write_npz"):
        a = result.write_npz(tmp_path / "a.npz")
    assert a.read_bytes() == write_npz(result, tmp_path / "b.npz").read_bytes()
    with pytest.warns(DeprecationWarning, match=r"cooplift\.sim\.output\.write_csv"):
        a = result.write_csv(tmp_path / "a.csv")
    assert a.read_bytes() == write_csv(result, tmp_path / "b.csv").read_bytes()
    (tmp_path / "into").mkdir()
    with pytest.warns(DeprecationWarning, match=r"cooplift\.sim\.output\.write_result"):
        result.write_into(tmp_path / "into", plots=False)
    (tmp_path / "into2").mkdir()
    write_result(result, tmp_path / "into2", plots=False)
    assert _files(tmp_path / "into") == _files(tmp_path / "into2")


def test_the_deprecated_plot_draws_what_plot_run_draws(result, tmp_path):
    new = plot_run(result, tmp_path / "new", workers=1)
    with pytest.warns(DeprecationWarning, match=r"cooplift\.sim\.plots\.plot_run"):
        old = result.plot(tmp_path / "old", workers=1)
    assert [p.name for p in new] == [p.name for p in old]
    assert {p.name for p in new} >= {"states.png", "inputs.png", "errors.png"}
    assert _files(tmp_path / "new") == _files(tmp_path / "old")


def test_a_saved_result_reads_back(result, tmp_path):
    out = save_result(result, tmp_path / "run", plots=False)
    back = cooplift.load_result(out)
    assert back.metrics["max_error_m"] == result.metrics["max_error_m"]


def test_importing_the_result_type_imports_no_figure_code():
    code = (
        "import sys, cooplift.sim.result; "
        "print(sorted(m for m in sys.modules if m.startswith(('matplotlib', "
        "'cooplift.sim.plots'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    ).stdout
    assert out.strip() == "[]"


def test_the_contract_refuses_the_result_type_drawing(tmp_path):
    """The contract can fail: a copy of the package whose result type imports the
    figure code inside a method is refused by lint-imports."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    contract = next(c for c in cfg["contracts"] if c["name"] == CONTRACT)
    assert contract["source_modules"] == ["cooplift.sim.result"]
    assert "cooplift.sim.plots" in contract["forbidden_modules"]
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.skip("import-linter is not installed (the test extra)")
    src = Path(cooplift.__file__).parent
    pkg = tmp_path / "src" / "cooplift"
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    result_py = pkg / "sim" / "result.py"
    lazy = "\n\ndef _draw():\n    from cooplift.sim.plots import plot_run\n"
    result_py.write_text(result_py.read_text() + lazy)
    text = (ROOT / "pyproject.toml").read_text()
    text = text.replace(
        'root_packages = ["cooplift", "cooplift_studies"]', 'root_packages = ["cooplift"]'
    )
    (tmp_path / "pyproject.toml").write_text(text)
    env = {"PYTHONPATH": str(tmp_path / "src"), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run(
        [exe, "--no-cache", "--config", "pyproject.toml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode != 0, proc.stdout[-3000:]
    assert f"{CONTRACT} BROKEN" in proc.stdout, proc.stdout[-3000:]
    assert "cooplift.sim.result -> cooplift.sim.plots" in proc.stdout, proc.stdout[-3000:]
