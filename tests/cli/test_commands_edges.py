"""`cooplift new`, `scenarios show FILE`, `schema --defaults`, `--version`, indexed --set."""

from __future__ import annotations

import tomllib

import pytest

from cooplift import __version__
from cooplift.cli import main
from cooplift.scenarios import load_scenario, parse_scenario
from cooplift.scenarios.base import KIND_REFERENCE


def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"cooplift {__version__}"


@pytest.mark.parametrize("kind", list(KIND_REFERENCE))
def test_new_writes_a_complete_commented_file_that_loads_back(tmp_path, capsys, kind):
    path = tmp_path / "mine.toml"
    assert main(["new", kind, str(path)]) == 0
    text = path.read_text()
    assert text.startswith("# A ") and " # " in text  # commented
    doc = tomllib.loads(text)
    sc = load_scenario(path)
    ref = load_scenario(KIND_REFERENCE[kind])
    # the kind's defaults are its reference built-in's values (labels and paper cases aside)
    assert sc.kind == kind and sc.name == "mine" and doc["sim"]["t_final"] == ref.sim.t_final
    assert sc.model_dump()["sim"] == ref.model_dump()["sim"]
    # complete: every section of the kind is written out
    assert set(type(sc).model_fields) - {"kind"} <= set(doc) | {
        k for k, v in sc.model_dump().items() if v is None
    }
    # never replaces a file
    assert main(["new", kind, str(path)]) == 2
    assert "FILE: expected a new file" in capsys.readouterr().err


def test_new_from_a_builtin_and_bad_kind(tmp_path, capsys):
    path = tmp_path / "b.toml"
    assert main(["new", "dual_arm", str(path), "--from", "paper-b-independent"]) == 0
    a, b = load_scenario(path), load_scenario("paper-b-independent")
    assert a.model_dump(exclude={"name"}) == b.model_dump(exclude={"name"})
    assert main(["new", "dual_arm", str(tmp_path / "c.toml"), "--from", "single-arm-line"]) == 2
    assert "--from: expected a built-in scenario of kind 'dual_arm'" in capsys.readouterr().err
    assert main(["new", "tri_arm", str(tmp_path / "d.toml")]) == 2
    assert "kind:" in capsys.readouterr().err


def test_scenarios_show_resolves_a_file(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text('kind = "quad_team"\n[sim]\nt_final = 3.0\n')
    assert main(["scenarios", "show", str(path)]) == 0
    out = capsys.readouterr().out
    sc = parse_scenario(tomllib.loads(out))
    assert sc.model_dump() == load_scenario(path).model_dump()
    assert 'type = "none"' in out  # no wind unless asked for
    assert "k_s = 0.5" in out  # the calibrated translational gains
    assert main(["scenarios", "show", "single-arm-line"]) == 0
    assert capsys.readouterr().out.startswith("# One 3-link planar arm")  # the commented text
    assert main(["scenarios", "show", "single-arm-line", "--resolved"]) == 0
    assert "stall_torque = [150.0, 100.0, 50.0]" in capsys.readouterr().out


def test_schema_defaults_is_a_readable_listing(capsys):
    assert main(["schema", "quad_team", "--defaults"]) == 0
    out = capsys.readouterr().out
    assert "dt_control = 0.005  # Control period [s]" in out
    assert "error_bound" in out and "[requirements]" in out


def test_set_with_an_index(tmp_path, capsys):
    out = tmp_path / "o"
    argv = [
        "run",
        "paper-a-spiral",
        "--out",
        str(out),
        "--no-plots",
        "-q",
        "--set",
        "sim.t_final=0.5",
        "--set",
        "requirements.error_after=0",
        "--set",
        "quadrotors[0].yaw=0.1",
    ]
    assert main(argv) == 0
    bad = ["run", "paper-a-spiral", "--out", str(out), "--no-plots"]
    assert main([*bad, "--set", "quadrotors[9].yaw=0.1"]) == 2
    assert "quadrotors[9]: expected an index below 4" in capsys.readouterr().err
    assert main([*bad, "--set", "quadrotors.yaw=0.1"]) == 2
    assert "quadrotors: expected a table (use an index for a list)" in capsys.readouterr().err
    assert main([*bad, "--set", "payload[0].mass=1"]) == 2
    assert "payload[0]" in capsys.readouterr().err
