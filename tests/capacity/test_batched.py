"""Studies' runs as batches of the compiled engine: each is its own ``run()``, answers kept.

- :func:`run_scenarios` gives every scenario the result (arrays, status, verdict,
  engine) or the exception its own ``run()`` gives, batching only what can batch;
- a capacity search whose rounds step together on threads evaluates the masses, and
  finds the capacity, of the same search run one mass at a time;
- the capacity with a confidence bound, its draws batched, is the one of the draws
  run one by one.
"""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.capacity.batched import can_batch, engine_of, run_scenarios
from cooplift.capacity.scenario import ScenarioFeasibility, scenario_capacity
from cooplift.capacity.search import search_capacity
from cooplift.capacity.uncertain import UncertainFeasibility, uncertain_capacity
from cooplift.errors import ConfigError
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.period import ARRAYS

GAMMA0 = [0.3, 0.1, 0.05, 0.5, 0.3, 0.2]


def _arm(t_final: float = 0.3):
    return with_overrides(
        load_scenario("single-arm-line"),
        {"uncertainty.gamma0": GAMMA0, "sim.t_final": t_final, "requirements.error_after": 0.0},
    )


def test_each_scenario_gets_the_result_of_its_own_run():
    sc = _arm()
    scs = [sc.with_draw(i) for i in range(3)]
    scs.append(with_overrides(sc.with_draw(3), {"sim.engine": "python"}))
    scs.append(sc.with_payload(30.0))  # the motors cannot hold it: run() raises
    scs.append(sc.with_draw(4).with_payload(5.0))
    got = run_scenarios(scs)
    assert [can_batch(s) for s in scs] == [True, True, True, False, False, True]
    for s, many in zip(scs, got, strict=True):
        try:
            one = s.run()
        except ConfigError as err:
            assert type(many) is type(err) and str(many) == str(err)
            continue
        assert not isinstance(many, BaseException)
        assert many.status is one.status and many.message == one.message
        assert many.verdict == one.verdict and many.metrics == one.metrics
        for key in ARRAYS:
            np.testing.assert_array_equal(getattr(many, key), getattr(one, key), err_msg=key)
        assert many.metadata["engine"] == one.metadata["engine"]
        assert many.metadata["engine_reason"] == one.metadata["engine_reason"]
    assert [engine_of(r) for r in got if not isinstance(r, BaseException)] == [
        "compiled-batch",
        "compiled-batch",
        "compiled-batch",
        "python",
        "compiled-batch",
    ]


def test_a_batched_capacity_search_is_the_search_run_one_mass_at_a_time():
    sc = _arm()
    kw = dict(start=3.0, step=3.0, tol=0.25)
    batched = scenario_capacity(sc, workers=2, error_bound=0.01, **kw)
    feas = ScenarioFeasibility(sc, 0.01)
    one_by_one = search_capacity(
        feas, batch=2, map_fn=lambda f, masses: [f(m) for m in masses], **kw
    )  # the masses of each round that a pool of two processes would run
    assert batched.capacity_kg == one_by_one.capacity_kg
    assert [e.mass_kg for e in batched.evaluations] == [e.mass_kg for e in one_by_one.evaluations]
    for a, b in zip(batched.evaluations, one_by_one.evaluations, strict=True):
        assert a.feasible == b.feasible and a.message == b.message
        assert [(m.name, m.value) for m in a.margins] == [(m.name, m.value) for m in b.margins]


@pytest.mark.parametrize("workers", [2, None])
def test_the_capacity_with_a_bound_is_that_of_its_draws_run_one_by_one(workers):
    sc = _arm()
    kw = dict(draws=12, confidence=0.9, pass_probability=0.6, step=6.0, tol=0.5)
    batched = uncertain_capacity(sc, workers=workers, **kw)
    ref = uncertain_capacity(sc, workers=1, **kw)  # one draw at a time, in this process
    assert batched.to_dict() == ref.to_dict()
    assert batched.runs >= ref.runs  # (a batch may run draws a decided mass did not need)


def test_only_a_draw_that_runs_many_is_batched():
    calls: list[int] = []

    def draw(item):
        calls.append(item[1])
        return item[0] < 5.0

    feas = UncertainFeasibility(draw, 12, 0.9, 0.6)
    feas.batched = True  # a plain callable has no `many`: run one by one
    assert feas(3.0).feasible and not feas(6.0).feasible
    assert calls[:12] == list(range(12))


def test_a_scenario_class_with_a_run_of_its_own_runs_its_own_way():
    base = _arm()

    class Tagged(type(base)):  # a user's subclass whose run() adds to the result
        def run(self, progress=None, *, keep_series=True):
            res = super().run(progress, keep_series=keep_series)
            res.metadata["tagged"] = True
            return res

    scs = [Tagged.model_validate(base.with_draw(i).model_dump(mode="json")) for i in range(2)]
    assert not can_batch(scs[0])
    assert all(r.metadata.get("tagged") for r in run_scenarios(scs))
