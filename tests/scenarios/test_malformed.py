"""Malformed scenario files: one line naming the field, exit code 2, no traceback, no output.

Each file in ``tests/data/malformed/`` starts with ``# expect: <text>``, a piece of
the one-line message (the field path, usually) that the CLI must print.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cooplift.cli import main
from cooplift.errors import CoopliftError
from cooplift.scenarios import parse_scenario

HERE = Path(__file__).resolve().parents[1] / "data" / "malformed"
SPECIAL = {"not_utf8.toml": "UTF-8"}


def expectation(path: Path) -> str:
    if path.name in SPECIAL:
        return SPECIAL[path.name]
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} lacks its expectation line"
    return first.removeprefix("# expect: ")


FILES = sorted(HERE.glob("*.toml"))


def test_there_are_at_least_25_malformed_files():
    assert len(FILES) >= 25


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
@pytest.mark.parametrize("command", ["run", "validate"])
def test_malformed_file_is_rejected_cleanly(path, command, tmp_path, capsys):
    out = tmp_path / "out"
    args = [command, str(path)] + (["--out", str(out), "--no-plots"] if command == "run" else [])
    code = main(args)
    captured = capsys.readouterr()
    assert code == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("cooplift: error: ")
    assert expectation(path) in lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["unknown_key.toml", "not_toml.toml", "payload_too_heavy.toml"])
def test_malformed_file_through_the_real_console_entry_point(name, tmp_path):
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, "-m", "cooplift", "run", str(HERE / name), "--out", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "MPLBACKEND": "Agg"},
        timeout=300,
    )
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1
    assert expectation(HERE / name) in p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists()


def test_a_directory_instead_of_a_file(tmp_path, capsys):
    assert main(["run", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "a file" in capsys.readouterr().err


# ----------------------------------------------------------------- fuzzing
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)
known_keys = st.sampled_from(
    ["kind", "sim", "arm", "payload", "path", "controller", "uncertainty", "seed", "name"]
)
documents = st.dictionaries(st.one_of(known_keys, st.text(max_size=6)), values, max_size=7)


def _with_kind(doc):
    return {"kind": "single_arm", "sim": {"t_final": 0.01}, **doc}


@settings(
    derandomize=True,
    deadline=None,
    max_examples=300,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(doc=st.one_of(documents, documents.map(_with_kind)))
def test_random_documents_give_a_scenario_or_a_typed_error(doc):
    try:
        sc = parse_scenario(doc)
    except CoopliftError as err:
        assert "\n" not in str(err)
        return
    # a valid document must also prepare cleanly or fail with a typed error
    try:
        sc.prepare()
    except CoopliftError as err:
        assert "\n" not in str(err)
