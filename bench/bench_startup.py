"""Benchmark: cold start of the command line, in fresh processes.

The whole ``cooplift run single-arm-line --no-plots --timeseries none`` (the
metrics table printed, ``metrics.json`` written) is timed as a subprocess,
interleaved with fresh interpreters that only start (``python -c pass``) or
import NumPy and SciPy (``python -c "import numpy, scipy"``): the ratio to
those is what the machine cannot make faster.  Target: at most 1.0 s wall.

``COOPLIFT_BASELINE_SRC=/path/to/old/src`` adds the same command run from
another source tree (``PYTHONPATH``), e.g. an earlier commit unpacked with
``git archive``, as a before/after row.  Compiled kernels come from numba's
cache (one untimed run first fills it).

Python caches the bytecode of every module it imports (``__pycache__``), as it
does by default; an environment with ``PYTHONDONTWRITEBYTECODE`` set (some CI
and sandboxes) compiles every cooplift module from source in every process, so
that variable is removed for the timed commands and the same command with it
set is a row of its own, and so is the command with numba's LAPACK tables
imported through the ``scipy.linalg`` package (``COOPLIFT_LAPACK_PRELOAD=0``,
see ``cooplift._kernelcache``) instead of loaded from their files, and so is the
command with numba's own loader of cached kernels (``COOPLIFT_NUMBA_REFRESH=1``:
every lowering registry imported first, numba's runtime compiled in the
process, each cached library's LLVM bitcode parsed, numba's implementation
modules imported for their environments' globals).  Each row
also reports the processes' CPU time (user + system), which a shared machine
disturbs less than wall time.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import Row, ratio

COMMAND = ["run", "single-arm-line", "--no-plots", "--timeseries", "none"]


def _cli(out: Path) -> list[str]:
    code = "import sys; from cooplift.cli import main; sys.argv[0] = 'cooplift'; main()"
    return [sys.executable, "-c", code, *COMMAND, "--out", str(out)]


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _time(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one command."""
    c0, t0 = _cpu(), time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - t0, _cpu() - c0


def run(quick: bool) -> list[Row]:
    """Benchmark entry point (see the module docstring)."""
    reps = 3 if quick else 7
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # Python's default: bytecode is cached
    base_src = os.environ.get("COOPLIFT_BASELINE_SRC")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        cases: dict[str, tuple[list[str], dict[str, str]]] = {
            "python -c pass": ([sys.executable, "-c", "pass"], env),
            "python -c 'import numpy, scipy'": ([sys.executable, "-c", "import numpy, scipy"], env),
            "cooplift": (_cli(out), env),
            "cooplift, no bytecode cache (PYTHONDONTWRITEBYTECODE=1)": (
                _cli(out),
                dict(env, PYTHONDONTWRITEBYTECODE="1"),
            ),
            "cooplift, LAPACK through scipy.linalg (COOPLIFT_LAPACK_PRELOAD=0)": (
                _cli(out),
                dict(env, COOPLIFT_LAPACK_PRELOAD="0"),
            ),
            "cooplift, numba's own cache loader (COOPLIFT_NUMBA_REFRESH=1)": (
                _cli(out),
                dict(env, COOPLIFT_NUMBA_REFRESH="1"),
            ),
        }
        if base_src:
            benv = dict(env, PYTHONPATH=base_src)
            cases["cooplift (baseline source)"] = (_cli(Path(tmp) / "base"), benv)
        for cmd, e in cases.values():  # fill caches (numba, OS) untimed
            subprocess.run(cmd, env=e, check=True, capture_output=True)
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in cases}
        for _ in range(reps):
            for k, (cmd, e) in cases.items():
                times[k].append(_time(cmd, e))
    med = {k: statistics.median(w for w, _ in v) for k, v in times.items()}
    cpu = {k: statistics.median(c for _, c in v) for k, v in times.items()}
    ours = med.pop("cooplift")
    ours_cpu = cpu["cooplift"]
    note = (
        f"median of {reps} (min {min(w for w, _ in times['cooplift']):.2f} s, CPU "
        f"{ours_cpu:.2f} s); `cooplift {' '.join(COMMAND)}`; target <= 1.0 s"
    )
    rows = [
        Row(
            "startup.cli_run_single_arm",
            ours,
            "s",
            k,
            v,
            ratio(v, ours),
            f"{note}; baseline CPU {cpu[k]:.2f} s (CPU ratio {cpu[k] / ours_cpu:.2f})",
        )
        for k, v in med.items()
    ]
    return rows
