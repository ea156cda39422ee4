"""Controllers: ``update(t, state, reference) -> command``.

See :class:`cooplift.protocols.Controller`.

- :mod:`~cooplift.controllers.sdre`: nominal SDRE tracking and the arm compensation ``u_add``.
- :mod:`~cooplift.controllers.robust_sdre`: robust SDRE via the auxiliary system (Paper B).
- :mod:`~cooplift.controllers.miss`: mixed SDRE-SMC baseline (Paper B's MiSS).
- :mod:`~cooplift.controllers.rosmc`, :mod:`~cooplift.controllers.quad_sdre`,
  :mod:`~cooplift.controllers.quad_lqr`: quadrotor-team controllers (Paper A).
"""

from cooplift.controllers.sdre import ArmCompensation, SDRETracking

__all__ = ["ArmCompensation", "SDRETracking"]
