"""A plain ``cooplift run`` line is read without typer, exactly as typer reads it.

``cooplift.cli._run.parse_run_args`` accepts a narrow set of ``run`` command
lines; for each of them click's own parser (of the ``run`` command typer
builds) must give the same values, and every line it is unsure of must be
left to typer (``None``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cooplift.cli._run import parse_run_args

ACCEPTED = [
    ["run", "paper-b-cooperative"],
    ["run", "paper-b-cooperative", "--no-plots"],
    ["run", "--no-plots", "paper-b-cooperative", "--out", "o/x"],
    ["run", "a.toml", "--out=o", "-q", "--check", "--animate"],
    ["run", "a.toml", "--quiet", "--timeseries", "csv", "--log-every", "10"],
    ["run", "a.toml", "--timeseries=none", "--log-every=007"],
    ["run", "a.toml", "--set", "payload.mass=3.0", "--set=sim.t_final=2", "--set", "a=b=c"],
    ["run", "name with space", "--out", "dir with space"],
    ["run", "a.toml", "--set", "x='-1'"],
]

REFUSED = [
    [],
    ["dlcc", "x"],
    ["run"],
    ["run", "--help"],
    ["run", "a.toml", "--help"],
    ["run", "a", "b"],
    ["run", "a", "--"],
    ["run", "-", "--no-plots"],
    ["run", "a", "--out"],
    ["run", "a", "--out", ""],
    ["run", "a", "--out="],
    ["run", "a", "--out", "-x"],
    ["run", "a", "--out", "x", "--out", "y"],
    ["run", "a", "-q", "-q"],
    ["run", "a", "-qq"],
    ["run", "a", "--no-plots=1"],
    ["run", "a", "--log-every", "-1"],
    ["run", "a", "--log-every", "1e3"],
    ["run", "a", "--log-every", " 5"],
    ["run", "a", "--log-every", "1_0"],
    ["run", "a", "--set", "-x=1"],
    ["run", "a", "--unknown"],
    ["run", "a", "--no-plot"],
    ["run", "a", "-h"],
    ["run", "a", "--version"],
    ["--version", "run", "a"],
]


def _click_params(args: list[str]) -> dict:
    """The values click's parser of typer's ``run`` command reads from ``args``."""
    import typer

    import cooplift.cli as cli

    cli._register()
    group = typer.main.get_command(cli.app)
    command = group.commands["run"]  # type: ignore[attr-defined]
    ctx = command.make_context("run", list(args[1:]))
    params = dict(ctx.params)
    params["sets"] = list(params["sets"]) or None  # typer hands the command a list or None
    return params


@pytest.mark.parametrize("args", ACCEPTED, ids=" ".join)
def test_an_accepted_line_reads_as_typer_reads_it(args):
    mine = parse_run_args(args)
    assert mine is not None
    theirs = _click_params(args)
    defaults = {
        "out": None,
        "no_plots": False,
        "animate": False,
        "sets": None,
        "quiet": False,
        "timeseries": "npz",
        "check": False,
        "log_every": None,
    }
    assert {**defaults, **mine} == theirs
    if mine.get("out") is not None:
        assert isinstance(mine["out"], Path)


@pytest.mark.parametrize("args", REFUSED, ids=lambda a: " ".join(a) or "(empty)")
def test_a_line_it_is_not_sure_of_is_left_to_typer(args):
    assert parse_run_args(args) is None


def test_a_plain_run_imports_neither_typer_nor_click(tmp_path):
    code = (
        "import sys\n"
        "from cooplift.cli import main\n"
        f"code = main(['run', 'single-arm-line', '--set', 'sim.t_final=0.05', '--no-plots', "
        f"'--timeseries', 'none', '-q', '--out', {str(tmp_path / 'r')!r}])\n"
        "print(code, sorted(m for m in sys.modules if m.split('.')[0] in ('typer', 'click')))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[-1] == "0 []"
    assert (tmp_path / "r" / "metrics.json").is_file()


def test_a_bad_value_on_the_plain_path_is_one_line_and_exit_2(tmp_path, capsys):
    from cooplift.cli import main

    out = tmp_path / "r"
    assert main(["run", "single-arm-line", "--timeseries", "xml", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cooplift: error: --timeseries")
    assert not out.exists()
