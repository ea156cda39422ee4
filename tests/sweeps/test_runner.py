"""Sweeps: the spec and case generator, the SQLite store, resume after SIGKILL, Dask."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cooplift.cli import main
from cooplift.errors import ConfigError, StoreError
from cooplift.sweeps import (
    DaskExecutor,
    ProcessExecutor,
    load_spec,
    open_sweep,
    plan_sweep,
    run_sweep,
)
from cooplift.sweeps.spec import SweepSpec

ENV = {**os.environ, "MPLBACKEND": "Agg"}
GAMMA0 = "[0.3, 0.1, 0.05, 0.5, 0.3, 0.2]"


def spec_text(masses="[1.0, 6.0, 11.5]", seeds=4, t_final=0.5, extra=""):
    return f"""
name = "test-sweep"
scenario = "single-arm-line"
{extra}
[overrides]
sim.t_final = {t_final}
uncertainty.gamma0 = {GAMMA0}

[[axes]]
path = "payload.mass"
values = {masses}

[[axes]]
path = "uncertainty.seed"
seeds = {seeds}
"""


def write(tmp_path: Path, text: str, name="sweep.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cooplift", *args],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=timeout,
    )


# --------------------------------------------------------------------- the plan
def test_grid_plan_is_the_product_with_unique_stable_keys(tmp_path):
    spec, root = load_spec(write(tmp_path, spec_text()))
    plan = plan_sweep(spec, root)
    assert len(plan.cases) == 3 * 4
    assert [c.params for c in plan.cases[:2]] == [
        {"payload.mass": 1.0, "uncertainty.seed": 0},
        {"payload.mass": 1.0, "uncertainty.seed": 1},
    ]
    keys = [c.key for c in plan.cases]
    assert len(set(keys)) == len(keys)
    again = plan_sweep(*load_spec(write(tmp_path, spec_text(), "again.toml")))
    assert [c.key for c in again.cases] == keys and again.plan_hash == plan.plan_hash
    # the key is that of the resolved scenario: the override is in the document
    assert plan.doc(plan.cases[0])["payload"]["mass"] == 1.0
    assert plan.doc(plan.cases[0])["sim"]["t_final"] == 0.5
    # a different error bound is a different sweep
    other = plan_sweep(*load_spec(write(tmp_path, spec_text(extra="error_bound = 0.01"), "e.toml")))
    assert not set(keys) & {c.key for c in other.cases}


def test_random_plan_is_seeded_and_distinct(tmp_path):
    def plan(seed):
        text = f"""
scenario = "single-arm-line"
sampling = "random"
samples = 25
seed = {seed}
[[axes]]
path = "payload.mass"
low = 0.5
high = 9.0
[[axes]]
path = "uncertainty.seed"
seeds = 1000
"""
        return plan_sweep(*load_spec(write(tmp_path, text, f"r{seed}.toml")))

    a, b, c = plan(3), plan(3), plan(4)
    assert len(a.cases) == 25 == len({x.key for x in a.cases})
    assert [x.params for x in a.cases] == [x.params for x in b.cases]
    assert [x.params for x in a.cases] != [x.params for x in c.cases]
    assert all(0.5 <= x.params["payload.mass"] <= 9.0 for x in a.cases)


def test_random_plan_asking_for_more_cases_than_exist_is_an_error(tmp_path):
    text = """
scenario = "single-arm-line"
sampling = "random"
samples = 5
[[axes]]
path = "uncertainty.seed"
seeds = 3
"""
    with pytest.raises(ConfigError, match="^samples:"):
        plan_sweep(*load_spec(write(tmp_path, text)))


BAD = [
    (spec_text(masses="[1.0, -2.0]"), "axes[0].values[1]"),
    (spec_text().replace('path = "payload.mass"', 'path = "paylod.mass"'), "axes[0].path"),
    (spec_text().replace('path = "payload.mass"', 'path = "payload..mass"'), "axes[0].path"),
    (spec_text(masses="[1.0, 1.0]"), "axes[0].values[1]"),
    (spec_text(masses="[]"), "axes[0].values"),
    (spec_text().replace("seeds = 4", "seeds = 4\nvalues = [1]"), "axes[1]"),
    (spec_text(t_final=-1), "overrides.sim.t_final"),
    (spec_text().replace('"single-arm-line"', '"no-such-scenario"'), "scenario"),
    (spec_text(extra="sampling = 'random'"), "samples"),
    (spec_text(extra="error_bound = 0"), "error_bound"),
    (spec_text(extra="colour = 'red'"), "colour"),
    ("scenario = 'single-arm-line'\naxes = []\n", "axes"),
]


@pytest.mark.parametrize(("text", "field"), BAD)
def test_spec_errors_name_the_field(tmp_path, text, field):
    with pytest.raises(ConfigError) as info:
        plan_sweep(*load_spec(write(tmp_path, text)))
    assert str(info.value).startswith(field + ":"), str(info.value)


def test_bad_spec_on_the_command_line_is_one_line_and_writes_nothing(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    spec = write(tmp_path, spec_text(masses="[1.0, -2.0]"))
    assert main(["sweep", str(spec), "--db", str(db)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "axes[0].values[1]" in err[0]
    assert not db.exists()


# -------------------------------------------------------------------- the store
def test_store_rows_and_pandas(tmp_path):
    pd = pytest.importorskip("pandas")
    spec = write(tmp_path, spec_text(masses="[2.0, 11.5]", seeds=2, t_final=0.3))
    db = tmp_path / "r.sqlite"
    plan, store = open_sweep(spec, db)
    with store:
        run = run_sweep(plan, store)
        assert run.complete and run.stored == 4 and not run.failed
        first = store.rows()[0]
        assert not store.insert(first), "a case key is unique: no second row"
        assert store.meta()["format"] == "cooplift-sweep"
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA user_version").fetchone()[0] == 1
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    df = pd.read_sql("SELECT * FROM results", con)
    con.close()
    assert len(df) == 4 and df["case_key"].is_unique
    assert sorted(df["payload.mass"].unique()) == [2.0, 11.5]
    assert set(df["status"]) == {"completed"}
    light = df[df["payload.mass"] == 2.0]
    assert (light["passed"] == 1).all() and (light["max_error_m"] < 0.04).all()
    blob = json.loads(df["metrics"].iloc[0])
    assert blob["status"] == "completed" and "margins" in blob
    assert "timeseries" not in blob and len(df["metrics"].iloc[0]) < 20_000


def test_a_different_sweep_on_the_same_file_is_refused(tmp_path):
    db = tmp_path / "r.sqlite"
    _, store = open_sweep(write(tmp_path, spec_text(seeds=2, t_final=0.3)), db)
    store.close()
    with pytest.raises(StoreError, match="different sweep"):
        open_sweep(write(tmp_path, spec_text(seeds=3, t_final=0.3), "other.toml"), db)


def _foreign(path: Path) -> None:
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE cases (x INTEGER)")
    con.commit()
    con.close()


def _corrupt(path: Path) -> None:
    path.write_bytes(b"SQLite format 3\x00" + os.urandom(4096))


def _text(path: Path) -> None:
    path.write_text("name,value\na,1\n")


@pytest.mark.parametrize("make", [_foreign, _corrupt, _text])
@pytest.mark.parametrize("command", ["status", "report", "run"])
def test_corrupt_or_foreign_file_is_one_line_exit_2(tmp_path, capsys, make, command):
    db = tmp_path / "bad.sqlite"
    make(db)
    before = db.read_bytes()
    if command == "run":
        spec = write(tmp_path, spec_text(seeds=1, t_final=0.3))
        args = ["sweep", str(spec), "--db", str(db), "--workers", "1"]
    else:
        args = ["sweep", command, str(db)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(db) in err[0] and "Traceback" not in err[0], err
    assert db.read_bytes() == before, "a foreign file must not be written to"


def test_missing_file_is_one_line_exit_2(tmp_path, capsys):
    assert main(["sweep", "status", str(tmp_path / "nope.sqlite")]) == 2
    assert "no such file" in capsys.readouterr().err


# ------------------------------------------------------------ resume, executors
def test_sigkill_then_rerun_stores_every_case_exactly_once(tmp_path, count_rows):
    spec = write(tmp_path, spec_text(masses="[1.0, 4.0, 8.0, 11.5]", seeds=6, t_final=1.0))
    db = tmp_path / "r.sqlite"
    args = [sys.executable, "-m", "cooplift", "sweep", str(spec), "--db", str(db)]
    args += ["--workers", "1", "--no-report", "-q"]
    proc = subprocess.Popen(args, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 240
    while count_rows(db) < 3 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    con = sqlite3.connect(db)
    before = dict(con.execute("SELECT case_key, finished_at || worker FROM cases"))
    con.close()
    assert 3 <= len(before) < 24, "the kill should land mid-sweep"

    done = cli("sweep", str(spec), "--db", str(db), "--workers", "1", "--no-report")
    assert done.returncode == 0, done.stderr
    assert f"{len(before)} already in" in done.stderr
    con = sqlite3.connect(db)
    rows = con.execute("SELECT case_key, finished_at || worker FROM cases").fetchall()
    plan = {r[0] for r in con.execute("SELECT case_key FROM plan")}
    con.close()
    keys = [k for k, _ in rows]
    assert len(keys) == len(set(keys)) == 24 and set(keys) == plan
    # the cases stored before the kill were skipped, not run again
    assert all(dict(rows)[k] == v for k, v in before.items())

    st = cli("sweep", "status", str(db))
    assert st.returncode == 0 and "24/24 stored" in st.stdout


VOLATILE = {"wall_s", "worker", "finished_at"}


def _stable(rows):
    return {r["case_key"]: {k: v for k, v in r.items() if k not in VOLATILE} for r in rows}


def test_local_processes_and_dask_local_cluster_give_identical_rows(tmp_path):
    pytest.importorskip("distributed")
    spec = write(tmp_path, spec_text(masses="[2.0, 11.5]", seeds=2, t_final=0.5))
    results = {}
    for name, ex in (
        ("processes", ProcessExecutor(2)),
        ("dask", DaskExecutor(None, workers=2, processes=False)),
    ):
        plan, store = open_sweep(spec, tmp_path / f"{name}.sqlite")
        with store:
            run = run_sweep(plan, store, ex)
            assert run.complete and not run.failed
            results[name] = _stable(store.rows())
    assert len(results["dask"]) == 4
    assert results["processes"] == results["dask"]


def test_run_status_report_on_the_command_line(tmp_path, capsys):
    spec = write(tmp_path, spec_text(masses="[2.0, 11.5]", seeds=2, t_final=0.3))
    db = tmp_path / "r.sqlite"
    out = tmp_path / "rep"
    assert main(["sweep", str(spec), "--db", str(db), "--workers", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "pass rate" in printed and "4/4 cases stored" in printed
    for f in ("max_error_hist.png", "input_norm_hist.png", "capacity_by_controller.png"):
        assert (out / f).stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stored"] == 4 and summary["planned"] == 4
    assert summary["statuses"] == {"completed": 4}
    # the explicit form and the report command read the same file
    again = ["sweep", "run", str(spec), "--db", str(db), "--workers", "1", "--no-report"]
    assert main(again) == 0 and "4 already in" in capsys.readouterr().err
    assert main(["sweep", "report", str(db), "--out", str(tmp_path / "rep2")]) == 0
    assert "by controller" in capsys.readouterr().out
    assert main(["sweep", "status", str(db)]) == 0
    assert "4/4 stored" in capsys.readouterr().out


def test_spec_model_schema_documents_every_field():
    props = SweepSpec.model_json_schema()["properties"]
    assert {"scenario", "sampling", "samples", "seed", "error_bound", "overrides", "axes"} <= set(
        props
    )
    assert all(props[k].get("description") for k in props)


def test_the_shipped_example_plans_40_cases_and_its_cases_run():
    from cooplift.sweeps.worker import CaseTask, run_case

    example = Path(__file__).parents[2] / "examples" / "sweeps" / "arm-robustness.toml"
    plan = plan_sweep(*load_spec(example))
    assert len(plan.cases) == 40 and plan.error_bound == 0.04
    for c in (plan.cases[0], plan.cases[-1]):  # lightest and heaviest payload
        row = run_case(CaseTask(c.index, c.key, c.params, plan.doc(c), c.error_bound))
        assert row["status"] == "completed" and row["case_key"] == c.key
        assert row["payload_kg"] == c.params["payload.mass"]


def test_a_case_refused_for_its_configuration_is_not_labelled_a_payload_limit():
    from cooplift.scenarios import load_scenario, with_overrides
    from cooplift.sweeps.worker import CaseTask, run_case

    base = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.01})
    doc = base.model_dump(mode="json", exclude_none=True)
    bad_path = {**doc, "path": {**doc["path"], "end": [0.0, 5.0]}}
    heavy = {**doc, "payload": {"mass": 80.0}}
    rows = [run_case(CaseTask(i, f"k{i}", {}, d, 0.04)) for i, d in enumerate([bad_path, heavy])]
    assert rows[0]["status"] == "rejected"
    assert rows[0]["binding_constraint"] == "invalid[path]"
    assert rows[1]["status"] == "rejected"
    assert rows[1]["binding_constraint"] == "static_hold"
