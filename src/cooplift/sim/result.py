"""The one result object of a simulation run."""

from __future__ import annotations

import csv
import enum
import io
import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from cooplift._files import write_atomic
from cooplift.protocols import FloatArray
from cooplift.requirements import Verdict
from cooplift.sim.outdir import atomic_directory
from cooplift.status import ExitStatus

if TYPE_CHECKING:
    from cooplift.sim.metrics import RunStats

__all__ = [
    "TIMESERIES_FORMATS",
    "ExitStatus",
    "SimulationResult",
    "Verdict",
    "atomic_directory",
    "publish",
    "write_json_atomic",
]


#: Time-series file formats of :meth:`SimulationResult.save` (the first is the default):
#: ``npz`` (NumPy, exact, fastest), ``parquet`` (columnar, pandas/pyarrow read it; needs
#: the ``parquet`` extra), ``csv`` (text, exact with 17 digits, slow and large), ``none``.
TIMESERIES_FORMATS = ("npz", "parquet", "csv", "none")


def _norms(a: FloatArray) -> FloatArray:
    return np.sqrt(np.sum(a * a, axis=1)) if a.size else np.zeros(a.shape[0])


@dataclass
class SimulationResult:
    """Time series, metrics and exit status of one closed-loop run.

    All arrays have one row per logged control instant.  Units: time in s,
    states and references in the plant's units (``state_names`` carry them),
    inputs in N m (arms) or the plant's input units, task outputs in m.

    Attributes
    ----------
    time
        Sample times, shape ``(N,)`` [s].
    states
        Plant state at each sample, ``(N, n)``.
    reference_position, reference_velocity
        Desired generalised coordinates and rates, ``(N, q)``.
    task, task_reference
        Task-space output and its desired value, ``(N, k)`` [m].
    input_commanded, input_applied
        Controller command and actuator output, ``(N, m)``.
    saturated
        Per-input flag, True when the actuator changed the command, ``(N, m)``.
    input_lower, input_upper
        Actuator limits at each sample (torque-speed envelope), ``(N, m)``.
    extras
        Named diagnostic series from the controller and plant, ``(N, j)`` each.
    status, status_time, message
        How and when the run ended.
    metadata
        Free-form description (scenario, controller, seed, payload ...).
    """

    time: FloatArray
    states: FloatArray
    reference_position: FloatArray
    reference_velocity: FloatArray
    task: FloatArray
    task_reference: FloatArray
    input_commanded: FloatArray
    input_applied: FloatArray
    saturated: np.ndarray
    input_lower: FloatArray
    input_upper: FloatArray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    task_names: tuple[str, ...]
    input_groups: Mapping[str, slice]
    task_groups: Mapping[str, slice]
    extras: dict[str, FloatArray] = field(default_factory=dict)
    status: ExitStatus = ExitStatus.COMPLETED
    status_time: float = math.nan
    message: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)
    extra_metrics: dict[str, Any] = field(default_factory=dict)
    verdict: Verdict | None = None
    """Set by :meth:`cooplift.scenarios.ScenarioBase.run` from the scenario's requirements."""
    log_every: int = 1
    """Stride of the saved time series (``sim.log_every``); the arrays hold every sample."""
    stats: RunStats | None = field(default=None, repr=False, compare=False)
    """Metrics and margins computed as the run went (:class:`~cooplift.sim.metrics.RunStats`),
    for a run that kept no time series (``series_kept`` False)."""
    series_kept: bool = True
    """False when the run kept no time series (its arrays are empty, ``stats`` holds
    its metrics and margins): nothing to save as a time series or to draw."""

    #: Figures draw at most about this many points per line (longer series are thinned).
    MAX_PLOT_POINTS: ClassVar[int] = 20_000

    # ------------------------------------------------------------------ metrics
    @property
    def partial(self) -> bool:
        """True when the run did not reach its final time."""
        return not self.status.ok

    @property
    def task_error(self) -> FloatArray:
        """Task-space error ``task - task_reference``, ``(N, k)`` [m]."""
        return self.task - self.task_reference

    def error_norm(self, group: str | None = None) -> FloatArray:
        """Euclidean task error per sample for one task group (all if None) [m]."""
        e = self.task_error
        if group is not None:
            e = e[:, self.task_groups[group]]
        return _norms(e)

    def input_norm(self, group: str | None = None, *, applied: bool = True) -> FloatArray:
        """Euclidean norm of the (applied) input per sample for one input group."""
        u = self.input_applied if applied else self.input_commanded
        if group is not None:
            u = u[:, self.input_groups[group]]
        return _norms(u)

    def run_stats(self) -> RunStats:
        """The run's :class:`~cooplift.sim.metrics.RunStats`: streamed, or from the arrays.

        A result that kept its series computes them from its arrays (fed as one
        block); one that did not returns those computed while it ran.  The two
        are equal exactly (the tests check it).
        """
        if not self.series_kept:
            if self.stats is None:
                raise ValueError("a result without its series must carry its stats")
            return self.stats
        from cooplift.sim.metrics import RunStats

        st = RunStats(self)
        st.feed(self)
        return st

    def group_metrics(self) -> dict[str, dict[str, float]]:
        """Per-group metrics.

        Task groups give ``max_error_m`` and ``rms_error_m``; input groups give
        ``max_input_norm`` (applied input) and ``saturated_fraction`` (fraction
        of samples at which any input of the group was saturated).
        """
        return self.run_stats().group_metrics()

    def saturation_events(self) -> dict[str, int]:
        """Number of times each input entered saturation (rising edges of ``saturated``)."""
        return self.run_stats().saturation_events()

    @property
    def metrics(self) -> dict[str, Any]:
        """All metrics as a JSON-serialisable dictionary.

        ``rms_error_m`` is ``sqrt(sum / samples)`` with the sum of the squared
        error norms rounded once (:class:`~cooplift.sim.metrics.ExactSum`), so a
        run that streamed its metrics gives the same numbers as one that kept
        every sample.
        """
        m: dict[str, Any] = {
            "status": self.status.value,
            "verdict": None if self.verdict is None else self.verdict.value,
            "verdict_reasons": [] if self.verdict is None else list(self.verdict.reasons),
            "partial": self.partial,
            "status_time_s": None if math.isnan(self.status_time) else self.status_time,
            "message": self.message,
            **self.run_stats().metrics(),
        }
        m.update(self.extra_metrics)
        if self.verdict is not None:
            m["requirements"] = dict(self.verdict.requirements)
        return m

    # ------------------------------------------------------------------ export
    def thinned(self, every: int) -> SimulationResult:
        """A copy keeping every ``every``-th sample (rows 0, every, 2 every, ...).

        For saving and drawing only: the metrics of the copy are those of the
        thinned series, so compute metrics on the full result.
        """
        if every <= 1:
            return self
        import dataclasses

        sl = slice(None, None, every)
        arrays = {
            name: getattr(self, name)[sl]
            for name in (
                "time", "states", "reference_position", "reference_velocity", "task",
                "task_reference", "input_commanded", "input_applied", "saturated",
                "input_lower", "input_upper",
            )
        }  # fmt: skip
        extras = {k: np.asarray(v)[sl] for k, v in self.extras.items()}
        return dataclasses.replace(self, **arrays, extras=extras, log_every=1)

    def columns(self, every: int | None = None) -> dict[str, FloatArray]:
        """Flat named columns (``name [unit]`` -> 1-D array), in a stable order.

        ``every`` thins the rows (default :attr:`log_every`, what a saved result keeps).
        """
        every = self.log_every if every is None else every
        if every > 1:
            return self.thinned(every).columns(1)
        cols: dict[str, FloatArray] = {"t [s]": self.time}
        for i, n in enumerate(self.state_names):
            cols[n] = self.states[:, i]
        q = self.reference_position.shape[1]
        for i in range(q):
            cols[f"ref_pos_{i}"] = self.reference_position[:, i]
            cols[f"ref_vel_{i}"] = self.reference_velocity[:, i]
        for i, n in enumerate(self.task_names):
            cols[n] = self.task[:, i]
            cols[f"{n} desired"] = self.task_reference[:, i]
        for i, n in enumerate(self.input_names):
            cols[f"{n} commanded"] = self.input_commanded[:, i]
            cols[f"{n} applied"] = self.input_applied[:, i]
            cols[f"{n} lower"] = self.input_lower[:, i]
            cols[f"{n} upper"] = self.input_upper[:, i]
            cols[f"{n} saturated"] = self.saturated[:, i].astype(float)
        for key, arr in self.extras.items():
            a = np.asarray(arr)
            if a.ndim == 1:
                cols[key] = a
            else:
                for j in range(a.shape[1]):
                    cols[f"{key}_{j}"] = a[:, j]
        return cols

    def to_pandas(self):  # -> pandas.DataFrame
        """Every sample as a :class:`pandas.DataFrame` indexed by time (needs pandas)."""
        import pandas as pd

        cols = self.columns(1)
        t = cols.pop("t [s]")
        return pd.DataFrame(cols, index=pd.Index(t, name="t [s]"))

    def write_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the time series to a CSV file (atomically)."""
        path = Path(path)
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])

        def write(fh) -> None:
            text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
            csv.writer(text, lineterminator="\n").writerow(names)
            # %.17g round-trips every float64 exactly
            np.savetxt(text, data, fmt="%.17g", delimiter=",")
            text.flush()
            text.detach()

        return write_atomic(path, write)

    def plot(
        self, directory: str | os.PathLike[str], *, prefix: str = "", workers: int | None = None
    ) -> list[Path]:
        """Write the standard figures as PNG files into ``directory``; return their paths.

        The series drawn keep every :attr:`log_every`-th sample, and are thinned
        further to at most about :attr:`MAX_PLOT_POINTS` points per line.
        ``workers``: see :func:`cooplift.sim.plots.plot_result` (default: two
        processes where it is safe to fork).
        """
        from cooplift.sim.plots import plot_result

        n = int(self.time.size)
        every = max(self.log_every, -(-n // self.MAX_PLOT_POINTS) if n else 1)
        return plot_result(self.thinned(every), Path(directory), prefix=prefix, workers=workers)

    def write_npz(self, path: str | os.PathLike[str]) -> Path:
        """Write the time series to a compressed-free ``.npz`` (atomically).

        Keys are the column names of :meth:`columns`; ``numpy.load`` reads it
        back exactly, much faster than CSV for long runs.
        """
        path = Path(path)
        cols: dict[str, Any] = {k: np.asarray(v) for k, v in self.columns().items()}
        return write_atomic(path, lambda fh: np.savez(fh, **cols))

    def write_parquet(self, path: str | os.PathLike[str]) -> Path:
        """Write the time series to a Parquet file (atomically; needs ``pyarrow``).

        One float64 column per name of :meth:`columns`, uncompressed;
        ``pandas.read_parquet`` or ``pyarrow.parquet.read_table`` read it back
        exactly.
        """
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            from cooplift.errors import ConfigError

            raise ConfigError(
                "timeseries",
                "npz, csv or none (parquet needs pyarrow: pip install 'cooplift[parquet]')",
                "parquet",
            ) from None
        path = Path(path)
        cols = self.columns()
        table = pa.table({k: np.asarray(v, dtype=float) for k, v in cols.items()})
        return write_atomic(path, lambda fh: pq.write_table(table, fh, compression="none"))

    def save(
        self,
        directory: str | os.PathLike[str],
        *,
        plots: bool = True,
        overwrite: bool = True,
        timeseries: str = "npz",
        also: Callable[[Path], object] | None = None,
    ) -> Path:
        """Write ``metrics.json``, the time series and (optionally) PNG figures.

        Parameters
        ----------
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

        Notes
        -----
        The files are written into a staging directory that is published at the
        end, so an interrupted save leaves the earlier content as it was.  A
        partial run is saved too, with ``"partial": true`` in ``metrics.json``.
        """
        if timeseries not in TIMESERIES_FORMATS:
            from cooplift.errors import ConfigError

            raise ConfigError("timeseries", ", ".join(map(repr, TIMESERIES_FORMATS)), timeseries)
        self._check_series(timeseries, plots)
        with atomic_directory(directory, overwrite=overwrite, kind="run") as tmp:
            self.write_into(tmp, plots=plots, timeseries=timeseries)
            if also is not None:
                also(tmp)
        return Path(directory)

    def _check_series(self, timeseries: str, plots: bool) -> None:
        if not self.series_kept and (timeseries != "none" or plots):
            from cooplift.errors import ConfigError

            raise ConfigError(
                "timeseries",
                "'none' and no plots (this run kept no time series, only its metrics)",
                timeseries if timeseries != "none" else "plots",
            )

    def write_into(self, directory: Path, *, plots: bool = True, timeseries: str = "npz") -> None:
        """Write the result files into an existing directory (no atomicity)."""
        self._check_series(timeseries, plots)
        meta = {"metadata": _jsonable(self.metadata), **self.metrics}
        if self.log_every > 1:  # the saved series is thinned; the metrics above are not
            meta["log_every"] = self.log_every
            meta["logged_samples"] = len(range(0, meta["samples"], self.log_every))
        write_json_atomic(directory / "metrics.json", meta)
        if timeseries == "csv":
            self.write_csv(directory / "timeseries.csv")
        elif timeseries == "npz":
            self.write_npz(directory / "timeseries.npz")
        elif timeseries == "parquet":
            self.write_parquet(directory / "timeseries.parquet")
        if timeseries != "none":
            from cooplift.sim.load import write_layout  # what cooplift.load_result needs

            write_layout(self, directory)
        if plots:
            self.plot(directory)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def publish(
    tmp: str | os.PathLike[str], path: str | os.PathLike[str], *, directory: bool = False
) -> None:
    """Give a temporary file or directory ordinary permissions and rename it to ``path``.

    ``mkstemp``/``mkdtemp`` create private (0600/0700) entries; results are
    meant to be shared like any file the user writes, so the umask decides.
    """
    os.chmod(tmp, (0o777 if directory else 0o666) & ~_umask())
    os.replace(tmp, path)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as JSON to ``path`` via a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, json.dumps(_jsonable(data), indent=2) + "\n")
