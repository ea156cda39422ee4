"""Running a scenario inside a study: Ctrl-C stops the study.

:meth:`cooplift.scenarios.ScenarioBase.run` returns a result with status
``interrupted`` when Ctrl-C arrives during the loop (so that ``cooplift run``
can save what it ran).  A study of many runs (``reproduce``, ``docs-numbers``)
must stop instead of carrying a partial case into its report.
"""

from __future__ import annotations

from typing import Any

from cooplift.sim.result import ExitStatus, SimulationResult


def run_or_stop(scenario: Any) -> SimulationResult:
    """``scenario.run()``; an interrupted run raises :class:`KeyboardInterrupt`."""
    res = scenario.run()
    if res.status is ExitStatus.INTERRUPTED:
        raise KeyboardInterrupt
    return res
