"""Benchmark: whole ``cooplift run`` commands with their outputs, in fresh processes.

* ``outputs.paper_b_run``: ``cooplift run paper-b-cooperative --no-plots`` (5 s
  simulated) with the default time series (``timeseries.npz``) against the same
  command with ``--timeseries csv`` (the former default), as real-time factors
  (simulated seconds per wall second).  Timed inside a fresh interpreter from
  just after start-up: the first command (imports, compiled-kernel loads, the
  reference, the run, the files) and a second identical command in the same
  process (what each further run of a study costs).  Target: >= 15x real time.
* ``outputs.spiral_40s``: the 40 s ``paper-a-spiral`` run, file size and
  command time, npz against CSV.
"""

from __future__ import annotations

import json
import os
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


def _run(scenario: str, fmt: str, tmp: Path) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    out = tmp / f"{scenario}-{fmt}"
    p = subprocess.run(
        [sys.executable, "-c", _DRIVER, scenario, fmt, str(out)],
        env=env, check=True, capture_output=True, text=True,
    )  # fmt: skip
    return json.loads(p.stdout.strip().splitlines()[-1])


def _best(scenario: str, fmt: str, tmp: Path, reps: int) -> dict:
    runs = [_run(scenario, fmt, tmp) for _ in range(reps)]
    return {
        "first": min(r["first"] for r in runs),
        "second": min(r["second"] for r in runs),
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
                    " target >= 15x",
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
