"""Typed exceptions raised by cooplift.

Every error a user can cause derives from :class:`CoopliftError`; the CLI turns
those into a one-line message and exit code 2.  Numerical failures that happen
*during* a run (a Riccati equation without stabilising solution, a diverging
state) are raised as typed exceptions by the component that detects them and
turned into an :class:`~cooplift.sim.ExitStatus` by the simulation loop.
"""

from __future__ import annotations

__all__ = [
    "FOUNDATIONS",
    "ConfigError",
    "CoopliftError",
    "DimensionError",
    "InfeasibleLoadError",
    "PayloadTipped",
    "ResultError",
    "RiccatiError",
    "SimulationDiverged",
    "StoreError",
    "UnreachablePoseError",
]


#: Top-level packages cooplift is built on: a frame of theirs in a traceback is not a
#: user's own code (an error NumPy raises for a user's call is charged to the call).
FOUNDATIONS = frozenset(
    {
        "numpy",
        "scipy",
        "numba",
        "llvmlite",
        "matplotlib",
        "pydantic",
        "pydantic_core",
        "typer",
        "click",
        "rich",
        "dask",
        "distributed",
        "control",
        "slycot",
        "gymnasium",
        "pandas",
        "pyarrow",
    }
)

#: Characters of a bad value quoted in an error message (the rest is elided).
QUOTE_LIMIT = 300


def short_repr(value: object, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` of at most ``limit`` characters, safe for any nesting depth."""
    import reprlib

    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxset = 4, 12, 12, 12, 12
    r.maxstring, r.maxother, r.maxlong = limit, limit, limit
    try:
        text = r.repr(value)
    except (RecursionError, ValueError):  # a pathological object
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 4] + " ..."


class CoopliftError(Exception):
    """Base class of every error cooplift raises on purpose."""


class ConfigError(CoopliftError, ValueError):
    """A user-supplied value is invalid.

    Parameters
    ----------
    field
        Dotted path of the offending field, e.g. ``"arms[1].lengths[2]"``.
    expected
        What was expected, in words, e.g. ``"a positive number (kg)"``.
    got
        The value that was given (optional, shown with ``repr``).
    """

    def __init__(self, field: str, expected: str, got: object = ...) -> None:
        self.field = field
        self.expected = expected
        self.got = got
        msg = f"{field}: expected {expected}"
        if got is not ...:
            msg += f", got {short_repr(got)}"
        super().__init__(msg)


class DimensionError(CoopliftError, ValueError):
    """Arrays with incompatible shapes were passed to a numerical routine."""


class UnreachablePoseError(CoopliftError, ValueError):
    """A task-space pose lies outside a manipulator's workspace."""


class InfeasibleLoadError(CoopliftError, ValueError):
    """The actuators cannot hold (or lift) the requested payload even at rest."""


class RiccatiError(CoopliftError, ArithmeticError):
    """An algebraic Riccati equation has no stabilising solution.

    Attributes
    ----------
    cause
        Short machine-readable reason: ``"non-finite"``, ``"not-stabilisable"``,
        ``"imaginary-axis"``, ``"singular-R"``, ``"not-converged"``, ``"residual"``
        or ``"dimension"``.
    """

    def __init__(self, cause: str, message: str) -> None:
        self.cause = cause
        super().__init__(f"{cause}: {message}")


class SimulationDiverged(CoopliftError, ArithmeticError):
    """The simulated state left its bound or became non-finite."""


class PayloadTipped(CoopliftError, ArithmeticError):
    """A resting payload's cables would tip it about an edge, which the model does not
    cover (:class:`~cooplift.plants.cable_team.CableTeam`): the run ends with status
    ``payload_tipped``."""


class StoreError(CoopliftError):
    """A results database is missing, corrupt or not a cooplift store."""


class ResultError(ConfigError):
    """A saved result (a run directory) is missing a file, damaged or not cooplift's.

    Raised by :func:`cooplift.load_result` and ``cooplift report`` for every
    defect of a result's files (a truncated or corrupt time series, a column
    of text, a layout of the wrong types, a FIFO where a file should be ...),
    never the raw ``BadZipFile``, ``KeyError`` or ``MemoryError``.  ``field``
    names the file (and, where it applies, the entry inside it); the message
    says what was expected.
    """
