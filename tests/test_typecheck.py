"""The type checker passes on ``src/`` (mypy, configured in pyproject.toml; ``make test``
runs it too).  Skipped where mypy is not installed (it is in the ``test`` extra)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mypy(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    if importlib.util.find_spec("mypy") is None:
        pytest.skip("mypy is not installed (the test extra)")
    return subprocess.run(
        [sys.executable, "-m", "mypy", *args], cwd=cwd, capture_output=True, text=True, timeout=900
    )


def test_mypy_passes_on_src():
    proc = _mypy()
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]


def test_mypy_reports_a_type_error(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import math\n\nx: int = math.pi\n")  # a float where an int is declared
    proc = _mypy("--config-file", str(ROOT / "pyproject.toml"), str(bad))
    assert proc.returncode == 1 and "bad.py:3: error" in proc.stdout
