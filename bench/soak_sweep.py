"""Soak test: SIGKILL a sweep driver (or one of its workers) every few seconds until it completes.

Runs one sweep uninterrupted (the reference), then the same sweep into a new
file while killing its driver with SIGKILL at random intervals and starting it
again, until a run ends by itself.  With ``--worker-kills P`` a kill hits one
worker process instead of the driver with probability P (the driver then starts
new workers and runs the lost batches again, so the same run goes on).  (The
first run checks every case on its workers before it creates its store; the
first kill comes 4-10 s after the store exists, since a kill before that only
repeats the check.)  Then compares the two stores case by case:
every case must be present exactly once (0 lost, 0 duplicated) with the same
result columns (everything except ``wall_s``, ``worker`` and ``finished_at``),
and no process of a killed driver may outlive it (its spawn workers and the
resource tracker end with it).

Usage::

    python bench/soak_sweep.py                      # 2,000 cases, kills every 4-10 s
    python bench/soak_sweep.py --cases 200 --kill-min 1 --kill-max 3 --worker-kills 0.5

Exits 1 if any case is lost, duplicated or different, or a process was left
behind.  Not part of ``bench/run_all.py`` (it takes minutes, not seconds).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def _descendants(pid: int) -> set[int]:
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":
                parent[int(d.name)] = int(fields[1])
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parent.items() if p in frontier} - out
        out |= frontier
    return out


def _alive(pids: set[int]) -> set[int]:
    live = set()
    for p in pids:
        try:
            if Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                live.add(p)
        except OSError:
            pass
    return live


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _sweep_cmd(spec: Path, db: Path, workers: int) -> list[str]:
    return [sys.executable, "-m", "cooplift", "sweep", str(spec), "--db", str(db),
            "--workers", str(workers), "--no-report", "-q"]  # fmt: skip


def _has_plan(db: Path) -> bool:
    if not db.exists():
        return False
    try:
        con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
        try:
            return con.execute("SELECT count(*) FROM plan").fetchone()[0] > 0
        finally:
            con.close()
    except sqlite3.Error:
        return False


def _rows(db: Path) -> dict[str, tuple]:
    con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
    try:
        cur = con.execute("SELECT * FROM cases ORDER BY idx")
        names = [c[0] for c in cur.description]
        keep = [i for i, n in enumerate(names) if n not in EXECUTION]
        out: dict[str, tuple] = {}
        for r in cur:
            out[r[0]] = tuple(r[i] for i in keep)
        n, distinct = con.execute("SELECT count(*), count(DISTINCT case_key) FROM cases").fetchone()
        if n != distinct:
            raise SystemExit(f"duplicated rows: {n - distinct}")
        return out
    finally:
        con.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=2000, help="cases (masses x seeds)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--t-final", type=float, default=1.0, help="sim.t_final of each case [s]")
    ap.add_argument("--kill-min", type=float, default=4.0, help="shortest life of a driver [s]")
    ap.add_argument("--kill-max", type=float, default=10.0, help="longest life of a driver [s]")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill times")
    ap.add_argument(
        "--worker-kills", type=float, default=0.0, help="probability that a kill hits a worker"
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
    print(f"soak: {n} cases, {args.workers} workers, kills every {args.kill_min}-"
          f"{args.kill_max} s, in {root}")  # fmt: skip

    ref_db, soak_db = root / "reference.sqlite", root / "soak.sqlite"
    for p in (ref_db, soak_db):
        for suffix in ("", "-wal", "-shm"):
            Path(str(p) + suffix).unlink(missing_ok=True)
    t0 = time.perf_counter()
    subprocess.run(_sweep_cmd(spec, ref_db, args.workers), check=True)
    t_ref = time.perf_counter() - t0
    print(f"reference: {n} cases uninterrupted in {t_ref:.1f} s")

    rng = random.Random(args.seed)
    kills = worker_kills = reruns = 0
    orphans: set[int] = set()
    t0 = time.perf_counter()
    proc = None
    while True:
        if proc is None:
            proc = subprocess.Popen(_sweep_cmd(spec, soak_db, args.workers))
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
            workers = sorted(
                p for p in _descendants(proc.pid)
                if b"spawn_main" in _cmdline(p) and b"resource_tracker" not in _cmdline(p)
            )  # fmt: skip
            if workers and rng.random() < args.worker_kills:
                os.kill(rng.choice(workers), signal.SIGKILL)  # the same driver goes on
                worker_kills += 1
                continue
            kids = _descendants(proc.pid)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            kills += 1
            deadline = time.time() + 10
            while _alive(kids) and time.time() < deadline:
                time.sleep(0.05)
            left = _alive(kids)
            if left:
                orphans |= left
                for p in left:  # do not let them disturb the next run
                    os.kill(p, signal.SIGKILL)
            proc = None
            continue
        if code == 1 and reruns < 20:
            # a batch lost with two killed workers is reported, not stored (exit 1): the
            # same command resumes it, as a user would
            reruns += 1
            proc = None
            continue
        if code != 0:
            print(f"soak: a run exited with {code}")
            return 1
        break
    t_soak = time.perf_counter() - t0

    ref, got = _rows(ref_db), _rows(soak_db)
    lost = len(set(ref) - set(got))
    extra = len(set(got) - set(ref))
    differ = sum(1 for k in set(ref) & set(got) if ref[k] != got[k])
    print(
        f"soak: completed after {kills} SIGKILLs of the driver and {worker_kills} of a worker "
        f"({reruns} runs ended with unstored cases) in {t_soak:.1f} s; {len(got)} rows; "
        f"lost {lost}, duplicated 0, unexpected {extra}, different {differ}, "
        f"processes left behind {len(orphans)}"
    )
    return 0 if (lost, extra, differ, len(orphans)) == (0, 0, 0, 0) and len(got) == n else 1


if __name__ == "__main__":
    sys.exit(main())
