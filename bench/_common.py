"""Tiny benchmark harness shared by the ``bench/bench_*.py`` modules.

A benchmark module defines ``run(quick: bool) -> list[Row]``;
``bench/run_all.py`` collects, prints and saves the rows.  Timings are medians
of repeated ``time.perf_counter_ns`` measurements after a warm-up, so one
descheduled run (the machine is shared) does not move the figure.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["Row", "median_ns", "per_call_ns", "ratio"]

# The commands a bench starts cache their bytecode, as Python does by default: an
# environment with PYTHONDONTWRITEBYTECODE=1 (some CI images) makes every fresh process
# compile numba, SciPy and cooplift from source again, about 2 s a process here, and a CLI
# row would time that instead of cooplift (bench_mission's mission - spiral read +0.57 s).
# A row that wants it (bench_startup's) sets it in its own environment.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)


@dataclass
class Row:
    """One reported figure.

    Attributes
    ----------
    figure
        Dotted name, e.g. ``"riccati.gain_update.arms_n12_m6"``.
    value
        Our measured value.
    unit
        Unit of ``value`` and ``baseline_value`` (``"us"``, ``"s"``, ``"rel"``).
    baseline
        What we compare against (``""`` if nothing).
    baseline_value
        The baseline's value in the same unit (``None`` if not measured).
    ratio
        ``baseline_value / value`` for timings (speed-up, > 1 means we are
        faster); ``None`` when not meaningful.
    note
        Free text (targets, skipped baselines, matrix sizes, ...).
    """

    figure: str
    value: float
    unit: str
    baseline: str = ""
    baseline_value: float | None = None
    ratio: float | None = None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form for JSON."""
        return asdict(self)


def ratio(baseline_value: float | None, value: float) -> float | None:
    """``baseline_value / value`` or ``None``."""
    if baseline_value is None or not value > 0:
        return None
    return baseline_value / value


def median_ns(fn: Callable[[], object], repeat: int = 50, warmup: int = 5, inner: int = 1) -> float:
    """Median wall time of ``fn()`` in nanoseconds.

    Parameters
    ----------
    fn
        Zero-argument callable.
    repeat
        Number of timed samples.
    warmup
        Untimed calls first (JIT, caches).
    inner
        Calls per sample (the sample is divided by it), for sub-microsecond work.
    """
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        for _ in range(inner):
            fn()
        samples.append((time.perf_counter_ns() - t0) / inner)
    return float(statistics.median(samples))


def per_call_ns(fn: Callable[[Any], object], args: Iterable[Any]) -> list[float]:
    """Time ``fn(a)`` once per item of ``args`` (in order); returns the times in ns.

    For stateful callees (a warm-started solver), where each call must see the
    next item of a sequence exactly once.
    """
    out = []
    for a in args:
        t0 = time.perf_counter_ns()
        fn(a)
        out.append(float(time.perf_counter_ns() - t0))
    return out
