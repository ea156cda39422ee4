"""Controllers: ``update(t, state, reference) -> command``.

See :class:`cooplift.protocols.Controller`.

- :mod:`~cooplift.controllers.sdre`: nominal SDRE tracking and the arm compensation ``u_add``.
- :mod:`~cooplift.controllers.robust_sdre`: robust SDRE via the auxiliary system (Paper B).
- :mod:`~cooplift.controllers.miss`: mixed SDRE-SMC baseline (Paper B's MiSS).
- :mod:`~cooplift.controllers.rosmc`, :mod:`~cooplift.controllers.quad_sdre`,
  :mod:`~cooplift.controllers.quad_lqr`: quadrotor-team controllers (Paper A).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cooplift._lazy import lazy_exports

if TYPE_CHECKING:  # the names, for type checkers; imported on first use at run time
    from cooplift.controllers.sdre import ArmCompensation, SDRETracking

#: Where each public name lives (submodules are imported on first use).
_EXPORTS = {
    "ArmCompensation": "sdre",
    "SDRETracking": "sdre",
}

__all__ = [
    "ArmCompensation",
    "SDRETracking",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
