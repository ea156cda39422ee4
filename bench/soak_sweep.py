"""Soak: a long sweep whose worker processes (and, optionally, driver) are SIGKILLed as it runs.

In one session, on the same machine:

1. the reference: the sweep run undisturbed with ``cooplift sweep`` (timed);
2. the soak: the same sweep into a new file while, every ``--kill-min``..``--kill-max``
   seconds, one worker process is killed with SIGKILL (with probability
   ``--driver-kills`` the driver instead: it is then started again, as a user would
   run the same command to resume).  A kill waits until a row was stored since the
   last one, so that it hits a sweep at work, not workers still starting (killing
   those six times in a row is what ends a sweep with "keep dying", by design).

Every worker's resident memory is sampled (``VmRSS`` every 0.2 s) in both runs.  The
report: wall time and throughput of each run and their ratio, kills, the worker
processes started, runs that ended with unstored cases, and a comparison of the two
stores case by case: every case present exactly once (0 lost, 0 duplicated) with the
same bytes in every result column (everything except ``wall_s``, ``worker`` and
``finished_at``), no failure left in the ``failures`` table, and no process of a killed
driver left behind.  A worker loss costs one pool restart (new interpreters, imports,
cached kernels) and reruns the tasks that were in flight; nothing else.

Usage (about 3 minutes on 2 idle cores; not part of ``make bench``)::

    python bench/soak_sweep.py                          # 2,000 cases, a worker killed every 3-6 s
    python bench/soak_sweep.py --cases 400 --kill-min 1 --kill-max 2
    python bench/soak_sweep.py --driver-kills 0.3       # also SIGKILL the driver at times

Exits 1 if any case is lost, duplicated or different, a failure is left, a run exits
with anything but 0 (or 1 after a driver kill left cases unstored), or a process was
left behind.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the /proc helpers shared with the tests
from proctree import alive, descendants, rss_kb, spawn_workers  # noqa: E402

SPEC = """
name = "soak"
scenario = "single-arm-line"
[overrides]
sim.t_final = {t_final}
uncertainty.gamma0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]
[[axes]]
path = "payload.mass"
low = 1.0
high = 12.0
count = {masses}
[[axes]]
path = "uncertainty.seed"
seeds = {seeds}
"""

EXECUTION = {"wall_s", "worker", "finished_at"}


def _sweep_cmd(spec: Path, db: Path, workers: int) -> list[str]:
    return [
        sys.executable,
        "-m",
        "cooplift",
        "sweep",
        str(spec),
        "--db",
        str(db),
        "--workers",
        str(workers),
        "--no-report",
        "-q",
    ]


def _count(db: Path, table: str) -> int:
    """Rows of ``table`` in the store being written (0 before it exists)."""
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=5)
        try:
            return int(con.execute(f"SELECT count(*) FROM {table}").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def _has_plan(db: Path) -> bool:
    return _count(db, "plan") > 0


def _rows(db: Path) -> tuple[dict[str, tuple], int, int]:
    """(case key -> result columns, rows - distinct keys, failures left)."""
    con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
    try:
        cur = con.execute("SELECT * FROM cases ORDER BY idx")
        names = [c[0] for c in cur.description]
        keep = [i for i, n in enumerate(names) if n not in EXECUTION]
        out = {r[0]: tuple(r[i] for i in keep) for r in cur}
        n, distinct = con.execute("SELECT count(*), count(DISTINCT case_key) FROM cases").fetchone()
        failed = con.execute(
            "SELECT count(*) FROM failures WHERE case_key NOT IN (SELECT case_key FROM cases)"
        ).fetchone()[0]
        return out, n - distinct, failed
    finally:
        con.close()


class _Memory(threading.Thread):
    """Peak resident memory of every worker process of a driver [kB], sampled every 0.2 s."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.driver: int | None = None
        self.peak: dict[int, int] = {}
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.2):
            if self.driver is None:
                continue
            for p in spawn_workers(self.driver):
                kb = rss_kb(p)
                if kb is not None:
                    self.peak[p] = max(kb, self.peak.get(p, 0))

    def summary(self) -> str:
        mb = sorted(v / 1024 for v in self.peak.values())
        if not mb:
            return "no worker sampled"
        return (
            f"{len(mb)} workers, peak VmRSS median {statistics.median(mb):.0f} MB, "
            f"max {mb[-1]:.0f} MB"
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=2000, help="cases (masses x seeds)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--t-final", type=float, default=1.0, help="sim.t_final of each case [s]")
    ap.add_argument("--kill-min", type=float, default=3.0, help="shortest time between kills [s]")
    ap.add_argument("--kill-max", type=float, default=6.0, help="longest time between kills [s]")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill times and targets")
    ap.add_argument(
        "--driver-kills",
        type=float,
        default=0.0,
        help="probability that a kill hits the driver instead of a worker",
    )
    ap.add_argument("--dir", type=Path, default=None, help="work directory (default: a temp dir)")
    args = ap.parse_args()

    masses = 20
    seeds = max(1, args.cases // masses)
    root = args.dir or Path(tempfile.mkdtemp(prefix="cooplift-soak-"))
    root.mkdir(parents=True, exist_ok=True)
    spec = root / "soak.toml"
    spec.write_text(SPEC.format(t_final=args.t_final, masses=masses, seeds=seeds))
    n = masses * seeds
    print(
        f"soak: {n} cases of {args.t_final} s, {args.workers} workers, a kill every "
        f"{args.kill_min}-{args.kill_max} s (driver with p={args.driver_kills}), in {root}"
    )

    ref_db, soak_db = root / "reference.sqlite", root / "soak.sqlite"
    for p in (ref_db, soak_db):
        for suffix in ("", "-wal", "-shm"):
            Path(str(p) + suffix).unlink(missing_ok=True)

    ref_mem = _Memory()
    ref_mem.start()
    t0 = time.perf_counter()
    proc = subprocess.Popen(_sweep_cmd(spec, ref_db, args.workers))
    ref_mem.driver = proc.pid
    if proc.wait() != 0:
        print(f"soak: the reference run exited with {proc.returncode}")
        return 1
    t_ref = time.perf_counter() - t0
    ref_mem.stop.set()
    print(
        f"reference: {n} cases undisturbed in {t_ref:.1f} s ({n / t_ref:.1f} cases/s); "
        f"{ref_mem.summary()}"
    )

    rng = random.Random(args.seed)
    kills = worker_kills = reruns = stored_at_kill = 0
    orphans: set[int] = set()
    seen_workers: set[int] = set()
    mem = _Memory()
    mem.start()
    t0 = time.perf_counter()
    proc = None
    while True:
        if proc is None:
            proc = subprocess.Popen(_sweep_cmd(spec, soak_db, args.workers))
            mem.driver = proc.pid
        if not _has_plan(soak_db):
            # the first run checks every case before it creates the store (nothing is
            # written before that); a kill in that phase only repeats it, so the clock
            # of the first kill starts once the store exists
            while proc.poll() is None and not _has_plan(soak_db):
                time.sleep(0.1)
        life = rng.uniform(args.kill_min, args.kill_max)
        try:
            code = proc.wait(timeout=life)
        except subprocess.TimeoutExpired:
            stored = _count(soak_db, "cases")
            if stored <= stored_at_kill:
                # nothing stored since the last kill (the new workers are still starting: a
                # few seconds on a loaded machine): a kill now would test nothing but start-up
                continue
            stored_at_kill = stored
            workers = spawn_workers(proc.pid)
            seen_workers.update(workers)
            if workers and rng.random() >= args.driver_kills:
                os.kill(rng.choice(workers), signal.SIGKILL)  # the same driver goes on
                worker_kills += 1
                continue
            kids = descendants(proc.pid)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            kills += 1
            deadline = time.time() + 10
            while alive(kids) and time.time() < deadline:
                time.sleep(0.05)
            left = alive(kids)
            if left:
                orphans |= left
                for p in left:  # do not let them disturb the next run
                    os.kill(p, signal.SIGKILL)
            proc = None
            continue
        if code == 1 and kills and reruns < 20:
            # after a driver kill a resumed run may still meet a case lost twice: the same
            # command resumes it, as a user would
            reruns += 1
            proc = None
            continue
        if code != 0:
            print(f"soak: a run exited with {code}")
            return 1
        break
    t_soak = time.perf_counter() - t0
    mem.stop.set()
    seen_workers |= set(mem.peak)

    (ref, ref_dup, _), (got, dup, failed) = _rows(ref_db), _rows(soak_db)
    lost = len(set(ref) - set(got))
    extra = len(set(got) - set(ref))
    differ = sum(1 for k in set(ref) & set(got) if ref[k] != got[k])
    print(
        f"soak: {n} cases in {t_soak:.1f} s ({n / t_soak:.1f} cases/s, "
        f"{t_ref / t_soak:.2f}x the reference's throughput) with {worker_kills} SIGKILLs of a "
        f"worker and {kills} of the driver; {len(seen_workers)} worker processes seen; "
        f"{reruns} runs ended with unstored cases; {mem.summary()}"
    )
    print(
        f"soak: {len(got)} rows of {n}; lost {lost}, duplicated {dup + ref_dup}, unexpected "
        f"{extra}, different {differ}, failures left {failed}, processes left behind "
        f"{len(orphans)}"
    )
    bad = (lost, dup, ref_dup, extra, differ, failed, len(orphans)) != (0,) * 7
    return 1 if bad or len(got) != n else 0


if __name__ == "__main__":
    sys.exit(main())
