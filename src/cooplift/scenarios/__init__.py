"""Scenarios: TOML files validated by pydantic, one module per kind.

``load_scenario("single-arm-line")`` or ``load_scenario("my.toml")`` returns a
scenario object; ``scenario.run()`` returns a :class:`~cooplift.sim.SimulationResult`.
Built-in scenarios live in ``scenarios/builtin/*.toml``.
"""

from cooplift.scenarios.base import (
    KINDS,
    Prepared,
    ScenarioBase,
    builtin_names,
    builtin_text,
    load_scenario,
    parse_scenario,
    plugin_modules,
    with_overrides,
)

__all__ = [
    "KINDS",
    "Prepared",
    "ScenarioBase",
    "builtin_names",
    "builtin_text",
    "load_scenario",
    "parse_scenario",
    "plugin_modules",
    "with_overrides",
]
