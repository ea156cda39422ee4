"""Benchmark: Paper A's continuous mission and grasp on the composed compiled loop.

Rows:

* ``mission.cli_run``         ``cooplift run paper-a-mission --no-plots`` in a fresh process,
  warm (numba's cache filled by one untimed run), against ``cooplift run paper-a-spiral
  --no-plots`` timed in the same rounds; target: at most 0.3 s more than the spiral.
* ``mission.loop_realtime``   simulated time / wall time of the mission's three closed
  loops (30 s, in this process, warm), against the 40 s spiral's loop measured alike;
  target >= 150.
* ``grasp.loop_realtime``     the same for the grasp's approach loop (8 s); target >= 200.
* ``grasp.loop_realtime_frozen_gains``  the grasp with ``controller.type = "lqr"`` (the
  same swarm kernel with its hover gains frozen: no Riccati solve), beside the grasp's
  ROSMC loop of the same run: the part of the grasp's loop its four 6x6 warm Riccati
  solves a step take (a profile, no target).

Each loop row is the median over fresh processes (5, 3 with ``--quick``) of each process's
best of ``reps`` runs, with the range in its note: the same compiled loop runs at one of two
speeds per process (the grasp at about 170x in some processes and 205-217x in the others,
stable within a process; code and data placement, it seems), so one process's figure is a draw.

The loops' wall time is the time spent in
:func:`cooplift.sim.compiled.compose.run_composed` (timed by wrapping it), so the
result assembly, the grasp and release maps, the stitching and the metrics are not in
it; the CLI rows have all of it.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import Row, ratio


def _cli(name: str, out: Path) -> list[str]:
    code = "import sys; from cooplift.cli import main; sys.argv[0] = 'cooplift'; main()"
    return [sys.executable, "-c", code, "run", name, "--no-plots", "--out", str(out)]


def _wall(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def _loop_seconds(name: str, repeat: int, over: dict | None = None) -> tuple[float, float, str]:
    """(best loop wall time [s], simulated time [s], engine) of a built-in scenario
    (with the overrides ``over``)."""
    import cooplift.sim.compiled.compose as C
    from cooplift.scenarios import load_scenario, with_overrides

    spent = [0.0]
    inner = C.run_composed

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t0

    C.run_composed = timed
    try:
        sc = with_overrides(load_scenario(name), over or {})
        sc.run()  # warm: the loop module compiled or loaded from the cache
        best, engine = float("inf"), ""
        for _ in range(repeat):
            spent[0] = 0.0
            res = sc.run()
            best, engine = min(best, spent[0]), res.metadata["engine"]
    finally:
        C.run_composed = inner
    return best, sc.sim.t_final, engine


def _loop_in_processes(
    name: str, reps: int, procs: int, lqr: bool = False
) -> tuple[float, float, str, str]:
    """(median real-time factor over ``procs`` fresh processes, simulated time [s], engine,
    the range as text) of a built-in scenario's loop; each process reports its best of
    ``reps`` (see the module docstring)."""
    cmd = [sys.executable, __file__, "--loop", name, str(reps)] + (["--lqr"] if lqr else [])
    factors, t_sim, engine = [], float("nan"), ""
    for _ in range(procs):
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        wall, t_sim, engine = json.loads(out.strip().splitlines()[-1])
        factors.append(t_sim / wall if wall > 0 else float("nan"))
    spread = f"{min(factors):.0f}-{max(factors):.0f}x over {procs} processes"
    return statistics.median(factors), t_sim, engine, spread


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    reps = 3 if quick else 5
    procs = 3 if quick else 5
    rows: list[Row] = []
    base_rt, t_spiral, _, base_spread = _loop_in_processes("paper-a-spiral", reps, procs)
    grasp_rt = float("nan")
    for figure, name, target in (
        ("mission.loop_realtime", "paper-a-mission", 150),
        ("grasp.loop_realtime", "paper-a-grasp", 200),
    ):
        rt, t_sim, engine, spread = _loop_in_processes(name, reps, procs)
        if name == "paper-a-grasp":
            grasp_rt = rt
        rows.append(
            Row(
                figure,
                rt,
                "x real time",
                f"paper-a-spiral loop ({t_spiral:g} s)",
                base_rt,
                ratio(base_rt, rt),
                f"{engine}; {t_sim:g} s simulated; median of {spread} (each the best of "
                f"{reps}; the spiral {base_spread}); target >= {target}",
            )
        )
    rt, t_sim, engine, spread = _loop_in_processes("paper-a-grasp", reps, procs, lqr=True)
    share = 1.0 - grasp_rt / rt if rt == rt and grasp_rt == grasp_rt else float("nan")
    rows.append(
        Row(
            "grasp.loop_realtime_frozen_gains",
            rt,
            "x real time",
            "paper-a-grasp loop (rosmc, warm Riccati solves)",
            grasp_rt,
            ratio(grasp_rt, rt),
            f"{engine}; controller.type = lqr; median of {spread}; the ROSMC grasp "
            f"spends about {100 * share:.0f} % of its loop beyond the frozen-gain one",
        )
    )
    env = dict(os.environ, MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as tmp:
        cmds = {n: _cli(n, Path(tmp) / n) for n in ("paper-a-spiral", "paper-a-mission")}
        for cmd in cmds.values():  # fill numba's cache and the OS's, untimed
            subprocess.run(cmd, env=env, check=True, capture_output=True)
        times: dict[str, list[float]] = {n: [] for n in cmds}
        for _ in range(reps):
            for n, cmd in cmds.items():
                times[n].append(_wall(cmd, env))
    med = {n: statistics.median(v) for n, v in times.items()}
    ours, base = med["paper-a-mission"], med["paper-a-spiral"]
    rows.append(
        Row(
            "mission.cli_run",
            ours,
            "s",
            "cooplift run paper-a-spiral --no-plots",
            base,
            ratio(base, ours),
            f"median of {reps}; mission - spiral = {ours - base:+.2f} s (target <= +0.3 s)",
        )
    )
    return rows


if __name__ == "__main__":
    if sys.argv[1:2] == ["--loop"]:  # one process's loop figure, for _loop_in_processes
        over = {"controller.type": "lqr"} if "--lqr" in sys.argv else None
        print(json.dumps(_loop_seconds(sys.argv[2], int(sys.argv[3]), over)))
