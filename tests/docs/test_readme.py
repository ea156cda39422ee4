"""The README's Python snippets run, headless."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def toml_blocks() -> list[str]:
    return re.findall(r"```toml\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(len(python_blocks())))
def test_readme_python_snippet_runs(index, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    exec(compile(python_blocks()[index], f"README.md:python[{index}]", "exec"), {})


@pytest.mark.parametrize("index", range(len(toml_blocks())))
def test_readme_scenario_snippet_validates(index, tmp_path):
    from cooplift.scenarios import load_scenario

    path = tmp_path / "snippet.toml"
    path.write_text(toml_blocks()[index])
    load_scenario(path).prepare()
