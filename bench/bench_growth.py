"""Benchmark: cost per step and peak memory against simulated time (single arm, compiled).

``single-arm-line`` is run for 10, 100 and 1,000 s of simulated time (10 and
100 s with ``--quick``), each in a fresh process that first runs 1 s to load
the kernels, then times the run and reads its peak resident set size
(``ru_maxrss``); a run's time is the best of 5 (10 s), 3 (100 s) or 1 (1,000 s),
since a single 0.07 s sample of the 10 s run varies by 10-40 % on the shared machine:

* ``growth.per_step``: wall time per control step (marginal: the time of a 1 s
  run in the same process, the fixed cost of a run, is taken off) of the run that
  keeps no time series (``run(keep_series=False)``, what ``cooplift run --timeseries none
  --no-plots``, sweeps and the capacity search do), against the 10 s run:
  target within 10 % from 10 s to 1,000 s (ratio ``>= 0.9``).
* ``growth.peak_rss``: peak RSS of the same runs against the 10 s run (flat:
  ratio near 1), and the run that keeps every row at 100 s as the baseline it
  replaces (about 0.3 KB a control step).  The peak is the run's own: on Linux
  it is reset (``/proc/self/clear_refs``) after the warm-up, so loading or
  compiling the kernels does not hide it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

from _common import Row, ratio

_CHILD = textwrap.dedent(
    """
    import json, resource, sys, time
    from pathlib import Path
    from cooplift.scenarios import load_scenario, with_overrides

    def peak_mb():  # the peak RSS since the last reset (Linux), else of the whole process
        try:
            for line in Path("/proc/self/status").read_text().splitlines():
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
        except OSError:
            pass
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    def reset_peak():  # Linux: writing 5 to clear_refs resets VmHWM to the current RSS
        try:
            Path("/proc/self/clear_refs").write_text("5")
            return True
        except OSError:
            return False

    t_final, keep = float(sys.argv[1]), sys.argv[2] == "keep"
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": t_final})
    one = with_overrides(sc, {"sim.t_final": 1.0})
    one.run(keep_series=keep)  # load the kernels
    t0 = time.perf_counter()
    one.run(keep_series=keep)
    one_s = time.perf_counter() - t0  # fixed cost of a run and its first 1,000 steps
    reset = reset_peak()
    before = peak_mb()
    seconds, res = float("inf"), None
    for _ in range(int(sys.argv[3])):  # best of n: one 0.07 s sample is too noisy
        res = None  # the last run's rows are not held during the next
        t0 = time.perf_counter()
        res = sc.run(keep_series=keep)
        seconds = min(seconds, time.perf_counter() - t0)
    peak = peak_mb()
    steps = round(t_final / sc.sim.dt_control)
    print(json.dumps({"seconds": seconds, "steps": steps, "peak_mb": peak, "one_s": one_s,
                      "before_mb": before, "reset": reset, "status": res.status.value,
                      "samples": res.metrics["samples"]}))
    """
)


def _measure(t_final: float, keep: bool) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    repeat = 5 if t_final <= 10.0 else 3 if t_final <= 100.0 else 1
    p = subprocess.run(
        [sys.executable, "-c", _CHILD, str(t_final), "keep" if keep else "stream", str(repeat)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["status"] == "completed" and out["samples"] == out["steps"] + 1, out
    return out


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    spans = (10.0, 100.0) if quick else (10.0, 100.0, 1000.0)
    lean = {t: _measure(t, keep=False) for t in spans}
    full = _measure(100.0, keep=True)
    base = lean[spans[0]]
    # marginal cost per step: the 1 s run's time (building the components, the first
    # 1,000 steps) taken off, so a fixed cost per run does not read as a change per step
    us = {t: 1e6 * (r["seconds"] - r["one_s"]) / (r["steps"] - 1000) for t, r in lean.items()}
    rows: list[Row] = []
    for t in spans[1:]:
        rows.append(
            Row(
                f"growth.per_step.{t:g}s",
                us[t],
                "us/step",
                f"{spans[0]:g} s run",
                us[spans[0]],
                ratio(us[spans[0]], us[t]),
                f"single-arm-line compiled, no series kept; {lean[t]['seconds']:.2f} s for "
                f"{t:g} s simulated (a 1 s run: {lean[t]['one_s']:.3f} s, taken off); "
                "target: ratio >= 0.9 (within 10 %)",
            )
        )
    for t in spans:
        rows.append(
            Row(
                f"growth.peak_rss.{t:g}s",
                lean[t]["peak_mb"],
                "MB",
                f"{spans[0]:g} s run",
                base["peak_mb"],
                ratio(base["peak_mb"], lean[t]["peak_mb"]),
                f"peak RSS during the run, no series kept (RSS before it: "
                f"{lean[t]['before_mb']:.0f} MB{'' if lean[t]['reset'] else '; peak not reset'}"
                "); flat: ratio near 1",
            )
        )
    rows.append(
        Row(
            "growth.peak_rss.100s_series_kept",
            lean[100.0]["peak_mb"],
            "MB",
            "the same run keeping every row",
            full["peak_mb"],
            ratio(full["peak_mb"], lean[100.0]["peak_mb"]),
            f"100 s simulated: {full['peak_mb'] - full['before_mb']:.0f} MB more than before "
            f"the run with the series, {lean[100.0]['peak_mb'] - lean[100.0]['before_mb']:.0f}"
            " MB without",
        )
    )
    return rows


if __name__ == "__main__":
    for row in run("--quick" in sys.argv):
        print(row)
