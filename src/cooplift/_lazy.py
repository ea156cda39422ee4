"""Package namespaces whose names are imported on first use.

A package ``__init__`` that re-exports names from its submodules would import
every submodule (and what they import: numba kernels, SciPy, other kinds'
plants) as soon as any one submodule is used.  Instead it declares where each
name lives::

    _EXPORTS = {"DrydenTurbulence": "dryden", "ConstantWind": "wind"}
    __all__ = sorted(_EXPORTS)
    __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

and ``from cooplift.disturbances import ConstantWind`` imports only ``wind``.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: ``exports`` maps a name to its submodule.

    A submodule is given relative to the package (``"wind"``) or absolute
    (``"cooplift.protocols"``).  The value is cached in the package's namespace
    after the first access.
    """

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        full = module if "." in module else f"{package}.{module}"
        value = getattr(importlib.import_module(full), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *exports})

    return __getattr__, __dir__
