"""Load a run directory written by :func:`cooplift.sim.output.save_result` back into a result.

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
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cooplift._files import loads_json, open_regular, path_problem, read_regular, write_atomic
from cooplift.errors import ResultError
from cooplift.sim.result import ExitStatus, SimulationResult, write_json_atomic

__all__ = [
    "LAYOUT_FILE",
    "LAYOUT_VERSION",
    "SCENARIO_FILE",
    "check_layout",
    "check_metrics",
    "layout_of",
    "load_result",
    "read_result_json",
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

    ``cooplift report`` rebuilds the run's geometry (arms, vehicles) from it
    when the scenario names no plugin (a plugin's module is never imported to
    read a result: :func:`write_replay` keeps what the replay needs instead).
    """
    return write_atomic(Path(directory) / SCENARIO_FILE, scenario.to_toml())


#: Largest ``metrics.json``, ``layout.json`` or ``replay.json`` read [bytes].
MAX_JSON_BYTES = 64 * 2**20
#: Largest time-series file read [bytes] (and most bytes its arrays may unpack to).
MAX_SERIES_BYTES = 16 * 2**30
#: Most columns (and most names in one list of the layout) a result may have.
MAX_COLUMNS = 100_000
_SERIES = ("timeseries.npz", "timeseries.parquet", "timeseries.csv")


def _failing(path: Path, entry: str = ""):
    """``fail(expected)`` for the reading helpers: a :class:`ResultError` naming the file."""
    where = f"{path}{':' if entry else ''}{entry}"
    return lambda expected: ResultError(where, expected)


def read_result_json(path: Path, *, limit: int = MAX_JSON_BYTES) -> dict[str, Any]:
    """A JSON object read from a result's file: regular, bounded, nested at most 64 deep.

    The file must be the folder's own: a symbolic link (which could point at any
    file of the reader's, to be shown in a report they share) is refused.

    A missing file names the directory; every other defect is a
    :class:`ResultError` naming the file.
    """
    if not os.path.lexists(path):
        raise ResultError("DIR", f"a run directory with {path.name}", str(path.parent))
    fail = _failing(path)
    doc = loads_json(read_regular(path, limit=limit, fail=fail, follow=False), fail=fail)
    if not isinstance(doc, dict):
        raise fail(f"a JSON object, not {_json_type(doc)}")
    return doc


def _json_type(v: Any) -> str:
    if v is None:
        return "null"
    return {
        bool: "a boolean",
        int: "a number",
        float: "a number",
        str: "a string",
        list: "an array",
    }.get(type(v), "an object")


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


#: The keys of metrics.json that cooplift reads back, and what each must be.
_META_TYPES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "status": (lambda v: isinstance(v, str), "a run status (a string)"),
    "status_time_s": (lambda v: v is None or _is_number(v), "a number of seconds or null"),
    "message": (lambda v: isinstance(v, str), "a string"),
    "partial": (lambda v: isinstance(v, bool), "true or false"),
    "metadata": (lambda v: v is None or isinstance(v, dict), "an object"),
    "verdict": (lambda v: v in (None, "pass", "fail"), '"pass", "fail" or null'),
    "verdict_reasons": (
        lambda v: v is None or (isinstance(v, list) and all(isinstance(r, str) for r in v)),
        "an array of strings",
    ),
    "requirements": (lambda v: v is None or isinstance(v, dict), "an object"),
    "log_every": (
        lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1,
        "an integer >= 1",
    ),
    "samples": (
        lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
        "an integer >= 0",
    ),
    "groups": (
        lambda v: isinstance(v, dict) and all(isinstance(g, dict) for g in v.values()),
        "an object of one object per group",
    ),
}


#: The numbers of each group that the report tabulates.
_GROUP_NUMBERS = ("max_error_m", "rms_error_m", "max_input_norm", "saturated_fraction")


def check_metrics(meta: Mapping[str, Any], path: Path) -> None:
    """Refuse a ``metrics.json`` whose keys cooplift reads have the wrong types."""
    for key, (ok, expected) in _META_TYPES.items():
        if key in meta and not ok(meta[key]):
            raise ResultError(f"{path}:{key}", expected, meta[key])
    for name, g in (meta.get("groups") or {}).items():
        for k in _GROUP_NUMBERS:
            v = g.get(k)
            if not (v is None or _is_number(v)):
                raise ResultError(f"{path}:groups.{name}.{k}", "a number or null", v)
    if "status" in meta:
        try:
            ExitStatus(meta["status"])
        except ValueError:
            known = ", ".join(s.value for s in ExitStatus)
            raise ResultError(f"{path}:status", f"a run status ({known})", meta["status"]) from None


_LAYOUT_KEYS = (
    "layout_version",
    "state_names",
    "input_names",
    "task_names",
    "reference_size",
    "input_groups",
    "task_groups",
    "extras",
    "extra_metrics",
)


def _count(v: Any, most: int = MAX_COLUMNS) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= most


def check_layout(layout: Mapping[str, Any], path: Path) -> None:
    """Refuse a ``layout.json`` of unknown keys, wrong types or impossible sizes."""

    def bad(key: str, expected: str, got: Any = ...) -> ResultError:
        return ResultError(f"{path}:{key}", expected, got)

    if layout.get("layout_version") != LAYOUT_VERSION:
        raise bad("layout_version", str(LAYOUT_VERSION), layout.get("layout_version"))
    for key in layout:
        if key not in _LAYOUT_KEYS:
            raise bad(key, f"no such key (a layout has {', '.join(_LAYOUT_KEYS)})")
    for key in _LAYOUT_KEYS:
        if key not in layout:
            raise bad(key, "a key of every layout (it is missing)")
    for key in ("state_names", "input_names", "task_names", "extra_metrics"):
        v = layout[key]
        if not (isinstance(v, list) and len(v) <= MAX_COLUMNS):
            raise bad(key, f"an array of at most {MAX_COLUMNS:,} names", v)
        for i, name in enumerate(v):
            if not isinstance(name, str):
                raise bad(f"{key}[{i}]", "a name (a string)", name)
    if not _count(layout["reference_size"]):
        raise bad("reference_size", f"an integer in [0, {MAX_COLUMNS:,}]", layout["reference_size"])
    for key, names in (("input_groups", "input_names"), ("task_groups", "task_names")):
        groups = layout[key]
        if not isinstance(groups, dict):
            raise bad(key, "an object of [start, stop] per group", groups)
        n = len(layout[names])
        for g, sl in groups.items():
            if not (
                isinstance(sl, list)
                and len(sl) == 2
                and _count(sl[0], n)
                and _count(sl[1], n)
                and sl[0] <= sl[1]
            ):
                raise bad(
                    f"{key}.{g}", f"[start, stop], integers with 0 <= start <= stop <= {n}", sl
                )
    extras = layout["extras"]
    if not isinstance(extras, dict):
        raise bad("extras", "an object of null or a column count per extra", extras)
    for k, width in extras.items():
        if not (width is None or (_count(width) and width >= 1)):
            raise bad(f"extras.{k}", f"null or an integer in [1, {MAX_COLUMNS:,}]", width)


def _check_column(name: str, a: np.ndarray, where: str) -> np.ndarray:
    if a.ndim != 1:
        raise ResultError(f"{where}:{name}", f"a column of one value per sample (shape {a.shape})")
    if a.dtype.kind not in "biuf":
        raise ResultError(f"{where}:{name}", f"a column of numbers (it holds {a.dtype})")
    return a


def _npz_columns(path: Path) -> dict[str, np.ndarray]:
    import zipfile
    import zlib

    fail = _failing(path)
    with open_regular(path, limit=MAX_SERIES_BYTES, fail=fail, follow=False) as fh:
        try:
            with zipfile.ZipFile(fh) as zf:
                infos = zf.infolist()
                if len(infos) > 2 * MAX_COLUMNS:
                    raise fail(f"at most {2 * MAX_COLUMNS:,} arrays")
                unpacked = sum(i.file_size for i in infos)
                if unpacked > MAX_SERIES_BYTES:
                    raise fail(f"arrays of at most {MAX_SERIES_BYTES // 2**30} GiB in all")
                out = {}
                for info in infos:  # each array: its header checked before it is allocated
                    name, a = _npy_member(zf, info, fail)
                    if name in out:
                        raise fail(f"each array once ({name!r} is given twice)")
                    out[name] = _check_column(name, a, str(path))
                return out
        except ResultError:
            raise
        except (
            OSError,
            ValueError,
            EOFError,
            KeyError,
            zipfile.BadZipFile,
            zlib.error,
            NotImplementedError,
            MemoryError,
        ) as err:
            why = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise fail(f"a readable .npz file ({why[:200]})") from None


def _npy_member(zf, info, fail) -> tuple[str, np.ndarray]:
    """One ``.npy`` member of an archive, read once; its header is checked before any
    allocation (a header claiming more bytes than the member holds, or Python objects,
    which only unpickling could read, is refused), and its CRC when it is read."""
    from numpy.lib import format as npy

    name = info.filename.removesuffix(".npy")
    with zf.open(info) as m:
        version = npy.read_magic(m)
        read = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
        shape, fortran, dtype = read(m, max_header_size=10_000)
        if dtype.hasobject:
            raise fail(f"arrays of numbers ({name!r} holds Python objects)")
        need = math.prod(shape) * dtype.itemsize
        if need > info.file_size:
            raise fail(
                f"arrays as large as their headers say ({name!r} claims shape {shape}, "
                f"{need:,} bytes, in {info.file_size:,})"
            )
        buf = bytearray(need)
        got = m.readinto(buf)
        if got != need or m.read(1):  # reading to the end also checks the member's CRC
            raise fail(
                f"arrays as large as their headers say ({name!r} holds other than "
                f"{need:,} bytes of data)"
            )
    a = np.frombuffer(buf, dtype=dtype)
    return name, a.reshape(shape[::-1]).T if fortran else a.reshape(shape)


def _parquet_columns(path: Path) -> dict[str, np.ndarray]:
    fail = _failing(path)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise fail("pyarrow to read it (pip install 'cooplift[parquet]')") from None
    with open_regular(path, limit=MAX_SERIES_BYTES, fail=fail, follow=False) as fh:
        try:
            table = pq.read_table(fh)
            names = table.column_names
            if len(set(names)) != len(names):
                raise fail("each column once")
            return {n: _check_column(n, table.column(n).to_numpy(), str(path)) for n in names}
        except ResultError:
            raise
        except (OSError, ValueError, MemoryError, pa.ArrowException) as err:
            why = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise fail(f"a readable Parquet file ({why[:200]})") from None


def _csv_columns(path: Path) -> dict[str, np.ndarray]:
    import io

    fail = _failing(path)
    with open_regular(path, limit=MAX_SERIES_BYTES, fail=fail, follow=False) as raw:
        fh = io.TextIOWrapper(raw, encoding="utf-8", newline="")
        try:
            header = next(csv.reader(fh))
            data = np.loadtxt(fh, delimiter=",", dtype=float, ndmin=2)
        except StopIteration:
            raise fail("a time-series CSV with a header row") from None
        except (OSError, ValueError, UnicodeDecodeError, csv.Error, MemoryError) as err:
            why = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise fail(f"a readable time-series CSV ({why[:200]})") from None
    if len(set(header)) != len(header):
        raise fail("each column once in the header")
    if data.size == 0:
        data = np.zeros((0, len(header)))
    if data.shape[1] != len(header):
        raise fail(f"{len(header)} values per row, as in the header (a row has {data.shape[1]})")
    return {name: data[:, i].copy() for i, name in enumerate(header)}


def _read_columns(directory: Path) -> tuple[dict[str, np.ndarray], Path]:
    for name, read in zip(_SERIES, (_npz_columns, _parquet_columns, _csv_columns)):
        path = directory / name
        if os.path.lexists(path):
            return read(path), path
    raise ResultError(
        "DIR",
        "a run directory with timeseries.npz, timeseries.parquet or timeseries.csv",
        str(directory),
    )


def load_result(directory: str | os.PathLike[str]) -> SimulationResult:
    """The :class:`SimulationResult` saved in a run directory.

    Reading runs no code: no plugin module named in the result is imported.

    Parameters
    ----------
    directory
        A directory written by :func:`cooplift.sim.output.save_result` or ``cooplift run``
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
    ResultError
        (a :class:`~cooplift.errors.ConfigError`) when a file is missing, is not
        a regular file, is larger than its limit (:data:`MAX_JSON_BYTES`,
        :data:`MAX_SERIES_BYTES`), is damaged (a truncated or corrupt archive,
        JSON nested too deep or with a key twice), holds values of the wrong
        types (a column of text, a two-dimensional column, a layout whose
        groups are not index ranges), or does not match the layout.  The
        message names the file and what is wrong; no other exception escapes
        for a damaged result.
    """
    from cooplift import _arguments as check

    check.path("directory", directory)
    d = Path(directory)
    try:
        is_dir = d.is_dir()
    except OSError as err:
        raise ResultError("DIR", path_problem(err), str(d)) from None
    if not is_dir:
        raise ResultError("DIR", "an existing run directory", str(d))
    mpath = d / "metrics.json"
    meta = read_result_json(mpath)
    check_metrics(meta, mpath)
    lpath = d / LAYOUT_FILE
    layout = read_result_json(lpath)
    check_layout(layout, lpath)
    cols, where = _read_columns(d)

    def col(name: str) -> np.ndarray:
        try:
            a = cols[name]
        except KeyError:
            raise ResultError(str(where), f"a time series with the column {name!r}") from None
        if a.shape[0] != N:
            raise ResultError(f"{where}:{name}", f"{N} samples, as the time column has", a.shape[0])
        return np.asarray(a, dtype=float)

    def stack(names: list[str], rows: int) -> np.ndarray:
        if not names:
            return np.zeros((rows, 0))
        return np.column_stack([col(n) for n in names])

    if "t [s]" not in cols:
        raise ResultError(str(where), "a time series with the column 't [s]'")
    N = cols["t [s]"].shape[0]
    t = col("t [s]")
    sn, inn, tn = layout["state_names"], layout["input_names"], layout["task_names"]
    q = layout["reference_size"]
    extras: dict[str, np.ndarray] = {}
    for key, width in layout["extras"].items():
        if width is None:
            extras[key] = col(key)
        else:
            if width > len(cols):
                raise ResultError(
                    f"{lpath}:extras.{key}",
                    f"at most {len(cols)} columns (the time series has {len(cols)})",
                    width,
                )
            extras[key] = stack([f"{key}_{j}" for j in range(width)], N)
    status_time = meta.get("status_time_s")
    status = ExitStatus(meta.get("status", "completed"))
    kwargs: dict[str, Any] = {}
    if meta.get("verdict") is not None and "verdict" in _result_fields():
        # results that carry a requirements verdict (pass/fail with reasons)
        from cooplift.sim import result as result_module

        kwargs["verdict"] = result_module.Verdict(
            passed=meta["verdict"] == "pass",
            reasons=tuple(meta.get("verdict_reasons") or ()),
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
_EXACT_KEYS = (
    "duration_s",
    "samples",
    "max_error_m",
    "rms_error_m",
    "max_input_norm",
    "saturated_fraction",
    "saturation_events",
    "groups",
    "log_every",
    "logged_samples",
)


def _extra_metrics(meta: dict[str, Any], layout: dict[str, Any]) -> dict[str, Any]:
    extra = {k: meta[k] for k in layout["extra_metrics"] if k in meta}
    if int(meta.get("log_every", 1) or 1) > 1:  # thinned arrays: keep the exact metrics
        extra.update({k: meta[k] for k in _EXACT_KEYS if k in meta})
    return extra
