"""A/B of the Paper A spiral (40 s, compiled engine) against a baseline source tree.

Usage::

    git worktree add --detach /tmp/base 18e4278
    python bench/ab_quad_spiral.py /tmp/base/src [--rounds 3] [--runs 8]
    git worktree remove /tmp/base

Two versions of the package cannot share a process, so each side runs in its own
interpreter (``PYTHONPATH`` = its ``src``), the sides alternate, and each reports
its best of ``--runs``: CPU time of the compiled loop's calls (``compose._call``, or
the old ``quad_team._loop``), CPU and wall time of the whole ``Scenario.run`` (set-up,
loop, metrics, verdict).  CPU time is what a loaded shared machine distorts least.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

SIDE = r"""
import json, sys, time
from cooplift.scenarios import load_scenario, with_overrides
try:  # the old engine: one loop function
    from cooplift.sim.compiled import quad_team as mod
    name = "_loop"
except ImportError:  # the composed loop
    from cooplift.sim.compiled import compose as mod
    name = "_call"
inner, acc = getattr(mod, name), [0.0]
def timed(*a):
    c0 = time.process_time(); r = inner(*a); acc[0] += time.process_time() - c0; return r
setattr(mod, name, timed)
sc = with_overrides(load_scenario("paper-a-spiral"), {"sim.engine": "compiled"})
sc.run()  # load the cached kernels (or compile them) outside the timing
best = {"loop_cpu": 9e9, "run_cpu": 9e9, "run_wall": 9e9}
for _ in range(int(sys.argv[1])):
    acc[0] = 0.0
    c0, w0 = time.process_time(), time.perf_counter()
    res = sc.run()
    run_cpu, run_wall = time.process_time() - c0, time.perf_counter() - w0
    assert res.status.ok and res.metadata["engine"] == "compiled"
    for k, v in (("loop_cpu", acc[0]), ("run_cpu", run_cpu), ("run_wall", run_wall)):
        best[k] = min(best[k], v)
print(json.dumps(best))
"""


def _side(src: Path, runs: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run(
        [sys.executable, "-c", SIDE, str(runs)], env=env, check=True, capture_output=True, text=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline_src", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=8)
    a = ap.parse_args()
    ours = Path(__file__).resolve().parents[1] / "src"
    best: dict[str, dict[str, float]] = {"baseline": {}, "ours": {}}
    for r in range(a.rounds):
        for label, src in (("baseline", a.baseline_src), ("ours", ours)):
            got = _side(src, a.runs)
            print(
                f"round {r + 1} {label:8s} " + "  ".join(f"{k} {v:.4f} s" for k, v in got.items())
            )
            for k, v in got.items():
                best[label][k] = min(best[label].get(k, v), v)
    for k in best["ours"]:
        b, o = best["baseline"][k], best["ours"][k]
        print(f"best {k}: baseline {b:.4f} s, ours {o:.4f} s, ours/baseline {o / b:.3f}")
    print(f"real time (best wall): {40.0 / best['ours']['run_wall']:.0f}x")


if __name__ == "__main__":
    main()
