"""A sweep refuses a case whose path would not start within its run (review F18)."""

from __future__ import annotations

import pytest

from cooplift.cli import main
from cooplift.errors import ConfigError
from cooplift.sweeps.spec import SweepSpec, plan_sweep

SPEC = {
    "scenario": "two-panda-box",
    "overrides": {"sim.t_final": 1.0},
    "axes": [{"path": "path.t_start", "values": [1.0, 0.5]}],
}


def test_a_path_starting_at_or_after_t_final_is_refused_naming_the_case_and_field():
    with pytest.raises(ConfigError) as info:
        plan_sweep(SweepSpec.model_validate(SPEC))
    msg = str(info.value)
    assert msg.startswith("case (path.t_start=1.0): path.t_start:"), msg
    assert "before sim.t_final = 1 s" in msg and "\n" not in msg


def test_a_path_starting_before_t_final_plans():
    spec = dict(SPEC, axes=[{"path": "path.t_start", "values": [0.2, 0.5]}])
    plan = plan_sweep(SweepSpec.model_validate(spec), check=False)
    assert len(plan.cases) == 2


def test_the_command_refuses_it_in_one_line_and_writes_nothing(tmp_path, capsys):
    f = tmp_path / "late.toml"
    f.write_text(
        'scenario = "two-panda-box"\n[overrides]\nsim.t_final = 1.0\npath.t_start = 2.5\n'
        '[[axes]]\npath = "object.mass"\nvalues = [1.0, 2.0]\n'
    )
    db = tmp_path / "late.sqlite"
    assert main(["sweep", str(f), "--db", str(db)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "path.t_start" in err and "sim.t_final = 1 s" in err, err
    assert not db.exists()
