"""Benchmark: how soon `cooplift run` gives its answer, against a floor measured in the same run.

``cooplift run paper-b-cooperative`` is run as a fresh process with its output
going to a pipe (as in a script or CI log); the bench reads the output line by
line and notes when the verdict line (the table title ``...: status completed,
verdict pass``) arrives and when the process ends.  The same for
``--no-plots``.

The floor is what the machine cannot make faster (issue 25): a fresh
``python -c "import numpy, scipy.linalg, numba"`` plus the loop's own time.
The loop time is measured by a probe process that runs the scenario twice
and times the composed loop (``run_composed``) of the second run, whose
kernels are already loaded; where the run records ``metadata["loop_seconds"]``
the probe reports that too (in the note).

Rows (wall seconds, medians of fresh processes, interleaved so the machine's
load hits each alike; the machine may be shared, so notes give the load):

* ``answer.verdict``: time to the verdict line, with figures; target floor + 0.1 s;
* ``answer.figures_after_verdict``: the command's end minus its verdict line;
  target at most 0.4 s;
* ``answer.figures_after_verdict.one_process`` and ``.two_processes``: the
  same against ``COOPLIFT_PLOT_WORKERS=1`` (figures in the command's own
  process) and ``=2`` (two processes drawing, no early process);
* ``answer.no_plots``: the whole ``--no-plots`` command; target floor + 0.15 s;
* ``answer.no_plots.cpu``: the CPU seconds of the ``--no-plots`` command against
  the floor's (the imports' process and the loop's CPU time), which a shared
  machine's load changes less than the wall times;
* ``answer.figures.cpu``: the CPU seconds the figures add (the command with
  figures, its figure processes included, minus ``--no-plots``);
* ``answer.verdict_no_plots``: its verdict line;
* ``answer.no_plots_exit``: the ``--no-plots`` command against the same with
  ``COOPLIFT_FULL_EXIT=1`` (the interpreter's own finalisation at the end);
* ``answer.figure.<name>``: figure by figure, the CPU seconds to build and
  write each standard figure of the run (``cooplift.sim.plots``: fixed
  layout, one draw, the legend's "best" place searched once, panel titles
  placed without a search, no garbage collection meanwhile,
  :func:`~cooplift.sim.plots.write_png`) against the same figure (the same
  fixed layout) drawn matplotlib's own way: its ``Legend``, its title search,
  ``Figure.savefig``; in one process after a warm-up (the command's imports
  loaded), interleaved, the minimum of the repeats; ``answer.figure.all``
  their sum.

``python bench/bench_answer.py`` runs it alone and prints the rows.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import Row, ratio

SCENARIO = "paper-b-cooperative"

_LOOP_PROBE = textwrap.dedent(
    """
    import json, sys, time
    from cooplift.sim.compiled import compose
    seen = []
    inner = compose.run_composed
    def timed(*a, **k):
        t0, c0 = time.perf_counter(), time.process_time()
        r = inner(*a, **k)
        seen.append((time.perf_counter() - t0, time.process_time() - c0))
        return r
    compose.run_composed = timed
    from cooplift.scenarios import load_scenario
    sc = load_scenario(sys.argv[1])
    sc.run()
    res = sc.run()
    print(json.dumps({"loop": seen[-1][0], "loop_cpu": seen[-1][1], "status": res.status.value,
                      "meta": res.metadata.get("loop_seconds"),
                      "rtf": res.metadata.get("real_time_factor"),
                      "t_final": float(res.time[-1])}))
    """
)

_IMPORTS = "import numpy, scipy.linalg, numba"

_FIGURE_PROBE = textwrap.dedent(
    """
    import json, sys, tempfile, time
    from pathlib import Path
    import cooplift.cli, numba, scipy.linalg  # the command's heap
    from cooplift.scenarios import load_scenario
    from cooplift.sim import plots
    res = load_scenario(sys.argv[1]).run()
    reps = int(sys.argv[2])
    n = int(res.time.size)
    r = res.thinned(max(res.log_every, -(-n // plots.MAX_PLOT_POINTS) if n else 1))
    plots._warm_up()
    ours, theirs = {}, {}
    from matplotlib.legend import Legend
    def savefig(key, path):  # matplotlib's own way: its legend, its title search, savefig
        ours = plots._legend_class
        plots._legend_class = lambda: Legend
        try:
            fig = plots._FIGURES[key](r)
        finally:
            plots._legend_class = ours
        if fig is not None:
            for ax in fig.axes:
                ax._autotitlepos = None
            fig.savefig(path, dpi=plots.DPI)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for rep in range(reps + 1):  # the first round warms each figure up, untimed
            for key in plots._FIGURES:
                c0 = time.process_time()
                plots._write(r, d, "", [key])
                c1 = time.process_time()
                savefig(key, d / f"ref_{key}.png")
                c2 = time.process_time()
                if rep:
                    ours[key] = min(ours.get(key, 1e9), c1 - c0)
                    theirs[key] = min(theirs.get(key, 1e9), c2 - c1)
    print(json.dumps({"ours": ours, "savefig": theirs}))
    """
)


def _command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "cooplift", "run", SCENARIO, "--out", str(out), *extra]


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's waited-for children so far."""
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _timed_answer(cmd: list[str], env: dict[str, str], cpu: list[float] | None = None):
    """(seconds to the verdict line, seconds to the process's end), output to a pipe.

    ``cpu``: the process's CPU seconds (its children's too) are appended to it.
    """
    c0 = _children_cpu()
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    verdict = float("nan")
    assert p.stdout is not None
    for raw in p.stdout:
        if verdict != verdict and b"verdict" in raw:
            verdict = time.perf_counter() - t0
    p.wait()
    end = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(_children_cpu() - c0)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {p.stderr.read().decode()[-2000:]}")
    return verdict, end


def _wall(cmd: list[str], env: dict[str, str], cpu: list[float] | None = None) -> float:
    c0 = _children_cpu()
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    if cpu is not None:
        cpu.append(_children_cpu() - c0)
    return wall


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    reps = 3 if quick else 7
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env.pop("COOPLIFT_PLOT_WORKERS", None)
    load0 = os.getloadavg()[0]
    imports_cmd = [sys.executable, "-c", _IMPORTS]
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        plots_cmd = _command(t / "plots")
        bare_cmd = _command(t / "bare", "--no-plots")
        probe = [sys.executable, "-c", _LOOP_PROBE, SCENARIO]
        for cmd in (imports_cmd, plots_cmd, bare_cmd, probe):  # caches filled, untimed
            subprocess.run(cmd, env=env, check=True, capture_output=True)
        imports, loops, metas, with_plots, bare, full, serial, two = ([] for _ in range(8))
        imports_cpu: list[float] = []
        loops_cpu: list[float] = []
        bare_cpu: list[float] = []
        plots_cpu: list[float] = []
        two_env = dict(env, COOPLIFT_PLOT_WORKERS="2")
        full_env = dict(env, COOPLIFT_FULL_EXIT="1")
        serial_env = dict(env, COOPLIFT_PLOT_WORKERS="1")
        for _ in range(reps):  # interleaved
            imports.append(_wall(imports_cmd, env, imports_cpu))
            p = subprocess.run(probe, env=env, check=True, capture_output=True, text=True)
            doc = json.loads(p.stdout.strip().splitlines()[-1])
            loops.append(doc["loop"])
            loops_cpu.append(doc["loop_cpu"])
            metas.append(doc["meta"])
            with_plots.append(_timed_answer(plots_cmd, env, plots_cpu))
            serial.append(_timed_answer(plots_cmd, serial_env))
            two.append(_timed_answer(plots_cmd, two_env))
            bare.append(_timed_answer(bare_cmd, env, bare_cpu))
            full.append(_timed_answer(bare_cmd, full_env))
        p = subprocess.run(
            [sys.executable, "-c", _FIGURE_PROBE, SCENARIO, str(reps)],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
        per_figure = json.loads(p.stdout.strip().splitlines()[-1])
    load1 = os.getloadavg()[0]
    med = statistics.median
    imp, loop = med(imports), med(loops)
    floor = imp + loop
    floor_cpu = med(imports_cpu) + med(loops_cpu)
    verdict = med(v for v, _ in with_plots)
    after = med(e - v for v, e in with_plots)
    end = med(e for _, e in with_plots)
    bare_end = med(e for _, e in bare)
    bare_verdict = med(v for v, _ in bare)
    full_end = med(e for _, e in full)
    after_serial = med(e - v for v, e in serial)
    after_two = med(e - v for v, e in two)
    verdicts = (
        f"verdict lines {verdict:.3f} s (default), {med(v for v, _ in serial):.3f} s "
        f"(one process), {med(v for v, _ in two):.3f} s (two)"
    )
    meta = [m for m in metas if m is not None]
    recorded = f"; the run records loop_seconds {med(meta):.3f} s" if meta else ""
    common = (
        f"median of {reps} fresh processes, output to a pipe; floor = `python -c "
        f"'{_IMPORTS}'` {imp:.3f} s + the warm loop {loop:.3f} s{recorded}; "
        f"1-min load {load0:.1f} -> {load1:.1f}"
    )
    ours, theirs = per_figure["ours"], per_figure["savefig"]
    figure_rows = [
        Row(
            f"answer.figure.{key}",
            ours[key],
            "s",
            "the same figure drawn matplotlib's own way (Legend, title search, savefig)",
            theirs[key],
            ratio(theirs[key], ours[key]),
            f"CPU seconds to build and write {key}.png, minimum of {reps} interleaved "
            f"repeats in one warm process; floor {floor:.3f} s (imports {imp:.3f} s + loop "
            f"{loop:.3f} s); 1-min load {load0:.1f} -> {load1:.1f}",
        )
        for key in ours
    ]
    all_ours, all_theirs = sum(ours.values()), sum(theirs.values())
    figure_rows.append(
        Row(
            "answer.figure.all",
            all_ours,
            "s",
            "the same figures drawn matplotlib's own way",
            all_theirs,
            ratio(all_theirs, all_ours),
            f"CPU seconds of the {len(ours)} figures, one process, figure by figure as above "
            f"({', '.join(f'{k} {1e3 * v:.0f} ms' for k, v in ours.items())}); on two cores "
            f"about half of it after the verdict (target <= 0.4 s wall); floor {floor:.3f} s",
        )
    )
    return [
        Row(
            "answer.verdict",
            verdict,
            "s",
            "floor (imports + loop)",
            floor,
            ratio(floor, verdict),
            f"`cooplift run {SCENARIO}` (figures too): its verdict line {verdict - floor:+.3f} s "
            f"from the floor (target <= +0.1 s); {common}",
        ),
        Row(
            "answer.figures_after_verdict",
            after,
            "s",
            "target",
            0.4,
            ratio(0.4, after),
            f"the whole command with figures ends {after:.3f} s after its verdict line "
            f"({end:.3f} s in all; target <= 0.4 s); {common}",
        ),
        Row(
            "answer.figures_after_verdict.one_process",
            after,
            "s",
            "COOPLIFT_PLOT_WORKERS=1 (figures drawn in the command's process)",
            after_serial,
            ratio(after_serial, after),
            f"figures after the verdict line: {after:.3f} s by default (a figure process "
            f"started before the run where a core is free, cooplift.sim.plots.core_free) vs "
            f"{after_serial:.3f} s (one process); {verdicts}; {common}",
        ),
        Row(
            "answer.figures_after_verdict.two_processes",
            after,
            "s",
            "COOPLIFT_PLOT_WORKERS=2 (two drawing, no early process)",
            after_two,
            ratio(after_two, after),
            f"figures after the verdict line: {after:.3f} s by default vs {after_two:.3f} s "
            f"(always two processes drawing); {verdicts}; {common}",
        ),
        Row(
            "answer.no_plots",
            bare_end,
            "s",
            "floor (imports + loop)",
            floor,
            ratio(floor, bare_end),
            f"`cooplift run {SCENARIO} --no-plots`: {bare_end - floor:+.3f} s from the floor "
            f"(target <= +0.15 s); {common}",
        ),
        Row(
            "answer.no_plots.cpu",
            med(bare_cpu),
            "s",
            "floor's CPU (imports + loop)",
            floor_cpu,
            ratio(floor_cpu, med(bare_cpu)),
            f"CPU seconds (user + system) of `--no-plots` {med(bare_cpu):.3f} s vs the floor's "
            f"{floor_cpu:.3f} s (imports {med(imports_cpu):.3f} s + the loop "
            f"{med(loops_cpu):.3f} s): {med(bare_cpu) - floor_cpu:+.3f} s, less affected by a "
            f"shared machine's load than the wall times; {common}",
        ),
        Row(
            "answer.figures.cpu",
            med(plots_cpu) - med(bare_cpu),
            "s",
            "target (wall, after the verdict)",
            0.4,
            ratio(0.4, med(plots_cpu) - med(bare_cpu)),
            f"CPU seconds the figures add: the command with figures {med(plots_cpu):.3f} s "
            f"(its figure processes included) minus `--no-plots` {med(bare_cpu):.3f} s; on two "
            f"free cores the wall time after the verdict can be about half of it; {common}",
        ),
        Row(
            "answer.verdict_no_plots",
            bare_verdict,
            "s",
            "floor (imports + loop)",
            floor,
            ratio(floor, bare_verdict),
            f"its verdict line, {bare_verdict - floor:+.3f} s from the floor; {common}",
        ),
        Row(
            "answer.no_plots_exit",
            bare_end,
            "s",
            "the interpreter's own exit (COOPLIFT_FULL_EXIT=1)",
            full_end,
            ratio(full_end, bare_end),
            f"`--no-plots` ending with os._exit after atexit (cooplift._console) vs the "
            f"interpreter's finalisation; {common}",
        ),
        *figure_rows,
    ]


if __name__ == "__main__":
    for row in run(quick="--quick" in sys.argv):
        print(
            f"{row.figure:32s} {row.value:8.3f} {row.unit}  vs {row.baseline} "
            f"{row.baseline_value:.3f}  | {row.note}"
        )
