"""pyproject.toml against the repository: license file, package data, extras."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))

#: the tools the suite runs with (not features a user asks for)
TEST_TOOLS = {"pytest", "pytest-xdist", "hypothesis", "ruff", "playwright", "import-linter", "mypy"}


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].strip().lower()


def _expand(extras: dict[str, list[str]], name: str) -> set[str]:
    """Distribution names an extra installs, with ``cooplift[...]`` self-references expanded."""
    out: set[str] = set()
    for req in extras[name]:
        m = re.fullmatch(r"cooplift\[([^\]]+)\]", req.strip())
        if m:
            for sub in m.group(1).split(","):
                out |= _expand(extras, sub.strip())
        else:
            out.add(_name(req))
    return out


def test_license_file_matches_the_declared_license():
    assert PROJECT["project"]["license"] == "BSD-3-Clause"
    text = (ROOT / "LICENSE").read_text("utf-8")
    assert text.startswith("BSD 3-Clause License")
    assert "Copyright (c) 2026, cooplift developers" in text
    # the three clauses of the BSD-3-Clause text
    for clause in (
        "Redistributions of source code must retain",
        "Redistributions in binary form must reproduce",
        "Neither the name of the copyright holder",
    ):
        assert clause in text


def test_package_data_globs_each_match_a_file():
    data = PROJECT["tool"]["setuptools"]["package-data"]
    for package, globs in data.items():
        base = ROOT / "src" / package.replace(".", "/")
        for pattern in globs:
            assert list(base.glob(pattern)), f"package-data {package}: {pattern} matches nothing"


def test_all_is_the_features_and_test_the_tools():
    extras = PROJECT["project"]["optional-dependencies"]
    # `rl` (Stable-Baselines3, with torch: several GB) is left out of `all` on purpose
    features = set(extras) - {"all", "test", "rl"}
    everything = _expand(extras, "all")
    assert everything == set().union(*(_expand(extras, f) for f in features))
    assert not everything & TEST_TOOLS, "the 'all' extra pulls in test tools"
    assert _expand(extras, "test") <= TEST_TOOLS
    assert "imageio-ffmpeg" in _expand(extras, "video")


def test_make_setup_installs_features_and_test_tools():
    makefile = (ROOT / "Makefile").read_text("utf-8")
    assert "pip install --quiet -e '.[all,test]'" in makefile


def test_tomli_w_is_a_core_dependency():
    """cooplift writes every TOML file with tomli-w (scenario.toml of each result, `new`)."""
    assert "tomli-w" in {_name(r) for r in PROJECT["project"]["dependencies"]}
