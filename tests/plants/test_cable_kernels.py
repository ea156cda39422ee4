"""The cable kernels' work records (plants/_cable_kernels.py): no allocation per step,
and reusing the records changes no bit.

A physics step of :func:`~cooplift.plants._cable_kernels.advance` works in the plant's
work records (:func:`~cooplift.plants._cable_kernels.carve`), so a step without an
event allocates nothing (counted by numba's own allocator statistics); and every kernel
writes what it reads there before reading it, so the same call on records left dirty
by earlier steps gives the bits of a call on fresh ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from numba.core.runtime import _nrt_python, rtsys

from cooplift.plants import _cable_kernels as CK
from cooplift.scenarios import load_scenario


@pytest.fixture(scope="module")
def carrying():
    """cable-lift-4's plant with every cable taut, its rotor speeds held, after 20 steps
    (its work records hold those steps' numbers)."""
    prep = load_scenario("cable-lift-4").prepare()
    plant = prep.plant
    x = np.array(prep.x0, dtype=float)
    n = plant.n
    fo = CK.BODY * (n + 1)  # the cable flags
    x[fo : fo + n] = 1.0
    x = plant._project(x)
    u = np.full(4 * n, 240.0)
    calm = lambda t, s: np.zeros(3)  # noqa: E731
    for i in range(20):
        x = plant.advance(i * 1e-3, x, u, calm, 1e-3)
    return plant, x, u


@njit
def _steps(k, x, u, d, params, events, counts, info, work):
    code = 0
    for _ in range(k):
        code += CK.advance(0.0, x, u, d, d, d, 1e-3, *params, events, counts, info, *work)
    return code


def test_a_step_without_an_event_allocates_nothing(carrying):
    plant, x0, u = carrying
    params = tuple(plant._named.values())
    work = tuple(plant._work.values())
    log = (np.zeros((100, 4)), np.zeros(2, dtype=np.int64), np.zeros(2))
    d = np.zeros(3)
    _steps(1, x0.copy(), u, d, params, *log, work)  # compiled before counting
    was = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    try:
        counts = []
        for k in (1, 11):
            a0 = rtsys.get_allocation_stats().alloc
            assert _steps(k, x0.copy(), u, d, params, *log, work) == 0
            counts.append(rtsys.get_allocation_stats().alloc - a0)
    finally:
        if not was:
            _nrt_python.memsys_disable_stats()
    assert log[1][0] == 0, "the steps had an event: not the path under test"
    assert counts[1] == counts[0], f"10 more steps allocated {counts[1] - counts[0]} times"


def test_dirty_records_give_the_bits_of_fresh_ones(carrying):
    plant, x, u = carrying
    kp = plant.kernel_params
    wind = np.array([0.3, -0.2, 0.0])
    dirty = CK.carve(*plant._work.values())
    a, b = np.empty_like(x), np.empty_like(x)
    CK.derivative_ws(0.0, x, u, wind, a, *kp, dirty)
    CK.derivative(0.0, x, u, wind, b, *kp)
    assert np.array_equal(a, b)
    ga, gb = np.empty(plant.n + 1), np.empty(plant.n + 1)
    CK.event_values_ws(0.0, x, u, wind, ga, *kp, dirty)
    CK.event_values(0.0, x, u, wind, gb, *kp)
    assert np.array_equal(ga, gb)
    xs = x + 1e-6  # off the constraints: the projection works
    pa, pb = xs.copy(), xs.copy()
    CK.project_ws(pa, *kp, dirty)
    CK.project(pb, *kp)
    assert np.array_equal(pa, pb)
    assert not np.array_equal(pa, xs)


def test_records_of_another_plant_are_refused(carrying):
    plant, _x, _u = carrying
    other = CK.new_records(plant.n - 1, plant.n_states - 14)
    with pytest.raises(ValueError, match="work records do not match"):
        CK.carve(*other[:-1], plant._work["iwork"])


def test_the_rate_left_at_a_step_end_is_the_next_stage_bit_for_bit(carrying):
    plant, x0, u = carrying
    kp = plant.kernel_params
    d = np.array([0.0, 0.4, 0.0])
    x = x0.copy()
    rec = (*plant._named.values(), plant._events, plant._counts, plant._info)
    assert CK.advance(0.0, x, u, d, d, d, 1e-3, *rec, *plant._work.values()) == 0
    wrate = plant._work["wrate"]
    cached, fresh = np.empty_like(x), np.empty_like(x)
    assert CK._rate_cached(x, u, d, cached, wrate)
    CK.derivative(0.0, x, u, d, fresh, *kp)
    assert np.array_equal(cached, fresh)
    # another input, wind or state is not served from it
    assert not CK._rate_cached(x, u + 1.0, d, cached, wrate)
    assert not CK._rate_cached(x, u, d + 1e-12, cached, wrate)
    assert not CK._rate_cached(np.nextafter(x, 2.0), u, d, cached, wrate)
