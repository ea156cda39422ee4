"""Sweeps at scale (issue 14): batched and reused workers, Dask, kill safety with batches.

The rows of a case must not depend on how it was run: one case per task in this
process, many cases per task on reused local processes, or on a real Dask
``LocalCluster`` of worker processes give the same bytes in every result
column.  Killing a worker or the driver mid-batch loses and repeats nothing.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import arm_sweep_spec as _spec
from cooplift.cli import main
from cooplift.errors import ConfigError
from cooplift.sweeps import InlineExecutor, ProcessExecutor, load_spec, open_sweep, run_sweep
from cooplift.sweeps.spec import expand_params, plan_sweep
from cooplift.sweeps.store import SweepStore
from cooplift.sweeps.worker import METRIC_COLUMNS

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "sweeps" / "paper-b-robustness.toml"
ENV = {**os.environ, "MPLBACKEND": "Agg"}
#: every column that depends only on the case (the rest describe the execution)
RESULT_COLUMNS = ["case_key", "idx", "params", *METRIC_COLUMNS]


def _result_bytes(db: Path) -> dict[str, tuple]:
    """Case key -> the raw stored values of every result column (metrics blob included)."""
    con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
    try:
        cols = ", ".join(f'"{c}"' for c in RESULT_COLUMNS)
        return {r[0]: tuple(r) for r in con.execute(f"SELECT {cols} FROM cases")}
    finally:
        con.close()


def _sweep(spec: Path, db: Path, executor, **kw) -> None:
    plan, store = open_sweep(spec, db, executor)
    with store:
        run = run_sweep(plan, store, executor, **kw)
    assert run.complete and not run.failed, run.failed[:2]


def test_batched_reused_workers_store_the_bytes_of_one_case_per_task(tmp_path):
    spec = _spec(tmp_path, 12)
    _sweep(spec, tmp_path / "one.sqlite", InlineExecutor(), batch_size=1)
    _sweep(spec, tmp_path / "inline.sqlite", InlineExecutor(), batch_size=5)
    ex = ProcessExecutor(2)
    _sweep(spec, tmp_path / "procs.sqlite", ex, batch_size=4)  # check + run on the same pool
    _sweep(spec, tmp_path / "adaptive.sqlite", ProcessExecutor(2))
    one = _result_bytes(tmp_path / "one.sqlite")
    assert len(one) == 12
    assert {r[RESULT_COLUMNS.index("status")] for r in one.values()} == {"completed", "rejected"}
    for name in ("inline", "procs", "adaptive"):
        assert _result_bytes(tmp_path / f"{name}.sqlite") == one, name
    # one worker process served many cases: each worker was started once and reused
    con = sqlite3.connect(tmp_path / "procs.sqlite")
    per_worker = [n for (n,) in con.execute("SELECT count(*) FROM cases GROUP BY worker")]
    con.close()
    assert len(per_worker) <= 2 and sum(per_worker) == 12 and max(per_worker) >= 4


def test_the_workers_check_every_case_before_the_store_exists(tmp_path):
    spec = _spec(tmp_path, 6)
    text = spec.read_text().replace("sim.t_final = 0.3", "sim.t_final = 0.3\npath.end = [0.0, 5.0]")
    spec.write_text(text)
    ex = ProcessExecutor(2)
    with pytest.raises(ConfigError, match=r"case \(payload.mass=2.0, uncertainty.seed=0\)"):
        open_sweep(spec, tmp_path / "s.sqlite", ex)
    assert not (tmp_path / "s.sqlite").exists()
    assert ex._pool is None  # the workers were stopped with the error


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to find the workers")
def test_a_killed_local_worker_loses_and_repeats_no_case_of_its_batch(tmp_path):
    spec = _spec(tmp_path, 24, t_final=0.5)
    ref = tmp_path / "ref.sqlite"
    _sweep(spec, ref, InlineExecutor())
    db = tmp_path / "k.sqlite"
    ex = ProcessExecutor(2)
    plan, store = open_sweep(spec, db, ex)
    killed: list[int] = []

    def on_case(row, failure) -> None:
        pool = ex._pool
        if killed or pool is None:
            return
        pids = sorted(pool._processes)  # the live workers of this sweep
        if pids:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    with store:
        run = run_sweep(plan, store, ex, batch_size=3, on_case=on_case)
    assert killed
    assert run.failed == [] and run.complete
    got = _result_bytes(db)
    assert got == _result_bytes(ref)  # every case once, with the uninterrupted bytes
    con = sqlite3.connect(db)
    assert con.execute("SELECT count(*), count(DISTINCT case_key) FROM cases").fetchone() == (
        24,
        24,
    )
    con.close()


def test_sigkill_of_the_driver_mid_batches_then_resume_gives_the_same_rows(tmp_path, count_rows):
    spec = _spec(tmp_path, 36, t_final=0.3)
    ref = tmp_path / "ref.sqlite"
    _sweep(spec, ref, InlineExecutor())
    db = tmp_path / "k.sqlite"
    args = [sys.executable, "-m", "cooplift", "sweep", str(spec), "--db", str(db)]
    args += ["--workers", "2", "--no-report", "-q"]
    proc = subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    while count_rows(db) < 6 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    before = _result_bytes(db)
    assert 6 <= len(before) < 36, "the kill should land mid-sweep"
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()

    done = subprocess.run(args, env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    after = _result_bytes(db)
    assert after == _result_bytes(ref)  # every case exactly once, the same bytes
    assert all(after[k] == v for k, v in before.items())


def test_dask_local_cluster_processes_store_the_rows_of_local_processes(tmp_path):
    pytest.importorskip("distributed")
    from cooplift.sweeps import DaskExecutor

    spec = _spec(tmp_path, 12)
    _sweep(spec, tmp_path / "local.sqlite", ProcessExecutor(2), batch_size=3)
    _sweep(spec, tmp_path / "dask.sqlite", DaskExecutor(None, workers=2), batch_size=3)
    local = _result_bytes(tmp_path / "local.sqlite")
    assert len(local) == 12
    assert _result_bytes(tmp_path / "dask.sqlite") == local


def test_a_table_value_sets_only_the_keys_it_names(tmp_path):
    spec = tmp_path / "t.toml"
    spec.write_text(
        'scenario = "paper-b-cooperative"\n[overrides]\nsim.t_final = 0.1\n'
        '[[axes]]\npath = "controller"\n'
        'values = [{ type = "sdre", policy = "independent" }, { type = "miss" }]\n'
    )
    plan = plan_sweep(*load_spec(spec))
    a, b = (plan.doc(c)["controller"] for c in plan.cases)
    assert (a["type"], a["policy"], b["type"], b["policy"]) == (
        "sdre",
        "independent",
        "miss",
        "overall",
    )
    assert a["a"] == b["a"] == 15.0  # the rest of [controller] is the scenario's
    assert expand_params({"controller": {"type": "miss"}, "x.y": 1}) == {
        "controller.type": "miss",
        "x.y": 1,
    }
    db = tmp_path / "t.sqlite"
    _sweep(spec, db, InlineExecutor())
    with SweepStore.open(db) as store:
        rows = store.rows()
    # the axis column of the results view does not hide the controller column
    assert [r["controller"] for r in rows] == ["sdre", "miss"]
    assert '"type": "miss"' in rows[1]["axis:controller"] or "miss" in rows[1]["axis:controller"]


def test_the_shipped_paper_b_study_plans_1000_full_runs_and_reports_per_controller(tmp_path):
    plan = plan_sweep(*load_spec(EXAMPLE))
    assert len(plan.cases) == 1000
    docs = [plan.doc(c) for c in plan.cases[::10]]  # every controller, every 10th draw
    assert {d["sim"]["t_final"] for d in docs} == {5.0}  # the scenario's own duration
    kinds = {(d["controller"]["type"], d["controller"]["policy"]) for d in docs}
    assert kinds == {
        ("robust_sdre", "overall"),
        ("robust_sdre", "independent"),
        ("sdre", "overall"),
        ("miss", "overall"),
    }
    assert {d["uncertainty"]["gamma0"][0] for d in docs} == {0.3}  # its own model
    assert {d["uncertainty"]["seed"] for d in docs} == set(range(0, 250, 10))
    # one draw per controller through the commands a user runs
    small = tmp_path / "pb.toml"
    small.write_text(EXAMPLE.read_text().replace("seeds = 250 ", "seeds = 1 "))
    db, out = tmp_path / "pb.sqlite", tmp_path / "report"
    assert (
        main(["sweep", "run", str(small), "--db", str(db), "--workers", "1", "-q", "--no-report"])
        == 0
    )
    assert main(["sweep", "report", str(db), "--out", str(out)]) == 0
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["by_controller"]) == {
        "robust_sdre / overall",
        "robust_sdre / independent",
        "sdre",
        "miss",
    }
    for d in summary["by_controller"].values():
        assert d["cases"] == 1 and d["max_error_m"]["median"] > 0
    png = out / "error_by_controller.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
