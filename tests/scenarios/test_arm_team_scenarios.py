"""Scenario kind ``arm_team`` and its built-ins (``two-panda-box``, ``three-ur5-plate``)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from cooplift.cli import main
from cooplift.plants import _chain_kernels as CK
from cooplift.scenarios.base import load_scenario, with_overrides
from cooplift.sim import check_components
from cooplift.sim.result import ExitStatus

BUILTINS = ["two-panda-box", "three-ur5-plate"]


@pytest.fixture(scope="module")
def prepared():
    out = {}
    for name in BUILTINS:
        sc = with_overrides(load_scenario(name), {"sim.t_final": 1.0})
        out[name] = (sc, sc.prepare())
    return out


@pytest.mark.parametrize("name", BUILTINS)
def test_builtin_starts_closed_and_its_reference_follows_the_path(prepared, name):
    sc, prep = prepared[name]
    plant, ref, x0 = prep.plant, prep.trajectory, prep.x0
    team = plant.team
    check_components(plant, prep.controller, ref, x0)
    assert np.abs(team.grasp_errors(x0)).max() < 1e-10
    assert np.array_equal(ref(0.0).position, x0[: team.n])
    assert np.abs(ref(0.0).velocity).max() < 1e-9  # rest to rest
    # along the move, each arm's reference puts its tip on its grasp of the desired object
    path = sc._path()
    R, p = np.empty((3, 3)), np.empty(3)
    for t in (0.6, 0.8, 1.0):
        q = ref(t).position
        p_o, R_o = path(t)[:2]
        for k, arm in enumerate(team.arms):
            qk = q[team.arm_slice(k)]
            CK.frame_placement(arm.topo, arm.body, qk, arm.tip_joint, arm.tip_R, arm.tip_p, R, p)
            assert np.abs(p - (p_o + R_o @ team.gp[k])).max() < 1e-5
            assert np.abs(R - R_o @ team.gR[k]).max() < 1e-5


def test_two_panda_box_short_run_passes():
    sc = with_overrides(load_scenario("two-panda-box"), {"sim.t_final": 0.3})
    res = sc.run()
    assert res.status is ExitStatus.COMPLETED and res.verdict is not None and res.verdict.passed
    assert res.metadata["robots"] == ["panda", "panda"]
    assert res.input_names[1] == "arm0 panda_joint2 [N m]"
    assert np.max(res.extras["grasp_error"]) < 1e-8


def test_policies_payload_and_controllers():
    sc = load_scenario("two-panda-box")
    assert type(sc).policy_types == ("independent", "team")
    assert sc.with_policy("independent").controller.policy == "independent"
    assert sc.with_payload(5.0).payload_kg == 5.0
    assert sc.with_controller("computed_torque").controller.type == "computed_torque"
    with pytest.raises(Exception, match="controller.type"):
        sc.with_controller("nope")


@pytest.mark.parametrize(
    ("arm", "field"),
    [
        ({"urdf": "BROKEN", "tip": "tool"}, "arms[0].urdf: expected a URDF file that parses"),
        ({"urdf": "panda", "tip": "flange"}, "arms[0].tip: expected a frame of panda.urdf"),
        ({"urdf": "nowhere.urdf", "tip": "t"}, "arms[0].urdf: expected an existing URDF file"),
        # a mistyped robot name (no tip given) is a bad urdf, not a missing tip
        ({"urdf": "pnda", "tip": None}, "arms[0].urdf: expected an existing URDF file or one of"),
    ],
)
def test_bad_arms_one_line_exit_2(tmp_path, capsys, arm, field):
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot>")
    urdf = str(broken) if arm["urdf"] == "BROKEN" else arm["urdf"]
    path = tmp_path / "s.toml"
    path.write_text(
        f'kind = "arm_team"\n[sim]\nt_final = 0.1\n[[arms]]\nurdf = "{urdf}"\n'
        + (f'tip = "{arm["tip"]}"\n' if arm["tip"] else "")
        + "grasp = { xyz = [0.0, -0.15, 0.0] }\n"
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0]
    assert not out.exists()


def test_unreachable_grasp_one_line_exit_2(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(
        'kind = "arm_team"\n[sim]\nt_final = 0.1\n[path]\n'
        "waypoints = [ { xyz = [0.0, 0.0, 2.5] }, { xyz = [0.1, 0.0, 2.5] } ]\n"
    )
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "arms[0].grasp: expected a grasp that arm 0 (panda) reaches" in err[0]


def test_path_rotations_equal_scipy():
    from scipy.spatial.transform import Rotation

    from cooplift.trajectories.arm_team import _exp, _log

    rng = np.random.default_rng(0)
    for _ in range(20):
        v = rng.normal(size=3)
        v *= rng.uniform(0.0, 3.0) / np.linalg.norm(v)
        assert np.abs(_exp(v) - Rotation.from_rotvec(v).as_matrix()).max() < 1e-14
        assert np.abs(_log(_exp(v)) - v).max() < 1e-12
