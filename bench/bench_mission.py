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

The loops' wall time is the time spent in
:func:`cooplift.sim.compiled.compose.run_composed` (timed by wrapping it), so the
result assembly, the grasp and release maps, the stitching and the metrics are not in
it; the CLI rows have all of it.
"""

from __future__ import annotations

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


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    reps = 3 if quick else 5
    rows: list[Row] = []
    spiral, t_spiral, _ = _loop_seconds("paper-a-spiral", reps)
    base_rt = t_spiral / spiral
    grasp_rt = float("nan")
    for figure, name, target in (
        ("mission.loop_realtime", "paper-a-mission", 150),
        ("grasp.loop_realtime", "paper-a-grasp", 200),
    ):
        wall, t_sim, engine = _loop_seconds(name, reps)
        rt = t_sim / wall if wall > 0 else float("nan")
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
                f"{engine}; {t_sim:g} s simulated in {wall:.3f} s (best of {reps}); "
                f"target >= {target}",
            )
        )
    wall, t_sim, engine = _loop_seconds("paper-a-grasp", reps, {"controller.type": "lqr"})
    rt = t_sim / wall if wall > 0 else float("nan")
    share = 1.0 - grasp_rt / rt if rt == rt and grasp_rt == grasp_rt else float("nan")
    rows.append(
        Row(
            "grasp.loop_realtime_frozen_gains",
            rt,
            "x real time",
            "paper-a-grasp loop (rosmc, warm Riccati solves)",
            grasp_rt,
            ratio(grasp_rt, rt),
            f"{engine}; controller.type = lqr; the ROSMC grasp spends about "
            f"{100 * share:.0f} % of its loop beyond the frozen-gain one",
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
