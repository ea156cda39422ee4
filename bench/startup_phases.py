"""Where a fresh ``cooplift run`` spends its CPU time, phase by phase, A/B against other trees.

    python bench/startup_phases.py [--rounds N] [--src OTHER/src ...] -- run single-arm-line \
        --no-plots --timeseries none

Each round starts one fresh interpreter per source tree (this tree's ``src``
first, then every ``--src``, run through ``PYTHONPATH`` with this interpreter),
alternating, so the machine's load hits each alike.  Inside, the third-party
packages are imported first in a fixed order, then the command line, the
scenario modules, and the command runs with marks around preparing the run
(the reference), the compiled loop (loading the cached kernels and running) and
the printing.  Each phase is the process CPU time (``time.process_time``)
between two marks; the table shows the median of the rounds.  Not part of
``make bench`` (a diagnostic, like ``ab_trees.py``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_PROBE = r"""
import json, sys, time
T = [("start", time.process_time())]
def mark(name):
    T.append((name, time.process_time()))
import numpy; mark("import numpy")
import numba; mark("import numba")
import pydantic; from pydantic import BaseModel; mark("import pydantic")
import typer, typer.main, typer._adapters; mark("import typer (+ its pydantic adapters)")
import cooplift.cli; cooplift.cli._register(); mark("cooplift.cli and its commands")
import cooplift.scenarios; mark("cooplift.scenarios (base, sections)")
import cooplift.cli._commands as C
import cooplift.scenarios.base as B
prepared, judge = B.ScenarioBase._prepared, B.ScenarioBase.judge
answer, files = C.print_answer, C.print_files
def _prepared(self):
    mark("parse, the kind's modules, validate"); r = prepared(self)
    mark("prepare (the reference)"); return r
def _judge(self, res):
    mark("run (kernel loads + loop)"); return judge(self, res)
def _answer(*a, **k):
    mark("verdict"); r = answer(*a, **k); mark("print the answer (plain text)"); return r
def _files(*a, **k):
    mark("files (and figures)"); r = files(*a, **k); mark("print the files"); return r
B.ScenarioBase._prepared, B.ScenarioBase.judge = _prepared, _judge
C.print_answer, C.print_files = _answer, _files
out = sys.argv.pop(1)
code = cooplift.cli.main(sys.argv[1:])
mark("end")
phases = [(b[0], b[1] - a[1]) for a, b in zip(T, T[1:])]
json.dump({"code": code, "phases": phases, "total": time.process_time()}, open(out, "w"))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--src", action="append", default=[], help="another tree's src folder")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="after --: the cooplift command")
    a = ap.parse_args()
    command = [c for c in a.command if c != "--"] or [
        "run",
        "single-arm-line",
        "--no-plots",
        "--timeseries",
        "none",
    ]
    trees = [str(ROOT / "src"), *a.src]
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # Python's default: bytecode is cached
    runs: dict[str, list[dict]] = {t: [] for t in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(a.rounds + 1):  # round 0 fills the caches, untimed
            for i, src in enumerate(trees):
                report = Path(tmp) / f"{i}.json"
                args = [*command, "--out", str(Path(tmp) / f"out{i}")]
                subprocess.run(
                    [sys.executable, "-c", _PROBE, str(report), *args],
                    env=dict(env, PYTHONPATH=src),
                    check=True,
                    stdout=subprocess.DEVNULL,
                )
                if k:
                    runs[src].append(json.loads(report.read_text()))
    names = [n for n, _ in runs[trees[0]][0]["phases"]]
    print(f"`cooplift {' '.join(command)}`: CPU ms, median of {a.rounds} fresh processes")
    print(f"{'phase':42s}" + "".join(f"{Path(t).parent.name:>12s}" for t in trees))
    for j, name in enumerate(names):
        cells = [statistics.median(r["phases"][j][1] for r in runs[t]) for t in trees]
        print(f"{name:42s}" + "".join(f"{1e3 * c:12.1f}" for c in cells))
    totals = [statistics.median(r["total"] for r in runs[t]) for t in trees]
    print(
        f"{'process (interpreter start-up included)':42s}"
        + "".join(f"{1e3 * c:12.1f}" for c in totals)
    )


if __name__ == "__main__":
    main()
