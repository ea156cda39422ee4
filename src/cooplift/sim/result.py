"""The one result object of a simulation run."""

from __future__ import annotations

import enum
import importlib
import json
import math
import os
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from cooplift._files import write_atomic
from cooplift.protocols import FloatArray
from cooplift.requirements import Verdict
from cooplift.sim.outdir import atomic_directory
from cooplift.status import ExitStatus

if TYPE_CHECKING:
    from cooplift.sim.metrics import RunStats

__all__ = [
    "ARRAYS",
    "TIMESERIES_FORMATS",
    "ExitStatus",
    "SimulationResult",
    "Verdict",
    "atomic_directory",
    "publish",
    "write_json_atomic",
]


#: The result's logged arrays (fields of :class:`SimulationResult`), in the order the loops
#: fill them: the one list every engine, the streaming statistics and thinning read.
ARRAYS = (
    "time",
    "states",
    "reference_position",
    "reference_velocity",
    "task",
    "task_reference",
    "input_commanded",
    "input_applied",
    "saturated",
    "input_lower",
    "input_upper",
)

#: Time-series file formats of :func:`cooplift.sim.output.save_result` (the first is the default):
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
        arrays = {name: getattr(self, name)[sl] for name in ARRAYS}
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

    # ------------------------------------------------ deprecated: files and figures
    # The result type neither writes nor draws itself (cooplift.sim.output and
    # cooplift.sim.plots do; an import-linter contract forbids this module
    # importing the figure code).  These forwards keep old code working: each
    # warns and calls the function named, looked up when called.
    def save(self, directory: str | os.PathLike[str], **kwargs: Any) -> Path:
        """Deprecated: :func:`cooplift.sim.output.save_result` (same arguments)."""
        return _forward("save", "cooplift.sim.output", "save_result")(self, directory, **kwargs)

    def write_into(self, directory: Path, **kwargs: Any) -> None:
        """Deprecated: :func:`cooplift.sim.output.write_result` (same arguments)."""
        _forward("write_into", "cooplift.sim.output", "write_result")(self, directory, **kwargs)

    def write_csv(self, path: str | os.PathLike[str]) -> Path:
        """Deprecated: :func:`cooplift.sim.output.write_csv`."""
        return _forward("write_csv", "cooplift.sim.output", "write_csv")(self, path)

    def write_npz(self, path: str | os.PathLike[str]) -> Path:
        """Deprecated: :func:`cooplift.sim.output.write_npz`."""
        return _forward("write_npz", "cooplift.sim.output", "write_npz")(self, path)

    def write_parquet(self, path: str | os.PathLike[str]) -> Path:
        """Deprecated: :func:`cooplift.sim.output.write_parquet`."""
        return _forward("write_parquet", "cooplift.sim.output", "write_parquet")(self, path)

    def plot(self, directory: str | os.PathLike[str], **kwargs: Any) -> list[Path]:
        """Deprecated: :func:`cooplift.sim.plots.plot_run` (same arguments)."""
        return _forward("plot", "cooplift.sim.plots", "plot_run")(self, directory, **kwargs)


def _forward(method: str, module: str, function: str) -> Callable[..., Any]:
    """``module.function``, after a :class:`DeprecationWarning` naming it for ``method``."""
    warnings.warn(
        f"SimulationResult.{method} is deprecated; use {module}.{function}(result, ...)",
        DeprecationWarning,
        stacklevel=3,
    )
    return cast(Callable[..., Any], getattr(importlib.import_module(module), function))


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
