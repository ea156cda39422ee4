"""Sweeps at scale: the shipped 1,000-case Paper B study, end to end, and memory over 10,000 cases.

Every figure times a fresh sweep into a new SQLite file as ``cooplift sweep run``
does it: read and plan the spec, check every case before the store exists,
create the store, start the workers, run every case, store every row.  The
2-worker time includes starting the worker processes (interpreter, imports,
loading the cached numba kernels), which is what a user waits for.

- ``sweep.paper_b_1000.*``: ``examples/sweeps/paper-b-robustness.toml`` (1,000
  full 5 s Paper B Case 2 runs) in-process (``--workers 1``, the baseline: its
  batches step on every core's thread), on 2 local processes (one thread
  each) and on a real Dask ``LocalCluster`` of 2 worker processes.  The
  cases of a task step together through the batch engine
  (:mod:`cooplift.capacity.batched`).  Targets: at most 45 s on 2 workers
  (issue 22), Dask at least 0.8x the local processes' throughput (and the same rows).
- ``sweep.paper_b_1000.floor``: the bare compiled loop of the 1,000 cases on 2
  cores: 8 cases per controller stepped as one batch on one thread (its CPU
  time, robust to other jobs on a shared machine; no start-up, building,
  judging or storing), per case times 250, summed, halved.  When 45 s is below it the target is
  blocked by the loop itself; the note says where a step's time goes, plant
  against controller, measured by running the same worlds with a PD kernel
  (a few multiply-adds) in the controller's slot: plant = the PD loop's time per
  step, controller = the difference.
- ``sweep.paper_b_1000.overhead_pct``: what is not the loop, per case (start-up,
  checking, building and preparing each case, moving it to a worker and its row
  back, judging, storing) as a share of the total: the 2-worker sweep's wall
  time minus the floor, over the wall time (target <= 5 %); the in-process
  sweep's own share (its wall time minus the loop seconds its batches report)
  in the note.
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
import resource
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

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


class _LoopSpy:
    """Sums the loop seconds the compiled runs of this process report (batches and singles)."""

    def __init__(self) -> None:
        self.loop = 0.0
        self.compile = 0.0
        self.worlds = 0

    def __enter__(self) -> _LoopSpy:
        from cooplift.sim.compiled import batch, compose

        self._saved = (batch.run_batch, compose.run_composed)
        real_batch, real_single = self._saved

        def run_batch(*args: Any, **kw: Any) -> Any:
            out = real_batch(*args, **kw)
            if out:
                self.loop += float(out[0].metadata["batch_loop_seconds"])
                self.compile += float(out[0].metadata["batch_compile_seconds"])
                self.worlds += len(out)
            return out

        def run_composed(*args: Any, **kw: Any) -> Any:
            res = real_single(*args, **kw)
            self.loop += float(res.metadata["loop_seconds"])
            self.compile += float(res.metadata["compile_seconds"])
            self.worlds += 1
            return res

        batch.run_batch, compose.run_composed = run_batch, run_composed
        return self

    def __exit__(self, *exc: object) -> None:
        from cooplift.sim.compiled import batch, compose

        batch.run_batch, compose.run_composed = self._saved


@njit(cache=True)
def pd_update(t, x, q_r, qd_r, qdd_r, u, diag, kp, kd):  # pragma: no cover - numba
    """A PD law in a controller's slot (the plant's cost per step is the loop's time with it)."""
    m = u.shape[0]
    for j in range(m):
        u[j] = kp[j] * (q_r[j] - x[j]) + kd[j] * (qd_r[j] - x[m + j])
    return 0


def floor_rows(
    tmp: Path, seeds: int, wall2: float | None, one: dict | None, two: dict | None = None
) -> list[Row]:
    """The bare loop of the sweep's cases on 2 cores, and where a step's time goes."""
    import numba

    from cooplift.plugins import KernelController
    from cooplift.sim.compiled.batch import run_batch
    from cooplift.sim.compiled.compose import kernel_plan
    from cooplift.sweeps import load_spec
    from cooplift.sweeps.spec import build_case, plan_sweep

    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    import bench_sweep as me  # the PD kernel, importable by its module's name (numba's cache)

    spec, root = load_spec(_spec(tmp, "floor", 8))
    plan = plan_sweep(spec, root, check=False)
    by_ctrl: dict[str, list[Any]] = {}
    for c in plan.cases:
        sc = build_case(plan.base, spec.overrides, c.params)
        by_ctrl.setdefault(json_key(c.params["controller"]), []).append(sc)
    before = numba.get_num_threads()
    numba.set_num_threads(1)  # the bare loop of one core
    per_case: dict[str, float] = {}
    split: list[str] = []
    walls: list[str] = []
    try:
        for name, scs in by_ctrl.items():
            preps = [sc.prepare() for sc in scs]
            plans = [kernel_plan(p)[0] for p in preps]
            run_batch(preps, plans)  # warm: compiles once, then loads from the cache
            preps = [sc.prepare() for sc in scs]
            plans = [kernel_plan(p)[0] for p in preps]
            c0 = time.process_time()
            out = run_batch(preps, plans)
            cpu = time.process_time() - c0  # one thread: robust to other jobs' load
            wall_loop = float(out[0].metadata["batch_loop_seconds"])
            loop = cpu
            steps = sum(int(r.time.size) for r in out)
            per_case[name] = loop / len(out)
            full_us = 1e6 * loop / steps
            pd_preps = [sc.prepare() for sc in scs]
            for p in pd_preps:
                m = p.plant.n_inputs
                p.controller = KernelController(
                    me.pd_update, m, params={"kp": np.full(m, 400.0), "kd": np.full(m, 40.0)}
                )
            run_batch(pd_preps, [kernel_plan(p)[0] for p in pd_preps])  # warm
            pd_preps2 = [sc.prepare() for sc in scs]
            for p in pd_preps2:
                m = p.plant.n_inputs
                p.controller = KernelController(
                    me.pd_update, m, params={"kp": np.full(m, 400.0), "kd": np.full(m, 40.0)}
                )
            pd_plans = [kernel_plan(p)[0] for p in pd_preps2]
            c0 = time.process_time()
            pd = run_batch(pd_preps2, pd_plans)
            pd_cpu = time.process_time() - c0
            pd_steps = sum(int(r.time.size) for r in pd)
            plant_us = 1e6 * pd_cpu / max(1, pd_steps)
            walls.append(f"{name} {1e3 * wall_loop / len(out):.0f}")
            split.append(
                f"{name}: {full_us:.1f} us/step = plant {plant_us:.1f} + controller "
                f"{full_us - plant_us:.1f} ({100 * (full_us - plant_us) / full_us:.0f} %)"
            )
    finally:
        numba.set_num_threads(before)
    n_per = seeds  # cases per controller in the measured sweep
    floor = sum(v * n_per for v in per_case.values()) / 2
    n = n_per * len(per_case)
    target = 45.0 * n / 1000
    verdict = (
        f"the {target:.0f} s target is BLOCKED by the loop itself (floor {floor:.1f} s > target)"
        if floor > target
        else f"the {target:.0f} s target is above the floor"
    )
    rows = [
        Row(
            "sweep.paper_b_1000.floor",
            floor,
            "s",
            note=f"bare compiled loop of the {n} cases / 2 cores (8 cases per controller as one "
            "batch on 1 thread, its CPU time: "
            + ", ".join(f"{k} {1e3 * v:.0f} ms/case" for k, v in per_case.items())
            + " (wall: "
            + ", ".join(walls)
            + f" ms/case, machine shared)); {verdict}; per step (CPU): "
            + "; ".join(split),
        )
    ]
    if wall2 is not None:
        note = "2-worker wall time minus the floor, over the wall time; target <= 5 %"
        if two is not None and two.get("workers_cpu"):
            cpu = two["workers_cpu"] + two["driver_cpu"]
            note += (
                f"; in CPU time (robust to other jobs' load): the sweep's processes used "
                f"{cpu:.1f} s, the bare loop {2 * floor:.1f} s, so "
                f"{100 * (cpu - 2 * floor) / cpu:.1f} % is not the loop"
            )
        if one is not None and one.get("loop") is not None:
            own = 100 * (one["wall"] - one["loop"]) / one["wall"]
            note += (
                f"; in-process: {own:.1f} % of {one['wall']:.1f} s outside the loop seconds its "
                f"batches report ({one['loop']:.1f} s loop, {one['compile']:.1f} s compile, "
                f"{one['worlds']} worlds)"
            )
        rows.append(
            Row("sweep.paper_b_1000.overhead_pct", 100 * (wall2 - floor) / wall2, "%", note=note)
        )
    return rows


def json_key(v: Any) -> str:
    """A short name of a controller axis value (``robust_sdre/overall``)."""
    if isinstance(v, dict):
        return "/".join(str(v[k]) for k in sorted(v, key=lambda k: k != "type"))
    return str(v)


def _sweep(spec: Path, db: Path, executor: Any, *, progress: list[int] | None = None) -> dict:
    """One sweep end to end; returns its timings and its rows."""
    from cooplift.sweeps import open_sweep, run_sweep

    stamps: list[tuple[float, int]] = []
    count = progress if progress is not None else [0]
    t0 = time.perf_counter()
    c0 = time.process_time()
    k0 = resource.getrusage(resource.RUSAGE_CHILDREN)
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
    k1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the worker processes, ended and reaped
    workers_cpu = (k1.ru_utime + k1.ru_stime) - (k0.ru_utime + k0.ru_stime)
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
        "workers_cpu": workers_cpu,
        "rows": {r["case_key"]: {k: v for k, v in r.items() if k not in VOLATILE} for r in rows},
    }


def run(quick: bool = False, *, dask_and_memory: bool = True) -> list[Row]:
    """The three 1,000-case sweeps and the 10,000-case memory sweep (``quick``: 100 and 1,000).

    ``dask_and_memory=False`` (``--paper-b``): the in-process and 2-process sweeps and
    the floor only.
    """
    from cooplift.sweeps import DaskExecutor, InlineExecutor, ProcessExecutor

    seeds = 25 if quick else 250
    mem_seeds = 50 if quick else 500
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        spec = _spec(tmp, "paper-b", seeds)
        # warm-up: load the kernels in this process (the workers load their own)
        _sweep(_spec(tmp, "warm", 1, t_final=0.1), tmp / "warm.sqlite", InlineExecutor())
        with _LoopSpy() as spy:
            one = _sweep(spec, tmp / "w1.sqlite", InlineExecutor())
        one.update(loop=spy.loop, compile=spy.compile, worlds=spy.worlds)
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
        dask_note = "not measured (--paper-b)"
        try:
            if dask_and_memory:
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
                note=f"{label}, end to end incl. worker start (in-process batches use every "
                "core's thread too)",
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

        rows.extend(floor_rows(tmp, seeds, two["wall"], one, two))
        if dask_and_memory:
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
    elif "--floor-only" in sys.argv:  # python bench/bench_sweep.py --floor-only
        with tempfile.TemporaryDirectory() as tmp:
            for r in floor_rows(Path(tmp), 250, None, None):
                print(r)
    else:  # [--quick] [--paper-b]
        for r in run(quick="--quick" in sys.argv, dask_and_memory="--paper-b" not in sys.argv):
            print(r)
