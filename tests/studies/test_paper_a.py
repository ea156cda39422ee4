"""Paper A scenarios, their bad-input errors and the reproduction report (quick)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cooplift.errors import ConfigError
from cooplift.scenarios import builtin_names, builtin_text, load_scenario, with_overrides

PAPER_A = ("paper-a-grasp", "paper-a-point-to-point", "paper-a-spiral")


def test_the_paper_a_scenarios_are_built_in_and_printable():
    names = builtin_names()
    for name in PAPER_A:
        assert name in names
        text = builtin_text(name)
        assert 'kind = "quad_team"' in text
        sc = load_scenario(name)
        assert sc.name == name
        assert load_scenario(name).to_toml()  # round trips through the writer


@pytest.mark.parametrize(
    "overrides, field",
    [
        # two grasp points on top of each other
        (
            {
                "quadrotors": [
                    {"position": [0.5, 0, 0]},
                    {"position": [0, 0.5, 0]},
                    {"position": [0.5, 0.0, 0.0]},
                    {"position": [0, -0.5, 0]},
                ]
            },
            r"quadrotors\[2\]\.position",
        ),
        # more payload than four set-B vehicles lift at full speed (about 6.6 kg)
        ({"payload.mass": 9.0}, r"payload\.mass"),
        ({"payload.mass": -1.0}, r"payload\.mass"),
        ({"controller.type": "pid"}, r"controller\.type"),
        ({"wind.end": 5.5}, r"wind\.end"),
    ],
)
def test_bad_input_is_one_config_error_naming_the_field(overrides, field):
    with pytest.raises(ConfigError, match=field) as err:
        sc = with_overrides(load_scenario("paper-a-point-to-point"), overrides)
        sc.prepare()
    assert "\n" not in str(err.value)


def test_rank_deficient_allocation_names_the_layout():
    # thrust-only split with two vehicles on the x axis: no roll authority
    sc = with_overrides(
        load_scenario("paper-a-point-to-point"),
        {
            "quadrotors": [{"position": [0.5, 0, 0]}, {"position": [-0.5, 0, 0]}],
            "controller.allocation_weights": [1.0, 1e12, 1e12, 1.0],
        },
    )
    with pytest.raises(ConfigError, match=r"quadrotors\[\*\]\.position"):
        sc.prepare()


def test_grasp_vehicles_arrive_together():
    sc = with_overrides(load_scenario("paper-a-grasp"), {"sim.t_final": 6.0})
    res = sc.run()
    m = res.extra_metrics
    assert res.status.ok
    assert all(a is not None for a in m["arrival_times_s"])
    # the stated tolerance of the reproduction report
    from cooplift_studies.paper_a import ARRIVAL_TOLERANCE_S

    assert m["arrival_time_spread_s"] <= ARRIVAL_TOLERANCE_S
    # every approach is planned to end at grasp.duration: nobody arrives much later
    assert max(m["arrival_times_s"]) <= sc.grasp.duration + 0.5
    assert m["max_rotor_speed_rad_s"] <= m["rotor_speed_limit_rad_s"]


def test_carry_metrics_have_the_documented_keys():
    over = {"sim.t_final": 1.0, "seed": 3, "requirements.error_after": 0.0}
    sc = with_overrides(load_scenario("paper-a-spiral"), over)
    res = sc.run()
    m = res.metrics
    for key in (
        "max_position_error_m",
        "rms_position_error_m",
        "max_attitude_error_rad",
        "max_rotor_speed_rad_s",
        "rotor_saturated_fraction",
        "controller",
        "payload_kg",
        "seed",
    ):
        assert key in m
    assert m["controller"] == "rosmc" and m["seed"] == 3 and m["payload_kg"] == 0.5
    assert np.isfinite(m["max_position_error_m"])


def test_same_seed_same_run_different_seed_different_plant():
    base = with_overrides(load_scenario("paper-a-point-to-point"), {"sim.t_final": 1.0})
    a, b = base.run(), base.run()
    np.testing.assert_array_equal(a.states, b.states)
    c = with_overrides(base, {"seed": 5}).run()
    assert not np.array_equal(a.states, c.states)


@pytest.mark.slow
def test_reproduce_quick_writes_the_report(tmp_path):
    from cooplift_studies import paper_a

    out = tmp_path / "paper-a"
    small = {
        k: v
        for k, v in paper_a.CASES.items()
        if k in ("grasp", "grasp_sdre", "point_to_point", "point_to_point_sdre")
    }
    orig = paper_a.CASES
    paper_a.CASES = small
    quick_t = dict(paper_a.QUICK_T_FINAL)
    paper_a.QUICK_T_FINAL.update({"paper-a-grasp": 2.0, "paper-a-point-to-point": 2.0})
    try:
        metrics = paper_a.reproduce(out, quick=True)
    finally:
        paper_a.CASES = orig
        paper_a.QUICK_T_FINAL.update(quick_t)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["cases"].keys() == metrics["cases"].keys() == small.keys()
    for name in (
        "report.md",
        "team_point_to_point.gif",
        "grasp_angles.png",
        "point_to_point_motor_torque.png",
    ):
        assert (out / name).is_file()
    assert "| ROSMC tracks better" in (out / "report.md").read_text()
    assert not list(tmp_path.glob(".paper-a.*"))  # the temporary directory is gone
