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

from __future__ import annotations

from typing import TYPE_CHECKING

from cooplift._lazy import lazy_exports

if TYPE_CHECKING:  # the names, for type checkers; imported on first use at run time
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

#: Where each public name lives (submodules are imported on first use).
_EXPORTS = {
    "CapacityResult": "search",
    "Constraint": "constraints",
    "DEFAULT_ERROR_BOUND": "constraints",
    "ErrorBound": "constraints",
    "Evaluation": "search",
    "InputEnvelope": "constraints",
    "Margin": "constraints",
    "RunCompleted": "constraints",
    "ScenarioFeasibility": "scenario",
    "compare_capacity": "scenario",
    "default_error_bound": "constraints",
    "policy_types": "scenario",
    "scenario_capacity": "scenario",
    "search_capacity": "search",
    "select": "scenario",
    "standard_constraints": "constraints",
}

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
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
