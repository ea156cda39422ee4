"""Helpers shared by test modules."""

from __future__ import annotations

import os
import signal
import sqlite3
from pathlib import Path

import pytest


def sweep_rows(
    scenario,
    executor,
    tmp_path: Path,
    name: str,
    *,
    t_final: float,
    masses: list[float],
    columns: str,
) -> list[tuple]:
    """Sweep ``scenario`` (a file) over ``payload.mass`` on ``executor``; ``columns`` per case."""
    from cooplift.sweeps import open_sweep, run_sweep

    spec = tmp_path / f"{name}.toml"
    spec.write_text(
        f'scenario = "{scenario}"\n[overrides]\nsim.t_final = {t_final!r}\n'
        f'[[axes]]\npath = "payload.mass"\nvalues = {[float(m) for m in masses]!r}\n'
    )
    db = tmp_path / f"{name}.sqlite"
    plan, store = open_sweep(spec, db)
    with store:
        result = run_sweep(plan, store, executor=executor)
    assert result.stored == len(masses) and not result.failed, result.failed
    con = sqlite3.connect(db)
    try:
        return con.execute(f"SELECT {columns} FROM cases ORDER BY idx").fetchall()
    finally:
        con.close()


@pytest.fixture(autouse=True, scope="session")
def _sigint_is_keyboard_interrupt():
    """Ctrl-C as in a terminal: pytest-xdist's workers ignore SIGINT, tests that send one
    (tests/sim/compiled/test_compose_chunks.py) expect Python's default handler."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def plugin_sweep():
    """:func:`sweep_rows`, for tests that sweep a plugin scenario."""
    return sweep_rows


def stored_rows(db: Path) -> int:
    """Rows in a sweep database's ``cases`` table, read-only while another process writes
    it (0 before the file or the table exists)."""
    try:
        con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute("SELECT count(*) FROM cases").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


@pytest.fixture
def count_rows():
    """:func:`stored_rows`, for tests that watch a sweep run in another process."""
    return stored_rows


def arm_sweep_spec(tmp_path: Path, n: int, t_final: float = 0.3, name: str = "s.toml") -> Path:
    """A sweep file of ``n`` single-arm cases: payloads x uncertainty draws (30 kg: rejected)."""
    masses = [2.0, 6.0, 30.0]
    p = tmp_path / name
    p.write_text(
        f'scenario = "single-arm-line"\n[overrides]\nsim.t_final = {t_final}\n'
        "uncertainty.gamma0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]\n"
        f'[[axes]]\npath = "payload.mass"\nvalues = {masses}\n'
        f'[[axes]]\npath = "uncertainty.seed"\nseeds = {-(-n // len(masses))}\n'
    )
    return p


def make_importable(monkeypatch, *folders: Path) -> None:
    """Put ``folders`` on ``sys.path`` here and on ``PYTHONPATH`` for worker processes."""
    for p in folders:
        monkeypatch.syspath_prepend(str(p))
    old = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([*map(str, folders), *([old] if old else [])]))


#: ``COOPLIFT_FULL_TESTS=1`` runs the tests that compile a batch wrapper for every built-in
#: (about a CPU-minute each, cold); by default one built-in per kind keeps the suite short.
FULL_TESTS = os.environ.get("COOPLIFT_FULL_TESTS", "") not in ("", "0")


def full_only(*names: str, keep: frozenset[str] = frozenset()) -> list:
    """``names`` as pytest params, those not in ``keep`` skipped unless ``COOPLIFT_FULL_TESTS``."""
    why = "one per kind by default: COOPLIFT_FULL_TESTS=1 runs it (its batch compiles ~1 min)"
    return [
        pytest.param(n, marks=pytest.mark.skipif(not FULL_TESTS and n not in keep, reason=why))
        for n in names
    ]
