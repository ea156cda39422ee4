"""Typed exceptions raised by cooplift.

Every error a user can cause derives from :class:`CoopliftError`; the CLI turns
those into a one-line message and exit code 2.  Numerical failures that happen
*during* a run (a Riccati equation without stabilising solution, a diverging
state) are raised as typed exceptions by the component that detects them and
turned into an :class:`~cooplift.sim.ExitStatus` by the simulation loop.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "CoopliftError",
    "DimensionError",
    "InfeasibleLoadError",
    "RiccatiError",
    "SimulationDiverged",
    "StoreError",
    "UnreachablePoseError",
]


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
            msg += f", got {got!r}"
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


class StoreError(CoopliftError):
    """A results database is missing, corrupt or not a cooplift store."""
