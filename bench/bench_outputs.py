"""Benchmark: whole ``cooplift run`` commands with their outputs, in fresh processes.

* ``outputs.paper_b_run``: ``cooplift run paper-b-cooperative --no-plots`` (5 s
  simulated) with the default time series (``timeseries.npz``) against the same
  command with ``--timeseries csv`` (the former default), as real-time factors
  (simulated seconds per wall second).  Timed inside a fresh interpreter from
  just after start-up: the first command (imports, compiled-kernel loads, the
  reference, the run, the files) and a second identical command in the same
  process (what each further run of a study costs).  Target: >= 15x real time.
* ``outputs.paper_b_run.with_plots``: the same command with its default outputs
  *and* the default figures (no ``--no-plots``), first and next command.  The
  command starts its figure process before the run (matplotlib's import and
  warm-up on the second core) and draws the five figures in two processes,
  where a core is free (``cooplift.sim.plots.core_free``; else in one);
  ``outputs.paper_b_run.with_plots_serial`` is the same command with
  ``COOPLIFT_PLOT_WORKERS=1`` (everything in one process, as before), in the
  same run.  Notes give the CPU time of the whole process tree too (a shared
  machine shifts it less than wall time; two processes cost some more CPU).
* ``outputs.figures``: the five figures of one 5 s Paper B result, drawn in a
  process that has drawn them once already (matplotlib imported and warm):
  two processes (``plot_result`` default) against one (``workers=1``).
* ``outputs.paper_b_first.*``: where the first command's time goes, in a fresh
  process: imports of the command line, the scenario (its kind's modules and
  kernels' Python side), preparing the run (the reference), the run (loading
  the compiled kernels, the loop, the verdict), writing ``metrics.json`` and
  ``timeseries.npz``, and the figures (matplotlib's import included: this
  driver calls ``SimulationResult.save`` without the command's early figure
  process, so the import is serial here; the five figures are drawn on two
  processes, ``plot_result``'s default).
* ``outputs.spiral_40s``: the 40 s ``paper-a-spiral`` run, file size and
  command time, npz against CSV.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from _common import Row, ratio

_DRIVER = textwrap.dedent(
    """
    import json, sys, time
    from pathlib import Path
    t0 = time.perf_counter()
    from cooplift.cli import main
    scenario, fmt, out = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    times = []
    for k in range(2):
        args = ["run", scenario, "--no-plots", "--quiet", "--out", str(out / str(k))]
        if fmt != "default":
            args += ["--timeseries", fmt]
        assert main(args) == 0
        times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
    files = {p.name: p.stat().st_size for p in (out / "0").iterdir()}
    print(json.dumps({"first": times[0], "second": times[1], "files": files}))
    """
)


_PHASES = textwrap.dedent(
    """
    import json, sys, time
    from pathlib import Path
    t = [time.perf_counter()]
    def lap():
        t.append(time.perf_counter())
    from cooplift.cli import main  # the command line and what it imports
    from cooplift.cli._commands import load_with_sets
    lap()
    sc = load_with_sets(sys.argv[1], [])
    lap()
    prep = sc._prepared()
    lap()
    res = sc.run()
    lap()
    from cooplift.sim.output import save_result
    save_result(res, Path(sys.argv[2]) / "files", plots=False)
    lap()
    save_result(res, Path(sys.argv[2]) / "plots", plots=True, timeseries="none")
    lap()
    names = ["imports", "scenario", "prepare", "run", "files", "plots"]
    print(json.dumps({n: b - a for n, a, b in zip(names, t[:-1], t[1:])}))
    """
)


_FIGURES = textwrap.dedent(
    """
    import json, resource, sys, time
    from pathlib import Path
    from cooplift.cli._commands import load_with_sets
    res = load_with_sets(sys.argv[1], []).run()
    out = Path(sys.argv[2])
    def cpu():
        return sum(getattr(resource.getrusage(w), f) for w in (resource.RUSAGE_SELF,
                   resource.RUSAGE_CHILDREN) for f in ("ru_utime", "ru_stime"))
    from cooplift.sim.plots import plot_run
    plot_run(res, out / "warm", workers=1)
    best = {}
    for k in range(int(sys.argv[3])):
        for workers in (1, None):
            c0, t0 = cpu(), time.perf_counter()
            plot_run(res, out / f"w{workers}", workers=workers)
            wall, c = time.perf_counter() - t0, cpu() - c0
            key = "one" if workers == 1 else "two"
            best[key] = min(best.get(key, (wall, c)), (wall, c))
    print(json.dumps(best))
    """
)


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _run(scenario: str, fmt: str, tmp: Path, plots: bool = False, serial: bool = False) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("COOPLIFT_PLOT_WORKERS", None)
    if serial:
        env["COOPLIFT_PLOT_WORKERS"] = "1"
    out = tmp / f"{scenario}-{fmt}-{int(plots)}-{int(serial)}"
    driver = _DRIVER if not plots else _DRIVER.replace('"--no-plots", ', "")
    c0 = _children_cpu()
    p = subprocess.run(
        [sys.executable, "-c", driver, scenario, fmt, str(out)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    doc = json.loads(p.stdout.strip().splitlines()[-1])
    doc["cpu"] = _children_cpu() - c0  # both commands, interpreter start-up included
    return doc


def _phases(scenario: str, tmp: Path, reps: int) -> dict[str, float]:
    env = dict(os.environ, MPLBACKEND="Agg")
    runs = []
    for k in range(reps):
        p = subprocess.run(
            [sys.executable, "-c", _PHASES, scenario, str(tmp / f"phases-{k}")],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
    return {k: sorted(r[k] for r in runs)[len(runs) // 2] for k in runs[0]}


def _best(scenario: str, fmt: str, tmp: Path, reps: int) -> dict:
    runs = [_run(scenario, fmt, tmp) for _ in range(reps)]
    return {
        "first": min(r["first"] for r in runs),
        "second": min(r["second"] for r in runs),
        "cpu": min(r["cpu"] for r in runs),
        "files": runs[0]["files"],
    }


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    reps = 1 if quick else 3
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        _run("paper-b-cooperative", "none", t)  # fill the numba cache, untimed
        if not quick:
            _run("paper-a-spiral", "none", t)
        sim_s = 5.0
        new = _best("paper-b-cooperative", "default", t, reps)
        old = _best("paper-b-cooperative", "csv", t, reps)
        for key, what in (("first", "first command in a fresh process"), ("second", "next")):
            rows.append(
                Row(
                    f"outputs.paper_b_run.{key}",
                    sim_s / new[key],
                    "x real time",
                    "--timeseries csv",
                    sim_s / old[key],
                    ratio(old[key], new[key]),
                    f"{what}: {new[key]:.2f} s (npz) vs {old[key]:.2f} s (csv) for 5 s simulated;"
                    f" target >= 15x; CPU of both commands with interpreter start-up: "
                    f"{new['cpu']:.2f} s vs {old['cpu']:.2f} s",
                )
            )
        plotted, serial = [], []
        for _ in range(reps):  # interleaved: the machine's load hits both alike
            plotted.append(_run("paper-b-cooperative", "default", t, plots=True))
            serial.append(_run("paper-b-cooperative", "default", t, plots=True, serial=True))
        cpu_two = min(r["cpu"] for r in plotted)
        cpu_one = min(r["cpu"] for r in serial)
        for key in ("first", "second"):
            best = min(r[key] for r in plotted)
            one = min(r[key] for r in serial)
            rows.append(
                Row(
                    f"outputs.paper_b_run.with_plots.{key}",
                    sim_s / best,
                    "x real time",
                    "--no-plots",
                    sim_s / new[key],
                    ratio(best, new[key]),
                    f"default outputs and the 5 default figures: {best:.2f} s; ratio: the "
                    "command with its figures takes this many times as long as without",
                )
            )
            rows.append(
                Row(
                    f"outputs.paper_b_run.with_plots_serial.{key}",
                    sim_s / best,
                    "x real time",
                    "COOPLIFT_PLOT_WORKERS=1 (figures in the command's process)",
                    sim_s / one,
                    ratio(one, best),
                    f"{best:.2f} s (figure process started before the run, 2 processes "
                    f"drawing) vs {one:.2f} s (1 process); CPU of both commands with "
                    f"interpreter start-up: {cpu_two:.2f} s vs {cpu_one:.2f} s",
                )
            )
        p = subprocess.run(
            [
                sys.executable,
                "-c",
                _FIGURES,
                "paper-b-cooperative",
                str(t / "figures"),
                str(max(reps, 2)),
            ],
            env=dict(os.environ, MPLBACKEND="Agg"),
            check=True,
            capture_output=True,
            text=True,
        )
        fig = json.loads(p.stdout.strip().splitlines()[-1])
        (w2, c2), (w1, c1) = fig["two"], fig["one"]
        rows.append(
            Row(
                "outputs.figures.two_processes",
                w2,
                "s",
                "one process (workers=1)",
                w1,
                ratio(w1, w2),
                f"the 5 figures of a 5 s Paper B result, matplotlib warm; CPU {c2:.2f} s "
                f"(both processes) vs {c1:.2f} s; best of {max(reps, 2)}",
            )
        )
        ph = _phases("paper-b-cooperative", t, reps)
        total = sum(ph.values())
        for k, v in ph.items():
            rows.append(
                Row(
                    f"outputs.paper_b_first.{k}",
                    v,
                    "s",
                    "whole first command",
                    total,
                    None,
                    f"{100 * v / total:.0f} % of {total:.2f} s (median of {reps} fresh processes; "
                    "imports: the command line; scenario: its kind's modules; prepare: the "
                    "reference; run: kernel loads, loop, verdict; files: metrics.json and "
                    "timeseries.npz; plots: matplotlib and the 5 figures)",
                )
            )
        if not quick:
            sp_new = _best("paper-a-spiral", "default", t, 1)
            sp_old = _best("paper-a-spiral", "csv", t, 1)
            size_new = sp_new["files"].get("timeseries.npz", 0) / 1e6
            size_old = sp_old["files"].get("timeseries.csv", 0) / 1e6
            rows.append(
                Row(
                    "outputs.spiral_40s.size",
                    size_new,
                    "MB",
                    "csv",
                    size_old,
                    ratio(size_old, size_new),
                    "timeseries file of the 40 s spiral",
                )
            )
            rows.append(
                Row(
                    "outputs.spiral_40s.time",
                    sp_new["first"],
                    "s",
                    "csv",
                    sp_old["first"],
                    ratio(sp_old["first"], sp_new["first"]),
                    "whole command (fresh process, after start-up), --no-plots; 40 s simulated",
                )
            )
    return rows
