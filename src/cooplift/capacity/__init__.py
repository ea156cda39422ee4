"""Dynamic load-carrying capacity (DLCC): the heaviest payload a team carries (models.md §8).

- :mod:`~cooplift.capacity.search`: the stepping + bisection search on any
  feasibility callable (:func:`search_capacity`);
- :mod:`~cooplift.capacity.scenario`: the search on a scenario, per controller
  and policy (:func:`scenario_capacity`, :func:`compare_capacity`);
- :mod:`~cooplift.capacity.plots`: margins against payload mass;
- :mod:`~cooplift.capacity.uncertain`: the capacity with a confidence bound on its pass
  probability over N draws of the uncertainty (:func:`uncertain_capacity`), with the
  Clopper-Pearson bounds of :mod:`~cooplift.capacity.confidence`.

A payload is feasible when its run meets the scenario's requirements: C1
(actuator envelope), C2 (error bound), C3 (run completed), the
:class:`~cooplift.requirements.Constraint` objects of :mod:`cooplift.requirements`,
which the engine's verdict uses too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from cooplift._lazy import lazy_exports

if TYPE_CHECKING:  # the names, for type checkers; imported on first use at run time
    from cooplift.capacity.scenario import (
        ScenarioFeasibility,
        compare_capacity,
        policy_types,
        scenario_capacity,
        select,
    )
    from cooplift.capacity.search import CapacityResult, Evaluation, search_capacity
    from cooplift.capacity.uncertain import UncertainFeasibility, uncertain_capacity

#: Where each public name lives (submodules are imported on first use).
_EXPORTS = {
    "CapacityResult": "search",
    "Evaluation": "search",
    "ScenarioFeasibility": "scenario",
    "compare_capacity": "scenario",
    "policy_types": "scenario",
    "scenario_capacity": "scenario",
    "search_capacity": "search",
    "select": "scenario",
    "UncertainFeasibility": "uncertain",
    "uncertain_capacity": "uncertain",
}

__all__ = [
    "CapacityResult",
    "Evaluation",
    "ScenarioFeasibility",
    "UncertainFeasibility",
    "compare_capacity",
    "policy_types",
    "scenario_capacity",
    "search_capacity",
    "select",
    "uncertain_capacity",
]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
