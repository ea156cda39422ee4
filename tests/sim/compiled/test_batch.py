"""The batch engine: N worlds in one compiled call equal N single composed runs, bit for bit.

Each world has its own draw of the scenario's randomness (``with_draw``) and one
carries another payload, so the worlds differ in parameters, seeds and initial
states; every logged array, extra, status and message of each world must equal
the single composed run of the same prepared scenario.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import full_only
from cooplift.errors import ConfigError
from cooplift.scenarios import builtin_names, load_scenario, with_overrides
from cooplift.sim.compiled.batch import batch_plan, run_batch
from cooplift.sim.compiled.compose import kernel_plan, run_composed
from cooplift.sim.period import ARRAYS

#: Which built-in runs as a batch, and why not where it does not.
BATCH_CENSUS = {
    "cable-lift-4": "refused: its plant offers no kernel (events located in the step)",
    "cable-point-3": "refused: its plant offers no kernel (events located in the step)",
    "paper-a-grasp": "batch",
    "paper-a-mission": "not a batch: three loops joined by the grasp and release maps",
    "paper-a-point-to-point": "batch",
    "paper-a-spiral": "batch",
    "paper-b-cooperative": "batch",
    "paper-b-cooperative-miss": "batch",
    "paper-b-independent": "batch",
    "single-arm-line": "batch",
    "three-ur5-plate": "batch",
    "two-panda-box": "batch",
}
SHORT = {"sim.t_final": 0.2, "requirements.error_after": 0.0}


def test_the_batch_census_lists_every_builtin_scenario():
    assert sorted(BATCH_CENSUS) == builtin_names()


def _worlds(name: str, n: int = 3):
    sc = with_overrides(load_scenario(name), SHORT)
    scs = [sc.with_draw(w) for w in range(n)]
    scs[-1] = scs[-1].with_payload(1.25 * sc.payload_kg)
    return scs


#: One built-in of each kind the batch runs, always tested; the rest with COOPLIFT_FULL_TESTS=1.
ONE_PER_KIND = frozenset(
    {"single-arm-line", "paper-b-cooperative", "paper-a-spiral", "two-panda-box"}
)


@pytest.mark.parametrize(
    "name",
    full_only(*sorted(k for k, v in BATCH_CENSUS.items() if v == "batch"), keep=ONE_PER_KIND),
)
def test_a_batch_equals_its_single_runs_bit_for_bit(name):
    scs = _worlds(name)
    singles = []
    for sc in scs:
        prep = sc.prepare()
        plan, why = kernel_plan(prep)
        assert plan is not None, why
        singles.append(run_composed(prep, plan))
    batch = run_batch([sc.prepare() for sc in scs])
    assert any(a.states.tobytes() != singles[0].states.tobytes() for a in singles[1:])
    for one, many in zip(singles, batch, strict=True):
        assert many.status is one.status and many.message == one.message
        for key in ARRAYS:
            np.testing.assert_array_equal(getattr(many, key), getattr(one, key), err_msg=key)
        assert many.extras.keys() == one.extras.keys()
        for key in one.extras:
            np.testing.assert_array_equal(many.extras[key], one.extras[key], err_msg=key)
        assert many.metadata["batch_worlds"] == len(scs)


@pytest.mark.parametrize(
    "name", sorted(k for k, v in BATCH_CENSUS.items() if v.startswith("refused"))
)
def test_a_scenario_without_kernels_is_refused_with_its_reason(name):
    sc = with_overrides(load_scenario(name), SHORT)
    try:
        prep = sc.prepare()
    except ConfigError as err:  # a robot model from an extra that is not installed
        if "extra installed" in str(err):
            pytest.skip(str(err))
        raise
    plans, why = batch_plan([prep])
    assert plans == [] and why.startswith("world 0: ") and "\n" not in why
    with pytest.raises(ConfigError, match=r"^batch: .*world 0: "):
        run_batch([prep])


def test_worlds_of_different_compositions_are_refused():
    a = with_overrides(load_scenario("paper-b-cooperative"), SHORT).prepare()
    b = with_overrides(load_scenario("single-arm-line"), SHORT).prepare()
    plans, why = batch_plan([a, b])
    assert plans == [] and why.startswith("world 1: its controller kernels differ")


def test_a_plugin_of_named_records_runs_as_a_batch_equal_to_its_single_runs(monkeypatch):
    """A user's ``KernelController`` (named records) is first-class in the batch too."""
    from pathlib import Path

    from conftest import make_importable

    plugins = Path(__file__).resolve().parents[3] / "examples" / "plugins"
    make_importable(monkeypatch, plugins)
    sc = with_overrides(load_scenario(plugins / "pd_kernel.toml"), SHORT)
    scs = [sc, sc.with_payload(1.25 * sc.payload_kg)]
    preps = [s.prepare() for s in scs]
    plan, why = kernel_plan(preps[0])
    assert plan is not None and plan["controller"].named, why
    singles = [run_composed(s.prepare(), kernel_plan(s.prepare())[0]) for s in scs]
    batch = run_batch(preps)
    assert singles[0].states.tobytes() != singles[1].states.tobytes()
    for one, many in zip(singles, batch, strict=True):
        assert many.status is one.status
        for key in ARRAYS:
            np.testing.assert_array_equal(getattr(many, key), getattr(one, key), err_msg=key)


def test_a_plant_plugin_of_named_records_runs_as_a_batch_equal_to_its_single_runs(monkeypatch):
    """F13: a ``KernelPlant`` of named records (the spring-balanced arm) in a batch.

    The batch wrapper calls the plant's ``task`` and the trajectory's ``evaluate``
    after each period itself; a named plant must get the records its kernel
    names, not every record positionally.
    """
    from pathlib import Path

    from conftest import make_importable

    plugins = Path(__file__).resolve().parents[3] / "examples" / "plugins"
    make_importable(monkeypatch, plugins)
    sc = with_overrides(load_scenario(plugins / "spring_kernel.toml"), SHORT)
    scs = [sc, sc.with_payload(1.25 * sc.payload_kg)]
    plan, why = kernel_plan(scs[0].prepare())
    assert plan is not None and plan["plant"].named, why
    singles = [run_composed(s.prepare(), kernel_plan(s.prepare())[0]) for s in scs]
    batch = run_batch([s.prepare() for s in scs])
    assert singles[0].states.tobytes() != singles[1].states.tobytes()
    for one, many in zip(singles, batch, strict=True):
        assert many.status is one.status and many.message == one.message
        for key in ARRAYS:
            np.testing.assert_array_equal(getattr(many, key), getattr(one, key), err_msg=key)
