"""DLCC search time on the arm scenario: 1 vs 2 workers, guided vs plain bisection.

The search on ``single-arm-line`` (SPEC §8: step from 0 kg by the scenario's
payload, refine to 0.01 kg) is timed end to end, including the process pool
start for 2 workers.  The plain-bisection row shows what the margin-guided
refinement saves (number of closed-loop runs and time).  Speed-issue target:
under a minute on 2 cores.

Usage: ``python bench/run_all.py --only dlcc [--quick]``.
"""

from __future__ import annotations

import time
from pathlib import Path

from _common import Row, ratio


def _search(workers: int, guided: bool, quick: bool):
    from cooplift.capacity import ScenarioFeasibility, search_capacity
    from cooplift.scenarios import load_scenario, with_overrides

    sc = load_scenario("single-arm-line")
    if quick:
        sc = with_overrides(sc, {"sim.t_final": 2.5, "path.duration": 2.5})
    feas = ScenarioFeasibility(sc)
    kw = dict(step=sc.payload_kg, tol=0.01, guided=guided, batch=workers)
    t0 = time.perf_counter()
    if workers > 1:
        from cooplift.parallel import spawn_pool

        with spawn_pool(workers) as pool:
            r = search_capacity(feas, map_fn=pool.map, **kw)
    else:
        r = search_capacity(feas, **kw)
    return time.perf_counter() - t0, r


def run(quick: bool = False) -> list[Row]:
    """Search time and runs for (workers, guided) in (1, on), (2, on), (1, off)."""
    _search(1, True, True)  # warm-up: load the compiled kernels
    t1, r1 = _search(1, True, quick)
    t2, r2 = _search(2, True, quick)
    tb, rb = _search(1, False, quick)
    what = "single-arm-line" + (" (2.5 s path)" if quick else "")

    def note(r) -> str:
        return (
            f"{what}: {r.capacity_kg:.3f} kg, {r.binding_constraint}, "
            f"{len(r.evaluations)} runs in {r.rounds} rounds"
        )

    return [
        Row("dlcc.search.single_arm.workers1", t1, "s", note=note(r1) + "; target < 60 s"),
        Row(
            "dlcc.search.single_arm.workers2",
            t2,
            "s",
            baseline="1 worker",
            baseline_value=t1,
            ratio=ratio(t1, t2),
            note=note(r2) + "; includes starting the pool",
        ),
        Row(
            "dlcc.search.single_arm.guided_vs_bisection",
            t1,
            "s",
            baseline="plain bisection, 1 worker",
            baseline_value=tb,
            ratio=ratio(tb, t1),
            note=f"bisection: {len(rb.evaluations)} runs, {rb.capacity_kg:.3f} kg",
        ),
    ]


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    for row in run(quick="--quick" in sys.argv):
        print(row)
