"""Sweep stores: read-only, tampered, damaged (issue 15, item 5)."""

from __future__ import annotations

import os
import shutil
import sqlite3
import tempfile
from pathlib import Path

import pytest

from cooplift.cli import main


def _sweep(tmp_path: Path, n: int = 4) -> tuple[Path, Path]:
    spec = tmp_path / "s.toml"
    values = ", ".join(str(0.5 + 0.25 * i) for i in range(n))
    spec.write_text(
        'scenario = "single-arm-line"\n[overrides]\nsim.t_final = 0.01\n'
        f'[[axes]]\npath = "payload.mass"\nvalues = [{values}]\n'
    )
    db = tmp_path / "s.sqlite"
    assert main(["sweep", str(spec), "--db", str(db), "--workers", "1", "-q", "--no-report"]) == 0
    return spec, db


def _one_line(capsys, *needles: str) -> None:
    err = capsys.readouterr().err.strip()
    assert err.startswith("cooplift: error: ") and "\n" not in err, err
    for n in needles:
        assert n in err, (n, err)


def _edit(db: Path, sql: str, *args) -> None:
    con = sqlite3.connect(db)
    con.execute(sql, args)
    con.commit()
    con.close()


def _status_as_reader(db: Path) -> tuple[int, str]:
    """``cooplift sweep status DB`` in a process that cannot write DB's directory.

    Root writes anywhere, so as root the command runs in a forked child that
    has dropped to the unprivileged user 65534 first.
    """
    import contextlib
    import io

    def status() -> tuple[int, str]:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            code = main(["sweep", "status", str(db)])
        return code, buf.getvalue()

    if os.geteuid() != 0:
        return status()
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child
        try:
            os.close(r)
            os.setgid(65534)
            os.setuid(65534)
            code, text = status()
            os.write(w, f"{code}\n{text}".encode())
        finally:
            os._exit(0)
    os.close(w)
    with os.fdopen(r) as fh:
        data = fh.read()
    os.waitpid(pid, 0)
    code, _, text = data.partition("\n")
    return int(code or -1), text


def test_a_store_in_a_read_only_directory_reads(tmp_path):
    _, db = _sweep(tmp_path)
    ro = Path(tempfile.mkdtemp(prefix="cooplift-ro-"))
    try:
        shutil.copy(db, ro / db.name)
        os.chmod(ro / db.name, 0o444)
        os.chmod(ro, 0o555)
        code, text = _status_as_reader(ro / db.name)
        assert code == 0, text
        assert "cases: 4/4 stored (100.0 %)" in text
        assert sorted(p.name for p in ro.iterdir()) == [db.name]  # nothing written
    finally:
        os.chmod(ro, 0o755)
        shutil.rmtree(ro)


@pytest.mark.parametrize(
    "sql, args, needle",
    [
        ("DELETE FROM plan WHERE idx = 3", (), "plan table has 3 cases"),
        ("UPDATE plan SET case_key = 'x' WHERE idx = 1", (), "plan hash"),
        ("UPDATE meta SET value = '20' WHERE key = 'n_cases'", (), "meta says 20"),
        ("UPDATE meta SET value = 'abc' WHERE key = 'error_bound'", (), "error_bound"),
        ("UPDATE meta SET value = 'nan' WHERE key = 'error_bound'", (), "error_bound"),
        ("UPDATE meta SET value = ? WHERE key = 'axes'", ("[" * 5000,), "axes"),
        ("DELETE FROM meta WHERE key = 'plan_hash'", (), "plan_hash"),
    ],
    ids=[
        "plan-row-deleted",
        "plan-key-edited",
        "count",
        "bound-text",
        "bound-nan",
        "axes-nested",
        "hash-missing",
    ],
)
def test_a_tampered_store_is_refused_and_never_extended(tmp_path, capsys, sql, args, needle):
    spec, db = _sweep(tmp_path)
    _edit(db, "DELETE FROM cases WHERE idx = 0")
    _edit(db, sql, *args)
    capsys.readouterr()
    for argv in (
        ["sweep", "status", str(db)],
        ["sweep", "report", str(db)],
        ["sweep", str(spec), "--db", str(db), "--workers", "1", "-q"],
    ):
        assert main(argv) == 2, argv
        _one_line(capsys, str(db), "damaged store", needle)
    con = sqlite3.connect(db)
    assert con.execute("SELECT count(*) FROM cases").fetchone()[0] == 3  # not extended
    con.close()


def test_a_corrupt_file_is_a_one_line_error(tmp_path, capsys):
    _, db = _sweep(tmp_path)
    data = bytearray(db.read_bytes())
    data[100:4096] = b"\xff" * (4096 - 100)
    db.write_bytes(bytes(data))
    assert main(["sweep", "status", str(db)]) == 2
    _one_line(capsys, str(db))


def test_a_reordered_spec_resumes_the_same_sweep(tmp_path, capsys):
    spec, db = _sweep(tmp_path)
    _edit(db, "DELETE FROM cases WHERE idx IN (1, 2)")  # as if interrupted
    con = sqlite3.connect(db)
    before = dict(con.execute("SELECT case_key, idx FROM plan"))
    kept = con.execute("SELECT case_key, finished_at FROM cases ORDER BY idx").fetchall()
    con.close()
    text = spec.read_text()
    reordered = tmp_path / "reordered.toml"
    reordered.write_text(
        text.replace("values = [0.5, 0.75, 1.0, 1.25]", "values = [1.25, 1.0, 0.5, 0.75]")
    )
    assert reordered.read_text() != text
    args = ["--db", str(db), "--workers", "1", "-q", "--no-report"]
    assert main(["sweep", str(reordered), *args]) == 0
    con = sqlite3.connect(db)
    rows = dict(con.execute("SELECT case_key, idx FROM cases"))
    again = con.execute(
        "SELECT case_key, finished_at FROM cases WHERE case_key IN (?, ?) ORDER BY idx",
        [k for k, _ in kept],
    ).fetchall()
    con.close()
    assert rows == before  # every case once, at the index the store gave it
    assert again == kept  # finished cases untouched
    other = tmp_path / "other.toml"
    other.write_text(text.replace("values = [0.5, 0.75, 1.0, 1.25]", "values = [0.5, 0.75]"))
    assert main(["sweep", str(other), *args]) == 2
    _one_line(capsys, "different sweep")
