"""Checks of public functions' arguments: a wrong type or value is named at once.

A wrong type raises :class:`TypeError`, a wrong value :class:`ConfigError`
(a :class:`ValueError`); both messages start with the argument's name, e.g.
``t: expected a finite time >= 0 s, got -1.0``.  The public functions call these
first, before any work.
"""

from __future__ import annotations

import math
import operator
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cooplift.errors import ConfigError

__all__ = ["mapping", "number", "path", "plant", "scenario", "text"]


def _type_error(name: str, what: str, value: Any) -> TypeError:
    return TypeError(f"{name}: expected {what}, got {type(value).__name__}")


def number(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    strict: bool = False,
    what: str = "a finite number",
) -> float:
    """``value`` as a finite float, at least ``low`` (above it when ``strict``)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:  # NumPy scalars and 0-d arrays
            import numpy as np

            if isinstance(value, np.generic | np.ndarray) and np.ndim(value) == 0:
                value = float(value)
            else:
                raise _type_error(name, what, value)
        except ImportError:  # pragma: no cover - NumPy is a dependency
            raise _type_error(name, what, value) from None
    v = float(value)
    ok = math.isfinite(v) and (low is None or (v > low if strict else v >= low))
    if not ok:
        raise ConfigError(name, what, value)
    return v


def text(name: str, value: Any, *, optional: bool = False) -> str | None:
    """``value`` as a string (or ``None`` when ``optional``)."""
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise _type_error(name, "a string" + (" or None" if optional else ""), value)
    return value


def path(name: str, value: Any) -> Path:
    """``value`` as a :class:`~pathlib.Path` (a ``str`` or an ``os.PathLike``)."""
    if isinstance(value, bytes) or not isinstance(value, str | os.PathLike):
        raise _type_error(name, "a path (str or os.PathLike)", value)
    return Path(value)


def mapping(name: str, value: Any) -> Mapping[str, Any]:
    """``value`` as a mapping whose keys are strings."""
    if not isinstance(value, Mapping):
        raise _type_error(name, "a mapping of dotted paths to values", value)
    for key in value:
        if not isinstance(key, str):
            raise TypeError(f"{name}: expected string keys, got {type(key).__name__} {key!r}")
    return value


def scenario(name: str, value: Any) -> Any:
    """``value``, a scenario object (:class:`~cooplift.scenarios.base.ScenarioBase`)."""
    # by its class's ancestry: this layer does not import the scenarios (import-linter)
    is_scenario = any(
        c.__name__ == "ScenarioBase" and c.__module__ == "cooplift.scenarios.base"
        for c in type(value).__mro__
    )
    if not is_scenario:
        hint = " (load it with cooplift.scenarios.load_scenario)" if isinstance(value, str) else ""
        raise _type_error(name, f"a scenario object{hint}", value)
    return value


def plant(name: str, value: Any) -> Any:
    """``value``, a plant: ``n_states``, ``n_inputs`` and a callable ``derivative``."""

    def counts(attr: str) -> bool:
        try:
            operator.index(getattr(value, attr))
        except (AttributeError, TypeError):
            return False
        return True

    ok = value is not None and callable(getattr(value, "derivative", None))
    if not (ok and counts("n_states") and counts("n_inputs")):
        raise _type_error(
            name, "a plant (cooplift.protocols.Plant: n_states, n_inputs, derivative)", value
        )
    return value
