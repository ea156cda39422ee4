"""Defaults are the calibrated values the built-in scenarios use.

For each kind, a file with only the required keys (plus what a paper case
genuinely changes) validates to the built-in scenario it was cut from and runs
identically; an absent ``[wind]`` means no wind.
"""

from __future__ import annotations

import numpy as np
import pytest

from cooplift.disturbances import NoDisturbance
from cooplift.scenarios import load_scenario, parse_scenario
from cooplift.scenarios.base import builtin_path, read_toml

GUST = {"type": "gust", "amplitude": [3.0, 0.0, 0.0], "start": 5.0, "rise_time": 2.0, "end": 11.0}

#: kind -> (built-in it was cut from, the minimal document)
CUT_FROM = {
    "single_arm": ("single-arm-line", {"kind": "single_arm", "sim": {"t_final": 5.0}}),
    "dual_arm": ("paper-b-cooperative", {"kind": "dual_arm", "sim": {"t_final": 5.0}}),
    # Paper A's cases add the 1-cos gust (a paper case, not a default: no wind by default)
    "quad_team": ("paper-a-spiral", {"kind": "quad_team", "sim": {"t_final": 40.0}, "wind": GUST}),
}

_LABELS = ("name", "description", "requirements")


def _dump(sc) -> dict:
    d = sc.model_dump(mode="json")
    return {k: v for k, v in d.items() if k not in _LABELS}


@pytest.mark.parametrize("kind", list(CUT_FROM))
def test_a_file_with_only_the_required_keys_runs_like_its_builtin(kind):
    name, doc = CUT_FROM[kind]
    mini, full = parse_scenario(doc), load_scenario(name)
    assert _dump(mini) == _dump(full)
    a, b = mini.run(), full.run()
    assert a.status is b.status
    for field in ("time", "states", "input_commanded", "input_applied", "task"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


@pytest.mark.parametrize(
    "name",
    [
        "paper-a-spiral",
        "paper-a-point-to-point",
        "paper-a-grasp",
        "paper-b-cooperative",
        "paper-b-independent",
        "paper-b-cooperative-miss",
        "single-arm-line",
    ],
)
def test_builtin_files_do_not_restate_defaults(name):
    # every leaf a built-in file gives differs from the default of its kind (labels, the seed
    # and selection keys such as controller.type may be restated, for the reader)
    raw = read_toml(builtin_path(name))
    base = parse_scenario({"kind": raw["kind"], "sim": {"t_final": raw["sim"]["t_final"]}})
    dflt = base.model_dump(mode="json")

    def walk(doc, ref, path):
        for k, v in doc.items():
            r = ref.get(k) if isinstance(ref, dict) else None
            if isinstance(v, dict):
                walk(v, r or {}, f"{path}{k}.")
            elif isinstance(v, list) and v and isinstance(v[0], dict):
                continue  # [[quadrotors]]: a layout, compared as a whole by validation
            elif k not in ("kind", "name", "description", "seed", "t_final", "type", "mode"):
                assert v != r, f"{name}: {path}{k} = {v!r} restates the default"

    walk(raw, dflt, "")


def test_no_wind_without_a_wind_section():
    sc = parse_scenario({"kind": "quad_team", "sim": {"t_final": 2.0}})
    assert sc.wind.type == "none"
    assert isinstance(sc.prepare().disturbance, NoDisturbance)
    # an empty [wind] table is no wind either; the gust must be asked for
    assert (
        parse_scenario({"kind": "quad_team", "sim": {"t_final": 2.0}, "wind": {}}).wind.type
        == "none"
    )
    gusty = parse_scenario({"kind": "quad_team", "sim": {"t_final": 8.0}, "wind": GUST})
    calm = parse_scenario({"kind": "quad_team", "sim": {"t_final": 8.0}})
    ra, rb = gusty.run(), calm.run()
    assert not np.array_equal(ra.states, rb.states)


def test_a_partial_arm_section_keeps_the_kind_defaults():
    # [right_arm] with one key used to put the right arm's base at the left arm's
    sc = parse_scenario(
        {
            "kind": "dual_arm",
            "sim": {"t_final": 1.0},
            "right_arm": {"masses": [4.0, 3.0, 1.5]},
            "controller": {"right": {"q": 60.0}},
        }
    )
    assert sc.right_arm.base == [0.5, 0.0] and sc.left_arm.base == [-0.5, 0.0]
    assert sc.right_arm.inertias == [1.0, 0.5, 0.2]
    assert sc.controller.right.r == [1e-3, 1e-3, 1e-3]
