"""Load a run directory written by :meth:`SimulationResult.save` back into a result.

A run directory holds ``metrics.json`` (metadata, status and metrics), the
time series (``timeseries.npz``, ``.parquet`` or ``.csv``, one column per signal,
see :meth:`SimulationResult.columns`) and ``layout.json``: the names, the
group slices and the shapes of the extras, i.e. what the flat columns do not
say by themselves.  :func:`load_result` reads the three and rebuilds the same
:class:`SimulationResult`: equal arrays (CSV is written with 17 significant
digits, so every float64 comes back bit for bit), the same names, groups,
status and metrics.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from cooplift.errors import ConfigError
from cooplift.sim.result import ExitStatus, SimulationResult, write_json_atomic

__all__ = [
    "LAYOUT_FILE",
    "LAYOUT_VERSION",
    "SCENARIO_FILE",
    "layout_of",
    "load_result",
    "write_layout",
    "write_scenario",
]

LAYOUT_FILE = "layout.json"
LAYOUT_VERSION = 1
SCENARIO_FILE = "scenario.toml"


def _result_fields() -> set[str]:
    import dataclasses

    return {f.name for f in dataclasses.fields(SimulationResult)}


def layout_of(result: SimulationResult) -> dict[str, Any]:
    """What :func:`load_result` needs beyond the columns, as a JSON-ready dictionary."""

    def slices(groups) -> dict[str, list[int]]:
        return {str(k): [int(s.start or 0), int(s.stop)] for k, s in groups.items()}

    return {
        "layout_version": LAYOUT_VERSION,
        "state_names": list(result.state_names),
        "input_names": list(result.input_names),
        "task_names": list(result.task_names),
        "reference_size": int(result.reference_position.shape[1]),
        "input_groups": slices(result.input_groups),
        "task_groups": slices(result.task_groups),
        # None: a 1-D extra (one column named by its key); k: k columns key_0..key_{k-1}
        "extras": {
            k: (None if np.ndim(v) == 1 else int(np.shape(v)[1])) for k, v in result.extras.items()
        },
        "extra_metrics": sorted(result.extra_metrics),
    }


def write_layout(result: SimulationResult, directory: str | os.PathLike[str]) -> Path:
    """Write ``layout.json`` for ``result`` into ``directory`` (atomically)."""
    return write_json_atomic(Path(directory) / LAYOUT_FILE, layout_of(result))


def write_scenario(scenario, directory: str | os.PathLike[str]) -> Path:
    """Keep the scenario that was run beside its result (``scenario.toml``, atomically).

    ``cooplift report`` rebuilds the run's geometry (arms, vehicles) from it.
    """
    import tempfile

    from cooplift.sim.result import publish

    path = Path(directory) / SCENARIO_FILE
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".scenario.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(scenario.to_toml())
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError("DIR", f"a run directory with {path.name}", str(path.parent)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(str(path), f"a readable JSON file ({err})") from None
    if not isinstance(doc, dict):
        raise ConfigError(str(path), "a JSON object", type(doc).__name__)
    return doc


def _read_columns(directory: Path) -> dict[str, np.ndarray]:
    npz = directory / "timeseries.npz"
    csv_path = directory / "timeseries.csv"
    if npz.is_file():
        try:
            with np.load(npz, allow_pickle=False) as data:
                return {k: np.asarray(data[k]) for k in data.files}
        except (OSError, ValueError) as err:
            raise ConfigError(str(npz), f"a readable .npz file ({err})") from None
    parquet = directory / "timeseries.parquet"
    if parquet.is_file():
        try:
            import pyarrow.parquet as pq
        except ImportError:
            raise ConfigError(
                str(parquet), "pyarrow to read it (pip install 'cooplift[parquet]')"
            ) from None
        try:
            table = pq.read_table(parquet)
        except (OSError, ValueError) as err:
            raise ConfigError(str(parquet), f"a readable Parquet file ({err})") from None
        return {name: table.column(name).to_numpy() for name in table.column_names}
    if csv_path.is_file():
        try:
            with csv_path.open(newline="") as fh:
                header = next(csv.reader(fh))
                data = np.loadtxt(fh, delimiter=",", dtype=float, ndmin=2)
        except (OSError, StopIteration, ValueError) as err:
            raise ConfigError(str(csv_path), f"a readable time-series CSV ({err})") from None
        if data.size == 0:
            data = np.zeros((0, len(header)))
        if data.shape[1] != len(header):
            raise ConfigError(str(csv_path), f"{len(header)} values per row", data.shape[1])
        return {name: data[:, i].copy() for i, name in enumerate(header)}
    raise ConfigError(
        "DIR",
        "a run directory with timeseries.npz, timeseries.parquet or timeseries.csv",
        str(directory),
    )


def load_result(directory: str | os.PathLike[str]) -> SimulationResult:
    """The :class:`SimulationResult` saved in a run directory.

    Parameters
    ----------
    directory
        A directory written by :meth:`SimulationResult.save` or ``cooplift run``
        with a time series (``--timeseries npz``, ``parquet`` or ``csv``; the
        first of these that exists is read).

    Returns
    -------
    SimulationResult
        With the arrays, names, groups, extras, status, metadata and extra
        metrics of the saved run; ``result.metrics`` equals the saved
        ``metrics.json`` (up to JSON's spelling of tuples and NaN).

    Raises
    ------
    ConfigError
        When a file is missing, unreadable or does not match the layout.
    """
    from cooplift import _arguments as check

    check.path("directory", directory)
    d = Path(directory)
    if not d.is_dir():
        raise ConfigError("DIR", "an existing run directory", str(d))
    meta = _read_json(d / "metrics.json")
    layout = _read_json(d / LAYOUT_FILE)
    if layout.get("layout_version") != LAYOUT_VERSION:
        raise ConfigError(
            f"{d / LAYOUT_FILE}.layout_version", str(LAYOUT_VERSION), layout.get("layout_version")
        )
    cols = _read_columns(d)

    def col(name: str) -> np.ndarray:
        try:
            return np.asarray(cols[name], dtype=float)
        except KeyError:
            raise ConfigError("DIR", f"a time series with the column {name!r}", str(d)) from None

    def stack(names: list[str], rows: int) -> np.ndarray:
        if not names:
            return np.zeros((rows, 0))
        return np.column_stack([col(n) for n in names])

    t = col("t [s]")
    N = t.shape[0]
    sn = [str(s) for s in layout["state_names"]]
    inn = [str(s) for s in layout["input_names"]]
    tn = [str(s) for s in layout["task_names"]]
    q = int(layout["reference_size"])
    extras: dict[str, np.ndarray] = {}
    for key, width in layout["extras"].items():
        if width is None:
            extras[key] = col(key)
        else:
            extras[key] = stack([f"{key}_{j}" for j in range(int(width))], N)
    status_time = meta.get("status_time_s")
    try:
        status = ExitStatus(meta.get("status", "completed"))
    except ValueError:
        raise ConfigError("metrics.json.status", "a run status", meta.get("status")) from None
    kwargs: dict[str, Any] = {}
    if meta.get("verdict") is not None and "verdict" in _result_fields():
        # results that carry a requirements verdict (pass/fail with reasons)
        from cooplift.sim import result as result_module

        kwargs["verdict"] = result_module.Verdict(
            passed=meta["verdict"] == "pass",
            reasons=tuple(str(r) for r in meta.get("verdict_reasons") or ()),
            requirements=dict(meta.get("requirements") or {}),
        )
    return SimulationResult(
        **kwargs,
        time=t,
        states=stack(sn, N),
        reference_position=stack([f"ref_pos_{i}" for i in range(q)], N),
        reference_velocity=stack([f"ref_vel_{i}" for i in range(q)], N),
        task=stack(tn, N),
        task_reference=stack([f"{n} desired" for n in tn], N),
        input_commanded=stack([f"{n} commanded" for n in inn], N),
        input_applied=stack([f"{n} applied" for n in inn], N),
        saturated=stack([f"{n} saturated" for n in inn], N) != 0.0,
        input_lower=stack([f"{n} lower" for n in inn], N),
        input_upper=stack([f"{n} upper" for n in inn], N),
        state_names=tuple(sn),
        input_names=tuple(inn),
        task_names=tuple(tn),
        input_groups={k: slice(a, b) for k, (a, b) in layout["input_groups"].items()},
        task_groups={k: slice(a, b) for k, (a, b) in layout["task_groups"].items()},
        extras=extras,
        status=status,
        status_time=math.nan if status_time is None else float(status_time),
        message=str(meta.get("message", "")),
        metadata=dict(meta.get("metadata") or {}),
        extra_metrics=_extra_metrics(meta, layout),
    )


#: Metrics computed from the arrays; a run saved with ``log_every > 1`` keeps those of every
#: control sample in metrics.json, while its saved arrays are thinned.
_EXACT_KEYS = ("duration_s", "samples", "max_error_m", "rms_error_m", "max_input_norm",
               "saturated_fraction", "saturation_events", "groups", "log_every",
               "logged_samples")  # fmt: skip


def _extra_metrics(meta: dict[str, Any], layout: dict[str, Any]) -> dict[str, Any]:
    extra = {k: meta[k] for k in layout["extra_metrics"] if k in meta}
    if int(meta.get("log_every", 1) or 1) > 1:  # thinned arrays: keep the exact metrics
        extra.update({k: meta[k] for k in _EXACT_KEYS if k in meta})
    return extra
