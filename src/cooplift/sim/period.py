"""The one definition of how a control period ends: statuses, messages, buffers, results.

Every engine runs the same control period (reference, controller, actuator,
log, RK4 substeps with the input held, state checks): the Python loop
(:func:`cooplift.sim.simulate`), the composed compiled loop
(:func:`cooplift.sim.compiled.compose.run_composed`) and the Gymnasium step
(:class:`cooplift.envs.ScenarioEnv`).  What they share lives here, once:

- :func:`failure`: the status, message and failure record of an exception
  raised by a component (controller, plant, disturbance, trajectory), the user's
  own included: a typed cooplift error keeps its status (``riccati_failure``,
  ``diverged``, ``payload_tipped``, ``non_finite``, ``controller_error``); anything else, and a
  return value of the wrong type or shape, is ``component_error`` naming the
  component, its role and the time;
- :func:`early_stop`: the status and message of a loop that stopped on a state
  or command check (diverged, non-finite: the message names who returned the
  first non-finite number);
- :class:`PythonPeriod`: the period on Python components, with their returns
  checked (the Python loop and the Gymnasium step run it);
- :class:`Log` and :func:`assemble`: the log buffers of every sample and the
  :class:`~cooplift.sim.SimulationResult` built from them, with the loop's timing
  (:data:`TIMING_KEYS`) and the failure record in ``metadata``.
"""

from __future__ import annotations

import math
import sysconfig
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cooplift.errors import (
    FOUNDATIONS,
    CoopliftError,
    PayloadTipped,
    RiccatiError,
    SimulationDiverged,
    UnreachablePoseError,
)
from cooplift.protocols import Reference
from cooplift.sim.metrics import RunStats
from cooplift.sim.result import ARRAYS, SimulationResult
from cooplift.status import ExitStatus

__all__ = [
    "ARRAYS",
    "TIMING_KEYS",
    "BadReturn",
    "Log",
    "PythonPeriod",
    "PythonSlots",
    "Stop",
    "assemble",
    "component_name",
    "early_stop",
    "failure",
    "interrupted",
    "kernel_raised",
    "layout",
    "non_finite_command",
    "rk4_step",
    "timing",
    "user_frames",
]


#: Keys every run adds to ``metadata``: the wall time of the loop alone [s], the control
#: periods it ran per wall second, the simulated time per wall second, and the seconds
#: numba spent compiling during the run (not counted in the loop's time).
TIMING_KEYS = ("loop_seconds", "loop_steps_per_second", "real_time_factor", "compile_seconds")

#: Top-level packages whose frames are not the user's (cooplift and what it is built on).
_NOT_USER = FOUNDATIONS | {"cooplift", "_pytest", "pytest", "pluggy"}

#: Frames of the user's code kept in a failure record (the innermost ones).
MAX_FRAMES = 6


def component_name(obj: Any) -> str:
    """``Class (module)`` of a component, for messages."""
    cls = type(obj)
    return f"{cls.__qualname__} ({cls.__module__})"


@dataclass(frozen=True)
class Stop:
    """How a run ended early: status, time [s], one-line message and what failed.

    ``failure`` (``None`` for a state check) is the record saved in
    ``metadata["failure"]``: ``role``, ``component``, ``time_s``, ``error`` and
    ``frames`` (the user's own frames, innermost last; none of cooplift's).
    """

    status: ExitStatus
    time: float
    message: str
    failure: dict[str, Any] | None = field(default=None)


class BadReturn(Exception):
    """A component returned a value of the wrong type or shape (``what`` says which)."""

    def __init__(self, what: str) -> None:
        self.what = what
        super().__init__(what)


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else ""


def _stdlib() -> set[Path]:
    return {Path(sysconfig.get_paths()[k]).resolve() for k in ("stdlib", "platstdlib")}


def user_frames(err: BaseException, limit: int = MAX_FRAMES) -> list[str]:
    """``file:line in function: code`` of the frames of ``err`` in the user's own code.

    Frames of cooplift, of the packages it is built on and of the standard
    library are left out; at most ``limit``, the innermost last.
    """
    import linecache

    out: list[str] = []
    stdlib = None
    tb = err.__traceback__
    while tb is not None:
        frame = tb.tb_frame
        module = str(frame.f_globals.get("__name__", ""))
        name = frame.f_code.co_filename
        tb_line, tb = tb.tb_lineno, tb.tb_next
        if module.partition(".")[0] in _NOT_USER or name.startswith("<frozen"):
            continue
        path = Path(name)
        if "site-packages" not in path.parts:
            stdlib = _stdlib() if stdlib is None else stdlib
            if any(path.resolve().is_relative_to(d) for d in stdlib):
                continue
        code = linecache.getline(name, tb_line).strip()
        out.append(f"{name}:{tb_line} in {frame.f_code.co_name}" + (f": {code}" if code else ""))
    return out[-limit:]


def _record(role: str, obj: Any, t: float, error: str, err: BaseException | None = None):
    return {
        "role": role,
        "component": component_name(obj),
        "time_s": float(t),
        "error": error,
        "frames": user_frames(err) if err is not None else [],
    }


def bad_reference(obj: Any, t: float, err: BaseException | None = None) -> Stop:
    """The reference left the manipulator's workspace at ``t`` (every engine).

    ``err`` is the trajectory's :class:`~cooplift.errors.UnreachablePoseError`;
    without it (a kernel said so) the Python trajectory is asked again at ``t``
    for its own words, so both engines record the same failure.
    """
    if err is None:
        try:
            obj(t)
        except (Exception, SystemExit) as again:  # only its message is wanted
            err = again
    what = f"trajectory {component_name(obj)}: the reference left the workspace at t = {t:.4g} s"
    error = "UnreachablePoseError" if err is None else f"{type(err).__name__}: {_first_line(err)}"
    return Stop(ExitStatus.CONTROLLER_ERROR, t, what, _record("trajectory", obj, t, error, err))


def failure(role: str, obj: Any, t: float, err: BaseException) -> Stop:
    """The one map from an exception raised by component ``obj`` (``role``) at ``t``.

    - ``RiccatiError``: ``riccati_failure``; ``SimulationDiverged``: ``diverged``;
      ``PayloadTipped``: ``payload_tipped``;
      ``FloatingPointError``: ``non_finite`` (with the error's own message);
    - an :class:`~cooplift.errors.UnreachablePoseError` of the trajectory:
      ``controller_error``, "the reference left the workspace";
    - another cooplift error or a numerical error (``ArithmeticError``,
      ``LinAlgError``) of the controller: ``controller_error``;
    - anything else (``SystemExit`` included) and a :class:`BadReturn`:
      ``component_error``, naming the component, the role and the time.
    """
    if isinstance(err, RiccatiError):
        status, msg = ExitStatus.RICCATI_FAILURE, str(err)
    elif isinstance(err, SimulationDiverged):
        status, msg = ExitStatus.DIVERGED, str(err)
    elif isinstance(err, PayloadTipped):
        status, msg = ExitStatus.PAYLOAD_TIPPED, str(err)
    elif isinstance(err, FloatingPointError):
        status, msg = ExitStatus.NON_FINITE, str(err)
    elif role == "trajectory" and isinstance(err, UnreachablePoseError):
        return bad_reference(obj, t, err)
    elif isinstance(err, BadReturn):
        msg = f"{role} {component_name(obj)} {err.what} at t = {t:.4g} s"
        return Stop(ExitStatus.COMPONENT_ERROR, t, msg, _record(role, obj, t, err.what, err))
    elif role == "controller" and isinstance(
        err, CoopliftError | ArithmeticError | np.linalg.LinAlgError
    ):
        status, msg = ExitStatus.CONTROLLER_ERROR, f"{type(err).__name__}: {err}"
    else:
        text = f"{type(err).__name__}: {_first_line(err)}".rstrip(": ")
        if isinstance(err, SystemExit):
            text = f"SystemExit({err.code!r})"
        msg = f"{role} {component_name(obj)} raised {text} at t = {t:.4g} s"
        return Stop(ExitStatus.COMPONENT_ERROR, t, msg, _record(role, obj, t, text, err))
    return Stop(
        status, t, msg, _record(role, obj, t, f"{type(err).__name__}: {_first_line(err)}", err)
    )


def kernel_raised(
    plan: Mapping[str, Any], t: float, err: BaseException, *, step: bool = False
) -> Stop:
    """A kernel of a compiled loop raised (numba's ``raise``) in the chunk from ``t``.

    ``step``: in the control step at ``t`` itself (the chunk was run again step by
    step to find it).  The rows before are kept; which kernel raised is not known.
    """
    names = ", ".join(sorted({f for sp in plan.values() for f in sp.functions.values()}))
    text = f"{type(err).__name__}: {_first_line(err)}".rstrip(": ")
    where = "in the control step at" if step else "in the control steps from"
    msg = f"a compiled kernel ({names}) raised {text} {where} t = {t:.4g} s"
    rec = {
        "role": "kernel",
        "component": names,
        "time_s": float(t),
        "error": text,
        "frames": user_frames(err),
    }
    return Stop(ExitStatus.COMPONENT_ERROR, t, msg, rec)


def _finite(*arrays: np.ndarray) -> bool:
    return all(bool(np.all(np.isfinite(a))) for a in arrays)


def non_finite_command(
    controller: Any, trajectory: Any, t: float, reference: tuple[np.ndarray, ...]
) -> Stop:
    """A non-finite command at ``t``: the trajectory's when its reference was not finite."""
    if not _finite(*reference):
        what = "returned a non-finite reference"
        msg = f"trajectory {component_name(trajectory)} {what} at t = {t:.4g} s"
        return Stop(ExitStatus.NON_FINITE, t, msg, _record("trajectory", trajectory, t, what))
    what = "returned a non-finite command"
    msg = f"controller {component_name(controller)} {what} at t = {t:.4g} s"
    return Stop(ExitStatus.NON_FINITE, t, msg, _record("controller", controller, t, what))


def rk4_step(
    f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, h: float
) -> np.ndarray:
    """One classical Runge-Kutta step of ``xdot = f(t, x)`` with step ``h``."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + (0.5 * h) * k1)
    k3 = f(t + 0.5 * h, x + (0.5 * h) * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _blame(
    plant: Any, disturbance: Any, t: float, x: np.ndarray, u: np.ndarray, sub: int, h: float
) -> tuple[str, Any, float, str] | None:
    """Who returned the first non-finite number in the period from ``(t, x)`` with ``u``.

    Replays the period's RK4 stages on the Python components (the built-in ones
    call the same kernels): ``(role, component, time, what)`` or ``None`` (every
    return was finite: the integration itself overflowed).
    """
    x = np.array(x, dtype=float)

    class _Found(Exception):
        pass

    def f(ts: float, xs: np.ndarray) -> np.ndarray:
        d = np.asarray(disturbance.force(ts, xs), dtype=float)
        if not _finite(d):
            raise _Found("disturbance", disturbance, ts, "returned a non-finite force")
        k = np.asarray(plant.derivative(ts, xs, u, d), dtype=float)
        if not _finite(k):
            raise _Found("plant", plant, ts, "returned a non-finite derivative")
        return k

    try:
        tt = t
        for _ in range(sub):
            x = rk4_step(f, tt, x, h)
            tt += h
    except _Found as found:
        return found.args  # type: ignore[return-value]
    except (Exception, SystemExit):  # the replay only names a culprit; it never fails
        return None
    return None


def early_stop(
    kind: str,
    t_stop: float,
    x: np.ndarray,
    bound: float,
    *,
    replay: tuple[Any, Any, float, np.ndarray, np.ndarray, int, float] | None = None,
) -> Stop:
    """The stop of a state check at ``t_stop`` (``kind``: ``"diverged"`` or ``"non_finite"``).

    ``x`` is the state the loop stopped at, ``bound`` the divergence bound;
    ``replay`` (plant, disturbance, t, x, u, substeps, h of the period) lets a
    non-finite stop name the component that returned the first non-finite number.
    """
    if kind == "diverged":
        return Stop(
            ExitStatus.DIVERGED,
            t_stop,
            f"state magnitude {float(np.max(np.abs(x))):.3g} exceeded the bound "
            f"{bound:g} at t = {t_stop:.4g} s",
        )
    if kind != "non_finite":
        raise ValueError(f"unknown stop {kind!r}")
    msg = f"state became non-finite at t = {t_stop:.4g} s"
    who = _blame(*replay) if replay is not None else None
    if who is None:
        return Stop(ExitStatus.NON_FINITE, t_stop, msg)
    role, obj, ts, what = who
    msg += f": {role} {component_name(obj)} {what} at t = {ts:.4g} s"
    return Stop(ExitStatus.NON_FINITE, t_stop, msg, _record(role, obj, ts, what))


def interrupted(t: float) -> Stop:
    """Ctrl-C (or SIGTERM) at ``t``."""
    return Stop(ExitStatus.INTERRUPTED, t, "interrupted by the user")


def _vector(value: Any, size: int, what: str) -> np.ndarray:
    """``value`` as a float vector of ``size`` entries, else :class:`BadReturn` naming it."""
    if type(value) is np.ndarray and value.shape == (size,) and value.dtype == np.float64:
        return value
    if value is None or isinstance(value, str | bytes | Mapping):
        raise BadReturn(f"returned {type(value).__name__} from {what}, expected {size} numbers")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BadReturn(
            f"returned {type(value).__name__} from {what}, expected {size} numbers"
        ) from None
    if arr.shape != (size,):
        raise BadReturn(f"returned shape {arr.shape} from {what}, expected ({size},)")
    return arr


class PythonPeriod:
    """The control period on Python components, every return checked.

    ``who`` names the role being called, so an exception caught around a
    period is charged to it (:meth:`fail`).
    """

    def __init__(
        self,
        plant: Any,
        controller: Any,
        trajectory: Any,
        disturbance: Any,
        substeps: int,
        h: float,
    ) -> None:
        self.plant, self.controller = plant, controller
        self.trajectory, self.disturbance = trajectory, disturbance
        self.sub, self.h = substeps, h
        self.n, self.m = int(plant.n_states), int(plant.n_inputs)
        self.nd = int(plant.n_disturbance)
        self.nk = len(plant.task_names)
        self.nq = -1  # set by the first reference
        self.who = "trajectory"

    def component(self, role: str) -> Any:
        return {
            "controller": self.controller,
            "plant": self.plant,
            "trajectory": self.trajectory,
            "disturbance": self.disturbance,
        }[role]

    def fail(self, err: BaseException, t: float) -> Stop:
        """:func:`failure` of the component being called when ``err`` was raised."""
        return failure(self.who, self.component(self.who), t, err)

    def reference(self, t: float) -> Reference:
        """The trajectory's reference at ``t``, its vectors checked (lists are converted)."""
        self.who = "trajectory"
        ref = self.trajectory(t)
        if not isinstance(ref, Reference):
            raise BadReturn(f"returned {type(ref).__name__}, expected a cooplift Reference")
        if self.nq < 0:
            pos = np.asarray(ref.position) if not isinstance(ref.position, str) else None
            if pos is None or pos.ndim != 1 or pos.dtype.kind not in "iuf":
                raise BadReturn(
                    "returned a Reference whose position is not a vector of "
                    f"numbers ({type(ref.position).__name__})"
                )
            self.nq = pos.shape[0]
        nq, fixed = self.nq, {}
        for name in ("position", "velocity", "acceleration"):
            v = getattr(ref, name)
            if type(v) is not np.ndarray or v.shape != (nq,) or v.dtype != np.float64:
                fixed[name] = _vector(v, nq, f"its Reference's {name}")
        if type(ref.task) is not np.ndarray:
            try:
                fixed["task"] = np.atleast_1d(np.asarray(ref.task, dtype=float))
            except (TypeError, ValueError):
                raise BadReturn("returned a Reference whose task is not numbers") from None
        if fixed:
            import dataclasses

            ref = dataclasses.replace(ref, **fixed)
        return ref

    def command(self, t: float, x: np.ndarray, ref: Reference) -> np.ndarray:
        """The controller's command at ``t`` (not checked for finiteness: the caller does)."""
        self.who = "controller"
        return _vector(self.controller.update(t, x.copy(), ref), self.m, "update()")

    def actuate(self, x: np.ndarray, u_cmd: np.ndarray) -> tuple[np.ndarray, Any]:
        self.who = "plant"
        out = self.plant.actuate(x, u_cmd)
        if not isinstance(out, tuple) or len(out) != 2:
            raise BadReturn(
                f"returned {type(out).__name__} from actuate(), expected "
                "(applied input, saturated flags)"
            )
        return _vector(out[0], self.m, "actuate()"), out[1]

    def integrate(self, t: float, x: np.ndarray, u_app: np.ndarray) -> np.ndarray:
        """One control period of RK4 substeps from ``(t, x)`` with ``u_app`` held."""
        plant, dist, n, nd = self.plant, self.disturbance, self.n, self.nd

        def f(tt: float, xx: np.ndarray) -> np.ndarray:
            self.who = "disturbance"
            d = dist.force(tt, xx)
            if type(d) is not np.ndarray or d.shape != (nd,):
                d = _vector(d, nd, "force()")
            self.who = "plant"
            k = plant.derivative(tt, xx, u_app, d)
            if type(k) is not np.ndarray or k.shape != (n,):
                k = _vector(k, n, "derivative()")
            return k

        h, tt = self.h, t
        # a hybrid plant steps itself: advance(t, x, u, force, h) locates its events in the step
        advance = getattr(plant, "advance", None)
        for _ in range(self.sub):
            if advance is None:
                x = rk4_step(f, tt, x, h)
            else:
                self.who = "plant"
                x = advance(tt, x, u_app, dist.force, h)
                if type(x) is not np.ndarray or x.shape != (n,):
                    x = _vector(x, n, "advance()")
            tt += h
        return x

    def check_state(
        self, x: np.ndarray, t1: float, bound: float, replay: tuple[float, np.ndarray, np.ndarray]
    ) -> Stop | None:
        """The stop after a period that ended at ``t1`` in ``x`` (``None``: go on).

        ``replay`` is ``(t, x, u)`` of the period, to name who made ``x`` non-finite.
        """
        big = float(np.max(np.abs(x)))  # NaN propagates through max
        if not math.isfinite(big):
            t0, x0, u = replay
            return early_stop(
                "non_finite",
                t1,
                x,
                bound,
                replay=(self.plant, self.disturbance, t0, x0, u, self.sub, self.h),
            )
        if big > bound:
            return early_stop("diverged", t1, x, bound)
        return None


def _plant_limits(plant: Any, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The actuator envelope ``plant.input_limits(x)``, or +-inf without one."""
    fn = getattr(plant, "input_limits", None)
    if fn is None:
        inf = np.full(int(plant.n_inputs), np.inf)
        return -inf, inf
    lo, hi = fn(x)
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


class PythonSlots:
    """The slots of the generated loop body filled by Python components.

    Each method has the signature of its kernel slot (:data:`cooplift.protocols.
    KERNEL_SIGNATURES`, without records): it calls the component through a
    :class:`PythonPeriod` (so every return is checked and ``per.who`` names the
    role being called) and writes the result into the loop's arrays.  The
    components get copies of the loop's state arrays, which the body updates in
    place.  The body's state and RK4 stages are Python lists of floats here
    (IEEE doubles as numpy's, so the same bits, without numpy's per-element cost).

    Two choices keep the reference loop's meaning:

    - saturation: ``sat`` holds the plant's own flags from ``actuate`` (a kernel
      actuator has none, so the body sets ``ua != u`` for it);
    - diagnostics: a Python controller's ``diagnostics`` and a Python plant's
      ``monitor`` are logged here by name into :attr:`extras` (a column created
      at the first sample that has it, NaN before; the lengths need not be
      known beforehand), not into the kernels' fixed ``diag``/``mon`` columns.

    The driver sets :attr:`row` (the buffer row of the step) before each step and
    reads :attr:`after_log` (the step's row was logged: it is integrating).
    """

    def __init__(
        self,
        per: PythonPeriod,
        ref0: Reference | None,
        scratch: list[np.ndarray],
        *,
        keep: bool,
        rows: int,
    ) -> None:
        self.per = per
        self._ref0 = ref0
        self.ref = ref0
        self.lo, self.hi, self.sat = scratch[6], scratch[7], scratch[17]
        self.keep, self.rows = keep, rows
        self.extras: dict[str, np.ndarray] = {}
        self.row = 0
        self.after_log = False
        from cooplift.protocols import ReportsDiagnostics

        self._diag = isinstance(per.controller, ReportsDiagnostics)
        self._monitor = getattr(per.plant, "monitor", None)
        self._advance = getattr(per.plant, "advance", None)

    @property
    def advances(self) -> bool:
        """The plant steps itself (``advance``) instead of RK4 on ``derivative``."""
        return self._advance is not None

    @property
    def monitors(self) -> bool:
        """The plant has a ``monitor`` to log."""
        return self._monitor is not None

    def functions(self) -> dict[str, Callable[..., Any]]:
        """Slot name of the loop body -> bound method."""
        out: dict[str, Callable[..., Any]] = {
            "reference_evaluate": self.reference_evaluate,
            "controller_update": self.controller_update,
            "plant_actuate": self.plant_actuate,
            "plant_task": self.plant_task,
            "plant_derivative": self.plant_derivative,
            "disturbance_force": self.disturbance_force,
        }
        if self.monitors:
            out["plant_monitor"] = self.plant_monitor
        if self.advances:
            out["plant_advance"] = self.plant_advance
        return out

    def _log_extra(self, values: Mapping[str, Any]) -> None:
        for key, val in values.items():
            v = np.atleast_1d(np.asarray(val, dtype=float))
            arr = self.extras.get(key)
            if arr is None:
                arr = np.full((self.rows, v.shape[0]), np.nan)
                self.extras[key] = arr
            arr[self.row, : v.shape[0]] = v

    def reference_evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, task: np.ndarray
    ) -> bool:
        if self._ref0 is not None:  # asked once at t = 0 already (for the log's shape)
            ref, self._ref0 = self._ref0, None
        else:
            ref = self.per.reference(t)
        self.ref = ref
        q[:] = ref.position
        qd[:] = ref.velocity
        qdd[:] = ref.acceleration
        if ref.task.shape[0] == task.shape[0]:
            task[:] = ref.task
        else:
            task[:] = np.nan
        return True

    def controller_update(
        self,
        t: float,
        x: np.ndarray,
        q: np.ndarray,
        qd: np.ndarray,
        qdd: np.ndarray,
        u: np.ndarray,
        diag: np.ndarray,
    ) -> int:
        u[:] = self.per.command(t, np.array(x, dtype=float), self.ref)  # type: ignore[arg-type]
        return 0

    def plant_actuate(
        self, x: np.ndarray, u: np.ndarray, ua: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> None:
        applied, flags = self.per.actuate(np.array(x, dtype=float), u)
        ua[:] = applied
        self.sat[:] = flags

    def plant_task(self, x: np.ndarray, y: np.ndarray) -> None:
        """Task output and envelope, then the controller's diagnostics (the reference order)."""
        plant = self.per.plant
        y[:] = plant.task_output(np.array(x, dtype=float))
        self.lo[:], self.hi[:] = _plant_limits(plant, np.array(x, dtype=float))
        if self._diag and self.keep:
            self.per.who = "controller"
            self._log_extra(self.per.controller.diagnostics)

    def plant_monitor(self, t: float, x: np.ndarray, out: np.ndarray) -> None:
        self.per.who = "plant"
        watched = self._monitor(t, np.array(x, dtype=float))  # type: ignore[misc]
        if self.keep:
            self._log_extra(watched)

    def disturbance_force(self, t: float, x: np.ndarray, d: np.ndarray) -> None:
        self.after_log = True
        self.per.who = "disturbance"
        f = self.per.disturbance.force(t, np.array(x, dtype=float))
        if type(f) is not np.ndarray or f.shape != (self.per.nd,):
            f = _vector(f, self.per.nd, "force()")
        d[:] = f

    def plant_derivative(
        self, t: float, x: np.ndarray, u: np.ndarray, d: np.ndarray, xdot: np.ndarray
    ) -> None:
        self.per.who = "plant"
        k = self.per.plant.derivative(t, np.array(x, dtype=float), u, d)
        if type(k) is not np.ndarray or k.shape != (self.per.n,):
            k = _vector(k, self.per.n, "derivative()")
        xdot[:] = k.tolist()  # Python floats: the body's RK4 sums run on them (same bits)

    def plant_advance(self, t: float, x: np.ndarray, u: np.ndarray, h: float) -> None:
        self.after_log = True
        self.per.who = "plant"
        xn = self._advance(t, np.array(x, dtype=float), u, self.per.disturbance.force, h)  # type: ignore[misc]
        if type(xn) is not np.ndarray or xn.shape != (self.per.n,):
            xn = _vector(xn, self.per.n, "advance()")
        x[:] = xn.tolist()


class Log:
    """The buffers every engine logs its samples into.

    ``rows`` rows per array (every sample, or one block of a run that keeps no
    series: then full blocks go to ``stats``, a :class:`RunStats`).
    """

    def __init__(self, rows: int, n: int, m: int, nq: int, nk: int, stats: RunStats | None) -> None:
        self.rows = rows
        self.arrays: dict[str, np.ndarray] = {
            "time": np.zeros(rows),
            "states": np.zeros((rows, n)),
            "reference_position": np.zeros((rows, nq)),
            "reference_velocity": np.zeros((rows, nq)),
            "task": np.zeros((rows, nk)),
            "task_reference": np.zeros((rows, nk)),
            "input_commanded": np.zeros((rows, m)),
            "input_applied": np.zeros((rows, m)),
            "saturated": np.zeros((rows, m), dtype=np.bool_),
            "input_lower": np.zeros((rows, m)),
            "input_upper": np.zeros((rows, m)),
        }
        self.stats = stats
        self.base = 0  # run rows already fed to `stats`

    def flush(self, k: int) -> None:
        """Feed the buffered rows (run rows ``base`` .. ``k - 1``) to ``stats``."""
        if self.stats is not None:
            self.stats.feed(self.stats.block(k - self.base, self.arrays))
            self.base = k


#: Called with the frame of each run (:func:`layout`) as its loop starts.  ``cooplift run``
#: listens while it runs: its figure process then lays out the figures meanwhile
#: (:func:`cooplift.sim.plots.prestarted`).  A listener must not raise.
FRAME_LISTENERS: list[Callable[[SimulationResult], None]] = []


def layout(
    plant: Any, metadata: Mapping[str, Any] | None, log_every: int, arrays: Mapping[str, np.ndarray]
) -> SimulationResult:
    """The result's frame (names, groups, metadata), no rows; told to :data:`FRAME_LISTENERS`."""
    frame = SimulationResult(
        **{k: arrays[k][:0] for k in ARRAYS},  # type: ignore[arg-type]  # the array fields
        state_names=tuple(plant.state_names),
        input_names=tuple(plant.input_names),
        task_names=tuple(plant.task_names),
        input_groups=dict(plant.input_groups),
        task_groups=dict(plant.task_groups),
        metadata=dict(metadata or {}),
        log_every=log_every,
    )
    for listen in tuple(FRAME_LISTENERS):
        listen(frame)
    return frame


def timing(
    loop_seconds: float, steps: int, simulated: float, compile_seconds: float = 0.0
) -> dict[str, float]:
    """The :data:`TIMING_KEYS` of ``steps`` periods (``simulated`` s) run in ``loop_seconds``."""
    wall = max(float(loop_seconds), 1e-9)
    return {
        "loop_seconds": float(loop_seconds),
        "loop_steps_per_second": steps / wall,
        "real_time_factor": simulated / wall,
        "compile_seconds": float(compile_seconds),
    }


def assemble(
    log: Log,
    k: int,
    frame: SimulationResult,
    stop: Stop | None,
    *,
    extras: Mapping[str, np.ndarray] | None = None,
    loop_seconds: float,
    steps: int,
    dt: float,
    compile_seconds: float = 0.0,
) -> SimulationResult:
    """The result of a run that logged ``k`` rows into ``log`` and ended with ``stop``.

    ``frame`` is :func:`layout`'s; ``stop`` ``None`` means completed.  The
    loop's timing (:data:`TIMING_KEYS`) and the failure record (``failure``) go
    into ``metadata``.
    """
    status = stop.status if stop is not None else ExitStatus.COMPLETED
    fields: dict[str, Any]
    fields = dict(
        status=status,
        status_time=stop.time if stop is not None else math.nan,
        message=stop.message if stop is not None else "",
    )
    if log.stats is not None:
        log.flush(k)
        res = log.stats.result(**fields)
    else:
        rows: dict[str, Any] = {}
        for name in ARRAYS:
            a = log.arrays[name]
            rows[name] = a if k == a.shape[0] else a[:k].copy()
        ext = {key: (a if k == a.shape[0] else a[:k].copy()) for key, a in (extras or {}).items()}
        import dataclasses

        res = dataclasses.replace(frame, **rows, extras=ext, **fields)
        res.metadata = dict(frame.metadata)
    res.metadata.update(timing(loop_seconds, steps, steps * dt, compile_seconds))
    if stop is not None and stop.failure is not None:
        res.metadata["failure"] = dict(stop.failure)
    return res
