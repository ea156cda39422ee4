"""``arm_team``'s ``[uncertainty]`` and its robust controllers in the scenario schema."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from cooplift.cli import main
from cooplift.plants._chain_kernels import IC, MASS
from cooplift.scenarios.base import load_scenario, with_overrides
from cooplift.sim.result import ExitStatus

UNC = {"uncertainty.mass": 0.3, "uncertainty.inertia": 0.2, "uncertainty.friction": 0.5}


def test_nominal_by_default_and_draws_when_bounded():
    sc = load_scenario("two-panda-box")
    assert sc.random_sources() == ()
    prep = sc.prepare()
    assert np.array_equal(prep.plant.team.body, prep.controller.model.team.body)
    unc = with_overrides(sc, UNC)
    assert unc.random_sources() == ("uncertainty",)
    nominal = sc.team()
    a, a2, b = (unc.with_draw(i).prepare() for i in (0, 0, 1))
    # the same draw gives the same plant; another draw another one; the controller stays nominal
    assert a.plant.team.body.tobytes() == a2.plant.team.body.tobytes()
    assert not np.array_equal(a.plant.team.body, b.plant.team.body)
    assert np.array_equal(a.controller.model.team.body, nominal.body)
    # each factor lies in [1, 1 + bound) and only masses, inertias and friction move
    ratio_m = a.plant.team.body[:, MASS] / nominal.body[:, MASS]
    assert np.all((ratio_m >= 1.0) & (ratio_m < 1.3)) and np.ptp(ratio_m) > 0
    ratio_i = a.plant.team.body[:, IC] / nominal.body[:, IC]
    assert np.all((ratio_i >= 1.0) & (ratio_i < 1.2))
    moved = np.zeros(nominal.body.shape[1], dtype=bool)
    moved[MASS] = True
    moved[IC : IC + 9] = True
    assert np.array_equal(a.plant.team.body[:, ~moved], nominal.body[:, ~moved])
    ratio_f = a.plant.team.fric[:, 0] / nominal.fric[:, 0]
    assert np.all((ratio_f >= 1.0) & (ratio_f < 1.5))
    assert np.array_equal(a.x0, sc.prepare().x0)  # kinematics, IK and reference are nominal


@pytest.mark.parametrize("controller", ["robust_sdre", "miss"])
def test_two_panda_box_short_run_passes(controller):
    over = {"sim.t_final": 0.3, "controller.type": controller, **UNC}
    res = with_overrides(load_scenario("two-panda-box"), over).run()
    assert res.status is ExitStatus.COMPLETED and res.verdict.passed
    assert res.metadata["controller"] == controller
    assert np.max(res.extras["grasp_error"]) < 1e-8
    assert load_scenario("two-panda-box").with_controller(controller).controller.type == controller


def test_bad_uncertainty_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", "two-panda-box", "--set", "uncertainty.mass=-0.1", "--out", str(out)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "uncertainty.mass" in err[0]
    assert not out.exists()


def test_dlcc_uncertain_runs_on_arm_team(tmp_path):
    """`dlcc --uncertain N` draws the arms' parameters: a capacity with a confidence bound
    (short runs, two draws: the bound of 2 passes in 2 at 95 % is 1 - 0.05^(1/2))."""
    import json

    out = tmp_path / "dlcc"
    argv = [
        "dlcc",
        "two-panda-box",
        "--uncertain",
        "2",
        "--pass-probability",
        "0.2",
        "--set",
        "uncertainty.mass=0.2",
        "--set",
        "sim.t_final=0.05",
        "--set",
        "requirements.error_after=0",
        "--max-mass",
        "3",
        "--tol",
        "3",
        "--workers",
        "1",
        "--no-plots",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    row = json.loads((out / "dlcc.json").read_text())["sdre"]["team"]
    assert row["draws"] == 2 and row["passes_at_capacity"] == 2
    assert row["lower_bound_at_capacity"] == pytest.approx(0.05**0.5)
    # without bounds the scenario has no random source: the search is refused
    assert main([*argv[:-2], "--set", "uncertainty.mass=0", "--out", str(tmp_path / "x")]) == 2
