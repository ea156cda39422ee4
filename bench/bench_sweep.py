"""Sweep throughput: cases per second on 1 and 2 local workers, and the speed-up.

Each measurement runs a fresh sweep (new SQLite file) of single-arm cases end
to end as ``cooplift sweep`` does: plan, open the store, run every case, one
transaction per row.  With 2 workers the time includes starting the spawn
process pool (import and loading the cached numba kernels in each worker),
which is what a user waits for.

Usage: ``python bench/run_all.py --only sweep [--quick]``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from _common import Row, ratio

SPEC = """
name = "bench-sweep"
scenario = "single-arm-line"
[overrides]
sim.t_final = {t_final}
uncertainty.gamma0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]
[[axes]]
path = "payload.mass"
values = [2.0, 5.0, 8.0, 11.0]
[[axes]]
path = "uncertainty.seed"
seeds = {seeds}
"""


DUAL = """
name = "bench-sweep-dual"
scenario = "paper-b-cooperative"
[overrides]
sim.t_final = {t_final}
[[axes]]
path = "object.mass"
values = [3.0, 6.0]
[[axes]]
path = "uncertainty.seed"
seeds = {seeds}
"""


def _sweep_seconds(spec: Path, db: Path, workers: int) -> tuple[float, int, float]:
    """(end-to-end seconds, cases, steady-state cases/s after the first `workers` cases)."""
    from cooplift.sweeps import make_executor, open_sweep, run_sweep

    stamps: list[float] = []
    t0 = time.perf_counter()
    plan, store = open_sweep(spec, db)
    with store:
        run = run_sweep(
            plan,
            store,
            make_executor(workers),
            on_case=lambda r, e: stamps.append(time.perf_counter()),
        )
    if run.failed or not run.complete:
        raise RuntimeError(f"benchmark sweep incomplete: {run.failed[:1]}")
    k = workers  # by then every worker has started and finished one case
    span = stamps[-1] - stamps[k - 1] if len(stamps) > k else 0.0
    steady = (len(stamps) - k) / span if span > 0 else float("nan")
    return time.perf_counter() - t0, run.total, steady


def run(quick: bool = False) -> list[Row]:
    """Throughput with 1 and 2 workers (``quick``: 8 cases of 1 s, else 40 of 5 s)."""
    t_final, seeds = (1.0, 2) if quick else (5.0, 10)
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "bench.toml"
        spec.write_text(SPEC.format(t_final=t_final, seeds=seeds))
        # warm-up: compile/load the kernels once in this process
        warm = Path(tmp) / "warm.toml"
        warm.write_text(SPEC.format(t_final=0.1, seeds=1).replace("[2.0, 5.0, 8.0, 11.0]", "[2.0]"))
        _sweep_seconds(warm, Path(tmp) / "warm.sqlite", 1)
        secs: dict[int, float] = {}
        steady: dict[int, float] = {}
        n = 0
        for w in (1, 2):
            secs[w], n, steady[w] = _sweep_seconds(spec, Path(tmp) / f"w{w}.sqlite", w)
        # longer cases (the dual-arm robust SDRE): pool start matters less
        dual = Path(tmp) / "dual.toml"
        dual.write_text(DUAL.format(t_final=1.0 if quick else 2.0, seeds=2 if quick else 4))
        _sweep_seconds(dual, Path(tmp) / "dwarm.sqlite", 1)  # fills the store, loads kernels
        dsecs: dict[int, float] = {}
        dn = 0
        for w in (1, 2):
            dsecs[w], dn, _ = _sweep_seconds(dual, Path(tmp) / f"d{w}.sqlite", w)
    per1, per2 = secs[1] / n, secs[2] / n
    note = f"{n} single-arm cases, t_final = {t_final:g} s, fresh SQLite file, end to end"
    rows.append(Row("sweep.throughput.workers1", n / secs[1], "cases/s", note=note))
    rows.append(
        Row(
            "sweep.throughput.workers2",
            n / secs[2],
            "cases/s",
            baseline="1 worker (cases/s)",
            baseline_value=n / secs[1],
            note=note + "; includes starting 2 spawn workers",
        )
    )
    rows.append(
        Row(
            "sweep.steady_throughput.workers2",
            steady[2],
            "cases/s",
            baseline="1 worker, steady (cases/s)",
            baseline_value=steady[1],
            note="after every worker finished its first case (pool start excluded); "
            f"speed-up {steady[2] / steady[1]:.2f}",
        )
    )
    rows.append(
        Row(
            "sweep.case_time.workers2",
            per2,
            "s",
            baseline="1 worker",
            baseline_value=per1,
            ratio=ratio(per1, per2),
            note="wall time per case; ratio = speed-up of 2 workers over 1",
        )
    )
    rows.append(
        Row(
            "sweep.throughput.dual_arm.workers2",
            dn / dsecs[2],
            "cases/s",
            baseline="1 worker (cases/s)",
            baseline_value=dn / dsecs[1],
            note=f"{dn} paper-b-cooperative cases of {1.0 if quick else 2.0:g} s, end to end; "
            f"speed-up {dsecs[1] / dsecs[2]:.2f}",
        )
    )
    return rows


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    for r in run(quick="--quick" in sys.argv):
        print(r)
