"""docs/gym.md's training loop (the ```py block) runs when the `rl` extra is installed."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "gym.md"


def test_the_training_loop_of_the_docs_runs():
    pytest.importorskip("gymnasium", reason="needs the 'gym' extra: pip install 'cooplift[gym]'")
    pytest.importorskip(
        "stable_baselines3", reason="needs the 'rl' extra: pip install 'cooplift[rl]'"
    )
    blocks = re.findall(r"```py\n(.*?)```", DOC.read_text(), re.S)
    assert blocks, "docs/gym.md has no training loop"
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), {})


def test_the_docs_name_the_extra_of_the_training_loop():
    import tomllib

    extras = tomllib.loads((DOC.parents[1] / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    assert any(dep.startswith("stable-baselines3") for dep in extras["rl"])
    inside = extras["all"][0].split("[", 1)[1].rstrip("]").split(",")
    assert "rl" not in inside  # torch stays out of `all`
    assert "'cooplift[rl]'" in DOC.read_text()
