"""Distributed and shared stores: a lost Dask worker, an unreachable scheduler, two sweeps on
one store, a full disk (issue 15, item 9)."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cooplift.cli import main
from cooplift.errors import StoreError
from cooplift.sweeps.runner import open_sweep, run_sweep
from proctree import spawn_workers


def _default_sigint() -> None:
    """In the child: SIGINT back to its default, so Python turns it into KeyboardInterrupt.

    A shell starts background jobs with SIGINT ignored and children inherit that; a
    test suite run in the background would otherwise test nothing.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _spec(tmp_path: Path, n: int, t_final: float = 0.05) -> Path:
    spec = tmp_path / "s.toml"
    masses = ", ".join(f"{0.5 + 0.001 * i:.3f}" for i in range(n))
    spec.write_text(
        f'scenario = "single-arm-line"\n[overrides]\nsim.t_final = {t_final}\n'
        f'[[axes]]\npath = "payload.mass"\nvalues = [{masses}]\n'
    )
    return spec


def _rows(db: Path) -> tuple[int, int]:
    """(rows, distinct case keys) of the store."""
    con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=10)
    try:
        return tuple(con.execute("SELECT count(*), count(DISTINCT case_key) FROM cases").fetchone())
    except sqlite3.OperationalError:  # the driver is still creating the schema
        return (0, 0)
    finally:
        con.close()


def _rows_or_zero(db: Path) -> int:
    """Rows stored so far; 0 while the store is still being created."""
    try:
        return _rows(db)[0] if db.exists() else 0
    except sqlite3.Error:
        return 0


def _one_line(capsys, *needles: str) -> None:
    err = capsys.readouterr().err.strip()
    assert err.startswith("cooplift: error: ") and "\n" not in err, err
    for n in needles:
        assert n in err, (n, err)


def test_an_unreachable_scheduler_is_refused_before_any_store(tmp_path, capsys):
    db = tmp_path / "s.sqlite"
    argv = ["sweep", str(_spec(tmp_path, 2)), "--db", str(db), "--scheduler", "tcp://127.0.0.1:9"]
    assert main(argv) == 2
    _one_line(capsys, "--scheduler", "reachable")
    assert not db.exists()


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the worker")
def test_a_local_cluster_worker_killed_mid_sweep_loses_and_repeats_nothing(tmp_path):
    from cooplift.sweeps.executors import DaskExecutor

    n = 40
    plan, store = open_sweep(_spec(tmp_path, n, t_final=0.5), tmp_path / "s.sqlite")
    killed: list[int] = []

    def on_case(row, failure) -> None:
        if killed or _rows(tmp_path / "s.sqlite")[0] < 3:
            return
        # a worker process: a child of this process (the nannies live in it) that runs
        # multiprocessing's spawn entry point, not its resource tracker
        workers = spawn_workers(os.getpid(), children_only=True)
        if workers:
            os.kill(workers[0], signal.SIGKILL)
            killed.append(workers[0])

    try:
        result = run_sweep(plan, store, DaskExecutor(None, workers=2), on_case=on_case)
    finally:
        store.close()
    assert killed, "no worker process was found to kill"
    assert result.failed == []
    assert result.stored == n
    assert _rows(tmp_path / "s.sqlite") == (n, n)


def test_two_sweeps_on_one_store_the_second_is_refused_then_resumes(tmp_path, capsys):
    spec = _spec(tmp_path, 400, t_final=2.0)
    db = tmp_path / "s.sqlite"
    first = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cooplift",
            "sweep",
            str(spec),
            "--db",
            str(db),
            "--workers",
            "1",
            "-q",
            "--no-report",
        ],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.time() + 120
        while _rows_or_zero(db) < 1:
            assert first.poll() is None, first.communicate()
            assert time.time() < deadline
            time.sleep(0.1)
        capsys.readouterr()
        args = ["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--no-report"]
        assert main(args) == 2
        _one_line(capsys, "another `cooplift sweep` is running")
        assert main(["sweep", "status", str(db)]) == 0  # readers are not locked out
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert first.returncode == 130
    done, _ = _rows(db)
    assert done >= 1
    assert main(["sweep", "status", str(db)]) == 0


def test_a_full_disk_ends_the_sweep_with_rows_intact(tmp_path, monkeypatch, capsys):
    from cooplift.sweeps.store import SweepStore

    spec = _spec(tmp_path, 30)
    db = tmp_path / "s.sqlite"
    plan, store = open_sweep(spec, db)
    pages = store.con.execute("PRAGMA page_count").fetchone()[0]
    store.con.execute(f"PRAGMA max_page_count = {pages + 2}")  # room for a few rows only
    with pytest.raises(StoreError, match="full"):
        run_sweep(plan, store)
    store.close()
    kept, distinct = _rows(db)
    assert 0 < kept < 30 and kept == distinct
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()

    # the CLI: one line, exit 1, the rows kept; then space is back and the sweep resumes
    connect = SweepStore._connect

    def tiny(p, *, readonly):
        con = connect(p, readonly=readonly)
        if not readonly:
            n = con.execute("PRAGMA page_count").fetchone()[0]
            con.execute(f"PRAGMA max_page_count = {n + 2}")
        return con

    monkeypatch.setattr(SweepStore, "_connect", staticmethod(tiny))
    args = ["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--no-report"]
    assert main(args) == 1
    _one_line(capsys, "full", "cases stored", "resume")
    monkeypatch.undo()
    assert main(args) == 0
    assert _rows(db) == (30, 30)
