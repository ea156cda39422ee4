"""Dynamic load-carrying capacity (DLCC): the heaviest payload a team carries (SPEC §8).

- :mod:`~cooplift.capacity.constraints`: C1 (actuator envelope), C2 (error
  bound), C3 (run completed) as :class:`Constraint` objects with one verb,
  ``margin(result) -> Margin``;
- :mod:`~cooplift.capacity.search`: the stepping + bisection search on any
  feasibility callable (:func:`search_capacity`);
- :mod:`~cooplift.capacity.scenario`: the search on a scenario, per controller
  and policy (:func:`scenario_capacity`, :func:`compare_capacity`);
- :mod:`~cooplift.capacity.plots`: margins against payload mass.
"""

from cooplift.capacity.constraints import (
    DEFAULT_ERROR_BOUND,
    Constraint,
    ErrorBound,
    InputEnvelope,
    Margin,
    RunCompleted,
    default_error_bound,
    standard_constraints,
)
from cooplift.capacity.scenario import (
    ScenarioFeasibility,
    compare_capacity,
    policy_types,
    scenario_capacity,
    select,
)
from cooplift.capacity.search import CapacityResult, Evaluation, search_capacity

__all__ = [
    "DEFAULT_ERROR_BOUND",
    "CapacityResult",
    "Constraint",
    "ErrorBound",
    "Evaluation",
    "InputEnvelope",
    "Margin",
    "RunCompleted",
    "ScenarioFeasibility",
    "compare_capacity",
    "default_error_bound",
    "policy_types",
    "scenario_capacity",
    "search_capacity",
    "select",
    "standard_constraints",
]
