"""A sweep's cases stepped together by the batch engine store the rows they store one by one.

Cases of one composition run as a batch of the compiled engine, those that cannot
(``sim.engine = "python"``, a payload the motors cannot hold) as ``cooplift run``
runs them, all in the same task; every result column (the metrics blob included)
must equal that of the sweep run one case per task, and each row names its engine.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from cooplift.sweeps import InlineExecutor, open_sweep, run_sweep
from cooplift.sweeps.store import EXECUTION_COLUMNS
from sweeps.test_worker import _result_bytes


def _spec(tmp_path: Path) -> Path:
    p = tmp_path / "mixed.toml"
    p.write_text(
        'scenario = "single-arm-line"\n[overrides]\nsim.t_final = 0.3\n'
        "uncertainty.gamma0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]\n"
        '[[axes]]\npath = "sim.engine"\nvalues = ["auto", "python"]\n'
        '[[axes]]\npath = "payload.mass"\nvalues = [2.0, 6.0, 30.0]\n'
        '[[axes]]\npath = "uncertainty.seed"\nseeds = 2\n'
    )
    return p


def _sweep(spec: Path, db: Path, batch_size: int) -> None:
    ex = InlineExecutor()
    plan, store = open_sweep(spec, db, ex)
    with store:
        run = run_sweep(plan, store, ex, batch_size=batch_size)
    assert run.complete and not run.failed, run.failed[:2]


def _engines(db: Path) -> dict[tuple[str, float], set]:
    con = sqlite3.connect(db)
    try:
        q = (
            "SELECT json_extract(params, '$.\"sim.engine\"'), status, engine FROM cases "
            "ORDER BY idx"
        )
        out: dict[tuple[str, float], set] = {}
        for asked, status, engine in con.execute(q):
            out.setdefault((asked, status), set()).add(engine)
        return out
    finally:
        con.close()


def test_a_batched_sweep_stores_the_rows_of_the_unbatched_one(tmp_path):
    spec = _spec(tmp_path)
    _sweep(spec, tmp_path / "one.sqlite", batch_size=1)
    _sweep(spec, tmp_path / "many.sqlite", batch_size=12)  # one task: a mixed batch
    one, many = _result_bytes(tmp_path / "one.sqlite"), _result_bytes(tmp_path / "many.sqlite")
    assert len(one) == 12 and many == one
    assert "engine" in EXECUTION_COLUMNS  # how a case ran, not its result
    assert _engines(tmp_path / "one.sqlite") == {
        ("auto", "completed"): {"compiled"},
        ("python", "completed"): {"python"},
        ("auto", "rejected"): {None},  # nothing ran: the motors cannot hold 30 kg
        ("python", "rejected"): {None},
    }
    assert _engines(tmp_path / "many.sqlite") == {
        ("auto", "completed"): {"compiled-batch"},  # the four compiled cases, one batch
        ("python", "completed"): {"python"},
        ("auto", "rejected"): {None},
        ("python", "rejected"): {None},
    }


def test_a_store_written_before_the_engine_column_gets_it_on_resume(tmp_path):
    spec = _spec(tmp_path)
    db = tmp_path / "old.sqlite"
    _sweep(spec, db, batch_size=12)
    con = sqlite3.connect(db)  # as an older cooplift wrote it: no engine column
    with con:
        con.execute("DELETE FROM cases WHERE idx >= 6")
        con.execute("ALTER TABLE cases DROP COLUMN engine")
    con.close()
    _sweep(spec, db, batch_size=12)
    con = sqlite3.connect(db)
    try:
        got = dict(con.execute("SELECT idx, engine FROM results ORDER BY idx").fetchall())
    finally:
        con.close()
    assert len(got) == 12
    assert {got[i] for i in range(6)} == {None}  # stored before: how they ran is not known
    assert {got[i] for i in range(6, 12)} >= {"python"}
