"""Sweeps that lose worker processes: real processes, real signals, a real SQLite file.

- Local workers killed (SIGKILL) in the middle of a sweep: the lost tasks run again on new
  workers and the store ends with every case exactly once, with the bytes of an undisturbed
  run in every result column.
- A case that kills its own worker (a user's plant calling ``os._exit`` or dereferencing a
  null pointer through ``ctypes``): only that case fails, after the documented retry, with
  how its process ended; it is listed in the store's ``failures`` table, the command exits 1
  with one line, and a resume runs that case alone.
- Workers that die before they run anything end the sweep in one line (exit 1) with the
  store consistent; the same command then resumes it.
- A Dask ``LocalCluster``: a case that keeps killing its workers fails alone.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from conftest import arm_sweep_spec, make_importable
from cooplift.sweeps import InlineExecutor, ProcessExecutor, open_sweep, run_sweep
from cooplift.sweeps.store import SweepStore
from cooplift.sweeps.worker import METRIC_COLUMNS
from proctree import alive, spawn_workers

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find workers")

RESULT_COLUMNS = ["case_key", "idx", "params", *METRIC_COLUMNS]


def _env() -> dict[str, str]:
    return {**os.environ, "MPLBACKEND": "Agg"}


CRASHING = '''
"""A plant that ends its own process on one value of ``tag`` (and is the built-in arm else)."""
import ctypes
import os

from pydantic import BaseModel, ConfigDict


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    tag: int = 0
    crash_tag: int = -1
    how: str = "exit"


class Crashing:
    def __init__(self, arm, p):
        self.arm, self.p = arm, p
        for name in ("n_states", "n_inputs", "n_disturbance", "state_names", "input_names",
                     "task_names", "input_groups", "task_groups"):
            setattr(self, name, getattr(arm, name))

    def derivative(self, t, x, u, d):
        if t > 0.005 and self.p.tag == self.p.crash_tag:
            if self.p.how == "segv":
                ctypes.string_at(0)  # a null pointer read: SIGSEGV
            os._exit(3)
        return self.arm.derivative(t, x, u, d)

    def actuate(self, x, u):
        return self.arm.actuate(x, u)

    def input_limits(self, x):
        return self.arm.input_limits(x)

    def task_output(self, x):
        return self.arm.task_output(x)


def crashing(context, params: Params):
    return Crashing(context.plant, params)
'''


def _result_bytes(db: Path) -> dict[int, tuple]:
    """Case index -> the raw stored values of every result column."""
    con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
    try:
        cols = ", ".join(f'"{c}"' for c in RESULT_COLUMNS)
        n, distinct = con.execute("SELECT count(*), count(DISTINCT case_key) FROM cases").fetchone()
        assert n == distinct  # never a case twice
        return {r[1]: tuple(r) for r in con.execute(f"SELECT {cols} FROM cases")}
    finally:
        con.close()


def _reference(spec: Path, db: Path) -> dict[int, tuple]:
    plan, store = open_sweep(spec, db)
    with store:
        run = run_sweep(plan, store, InlineExecutor())
    assert run.complete and not run.failed
    return _result_bytes(db)


def _sweep_cmd(spec: Path, db: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "cooplift",
        "sweep",
        str(spec),
        "--db",
        str(db),
        "--workers",
        "2",
        "--no-report",
        "-q",
        *extra,
    ]


def test_workers_killed_mid_sweep_lose_and_repeat_nothing(tmp_path, count_rows):
    """Two SIGKILLs of a worker of `cooplift sweep`: exit 0, each case once, same bytes."""
    spec = arm_sweep_spec(tmp_path, 120, t_final=2.0)
    db = tmp_path / "killed.sqlite"
    proc = subprocess.Popen(_sweep_cmd(spec, db), env=_env(), stderr=subprocess.PIPE, text=True)
    killed: list[int] = []
    deadline = time.time() + 180
    try:
        while proc.poll() is None and len(killed) < 2:
            assert time.time() < deadline, "the sweep did not progress"
            n = count_rows(db)
            if n >= 5 * (len(killed) + 1) and n < 100:  # mid-sweep, after new rows each time
                workers = [p for p in spawn_workers(proc.pid) if p not in killed]
                if workers:
                    os.kill(workers[0], signal.SIGKILL)
                    killed.append(workers[0])
            time.sleep(0.05)
        _, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(killed) == 2, f"the sweep ended before two workers were killed: {err}"
    assert proc.returncode == 0, err
    assert alive(set(killed)) == set()
    got = _result_bytes(db)
    assert got == _reference(spec, tmp_path / "ref.sqlite")  # 120 cases, each once, same bytes
    with SweepStore.open(db) as store:
        assert store.failures() == []
    workers = {w for (w,) in sqlite3.connect(db).execute("SELECT DISTINCT worker FROM cases")}
    assert len(workers) >= 3  # the rows came from the first workers and their replacements


@pytest.fixture
def crashing_plugin(monkeypatch, tmp_path):
    """A module with the crashing plant, importable here and in worker processes."""
    parts = tmp_path / "parts"
    parts.mkdir()
    (parts / "crashing_arm.py").write_text(textwrap.dedent(CRASHING))
    make_importable(monkeypatch, parts)
    return parts


def _crash_spec(tmp_path: Path, crash_tag: int, how: str, n: int = 12, name: str = "c") -> Path:
    scenario = tmp_path / f"{name}-scenario.toml"
    scenario.write_text(
        'kind = "single_arm"\n[sim]\nt_final = 0.2\ndt_control = 0.001\n[payload]\nmass = 3.0\n'
        '[plant]\ntype = "crashing_arm:crashing"\n'
        f'[plant.params]\ncrash_tag = {crash_tag}\nhow = "{how}"\n'
    )
    spec = tmp_path / f"{name}.toml"
    spec.write_text(
        f'scenario = "{scenario.name}"\n[[axes]]\npath = "plant.params.tag"\n'
        f"values = {list(range(n))}\n"
    )
    return spec


def _other_columns(db: Path) -> dict[int, tuple]:
    """Result bytes without the case key (it hashes the scenario, which names crash_tag)."""
    return {i: r[1:] for i, r in _result_bytes(db).items()}


def test_a_case_that_kills_its_worker_fails_alone(crashing_plugin, tmp_path):
    """A null-pointer read in a batch of four: only that case fails; the others are stored."""
    crash_tag, how, ended = 6, "segv", "killed by SIGSEGV"
    spec = _crash_spec(tmp_path, crash_tag, how)
    db = tmp_path / "c.sqlite"
    ex = ProcessExecutor(2)
    plan, store = open_sweep(spec, db, ex)
    with store:
        run = run_sweep(plan, store, ex, batch_size=4)
        failures = store.failures()
    assert [i for i, _ in run.failed] == [crash_tag], run.failed
    msg = run.failed[0][1]
    assert "died while running it, 2 times" in msg and ended in msg, msg
    assert run.stored == 11 and not run.complete
    assert [(f["idx"], f["kind"], f["attempts"]) for f in failures] == [(crash_tag, "crashed", 1)]
    assert ex.restarts == 3  # the batch once (then split), the case twice: no more
    # the other cases: the rows of the same sweep where no case crashes (run in this process)
    clean = _crash_spec(tmp_path, -1, how, name="clean")
    plan, store = open_sweep(clean, tmp_path / "clean.sqlite")
    with store:
        run_sweep(plan, store, InlineExecutor())
    want = _other_columns(tmp_path / "clean.sqlite")
    del want[crash_tag]
    assert _other_columns(db) == want


def test_the_command_line_reports_a_crashing_case_and_resumes_only_it(crashing_plugin, tmp_path):
    """``os._exit`` in the very first case, before any task has finished."""
    spec = _crash_spec(tmp_path, 0, "exit", n=6)
    db = tmp_path / "c.sqlite"
    first = subprocess.run(_sweep_cmd(spec, db), env=_env(), capture_output=True, text=True)
    assert first.returncode == 1, first.stderr
    last = first.stderr.strip().splitlines()[-1]
    assert last.startswith("cooplift: error: 1 case(s) failed and were not stored"), last
    assert "case 0: " in last and "exited with code 3" in last, last
    assert "Traceback" not in first.stderr
    status = subprocess.run(
        [sys.executable, "-m", "cooplift", "sweep", "status", str(db)],
        env=_env(),
        capture_output=True,
        text=True,
    )
    assert status.returncode == 0, status.stderr
    assert "cases: 5/6 stored" in status.stdout
    assert "1 case(s), 1 of them by killing their worker process" in status.stdout
    assert "case 0 (failed in 1 run(s)): " in status.stdout and "code 3" in status.stdout
    cmd = [c for c in _sweep_cmd(spec, db) if c != "-q"]
    # wide enough that the (long, under pytest-xdist) database path is not wrapped mid-word
    again = subprocess.run(cmd, env={**_env(), "COLUMNS": "400"}, capture_output=True, text=True)
    assert again.returncode == 1
    assert f"6 cases, 5 already in {db}, 1 to run" in " ".join(again.stderr.split())
    with SweepStore.open(db) as store:
        assert [(f["idx"], f["attempts"]) for f in store.failures()] == [(0, 2)]
        assert len(store.done_keys()) == 5


SITE = """
import os, sys
if os.environ.get("COOPLIFT_TEST_KILL_WORKERS") and "spawn_main" in " ".join(sys.orig_argv):
    os._exit(7)  # every worker process dies as it starts
"""


def test_workers_dying_as_they_start_end_the_sweep_in_one_line_then_it_resumes(tmp_path):
    spec = arm_sweep_spec(tmp_path, 9, t_final=0.2)
    db = tmp_path / "s.sqlite"
    store = open_sweep(spec, db)[1]  # the store and its plan (a resumed sweep skips the check)
    store.close()
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITE)
    env = _env()
    env["PYTHONPATH"] = os.pathsep.join([str(site), *filter(None, [env.get("PYTHONPATH")])])
    env["COOPLIFT_TEST_KILL_WORKERS"] = "1"
    dead = subprocess.run(_sweep_cmd(spec, db), env=env, capture_output=True, text=True)
    assert dead.returncode == 1, dead.stderr
    err = dead.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert err.startswith("cooplift: error: local worker processes keep dying"), err
    assert f"0 of 9 cases stored in {db}; run the same command to resume" in err
    with SweepStore.open(db) as store:  # consistent: it opens and validates
        assert store.done_keys() == set() and store.failures() == []
    del env["COOPLIFT_TEST_KILL_WORKERS"]
    ok = subprocess.run(_sweep_cmd(spec, db), env=env, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert _result_bytes(db) == _reference(spec, tmp_path / "ref.sqlite")


def test_a_case_that_kills_dask_workers_fails_alone(crashing_plugin, tmp_path):
    dask = pytest.importorskip("dask")
    # distributed's defaults join dask.config when it is first imported: inside the
    # config.set below, leaving it would take them away from every later test
    pytest.importorskip("distributed")
    from cooplift.sweeps.executors import DaskExecutor

    spec = _crash_spec(tmp_path, 2, "exit", n=8)
    plan, store = open_sweep(spec, tmp_path / "d.sqlite")
    # one death is enough for the scheduler to give a task up (keeps the test short)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), store:
        run = run_sweep(plan, store, DaskExecutor(None, workers=2), batch_size=4)
        failures = store.failures()
    assert [i for i, _ in run.failed] == [2], run.failed
    assert "KilledWorker" in run.failed[0][1]
    assert run.stored == 7
    assert [(f["idx"], f["kind"]) for f in failures] == [(2, "crashed")]
