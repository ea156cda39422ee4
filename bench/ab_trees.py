"""A/B of whole runs between an earlier commit and this tree, back to back.

Usage::

    python bench/ab_trees.py REV [--rounds 3] [--repeat 8] [--scenarios a,b,...]

``git archive REV src`` is unpacked into a temporary folder; each round then
runs, in fresh processes and alternating, ``scenario.run()`` on the compiled
engine for every scenario with that tree on ``PYTHONPATH`` and with this one,
and keeps the best CPU time (``time.process_time``) of ``--repeat`` runs after
one warm-up run.  Both sides use this environment's packages, so only the
source differs.  The first round also compiles the old tree's kernels into its
own numba cache; its times count like the others' (best of the repeats).

Prints, per scenario, the best and median over the rounds of each side and the
ratio new / old (below 1: this tree is faster).  CPU time best-of-N is the
steadier figure on a shared machine; run it on a quiet one.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ("single-arm-line", "paper-b-cooperative", "paper-a-spiral")

_CHILD = """
import json, sys, time
from cooplift.scenarios import load_scenario, with_overrides
out = {}
for name in sys.argv[1].split(","):
    sc = with_overrides(load_scenario(name), {"sim.engine": "compiled"})
    sc.run()
    best = float("inf")
    for _ in range(int(sys.argv[2])):
        t = time.process_time()
        sc.run()
        best = min(best, time.process_time() - t)
    out[name] = best
print(json.dumps(out))
"""


def _side(src: Path, scenarios: list[str], repeat: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(src), OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    p = subprocess.run(
        [sys.executable, "-c", _CHILD, ",".join(scenarios), str(repeat)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
        cwd=tempfile.gettempdir(),
    )
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="the earlier commit (any git revision)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=8)
    ap.add_argument("--scenarios", default=",".join(DEFAULT))
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.repeat < 1:
        ap.error("--rounds and --repeat take whole numbers >= 1")
    scenarios = [s for s in args.scenarios.split(",") if s]
    with tempfile.TemporaryDirectory(prefix="cooplift-ab-") as tmp:
        archive = Path(tmp) / "src.tar"
        with archive.open("wb") as fh:
            done = subprocess.run(["git", "-C", str(ROOT), "archive", args.rev, "src"], stdout=fh)
        if done.returncode != 0:
            print(f"ab_trees: error: git archive of {args.rev!r} failed", file=sys.stderr)
            return 2
        with tarfile.open(archive) as tf:
            tf.extractall(tmp, filter="data")
        old_src, new_src = Path(tmp) / "src", ROOT / "src"
        old: dict[str, list[float]] = {s: [] for s in scenarios}
        new: dict[str, list[float]] = {s: [] for s in scenarios}
        for _ in range(args.rounds):
            for side, src in ((old, old_src), (new, new_src)):
                for name, t in _side(src, scenarios, args.repeat).items():
                    side[name].append(t)
    print(f"CPU seconds of scenario.run(), best of {args.repeat}, {args.rounds} alternating rounds")
    print(f"{'scenario':<24} {args.rev[:12]:>22} {'this tree':>22} {'new/old':>8}")
    for s in scenarios:
        o, n = old[s], new[s]
        print(
            f"{s:<24} {min(o):>9.4f} (med {statistics.median(o):.4f}) "
            f"{min(n):>9.4f} (med {statistics.median(n):.4f}) {min(n) / min(o):>8.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
