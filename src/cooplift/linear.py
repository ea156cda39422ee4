"""Linearisations for python-control: plants, SDC forms and closed loops.

Three functions turn cooplift models into :class:`control.StateSpace` objects
with named signals (the plant's state, input and output names with the units
dropped and ``.`` made ``_``, since python-control reserves ``.``):

:func:`linearize`
    ``xdot = f(t, x, u, d)`` about ``(x, u)``: ``A = df/dx``, ``B = df/du``.
    The plant's own Jacobians are used when it provides
    ``jacobians(t, x, u, d) -> (A, B)``: the arm plants (exact to rounding,
    their friction differentiated analytically) and the quadrotor plants (one
    quadrotor, the separate vehicles, the rigid team: exact to rounding, a
    complex step through their compiled kernels,
    :func:`cooplift._numdiff.complex_step`); otherwise central
    differences of ``plant.derivative`` extrapolated to the zero step with an
    error estimate (:func:`cooplift._numdiff.jacobian`; a point where they do
    not converge is refused).  ``step=h`` asks for plain central differences
    of relative step ``h`` instead.  Works for any plant that follows
    :class:`cooplift.protocols.Plant`, the built-in ones (single arm, two arms
    in every mode, the quadrotor team, one quadrotor) included.
:func:`sdc_statespace`
    The state-dependent-coefficient form ``xdot = A(x) x + B(x) u`` that the
    SDRE controllers solve, for plants with ``sdc(x) -> (A, B)`` (the arm
    plants, Paper B eq. 30: gravity and the non-viscous friction are outside
    ``A``).
:func:`closed_loop_statespace`
    A scenario's closed loop ``xdot = f(x, sat(kappa(t, x, r(t))))`` about a
    reference point; its input is a torque/rotor-speed disturbance added to
    the applied input, so ``B`` is the plant's.  The controller is treated as
    continuous (the zero-order hold of the control period is not modelled).

python-control is an optional dependency (``pip install cooplift[control]``),
imported only here.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from cooplift import _arguments as check
from cooplift._numdiff import jacobian
from cooplift.errors import ConfigError
from cooplift.protocols import FloatArray, Plant

__all__ = [
    "closed_loop_statespace",
    "jacobians",
    "linearize",
    "sdc_statespace",
    "signal_name",
]

_EPS3 = np.finfo(float).eps ** (1.0 / 3.0)


def _control():
    try:
        import control
    except ModuleNotFoundError:  # pragma: no cover - exercised without the extra only
        raise ConfigError(
            "cooplift.linear", "python-control installed (pip install 'cooplift[control]')"
        ) from None
    return control


def signal_name(label: str) -> str:
    """``"left q1 [rad]"`` -> ``"left_q1"``: a plant label as a python-control signal name."""
    base = re.sub(r"\s*\[[^\]]*\]\s*$", "", str(label)).strip()
    return re.sub(r"[^0-9A-Za-z_]+", "_", base).strip("_") or "s"


def _names(labels: Sequence[str], n: int, prefix: str) -> list[str]:
    out = [signal_name(s) for s in labels] if len(labels) == n else []
    if len(set(out)) != n:
        out = [f"{prefix}[{i}]" for i in range(n)]
    return out


def _vector(name: str, value: Any, n: int) -> FloatArray:
    v = np.asarray(value, dtype=float)
    if v.shape != (n,):
        raise ConfigError(name, f"a vector of length {n}", v.shape)
    if not np.all(np.isfinite(v)):
        raise ConfigError(name, "finite numbers", v.tolist())
    return v


def _central(fun, z: FloatArray, step: float | None) -> FloatArray:
    """Central-difference Jacobian of ``fun`` at ``z`` (columns one per component of ``z``)."""
    f0 = np.asarray(fun(z), dtype=float)
    J = np.empty((f0.shape[0], z.shape[0]))
    for j in range(z.shape[0]):
        h = (step if step is not None else _EPS3) * max(1.0, abs(z[j]))
        zp = z.copy()
        zm = z.copy()
        zp[j] += h
        zm[j] -= h
        J[:, j] = (np.asarray(fun(zp), float) - np.asarray(fun(zm), float)) / (zp[j] - zm[j])
    return J


def _check_point(
    plant: Any, t: Any, step: Any, *, outputs: Any = "state", name: Any = None
) -> None:
    """The arguments of :func:`jacobians` and :func:`linearize` that are not arrays."""
    check.plant("plant", plant)
    check.number("t", t, what="a finite time [s]")
    if step is not None:
        check.number("step", step, low=0.0, strict=True, what="a positive relative step")
    check.text("outputs", outputs)
    check.text("name", name, optional=True)


def _derivative(fun, z: FloatArray, step: float | None, name: str) -> FloatArray:
    """``d fun / dz`` at ``z``: the zero-step limit, or plain central differences of ``step``."""
    if step is not None:
        return _central(fun, z, step)
    return jacobian(fun, z, name=name)[0]


def jacobians(
    plant: Plant,
    x: Any,
    u: Any,
    d: Any = None,
    *,
    t: float = 0.0,
    step: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``(A, B) = (df/dx, df/du)`` of ``plant.derivative`` at ``(t, x, u, d)`` as arrays.

    Uses ``plant.jacobians(t, x, u, d)`` when the plant defines it (and no
    ``step`` is given: the arms analytically, the quadrotors by a complex
    step), else central differences extrapolated to the zero
    step (:func:`cooplift._numdiff.jacobian`), or with ``step`` plain central
    differences of that relative step.
    """
    _check_point(plant, t, step)
    n, m = int(plant.n_states), int(plant.n_inputs)
    x = _vector("x", x, n)
    u = _vector("u", u, m)
    d = np.zeros(plant.n_disturbance) if d is None else _vector("d", d, plant.n_disturbance)
    analytic = getattr(plant, "jacobians", None)
    if callable(analytic) and step is None:
        A, B = analytic(t, x.copy(), u.copy(), d.copy())
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float)
        if A.shape != (n, n) or B.shape != (n, m):
            raise ConfigError(
                "plant.jacobians", f"arrays of shapes ({n}, {n}) and ({n}, {m})", (A.shape, B.shape)
            )
        return A, B
    A = _derivative(lambda z: plant.derivative(t, z, u, d), x, step, "x")
    B = _derivative(lambda z: plant.derivative(t, x, z, d), u, step, "u")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ConfigError("x, u", "a point where the plant's derivative is finite")
    return A, B


def _outputs(plant: Plant, x: FloatArray, outputs: str, step: float | None):
    n = int(plant.n_states)
    if outputs == "state":
        return np.eye(n), _names(plant.state_names, n, "x")
    if outputs == "task":
        C = _derivative(lambda z: plant.task_output(z), x, step, "x")
        return C, _names(plant.task_names, C.shape[0], "y")
    raise ConfigError("outputs", "'state' or 'task'", outputs)


def linearize(
    plant: Plant,
    x: Any,
    u: Any,
    d: Any = None,
    *,
    t: float = 0.0,
    outputs: str = "state",
    step: float | None = None,
    name: str | None = None,
):
    """The plant linearised about ``(x, u)`` as a named :class:`control.StateSpace`.

    Parameters
    ----------
    plant
        Any plant (:class:`cooplift.protocols.Plant`).
    x, u
        State and applied input of the operating point; for an equilibrium
        ``plant.derivative(t, x, u, d) == 0`` (not required).
    d
        Disturbance input (zeros by default).
    t
        Time passed to ``derivative`` (the built-in plants are autonomous).
    outputs
        ``"state"`` (``C = I``, outputs named like the states) or ``"task"``
        (``C = d task_output / dx``: end-effector or payload position).
    step
        Relative step of plain central differences (default None: the
        plant's own Jacobians, else the zero-step limit of central
        differences, see :func:`jacobians`).
    name
        System name (default the plant's class name).

    Returns
    -------
    control.StateSpace
        ``dx' = A dx + B du``, ``y = C dx`` with ``D = 0``, in the deviations
        from the operating point.  ``sys.state_labels`` etc. name the signals.

    Notes
    -----
    A plant with memory between control periods (two arms in mode P with
    ``share_inertia=True``) is linearised with its memory held.  The team's
    quaternion is a 4-vector: ``A`` then includes the direction off the unit
    sphere, along which ``f`` keeps the norm (a zero eigenvalue).
    """
    _check_point(plant, t, step, outputs=outputs, name=name)
    control = _control()
    x = _vector("x", x, int(plant.n_states))
    A, B = jacobians(plant, x, u, d, t=t, step=step)
    C, out_names = _outputs(plant, x, outputs, step)
    D = np.zeros((C.shape[0], B.shape[1]))
    return control.ss(
        A,
        B,
        C,
        D,
        states=_names(plant.state_names, A.shape[0], "x"),
        inputs=_names(plant.input_names, B.shape[1], "u"),
        outputs=out_names,
        name=name or type(plant).__name__,
    )


def sdc_statespace(plant: Plant, x: Any, *, outputs: str = "state", name: str | None = None):
    """The plant's SDC form ``A(x), B(x)`` at ``x`` as a named :class:`control.StateSpace`.

    Needs a plant with ``sdc(x) -> (A, B)`` (the single-arm and two-arm
    plants).  At a state with zero joint rates, no gravity and no
    non-viscous friction it equals :func:`linearize` (the test suite checks
    this); elsewhere it is the frozen-coefficient model the SDRE solves, not a
    Jacobian.
    """
    check.plant("plant", plant)
    check.text("outputs", outputs)
    check.text("name", name, optional=True)
    control = _control()
    fn = getattr(plant, "sdc", None)
    if not callable(fn):
        raise ConfigError(
            "plant",
            f"a plant with an SDC form sdc(x) -> (A, B) ({type(plant).__name__} has none; "
            "use cooplift.linearize)",
        )
    x = _vector("x", x, int(plant.n_states))
    A, B = (np.asarray(a, dtype=float) for a in fn(x.copy()))
    C, out_names = _outputs(plant, x, outputs, None)
    return control.ss(
        A,
        B,
        C,
        np.zeros((C.shape[0], B.shape[1])),
        states=_names(plant.state_names, A.shape[0], "x"),
        inputs=_names(plant.input_names, B.shape[1], "u"),
        outputs=out_names,
        name=name or f"{type(plant).__name__}_sdc",
    )


def _reference_state(prep, ref, t: float) -> FloatArray:
    n = int(prep.plant.n_states)
    candidate = np.concatenate([ref.position, ref.velocity])
    if candidate.shape == (n,):
        return candidate
    if t == 0.0:
        return np.asarray(prep.x0, dtype=float)
    raise ConfigError(
        "x", f"a state of length {n} (this kind's reference is not a plant state)", None
    )


def closed_loop_statespace(
    scenario,
    t: float = 0.0,
    x: Any = None,
    *,
    outputs: str = "state",
    step: float | None = None,
):
    """A scenario's closed loop linearised about its reference at time ``t``.

    Parameters
    ----------
    scenario
        A scenario object (:func:`cooplift.scenarios.load_scenario`); its
        plant, controller and trajectory come from ``scenario.prepare()``.
    t
        Time on the reference [s].
    x
        Operating state; default the reference state ``[r.position,
        r.velocity]`` where that is a plant state (arms), else the scenario's
        initial state at ``t = 0`` (teams).

    Returns
    -------
    control.StateSpace
        ``A = df/dx + df/du dkappa/dx`` (through the actuator model, so a
        saturated input contributes no feedback), ``B = df/du`` for an input
        disturbance ``w`` added to the applied input, ``C`` as in
        :func:`linearize`.  Its poles are the local closed-loop poles.

    Notes
    -----
    The controller is evaluated on deep copies (its integrators, warm starts
    and held gains are not advanced).
    """
    check.scenario("scenario", scenario)
    t = check.number("t", t, low=0.0, what="a finite time >= 0 s on the reference")
    check.text("outputs", outputs)
    if step is not None:
        check.number("step", step, low=0.0, strict=True, what="a positive relative step")
    control = _control()
    prep = scenario.prepare()
    plant, ctrl = prep.plant, prep.controller
    ref = prep.trajectory(float(t))
    n = int(plant.n_states)
    x = _reference_state(prep, ref, float(t)) if x is None else _vector("x", x, n)
    dist = prep.disturbance
    d = np.zeros(plant.n_disturbance) if dist is None else np.asarray(dist.force(t, x), float)

    def applied(z: FloatArray) -> FloatArray:
        c = copy.deepcopy(ctrl)
        cmd = np.asarray(c.update(float(t), z.copy(), ref), dtype=float)
        return np.asarray(plant.actuate(z, cmd)[0], dtype=float)

    u0 = applied(x)

    def closed(z: FloatArray) -> FloatArray:
        return plant.derivative(t, z, applied(z), d)

    A = _central(closed, x, step)
    _, B = jacobians(plant, x, u0, d, t=t, step=step)
    C, out_names = _outputs(plant, x, outputs, step)
    return control.ss(
        A,
        B,
        C,
        np.zeros((C.shape[0], B.shape[1])),
        states=_names(plant.state_names, n, "x"),
        inputs=[f"w_{s}" for s in _names(plant.input_names, B.shape[1], "u")],
        outputs=out_names,
        name=f"{scenario.name or scenario.kind}_closed_loop",
    )
