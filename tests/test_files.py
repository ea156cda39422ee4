"""Hostile files and names: regular files only, size and nesting limits, literal output
(issue 15, item 6)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from cooplift.cli import main
from cooplift.scenarios.base import MAX_FILE_BYTES, MAX_NESTING


def _one_line(capsys, *needles: str, limit: int = 2100) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("cooplift: error: ") and "\n" not in err, err[:500]
    assert len(err) < limit, len(err)
    assert "Traceback" not in err and "RecursionError" not in err
    for n in needles:
        assert n in err, (n, err[:500])
    return err


def _deep(n: int) -> str:
    return "[" * n + "]" * n


def _builtin_text() -> str:
    from cooplift.scenarios import builtin_text

    return builtin_text("single-arm-line")


def test_deep_nesting_is_a_one_line_error_everywhere(tmp_path, capsys):
    f = tmp_path / "deep.toml"
    f.write_text(f"a = {_deep(5000)}\n")
    assert main(["validate", str(f)]) == 2
    _one_line(capsys, "nested", str(MAX_NESTING))
    g = tmp_path / "deep2.toml"  # nested below the parser's recursion, above the limit
    g.write_text(_builtin_text() + f"\n[extra]\nv = {_deep(MAX_NESTING + 5)}\n")
    assert main(["validate", str(g)]) == 2
    _one_line(capsys, "nested")
    assert main(["validate", "single-arm-line", "--set", f"payload.mass={_deep(5000)}"]) == 2
    _one_line(capsys, "--set payload.mass", "nested")
    s = tmp_path / "s.toml"
    s.write_text(f'scenario = "single-arm-line"\n[[axes]]\npath = "seed"\nvalues = {_deep(5000)}\n')
    assert main(["sweep", str(s), "--db", str(tmp_path / "x.sqlite")]) == 2
    _one_line(capsys, "nested")
    # a value nested within the limit but of the wrong type: the error quotes it briefly
    assert main(["validate", "single-arm-line", "--set", f"payload.mass={_deep(20)}"]) == 2
    _one_line(capsys, "payload.mass", limit=400)


def test_only_regular_files_are_read(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path in (str(fifo), "/dev/zero"):
        r = subprocess.run(
            [sys.executable, "-m", "cooplift", "validate", path],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 2, r.stderr
        assert "regular file" in r.stderr and r.stderr.count("\n") == 1


def test_oversized_files_are_refused_without_reading_them(tmp_path, capsys):
    big = tmp_path / "big.toml"
    with big.open("wb") as fh:  # sparse: nothing is really written
        fh.truncate(MAX_FILE_BYTES + 1)
    assert main(["validate", str(big)]) == 2
    _one_line(capsys, "MiB")
    spec = tmp_path / "big-spec.toml"
    spec.write_bytes(b"x" * 0)
    with spec.open("wb") as fh:
        fh.truncate(50 * 2**20)
    assert main(["sweep", str(spec), "--db", str(tmp_path / "b.sqlite")]) == 2
    _one_line(capsys, "SPEC", "MiB")


def test_error_lines_quote_a_bad_value_briefly(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text('scenario = "' + "x" * 1_000_000 + '"\n[[axes]]\npath = "seed"\nvalues = [1]\n')
    assert main(["sweep", str(f), "--db", str(tmp_path / "s.sqlite")]) == 2
    _one_line(capsys, "scenario", limit=600)
    assert (
        main(
            [
                "validate",
                "single-arm-line",
                "--set",
                "name=" + "y" * 100_000,
                "--set",
                "payload.mass=-1",
            ]
        )
        == 2
    )
    _one_line(capsys, "payload.mass", limit=600)
    assert (
        main(["validate", "single-arm-line", "--set", f"payload.mass={list(range(50_000))}"]) == 2
    )
    _one_line(capsys, "payload.mass", limit=600)


def _hostile_scenario(tmp_path: Path, name: str) -> Path:
    f = tmp_path / "h.toml"
    text = _builtin_text().splitlines()
    text = [f"name = {name}" if line.startswith("name =") else line for line in text]
    f.write_text("\n".join(text) + "\n")
    return f


@pytest.mark.parametrize(
    "name", ['"results in [/data]"', '"[bold red]x[/] \\u001b[31mred\\u001b[0m"', '"a\\nb\\u0007"']
)
def test_printed_names_are_literal(tmp_path, name):
    f = _hostile_scenario(tmp_path, name)
    env = {**os.environ, "COLUMNS": "200", "TERM": "dumb"}
    for argv in (
        ["run", str(f), "--set", "sim.t_final=0.01", "--no-plots", "--out", "o"],
        [
            "dlcc",
            str(f),
            "--set",
            "sim.t_final=0.01",
            "--no-plots",
            "--out",
            "d",
            "--start",
            "0",
            "--max-mass",
            "0.3",
            "--step",
            "0.2",
        ],
        ["validate", str(f)],
    ):
        r = subprocess.run(
            [sys.executable, "-m", "cooplift", *argv],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
        assert r.returncode == 0, (argv, r.stderr)
        out = r.stdout + r.stderr
        assert "\x1b" not in out and "\x07" not in out
        if "[/data]" in name:
            assert "results in [/data]" in out
        if "bold red" in name:
            assert "[bold red]x[/]" in out and "\\x1b[31m" in out


def test_store_metadata_is_printed_literally(tmp_path, capsys):
    import sqlite3

    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "[red]x[/] \\u001b]0;pwned\\u0007"\nscenario = "single-arm-line"\n'
        '[overrides]\nsim.t_final = 0.01\n[[axes]]\npath = "seed"\nvalues = [0]\n'
    )
    db = tmp_path / "s.sqlite"
    assert main(["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--no-report"]) == 0
    con = sqlite3.connect(db)
    con.execute("UPDATE meta SET value = 'a\x1b[2Jb' WHERE key = 'created'")
    con.commit()
    con.close()
    capsys.readouterr()
    assert main(["sweep", "status", str(db)]) == 0
    assert main(["sweep", "report", str(db)]) == 0
    cap = capsys.readouterr()
    out = cap.out + cap.err
    assert "\x1b" not in out and "\x07" not in out
    assert "\\x1b]0;pwned\\x07" in out and "a\\x1b[2Jb" in out


def test_a_scenario_name_cannot_steer_the_default_output_path(tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    f = _hostile_scenario(work, '"../../escaped"')
    assert main(["run", str(f), "--set", "sim.t_final=0.01", "--no-plots", "-q"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]
    (made,) = (work / "out").iterdir()
    assert made.name == "_.._escaped" or "escaped" in made.name
