"""Sweeps at scale: the shipped 1,000-case Paper B study, end to end, and memory over 10,000 cases.

Every figure times a fresh sweep into a new SQLite file as ``cooplift sweep run``
does it: read and plan the spec, check every case before the store exists,
create the store, start the workers, run every case, store every row.  The
2-worker time includes starting the worker processes (interpreter, imports,
loading the cached numba kernels), which is what a user waits for.

- ``sweep.paper_b_1000.*``: ``examples/sweeps/paper-b-robustness.toml`` (1,000
  full 5 s Paper B Case 2 runs) in-process (``--workers 1``, the baseline), on
  2 local processes and on a real Dask ``LocalCluster`` of 2 worker
  processes.  Targets: at most 90 s on 2 workers, at least 1.8x from 1 to 2
  workers end to end, Dask at least 0.8x the local processes' throughput
  (and the same rows).
- ``sweep.memory_10k.*``: a 10,000-case sweep of short single-arm cases
  (``single-arm-line`` with ``sim.t_final = 0.1 s``, 20 payloads x 500
  uncertainty draws, so that 10,000 take about a minute) on 2 local
  processes; every worker's resident memory (``VmRSS`` from ``/proc``) is
  sampled every 0.2 s.  Target: peak under 300 MB per worker and flat over
  the sweep (the median of the last tenth of the samples against the first
  tenth, after the first 500 cases).  The workers of the 1,000-case Paper B
  sweep are sampled too (in the note of ``sweep.paper_b_1000.workers2``).

``--quick`` runs 100 Paper B cases (25 seeds) and 1,000 memory cases instead.

Usage: ``python bench/run_all.py --only sweep [--quick]``.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from _common import Row

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the /proc helpers shared with the tests
from proctree import rss_kb, spawn_workers  # noqa: E402

EXAMPLE = ROOT / "examples" / "sweeps" / "paper-b-robustness.toml"
VOLATILE = {"wall_s", "worker", "finished_at"}


def _spec(tmp: Path, name: str, seeds: int, t_final: float | None = None) -> Path:
    """The shipped example with ``seeds`` draws (and a shorter run for the memory sweep)."""
    text = EXAMPLE.read_text()
    assert "seeds = 250 " in text, "the example's seed axis moved"
    text = text.replace("seeds = 250 ", f"seeds = {seeds} ")
    if t_final is not None:  # an [overrides] table before the first [[axes]]
        text = text.replace("[[axes]]", f"[overrides]\nsim.t_final = {t_final}\n\n[[axes]]", 1)
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return path


MEMORY = """
name = "bench-memory"
scenario = "single-arm-line"
[overrides]
sim.t_final = 0.1
uncertainty.gamma0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]
[[axes]]
path = "payload.mass"
low = 1.0
high = 10.5
count = 20
[[axes]]
path = "uncertainty.seed"
seeds = {seeds}
"""


class _Sampler(threading.Thread):
    """Samples the resident memory of this process's worker processes (spawned children)."""

    def __init__(self, progress: list[int], period: float = 0.2) -> None:
        super().__init__(daemon=True)
        self.progress = progress
        self.period = period
        self.samples: dict[int, list[tuple[int, int]]] = {}  # pid -> (cases done, RSS kB)
        self.stop = threading.Event()

    def _workers(self) -> list[int]:
        return spawn_workers(os.getpid(), children_only=True)

    def run(self) -> None:
        while not self.stop.wait(self.period):
            for p in self._workers():
                kb = rss_kb(p)
                if kb is not None:
                    self.samples.setdefault(p, []).append((self.progress[0], kb))


def _sweep(spec: Path, db: Path, executor: Any, *, progress: list[int] | None = None) -> dict:
    """One sweep end to end; returns its timings and its rows."""
    from cooplift.sweeps import open_sweep, run_sweep

    stamps: list[tuple[float, int]] = []
    count = progress if progress is not None else [0]
    t0 = time.perf_counter()
    c0 = time.process_time()
    plan, store = open_sweep(spec, db, executor)
    t_open = time.perf_counter() - t0

    def on_case(row: Any, err: Any) -> None:
        count[0] += 1
        stamps.append((time.perf_counter(), count[0]))

    with store:
        run = run_sweep(plan, store, executor, on_case=on_case)
        rows = store.rows()
    wall = time.perf_counter() - t0
    driver_cpu = time.process_time() - c0
    if run.failed or not run.complete:
        raise RuntimeError(f"benchmark sweep incomplete: {run.failed[:1]}")
    n = run.total
    # steady state: the cases finished between 10 % and 90 % of the sweep, over that span
    lo = next(t for t, k in stamps if k >= 0.1 * n)
    hi = next(t for t, k in stamps if k >= 0.9 * n)
    k_lo = next(k for t, k in stamps if k >= 0.1 * n)
    k_hi = next(k for t, k in stamps if k >= 0.9 * n)
    steady = (k_hi - k_lo) / (hi - lo) if hi > lo else float("nan")
    busy = sum(float(r["wall_s"]) for r in rows)
    return {
        "wall": wall,
        "open": t_open,
        "first_row": stamps[0][0] - t0 if stamps else float("nan"),
        "n": n,
        "steady": steady,
        "busy": busy,
        "driver_cpu": driver_cpu,
        "rows": {r["case_key"]: {k: v for k, v in r.items() if k not in VOLATILE} for r in rows},
    }


def run(quick: bool = False) -> list[Row]:
    """The three 1,000-case sweeps and the 10,000-case memory sweep (``quick``: 100 and 1,000)."""
    from cooplift.sweeps import DaskExecutor, InlineExecutor, ProcessExecutor

    seeds = 25 if quick else 250
    mem_seeds = 50 if quick else 500
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        spec = _spec(tmp, "paper-b", seeds)
        # warm-up: load the kernels in this process (the workers load their own)
        _sweep(_spec(tmp, "warm", 1, t_final=0.1), tmp / "warm.sqlite", InlineExecutor())
        one = _sweep(spec, tmp / "w1.sqlite", InlineExecutor())
        two_progress = [0]
        two_rss = _Sampler(two_progress)
        two_rss.start()
        try:
            two = _sweep(spec, tmp / "w2.sqlite", ProcessExecutor(2), progress=two_progress)
        finally:
            two_rss.stop.set()
            two_rss.join()
        two_peaks = sorted(max(kb for _, kb in v) / 1024 for v in two_rss.samples.values())
        dask = None
        try:
            dask = _sweep(spec, tmp / "dask.sqlite", DaskExecutor(None, workers=2))
        except Exception as err:  # dask not installed: say so in the rows
            dask_note = f"not measured ({type(err).__name__}: {err})"
        n = one["n"]
        label = f"{n} Paper B Case 2 cases of 5 s (examples/sweeps/paper-b-robustness.toml"
        label += ", seeds 0-24)" if quick else ")"

        def detail(m: dict, workers: int) -> str:
            eff = m["busy"] / (workers * m["wall"])
            # the wall time not spent in cases on every worker: planning, the check, worker
            # start, task round trips, an unbalanced end (robust to other jobs' load,
            # which slows the cases, not this)
            over = m["wall"] - m["busy"] / workers
            return (
                f"overhead {over:.1f} s ({1e3 * over / m['n']:.1f} ms/case) = wall - "
                f"sum(case wall_s) / {workers}; "
                f"plan+check+store {m['open']:.1f} s, first row at {m['first_row']:.1f} s, "
                f"steady {m['steady']:.2f} cases/s, driver CPU "
                f"{1e3 * m['driver_cpu'] / m['n']:.1f} ms/case, "
                f"workers busy {100 * eff:.0f} % of {workers} x wall"
            )

        rows.append(
            Row(
                "sweep.paper_b_1000.workers1",
                one["wall"],
                "s",
                note=f"{label}, in-process; {detail(one, 1)}",
            )
        )
        rows.append(
            Row(
                "sweep.paper_b_1000.workers2",
                two["wall"],
                "s",
                baseline="1 worker (in-process)",
                baseline_value=one["wall"],
                ratio=one["wall"] / two["wall"],
                note=f"{label}, 2 local processes, end to end incl. worker start; target <= 90 s "
                f"and ratio >= 1.8; {detail(two, 2)}; rows identical to 1 worker: "
                f"{'yes' if two['rows'] == one['rows'] else 'NO'}; peak VmRSS per worker "
                + ", ".join(f"{p:.0f}" for p in two_peaks)
                + " MB",
            )
        )
        rows.append(
            Row(
                "sweep.throughput.workers2",
                n / two["wall"],
                "cases/s",
                baseline="1 worker (cases/s)",
                baseline_value=n / one["wall"],
                ratio=one["wall"] / two["wall"],
                note=f"{label}, end to end incl. worker start; target ratio >= 1.8",
            )
        )
        rows.append(
            Row(
                "sweep.steady_throughput.workers2",
                two["steady"],
                "cases/s",
                baseline="1 worker, steady (cases/s)",
                baseline_value=one["steady"],
                ratio=two["steady"] / one["steady"],
                note="cases finished between 10 % and 90 % of the sweep, over that span",
            )
        )
        if dask is not None:
            rows.append(
                Row(
                    "sweep.throughput.dask2",
                    n / dask["wall"],
                    "cases/s",
                    baseline="2 local processes (cases/s)",
                    baseline_value=n / two["wall"],
                    ratio=two["wall"] / dask["wall"],
                    note=f"{label}, Dask LocalCluster of 2 worker processes, end to end incl. "
                    f"cluster start; target ratio >= 0.8; {detail(dask, 2)}; rows identical to "
                    f"local processes: {'yes' if dask['rows'] == two['rows'] else 'NO'}",
                )
            )
        else:
            rows.append(Row("sweep.throughput.dask2", float("nan"), "cases/s", note=dask_note))

        rows.extend(memory_rows(tmp, mem_seeds))
    return rows


def memory_rows(tmp: Path, seeds: int = 500) -> list[Row]:
    """The memory sweep: 20 x ``seeds`` short single-arm cases on 2 local processes."""
    from cooplift.sweeps import ProcessExecutor

    rows: list[Row] = []
    # memory: 10,000 short cases on 2 local processes, RSS of each worker sampled
    mem_spec = tmp / "memory.toml"
    mem_spec.write_text(MEMORY.format(seeds=seeds))
    progress = [0]
    sampler = _Sampler(progress)
    sampler.start()
    try:
        mem = _sweep(mem_spec, tmp / "mem.sqlite", ProcessExecutor(2), progress=progress)
    finally:
        sampler.stop.set()
        sampler.join()
    peaks, drifts = [], []
    skip = min(500, mem["n"] // 10)
    for series in sampler.samples.values():
        peaks.append(max(kb for _, kb in series) / 1024)
        late = [kb for k, kb in series if k >= skip]
        if len(late) >= 20:
            tenth = max(1, len(late) // 10)
            first = statistics.median(late[:tenth])
            last = statistics.median(late[-tenth:])
            drifts.append((last - first) / 1024)
    m = mem["n"]
    rows.append(
        Row(
            "sweep.memory_10k.peak_rss_per_worker",
            max(peaks) if peaks else float("nan"),
            "MB",
            note=f"{m} single-arm-line cases of 0.1 s on 2 local processes "
            f"({m / mem['wall']:.1f} cases/s, {mem['wall']:.0f} s); peak VmRSS of each worker: "
            + ", ".join(f"{p:.0f}" for p in sorted(peaks))
            + " MB; target < 300 MB",
        )
    )
    rows.append(
        Row(
            "sweep.memory_10k.rss_drift_per_worker",
            max(drifts, key=abs) if drifts else float("nan"),
            "MB",
            note=f"median RSS over the last tenth of the samples minus the first tenth, after "
            f"{skip} cases, per worker: "
            + ", ".join(f"{d:+.1f}" for d in drifts)
            + f" MB; {sum(len(s) for s in sampler.samples.values())} samples; target: flat",
        )
    )
    return rows


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    if "--memory-only" in sys.argv:  # python bench/bench_sweep.py --memory-only [--quick]
        with tempfile.TemporaryDirectory() as tmp:
            for r in memory_rows(Path(tmp), 50 if "--quick" in sys.argv else 500):
                print(r)
    else:
        for r in run(quick="--quick" in sys.argv):
            print(r)
