"""docs/linear.md holds the poles that examples/linear_arm.py computes, and its figure draws."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

pytest.importorskip("control")

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def script():
    return runpy.run_path(str(ROOT / "examples" / "linear_arm.py"), run_name="linear_arm")


def test_pole_table_in_the_docs_is_current(script):
    doc = (ROOT / "docs" / "linear.md").read_text()
    assert script["render"](doc) == doc, "run `python examples/linear_arm.py` to refresh"


def test_bode_figure_is_written(script, tmp_path):
    path = script["bode_figure"](tmp_path / "bode.png")
    assert path.stat().st_size > 10_000
    assert (ROOT / "docs" / "img" / "linear-arm-bode.png").is_file()


def test_docs_snippet_runs():
    import re

    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "linear.md").read_text(), re.S)
    assert blocks
    for code in blocks:
        exec(compile(code, "docs/linear.md", "exec"), {})
