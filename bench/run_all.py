"""Run every ``bench/bench_*.py`` module and report its rows.

Usage::

    python bench/run_all.py [--quick] [--only SUBSTRING] [--out out/bench/results.json]
    python bench/run_all.py --merge A.json B.json ... [--out out/bench/results.json]

``--merge`` joins runs of different modules (each made with ``--only``, say in
the quiet spells of a shared machine) into one file of the same form, so that
``make docs-bench-render`` can render the README's table from them: the
highest load of any part is kept as the run's load, every part is listed with
its own time and load, and two parts that ran the same module are refused.

Each module that defines ``run(quick: bool) -> list[Row]`` is imported and
run; the rows are printed as a table (figure, ours, baseline, baseline value,
ratio) and written as JSON together with the machine and library versions.

Thread counts: OMP/OpenBLAS/MKL are pinned to one thread *before* NumPy is
imported (unless already set), because (a) the kernels under test are
single-threaded, so multi-threaded BLAS in the baselines would compare
different amounts of hardware, and (b) threaded BLAS on 12×12 matrices is
slower anyway and noisy on a shared machine.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _load(path: Path):
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))  # so that modules can `import _common`
    spec = importlib.util.spec_from_file_location(f"bench_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if x == 0 or 1e-2 <= abs(x) < 1e5:
            return f"{x:.3g}" if abs(x) < 10 else f"{x:.1f}"
        return f"{x:.2e}"
    return str(x)


def _print(rows) -> None:
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is a dependency
        for r in rows:
            print(r)
        return
    table = Table(title="cooplift benchmarks")
    for col in ("figure", "ours", "unit", "baseline", "baseline value", "ratio", "note"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(
            r.figure,
            _fmt(r.value),
            r.unit,
            r.baseline,
            _fmt(r.baseline_value),
            _fmt(r.ratio),
            r.note,
        )
    Console(width=200).print(table)


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "numba", "control", "slycot"):
        try:
            out[name] = importlib.import_module(name).__version__
        except Exception:  # report whatever is missing
            out[name] = "not installed"
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (1 if a benchmark module crashed)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--only", default="", help="run only modules whose name contains this")
    ap.add_argument("--out", default=str(ROOT / "out" / "bench" / "results.json"))
    ap.add_argument("--merge", nargs="+", metavar="RUN", help="join these runs' rows; run nothing")
    args = ap.parse_args(argv)
    if args.merge:
        return _merge(args.merge, Path(args.out))

    rows = []
    failed = []
    ran: list[str] = []
    modules = sorted(HERE.glob("bench_*.py"))
    t_start = time.time()
    load_start = os.getloadavg()[0]  # the machine may be shared: say how busy it was
    for path in modules:
        if args.only and args.only not in path.stem:
            continue
        mod = _load(path)
        run = getattr(mod, "run", None)
        if run is None:
            continue
        print(f"[bench] {path.name} ...", flush=True)
        ran.append(path.name)
        try:
            rows.extend(run(quick=args.quick))
        except Exception:  # report and continue with the others
            traceback.print_exc()
            failed.append(path.name)
    _print(rows)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "quick": args.quick,
        "seconds": round(time.time() - t_start, 1),
        "load_start": round(load_start, 2),
        "load_end": round(os.getloadavg()[0], 2),
        "machine": {"platform": platform.platform(), "processor": platform.processor()},
        "threads": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        "versions": _versions(),
        "failed": failed,
        "modules": ran,
        "rows": [r.to_dict() for r in rows],
    }
    out.write_text(json.dumps(payload, indent=2))
    print(f"[bench] wrote {out}")
    return 1 if failed else 0


def _merge(paths: list[str], out: Path) -> int:
    """Join runs of disjoint module sets into one results file (see the module doc)."""
    parts = []
    for p in paths:
        try:
            d = json.loads(Path(p).read_text())
        except (OSError, ValueError) as err:
            print(f"run_all: --merge {p}: expected a results file of run_all ({err})")
            return 2
        if not isinstance(d, dict) or "modules" not in d or "rows" not in d:
            print(f"run_all: --merge {p}: expected a results file that lists its modules")
            return 2
        parts.append((p, d))
    seen: dict[str, str] = {}
    for p, d in parts:
        for m in d["modules"]:
            if m in seen:
                print(f"run_all: --merge: {m} is in both {seen[m]} and {p}; expected each once")
                return 2
            seen[m] = p
    if len({d["quick"] for _, d in parts}) > 1:
        print("run_all: --merge: expected runs that are all --quick or all full")
        return 2
    first = parts[0][1]
    payload = {
        "created": max(d["created"] for _, d in parts),
        "quick": first["quick"],
        "seconds": round(sum(d["seconds"] for _, d in parts), 1),
        "load_start": max(d["load_start"] for _, d in parts),
        "load_end": max(d["load_end"] for _, d in parts),
        "machine": first["machine"],
        "threads": first["threads"],
        "versions": first["versions"],
        "failed": [f for _, d in parts for f in d["failed"]],
        "modules": [m for _, d in parts for m in d["modules"]],
        "parts": [
            {k: d[k] for k in ("created", "seconds", "load_start", "load_end", "modules")}
            | {"file": p}
            for p, d in parts
        ],
        "rows": [r for _, d in parts for r in d["rows"]],
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(payload, indent=2))
    print(f"[bench] merged {len(parts)} runs ({len(payload['rows'])} rows) into {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
