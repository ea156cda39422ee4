"""Wind and parametric uncertainty.

Every wind model is a :class:`~cooplift.protocols.Disturbance` whose ``force``
returns the world-frame wind velocity (3,) [m/s]; the flying plants turn it
into drag on each body's relative airspeed.  Random models take a seeded
``numpy.random.Generator``.
"""

from cooplift.disturbances.dryden import DrydenTurbulence
from cooplift.disturbances.uncertainty import perturb_quadrotor, perturb_team
from cooplift.disturbances.wind import ConstantWind, DiscreteGust, SumWind
from cooplift.protocols import NoDisturbance

__all__ = [
    "ConstantWind",
    "DiscreteGust",
    "DrydenTurbulence",
    "NoDisturbance",
    "SumWind",
    "perturb_quadrotor",
    "perturb_team",
]
