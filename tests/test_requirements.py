"""Status and verdict: a run that plainly failed never reads as a success.

``status`` says how the simulation ended (the workspace and the ground included);
``verdict`` says whether the run met its scenario's ``[requirements]``.  The same
definition decides a run's verdict, a sweep row and a DLCC feasibility.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cooplift.capacity import ScenarioFeasibility
from cooplift.cli import main
from cooplift.requirements import Requirements, judge, workspace_exit
from cooplift.scenarios import load_scenario, parse_scenario, with_overrides
from cooplift.sim import ExitStatus, SimulationResult

#: Six quadrotors (SPEC §2 ring) and a 10 kg payload: validation accepts it (the
#: team can hold 10.1 kg at rest), but it cannot fly the spiral and falls.
FALLING_TEAM = """
kind = "quad_team"
name = "falling-team"
[sim]
t_final = 3.0
dt_control = 0.005
[[quadrotors]]
position = [0.5, 0.0, 0.0]
[[quadrotors]]
position = [0.25, 0.433, 0.0]
[[quadrotors]]
position = [-0.25, 0.433, 0.0]
[[quadrotors]]
position = [-0.5, 0.0, 0.0]
[[quadrotors]]
position = [-0.25, -0.433, 0.0]
[[quadrotors]]
position = [0.25, -0.433, 0.0]
[payload]
mass = 10.0
"""


def test_a_falling_team_is_not_completed_and_fails_its_verdict(tmp_path, capsys):
    path = tmp_path / "falling.toml"
    path.write_text(FALLING_TEAM)
    res = load_scenario(path).run()
    assert res.status is ExitStatus.GROUND_CONTACT and res.partial
    # the payload centre is below the ground (z = 0) minus the tolerance at status_time
    k = int(np.searchsorted(res.time, res.status_time))
    assert res.task[k, 2] < -0.05 <= res.task[k - 1, 2]
    assert res.verdict is not None and not res.verdict.passed
    assert res.verdict.reasons[0].startswith("status: the run ended as ground_contact")
    assert any(r.startswith("rotor_envelope[") for r in res.verdict.reasons)

    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plots", "-q"]) == 3
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ground_contact" and m["verdict"] == "fail" and m["partial"]
    assert m["verdict_reasons"] == list(res.verdict.reasons)
    assert m["requirements"]["ground_z_m"] == 0.0
    assert "ground_contact, verdict fail" in capsys.readouterr().out
    out2 = tmp_path / "out2"
    assert main(["run", str(path), "--out", str(out2), "--no-plots", "-q", "--check"]) == 4


def test_a_passing_run_exits_0_with_check_and_prints_where_the_result_went(tmp_path, capsys):
    out = tmp_path / "ok"
    argv = ["run", "single-arm-line", "--out", str(out), "--no-plots", "-q", "--check"]
    assert main(argv) == 0
    line = capsys.readouterr().out.strip()
    assert line == f"completed, verdict pass: {out}/metrics.json"
    m = json.loads((out / "metrics.json").read_text())
    assert m["verdict"] == "pass" and m["verdict_reasons"] == []
    assert m["requirements"]["error_bound_m"] == 0.04  # the arm default (SPEC §8)


def test_a_tight_requirement_fails_the_verdict_but_not_the_status(tmp_path, capsys):
    sc = with_overrides(load_scenario("single-arm-line"), {"requirements.error_bound": 1e-5})
    res = sc.run()
    assert res.status is ExitStatus.COMPLETED and not res.verdict.passed
    (reason,) = res.verdict.reasons
    worst = float(np.max(res.error_norm("arm")))
    assert reason.startswith(f"error_bound[arm]: task error {worst * 1e3:.1f} mm exceeds")
    out = tmp_path / "tight"
    argv = ["run", "single-arm-line", "--out", str(out), "--no-plots", "--check"]
    assert main([*argv, "--set", "requirements.error_bound=1e-5"]) == 4
    assert "verdict fail" in capsys.readouterr().out
    # the evaluation window: the error after the first seconds only
    late = res.time >= 4.0
    bound = 1.01 * float(np.max(res.error_norm("arm")[late]))
    sc2 = with_overrides(sc, {"requirements.error_bound": bound, "requirements.error_after": 4.0})
    assert sc2.run().verdict.passed


def _result(task: np.ndarray, ref: np.ndarray, names=("x [m]", "y [m]", "z [m]")):
    n = task.shape[0]
    z = np.zeros((n, 1))
    return SimulationResult(
        time=np.arange(n) * 0.1,
        states=z,
        reference_position=z,
        reference_velocity=z,
        task=task,
        task_reference=ref,
        input_commanded=z,
        input_applied=z,
        saturated=np.zeros((n, 1), bool),
        input_lower=z - 1,
        input_upper=z + 1,
        state_names=("s",),
        input_names=("u [N]",),
        task_names=names,
        input_groups={"u": slice(0, 1)},
        task_groups={"payload": slice(0, 3)},
    )


def test_the_workspace_is_the_reference_box_widened_by_its_diagonal():
    # reference on a 3 x 4 x 0 box (diagonal 5 m): the task may go 5 m beyond each face
    n = 50
    ref = np.zeros((n, 3))
    ref[:, 0] = np.linspace(0.0, 3.0, n)
    ref[:, 1] = np.linspace(0.0, 4.0, n)
    ref[:, 2] = 1.0
    task = ref.copy()
    req = Requirements(error_bound=0.1, workspace_margin=1.0, workspace_min=1.0)
    assert workspace_exit(_result(task, ref), req) is None
    task[30:, 1] = 4.0 + 5.0 - 1e-9  # on the face: inside
    assert workspace_exit(_result(task, ref), req) is None
    task[37:, 1] = 4.0 + 5.0 + 1e-6  # beyond it from sample 37
    status, t, msg = workspace_exit(_result(task, ref), req)
    assert status is ExitStatus.DIVERGED and t == pytest.approx(3.7) and "workspace" in msg
    # the margin scales with the task: half the margin, an earlier exit
    task[20:, 1] = 4.0 + 2.6
    status, t, _ = workspace_exit(_result(task, ref), Requirements(0.1, workspace_margin=0.5))
    assert t == pytest.approx(2.0)
    # a run that starts off the path: the start is inside the workspace
    off = ref.copy()
    off[:, 0] += 20.0
    off[-5:, 0] = ref[-5:, 0]  # ... and comes back
    assert workspace_exit(_result(off, ref), req) is None
    # off: no workspace check
    assert workspace_exit(_result(task, ref), Requirements(0.1, workspace_margin=math.inf)) is None
    # ground: a task height below ground_z - tolerance, whichever comes first
    task2 = ref.copy()
    task2[12:, 2] = -0.06
    status, t, msg = workspace_exit(_result(task2, ref), Requirements(0.1, ground_z=0.0))
    assert status is ExitStatus.GROUND_CONTACT and t == pytest.approx(1.2)
    assert workspace_exit(_result(task2, ref), Requirements(0.1, ground_z=None)) is None


def test_run_sweep_row_and_dlcc_share_one_definition_of_pass():
    from cooplift.sweeps.worker import CaseTask, run_case

    base = load_scenario("single-arm-line")
    for e_max in (0.04, 1e-4):
        sc = with_overrides(base, {"requirements.error_bound": e_max})
        res = sc.run()
        verdict, margins = judge(res, sc.resolved_requirements())
        assert verdict == res.verdict
        ev = ScenarioFeasibility(sc)(sc.payload_kg)
        assert ev.feasible == res.verdict.passed
        assert [m.value for m in ev.margins] == [m.value for m in margins]
        doc = sc.model_dump(mode="json", exclude_none=True)
        row = run_case(CaseTask(0, "k", {}, doc, e_max))
        assert row["feasible"] == int(res.verdict.passed)
        blob = json.loads(row["metrics"])
        assert blob["verdict"] == res.verdict.value
        assert blob["verdict_reasons"] == list(res.verdict.reasons)
        # a case that passed names no binding constraint
        assert (row["binding_constraint"] is None) == res.verdict.passed
    assert not ScenarioFeasibility(base, error_bound=1e-4)(base.payload_kg).feasible


def test_miss_dlcc_on_paper_b_cooperative_is_finite_and_feasible_from_zero(tmp_path, capsys):
    # MiSS carries a range of payloads from 0 kg on: a massless object is the limit of
    # light ones (the controllers split the arms' own loads through the grasp at m = 0 as
    # the plant does), so the search reports one interval from 0 and no note
    sc = load_scenario("paper-b-cooperative")
    out = tmp_path / "dlcc"
    argv = [
        "dlcc",
        "paper-b-cooperative",
        "--controller",
        "miss",
        "--policy",
        "cooperative",
        "--out",
        str(out),
        "--no-plots",
        "--workers",
        "1",
        "-q",
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "the lightest payload tried, 0 kg, fails" not in printed
    assert "feasibility is not monotone" not in printed
    r = json.loads((out / "dlcc_details.json").read_text())["miss"]["cooperative"]
    cap = r["capacity_kg"]
    assert cap is not None and math.isfinite(cap) and r["bounded"] and cap > sc.payload_kg
    assert r["upper_kg"] - cap <= r["tolerance_kg"]
    assert r["feasible_intervals_kg"] == [[0.0, cap]]
    assert r["lightest_feasible"] is True and r["monotone"] is True
    # the search probed the scenario's own payload; 0 kg is on the grid and passes
    assert r["evaluations"][0]["mass_kg"] == 0.0 and r["evaluations"][0]["feasible"]
    assert any(e["mass_kg"] == sc.payload_kg and e["feasible"] for e in r["evaluations"])


def test_requirements_section_is_validated_with_the_field_named():
    from cooplift.errors import ConfigError

    doc = {"kind": "single_arm", "sim": {"t_final": 1.0}, "requirements": {"error_bound": -1}}
    with pytest.raises(ConfigError, match=r"^requirements\.error_bound:"):
        parse_scenario(doc)
    doc["requirements"] = {"eror_bound": 0.1}
    with pytest.raises(ConfigError, match=r"^requirements\.eror_bound:"):
        parse_scenario(doc)


def test_a_verdict_has_no_truth_value():
    """``if res.verdict:`` would pass a failed run: it raises instead, naming ``.passed``."""
    from cooplift.requirements import Verdict

    for passed in (True, False):
        with pytest.raises(TypeError, match="verdict.passed"):
            bool(Verdict(passed=passed))
