"""The result's one list of logged arrays (:data:`cooplift.sim.result.ARRAYS`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.result import ARRAYS, SimulationResult


def test_every_logged_array_of_a_result_is_in_arrays_and_thinned():
    res = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.02}).run()
    logged = {
        f.name
        for f in dataclasses.fields(SimulationResult)
        if isinstance(getattr(res, f.name), np.ndarray)
        and len(getattr(res, f.name)) == len(res.time)
    }
    assert logged == set(ARRAYS)  # a new logged field must join the one list
    thin = res.thinned(2)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(thin, name), getattr(res, name)[::2])
