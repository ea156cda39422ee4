"""The most work one input may ask for: every limit, in one place.

An input that sizes work (a number of evaluations, grid points, cases,
samples, workers, frames or pixels) is checked against its limit here before
anything is allocated or run.  A refusal is one :class:`BudgetError` line that
names the input and what it would need, e.g.::

    dlcc --step: would evaluate 3e9 masses on the coarse grid; at most 100,000

The table :data:`LIMITS` lists every limit; ``docs/limits.md`` shows it (a test
checks that the page and this table agree).  Scenario keys keep their ranges in
the scenario schema (``sim.log_every <= 1,000,000``); those that size a run are
listed here too and the schema takes its bounds from these constants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cooplift.errors import ConfigError

__all__ = [
    "DLCC_MAX_GRID",
    "DLCC_MAX_MASS_KG",
    "DLCC_MIN_TOL_KG",
    "LIMITS",
    "MAX_ANIMATION_DPI",
    "MAX_ANIMATION_FPS",
    "MAX_ANIMATION_PIXELS",
    "MAX_AXIS_COUNT",
    "MAX_AXIS_SEEDS",
    "MAX_CASES",
    "MAX_CONTROL_STEPS",
    "MAX_FRAMES",
    "MAX_INTEGRATION_STEPS",
    "MAX_LOG_EVERY",
    "MAX_NUM_ENVS",
    "MIN_MAX_WORKERS",
    "REPLAY_MESH_TRIANGLES",
    "BudgetError",
    "Limit",
    "check_count",
    "check_int",
    "count",
    "inputs",
    "markdown_table",
    "max_workers",
    "num_envs_from",
    "workers_from",
]

# ------------------------------------------------------------------ the limits
#: Masses on the coarse grid of one DLCC search (``{0} ∪ {start ± j step}`` up to
#: the scan's end).  Each mass is one closed-loop run; the refinement then adds at
#: most ``log2(step / tol)`` runs per change of feasibility.
DLCC_MAX_GRID = 100_000
#: Heaviest payload a DLCC search may try [kg] (``--start``, ``--max-mass``); the
#: built-in kinds accept at most 1e4 kg (one arm) and 1e3 kg (two arms, teams).
DLCC_MAX_MASS_KG = 1e6
#: Finest DLCC tolerance [kg]: masses are compared at 1e-9 kg.
DLCC_MIN_TOL_KG = 1e-6
#: Draws per mass of a capacity with a confidence bound (``dlcc --uncertain N``).
DLCC_MAX_DRAWS = 100_000
#: Cases of one sweep (its plan and its store hold every case key).
MAX_CASES = 100_000
#: Grid points of one ``[[axes]]`` range (``count``).
MAX_AXIS_COUNT = MAX_CASES
#: ``seeds = N`` of one axis (the integers 0 .. N-1).
MAX_AXIS_SEEDS = 1_000_000
#: ``sim.log_every``: keep every N-th control sample.
MAX_LOG_EVERY = 1_000_000
#: Control periods of one run: ``sim.t_final / sim.dt_control``.
MAX_CONTROL_STEPS = 100_000_000
#: Integration steps of one run: control periods x ``dt_control / dt_sim``.
MAX_INTEGRATION_STEPS = 1_000_000_000
#: Worlds of one vector environment (``make_vec(num_envs=)``): each holds its own state
#: records, a row of every log buffer and, with different seeds, its own prepared scenario.
MAX_NUM_ENVS = 100_000
#: Local worker processes (``--workers``): the larger of this and twice the cores.
MIN_MAX_WORKERS = 64
#: Frames of an animation or of the replay in ``report.html`` (``frames=``).
MAX_FRAMES = 2_000
#: Frames per second of an animation.
MAX_ANIMATION_FPS = 60
#: Resolution of an animation [dots per inch of its 6 x 5 inch figure].
MAX_ANIMATION_DPI = 300
#: Pixels of all frames of an animation together (the GIF writer holds every frame).
MAX_ANIMATION_PIXELS = 100_000_000
#: Triangles of one URDF mesh in the report's 3-D replay: a larger mesh is decimated to
#: this (a Panda's visual meshes, 135,000 triangles, become about 16,000; the report's
#: HTML then grows by about 1 MB per robot model, plus three.js's 0.7 MB).
REPLAY_MESH_TRIANGLES = 1_500


def max_workers() -> int:
    """Most local worker processes: :data:`MIN_MAX_WORKERS` or twice the cores, the larger."""
    from cooplift.parallel import default_workers

    return max(MIN_MAX_WORKERS, 2 * default_workers())


@dataclass(frozen=True)
class Limit:
    """One row of the limits table.

    Attributes
    ----------
    inputs
        The options and keys it bounds, each as a user writes it with its command
        or file (``"dlcc --step"``, ``"sweep axes[].count"``, ``"sim.dt_sim"``,
        ``"animate(dpi=)"``).
    limit
        The limit, in words (the constant rendered).
    why
        What the input sizes.
    """

    inputs: tuple[str, ...]
    limit: str
    why: str


def count(n: float) -> str:
    """``n`` as a count a reader takes in at a glance: ``100,000``, ``3e9``, ``5.3e9``."""
    if not math.isfinite(n):
        return "infinitely many"
    if abs(n) < 1e7:
        return f"{int(n):,}" if float(n).is_integer() else f"{n:g}"
    mant, _, exp = f"{n:.2g}".partition("e")
    return f"{mant}e{int(exp)}"


#: Every limit, as docs/limits.md lists it.
LIMITS: tuple[Limit, ...] = (
    Limit(
        ("dlcc --start", "dlcc --step", "dlcc --max-mass"),
        f"{count(DLCC_MAX_GRID)} masses",
        "masses on the coarse grid, {0} and start ± j step up to the scan's end (each "
        "mass is one closed-loop run)",
    ),
    Limit(
        ("dlcc --start", "dlcc --step", "dlcc --tol", "dlcc --max-mass"),
        f"{count(DLCC_MAX_MASS_KG)} kg",
        "payload masses tried",
    ),
    Limit(
        ("dlcc --tol",),
        f"at least {DLCC_MIN_TOL_KG:g} kg",
        "refinement: at most log2(step / tol) runs per change of feasibility",
    ),
    Limit(
        ("dlcc --uncertain",),
        f"{count(DLCC_MAX_DRAWS)} draws",
        "closed-loop runs per mass of a capacity with a confidence bound",
    ),
    Limit(
        ("dlcc --workers", "sweep --workers"),
        f"{MIN_MAX_WORKERS} or twice the cores, the larger",
        "local worker processes",
    ),
    Limit(
        ("sweep samples", "sweep axes[].count", "sweep axes[].seeds"),
        f"{count(MAX_CASES)} cases",
        "cases of one sweep (grid product or samples)",
    ),
    Limit(("sweep axes[].count",), f"{count(MAX_AXIS_COUNT)} points", "grid points of a range"),
    Limit(("sweep axes[].values",), f"{count(MAX_CASES)} values", "entries of a list"),
    Limit(("sweep axes[].seeds",), f"{count(MAX_AXIS_SEEDS)} seeds", "seeds of an axis"),
    Limit(
        ("sim.t_final", "sim.dt_control"),
        f"{count(MAX_CONTROL_STEPS)} periods",
        "control periods of one run, t_final / dt_control",
    ),
    Limit(
        ("sim.dt_sim",),
        f"{count(MAX_INTEGRATION_STEPS)} steps",
        "integration steps of one run, periods x dt_control / dt_sim",
    ),
    Limit(
        ("sim.log_every", "run --log-every"),
        f"{count(MAX_LOG_EVERY)}",
        "every N-th control sample kept",
    ),
    Limit(
        ("make_vec(num_envs=)", "ScenarioVectorEnv(num_envs=)"),
        f"{count(MAX_NUM_ENVS)} worlds",
        "worlds of one vector environment, stepped in one batch",
    ),
    Limit(
        ("animate(frames=)", "scene(frames=)", "write_report(frames=)"),
        f"{count(MAX_FRAMES)} frames",
        "animation and replay length",
    ),
    Limit(("animate(fps=)",), f"{MAX_ANIMATION_FPS} per second", "frame rate"),
    Limit(("animate(dpi=)",), f"{MAX_ANIMATION_DPI} dpi", "frame size (6 x 5 inches)"),
    Limit(
        ("animate(frames=)", "animate(dpi=)"),
        f"{count(MAX_ANIMATION_PIXELS)} pixels",
        "all frames together (the GIF writer holds every one)",
    ),
)


def inputs() -> tuple[str, ...]:
    """Every input :data:`LIMITS` bounds, once each, in table order."""
    return tuple(dict.fromkeys(name for row in LIMITS for name in row.inputs))


def markdown_table() -> str:
    """:data:`LIMITS` as a Markdown table (the one in docs/limits.md)."""
    rows = ["| input | limit | what it sizes |", "|---|---|---|"]
    for r in LIMITS:
        names = ", ".join(f"`{n}`" for n in r.inputs)
        rows.append(f"| {names} | {r.limit} | {r.why} |")
    return "\n".join(rows) + "\n"


# ------------------------------------------------------------------ the checks
class BudgetError(ConfigError):
    """An input asks for more work than its limit allows.

    The message reads ``"<input>: would <need>; at most <limit>"``.
    """

    def __init__(self, field: str, need: str, limit: str, got: object = ...) -> None:
        super().__init__(field, f"at most {limit}", got)
        self.need = need
        self.args = (f"{field}: would {need}; at most {limit}",)

    def __str__(self) -> str:
        return str(self.args[0])


def check_count(field: str, n: float, limit: float, what: str) -> None:
    """Refuse ``n`` units of work (``what``, e.g. ``"evaluate {} masses"``) above ``limit``."""
    if not (math.isfinite(n) and n <= limit):
        raise BudgetError(field, what.format(count(n)), count(limit))


def check_int(
    field: str, value: object, *, low: int = 1, high: int | None = None, what: str = "use {}"
) -> int:
    """``value`` as an int in ``[low, high]``; else a :class:`ConfigError` naming ``field``.

    Above ``high`` the error is a :class:`BudgetError` that says what ``value`` would
    do (``what``, e.g. ``"start {} worker processes"``).
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"{field}: expected an integer, got {type(value).__name__}")
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        raise ConfigError(field, "an integer", value)
    v = int(value)
    if v < low:
        raise ConfigError(field, f"an integer >= {low}", value)
    if high is not None and v > high:
        raise BudgetError(field, what.format(count(v)), count(high), value)
    return v


def num_envs_from(field: str, value: object) -> int:
    """A vector environment's ``num_envs``: an integer in ``[1, MAX_NUM_ENVS]``.

    Checked before any world is prepared or any buffer allocated; a NumPy scalar
    counts as its Python value, anything else (a bool, a string) is refused.
    """
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(field, "a positive integer", value)
    return check_int(field, value, low=1, high=MAX_NUM_ENVS, what="step {} worlds in one batch")


def workers_from(field: str, value: object) -> int:
    """A ``--workers`` value: an integer in ``[1, max_workers()]``."""
    return check_int(field, value, low=1, high=max_workers(), what="start {} worker processes")
