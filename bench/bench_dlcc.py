"""DLCC search time on the arm scenario: 1 vs 2 workers, guided vs plain bisection.

The search on ``single-arm-line`` (SPEC §8: step from 0 kg by the scenario's
payload, refine to 0.01 kg) is timed end to end, including the process pool
start for 2 workers, and with each round's masses stepped as one batch of the
compiled engine on 2 threads instead (``workers2_batch``, what ``dlcc --workers 2``
runs for a composition that batches).  The plain-bisection row shows what the margin-guided
refinement saves (number of closed-loop runs and time).  Speed-issue target:
under a minute on 2 cores.  The last row is the capacity with a confidence bound
(``--uncertain 100`` with Paper B's ``gamma0``, issue 22: at most 60 s on 2 cores) beside
its ideal time, the runs it made times one run measured here, over 2 workers.

Usage: ``python bench/run_all.py --only dlcc [--quick]``.
"""

from __future__ import annotations

import time
from pathlib import Path

from _common import Row, ratio


def _search(workers: int, guided: bool, quick: bool, *, batched: bool = False):
    from cooplift.capacity import ScenarioFeasibility, search_capacity
    from cooplift.scenarios import load_scenario, with_overrides

    sc = load_scenario("single-arm-line")
    if quick:
        sc = with_overrides(sc, {"sim.t_final": 2.5, "path.duration": 2.5})
    feas = ScenarioFeasibility(sc)
    kw = dict(step=sc.payload_kg, tol=0.01, guided=guided, batch=workers)
    t0 = time.perf_counter()
    if workers > 1 and batched:  # a round's masses as one batch on `workers` threads
        feas.threads = workers
        r = search_capacity(feas, map_fn=feas.map, **kw)
    elif workers > 1:
        from cooplift.parallel import spawn_pool

        with spawn_pool(workers) as pool:
            r = search_capacity(feas, map_fn=pool.map, **kw)
    else:
        r = search_capacity(feas, **kw)
    return time.perf_counter() - t0, r


def _uncertain(quick: bool):
    """``dlcc single-arm-line --uncertain 100`` with Paper B's gamma0 on 2 workers (quick: 30
    draws, the 2.5 s path), and the time of one of its runs in this process."""
    from cooplift.capacity.uncertain import uncertain_capacity
    from cooplift.disturbances.uncertainty import PAPER_B_GAMMA0
    from cooplift.scenarios import load_scenario, with_overrides
    from cooplift.sweeps.executors import make_executor

    over = {"uncertainty.gamma0": list(PAPER_B_GAMMA0)}
    if quick:
        over.update({"sim.t_final": 2.5, "path.duration": 2.5})
    sc = with_overrides(load_scenario("single-arm-line"), over)
    n = 30 if quick else 100
    t0 = time.perf_counter()
    r = uncertain_capacity(
        sc, draws=n, confidence=0.95, pass_probability=0.9, workers=2, executor_for=make_executor
    )
    wall = time.perf_counter() - t0
    runs = 5
    t0 = time.perf_counter()
    for i in range(runs):
        sc.with_draw(i).run()
    return wall, r, n, (time.perf_counter() - t0) / runs


def run(quick: bool = False) -> list[Row]:
    """Search time and runs for (workers, guided) in (1, on), (2, on), (1, off)."""
    _search(1, True, True)  # warm-up: load the compiled kernels
    t1, r1 = _search(1, True, quick)
    t2, r2 = _search(2, True, quick)
    _search(2, True, True, batched=True)  # warm-up: load (or compile) the batch wrapper
    t2b, r2b = _search(2, True, quick, batched=True)
    tb, rb = _search(1, False, quick)
    tu, ru, n, run_s = _uncertain(quick)
    ideal = ru.runs * run_s / 2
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
            "dlcc.search.single_arm.workers2_batch",
            t2b,
            "s",
            baseline="2 workers (process pool)",
            baseline_value=t2,
            ratio=ratio(t2, t2b),
            note=note(r2b)
            + "; each round's 2 masses as one batch on 2 threads (what `dlcc --workers 2` "
            "runs); same masses and capacity as the pool: "
            + (
                "yes"
                if [e.mass_kg for e in r2b.evaluations] == [e.mass_kg for e in r2.evaluations]
                and r2b.capacity_kg == r2.capacity_kg
                else "NO"
            ),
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
        Row(
            f"dlcc.uncertain.single_arm.n{n}.workers2",
            tu,
            "s",
            baseline="runs x one run in-process / 2",
            baseline_value=ideal,
            ratio=ratio(ideal, tu),
            note=(
                f"{what}, gamma0 = Paper B, c = 0.95, p = 0.9: {ru.capacity_kg:.3f} kg "
                f"(P_L {ru.at_capacity.lower:.3f}), {len(ru.evaluations)} masses, {ru.runs} "
                f"runs of {run_s:.3f} s; the draws batched on 2 threads of this process; "
                "target <= 60 s at N = 100"
            ),
        ),
    ]


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    for row in run(quick="--quick" in sys.argv):
        print(row)
