"""Wind and parametric uncertainty.

Every wind model is a :class:`~cooplift.protocols.Disturbance` whose ``force``
returns the world-frame wind velocity (3,) [m/s]; the flying plants turn it
into drag on each body's relative airspeed.  Random models take a seeded
``numpy.random.Generator``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cooplift._lazy import lazy_exports

if TYPE_CHECKING:  # the names, for type checkers; imported on first use at run time
    from cooplift.disturbances.dryden import DrydenTurbulence
    from cooplift.disturbances.uncertainty import perturb_quadrotor, perturb_team
    from cooplift.disturbances.wind import ConstantWind, DiscreteGust, SumWind
    from cooplift.protocols import NoDisturbance

#: Where each public name lives (submodules are imported on first use).
_EXPORTS = {
    "ConstantWind": "wind",
    "DiscreteGust": "wind",
    "DrydenTurbulence": "dryden",
    "NoDisturbance": "cooplift.protocols",
    "SumWind": "wind",
    "perturb_quadrotor": "uncertainty",
    "perturb_team": "uncertainty",
}

__all__ = [
    "ConstantWind",
    "DiscreteGust",
    "DrydenTurbulence",
    "NoDisturbance",
    "SumWind",
    "perturb_quadrotor",
    "perturb_team",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
