"""The composed loop's slot for a plant that steps itself (``advance``, compose.py)."""

from __future__ import annotations

import dataclasses

import numpy as np

from cooplift.plants.cable_team import CableTeam
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.compiled.compose import kernel_plan, loop_source


def _prep():
    return with_overrides(load_scenario("cable-point-3"), {"sim.t_final": 0.1}).prepare()


def test_an_advance_kernel_replaces_the_rk4_block():
    """The generated body calls the plant's advance (with the step's three disturbance
    samples) and never its derivative; the other plants' bodies keep their RK4 block."""
    prep = _prep()
    plan, why = kernel_plan(prep)
    assert plan is not None, why
    n, m = prep.plant.n_states, prep.plant.n_inputs
    _, body, names = loop_source(plan, n, m, 4, 3, n + 1)
    assert "plant_advance(tt, x, ua, d0, d1, d2, h" in body
    assert "plant_derivative(" not in body
    assert "cooplift.plants._cable_kernels:advance" in names
    rk4 = dict(plan)
    rk4["plant"] = dataclasses.replace(
        plan["plant"],
        functions={k: v for k, v in plan["plant"].functions.items() if k != "advance"},
    )
    _, plain, _ = loop_source(rk4, n, m, 4, 3, n + 1)
    assert "plant_advance" not in plain and "plant_derivative(tt, x, ua, d, k1" in plain
    assert "d0 = d.copy()" not in plain


def test_a_plant_that_steps_itself_without_an_advance_kernel_runs_as_python():
    """A subclass that replaces advance() would be integrated by RK4 if its inherited
    kernels ran: the plan refuses it, naming advance."""

    class Mine(CableTeam):
        def advance(self, t, x, u, force, h):
            return super().advance(t, x, u, force, h)

    prep = _prep()
    prep = dataclasses.replace(prep, plant=Mine(prep.plant.params))
    plan, why = kernel_plan(prep)
    assert plan is None and "advance" in why
    res = prep.run()
    assert res.status.ok and np.all(np.isfinite(res.states))
