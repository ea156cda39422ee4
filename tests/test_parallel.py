"""Workers die with their driver: real processes, real signals (issue 15, item 2)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from proctree import alive as _alive
from proctree import descendants as _children

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to list processes")


def _default_sigint() -> None:
    """In the child: SIGINT back to its default, so Python turns it into KeyboardInterrupt.

    A shell starts background jobs with SIGINT ignored and children inherit that; a
    test suite run in the background would otherwise test nothing.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _spec(tmp_path: Path, n: int = 1000) -> Path:
    spec = tmp_path / "s.toml"
    masses = ", ".join(f"{0.5 + 0.001 * i:.3f}" for i in range(n))
    spec.write_text(
        'scenario = "single-arm-line"\n[overrides]\nsim.t_final = 2.0\n'
        f'[[axes]]\npath = "payload.mass"\nvalues = [{masses}]\n'
    )
    return spec


def _start_sweep(tmp_path: Path, count_rows) -> tuple[subprocess.Popen, Path, set[int]]:
    db = tmp_path / "s.sqlite"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cooplift",
            "sweep",
            str(_spec(tmp_path)),
            "--db",
            str(db),
            "--workers",
            "2",
            "--no-report",
            "-q",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    deadline = time.time() + 120
    while count_rows(db) < 2:
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline, "the sweep stored no case in 120 s"
        time.sleep(0.2)
    kids = _children(proc.pid)
    assert len(kids) >= 2  # two workers (and the resource tracker)
    return proc, db, kids


def _wait_gone(pids: set[int], timeout: float = 15.0) -> set[int]:
    deadline = time.time() + timeout
    while _alive(pids) and time.time() < deadline:
        time.sleep(0.1)
    return _alive(pids)


def test_sigkill_of_the_sweep_driver_ends_its_workers(tmp_path, count_rows):
    proc, db, kids = _start_sweep(tmp_path, count_rows)
    proc.kill()
    proc.wait(10)
    t0 = time.time()
    left = _wait_gone(kids)
    assert left == set(), f"processes left behind: {left}"
    assert time.time() - t0 < 10
    assert count_rows(db) >= 2  # the stored rows survive the kill


def test_sigterm_is_handled_like_ctrl_c(tmp_path, count_rows):
    proc, db, kids = _start_sweep(tmp_path, count_rows)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in err and "run again to resume" in err
    assert _wait_gone(kids) == set()
    n = count_rows(db)
    assert n >= 2 and f"{n} of 1000 cases stored" in err


def test_sigint_stops_workers_and_keeps_rows(tmp_path, count_rows):
    proc, db, kids = _start_sweep(tmp_path, count_rows)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert _wait_gone(kids) == set()
    assert not os.path.exists(str(db) + "-journal")
