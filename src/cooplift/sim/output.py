"""Writing a :class:`~cooplift.sim.result.SimulationResult` to files.

The result type holds a run's series and computes its metrics; this module
writes them: ``metrics.json``, the time series (:data:`TIMESERIES_FORMATS`),
the layout :func:`cooplift.load_result` reads back (:mod:`cooplift.sim.load`)
and, on request, the standard figures (:func:`cooplift.sim.plots.plot_run`).

:func:`save_result` writes a whole result directory atomically;
:func:`write_result` writes the same files into an existing directory;
:func:`write_npz`, :func:`write_parquet` and :func:`write_csv` write one time
series file.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np

from cooplift._files import write_atomic
from cooplift.errors import ConfigError
from cooplift.sim.outdir import atomic_directory
from cooplift.sim.result import (
    TIMESERIES_FORMATS,
    SimulationResult,
    _jsonable,
    write_json_atomic,
)

__all__ = [
    "TIMESERIES_FORMATS",
    "save_result",
    "write_csv",
    "write_npz",
    "write_parquet",
    "write_result",
]


def write_csv(res: SimulationResult, path: str | os.PathLike[str]) -> Path:
    """Write the time series (:meth:`SimulationResult.columns`) to a CSV file, atomically.

    One header row of column names, then one row per saved sample, each value
    with 17 significant digits (which round-trips every float64 exactly).
    """
    cols = res.columns()
    names = list(cols)
    data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])

    def write(fh: IO[bytes]) -> None:
        text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        csv.writer(text, lineterminator="\n").writerow(names)
        np.savetxt(text, data, fmt="%.17g", delimiter=",")
        text.flush()
        text.detach()

    return write_atomic(Path(path), write)


def write_npz(res: SimulationResult, path: str | os.PathLike[str]) -> Path:
    """Write the time series to an uncompressed ``.npz``, atomically.

    Keys are the column names of :meth:`SimulationResult.columns`;
    ``numpy.load`` reads it back exactly, much faster than CSV for long runs.
    """
    cols = {k: np.asarray(v) for k, v in res.columns().items()}
    return write_atomic(Path(path), lambda fh: np.savez(fh, allow_pickle=False, **cols))


def write_parquet(res: SimulationResult, path: str | os.PathLike[str]) -> Path:
    """Write the time series to a Parquet file, atomically (needs ``pyarrow``).

    One float64 column per name of :meth:`SimulationResult.columns`,
    uncompressed; ``pandas.read_parquet`` or ``pyarrow.parquet.read_table``
    read it back exactly.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ConfigError(
            "timeseries",
            "npz, csv or none (parquet needs pyarrow: pip install 'cooplift[parquet]')",
            "parquet",
        ) from None
    cols = res.columns()
    table = pa.table({k: np.asarray(v, dtype=float) for k, v in cols.items()})
    return write_atomic(Path(path), lambda fh: pq.write_table(table, fh, compression="none"))


def _check(res: SimulationResult, timeseries: str, plots: bool) -> None:
    if timeseries not in TIMESERIES_FORMATS:
        raise ConfigError("timeseries", ", ".join(map(repr, TIMESERIES_FORMATS)), timeseries)
    if not res.series_kept and (timeseries != "none" or plots):
        raise ConfigError(
            "timeseries",
            "'none' and no plots (this run kept no time series, only its metrics)",
            timeseries if timeseries != "none" else "plots",
        )


def write_result(
    res: SimulationResult, directory: Path, *, plots: bool = True, timeseries: str = "npz"
) -> None:
    """Write the result files into an existing directory (each file atomic, not the set).

    ``metrics.json`` (the run's metadata and :attr:`SimulationResult.metrics`),
    the time series in ``timeseries`` format with its layout (what
    :func:`cooplift.load_result` needs), and with ``plots`` the standard
    figures (:func:`cooplift.sim.plots.plot_run`).
    """
    _check(res, timeseries, plots)
    directory = Path(directory)
    meta = {"metadata": _jsonable(res.metadata), **res.metrics}
    if res.log_every > 1:  # the saved series is thinned; the metrics above are not
        meta["log_every"] = res.log_every
        meta["logged_samples"] = len(range(0, meta["samples"], res.log_every))
    write_json_atomic(directory / "metrics.json", meta)
    if timeseries != "none":
        if timeseries == "npz":
            write_npz(res, directory / "timeseries.npz")
        elif timeseries == "parquet":
            write_parquet(res, directory / "timeseries.parquet")
        else:
            write_csv(res, directory / "timeseries.csv")
        from cooplift.sim.load import write_layout

        write_layout(res, directory)
    if plots:
        from cooplift.sim.plots import plot_run

        plot_run(res, directory)


def save_result(
    res: SimulationResult,
    directory: str | os.PathLike[str],
    *,
    plots: bool = True,
    overwrite: bool = True,
    timeseries: str = "npz",
    also: Callable[[Path], object] | None = None,
) -> Path:
    """Write ``metrics.json``, the time series and (optionally) PNG figures into ``directory``.

    Parameters
    ----------
    res
        The run.
    directory
        Target directory: created if missing; an empty directory or an earlier
        cooplift result (see :mod:`cooplift.sim.outdir`) is accepted, anything
        else is refused with a :class:`~cooplift.errors.ConfigError`.
    plots
        Write the standard PNG figures.
    overwrite
        Update an earlier result (only once the new one is complete); only the
        files cooplift wrote there are replaced.
    timeseries
        ``"npz"`` (``timeseries.npz``, default: binary and exact, the fastest),
        ``"parquet"`` (``timeseries.parquet``, columnar, needs pyarrow),
        ``"csv"`` (``timeseries.csv``: text, large and slow for long runs) or
        ``"none"`` (see :data:`TIMESERIES_FORMATS`).
    also
        Called with the staging directory to add files to the same result
        (``cooplift run`` adds ``scenario.toml`` and the animation).

    Returns
    -------
    Path
        ``directory``.

    Notes
    -----
    With a figure process started early (:func:`cooplift.sim.plots.prestarted`,
    as ``cooplift run`` does), the figures are sent to it first and drawn
    while the other files are written.  The files are written into a staging
    directory that is published at the end (once every figure is complete),
    so an interrupted save leaves the earlier content as it was.  A partial run
    is saved too, with ``"partial": true`` in ``metrics.json``.
    """
    _check(res, timeseries, plots)
    with atomic_directory(directory, overwrite=overwrite, kind="run") as tmp:
        pending = None
        if plots:  # first: a figure process started early draws them while the rest is written
            from cooplift.sim.plots import begin_plot_run

            pending = begin_plot_run(res, tmp)
        try:
            write_result(res, tmp, plots=False, timeseries=timeseries)
            if also is not None:
                also(tmp)
        except BaseException:
            if pending is not None:
                pending.cancel()
            raise
        if pending is not None:
            pending.finish()
    return Path(directory)
