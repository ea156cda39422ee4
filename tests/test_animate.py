"""Animations: a GIF per scenario kind (and `cooplift run --animate`), geometry from the plants."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from PIL import Image

from cooplift.errors import ConfigError
from cooplift.plants.arm import PlanarArm
from cooplift.report.animate import animate, scene
from cooplift.scenarios import load_scenario, with_overrides

CASES = {
    "single_arm": ("single-arm-line", 0.3),
    "dual_arm sharing": ("paper-b-cooperative", 0.2),
    "dual_arm independent": ("paper-b-independent", 0.2),
    "quad_team grasp": ("paper-a-grasp", 0.5),
    "quad_team carry": ("paper-a-point-to-point", 0.5),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def run(request):
    name, t_final = CASES[request.param]
    sc = with_overrides(load_scenario(name), {"sim.t_final": t_final})
    return request.param, sc, sc.run()


def test_an_animation_file_per_kind(run, tmp_path):
    label, sc, res = run
    files = animate(res, sc, tmp_path / "a.gif", frames=6, dpi=40, mp4=False)
    assert files == [tmp_path / "a.gif"]
    with Image.open(files[0]) as im:
        assert im.n_frames == 6
        im.seek(0)
        first = np.asarray(im.convert("L"), dtype=float)
        im.seek(5)
        last = np.asarray(im.convert("L"), dtype=float)
    assert first.std() > 5.0  # something is drawn
    assert np.abs(first - last).mean() > 0.01, label  # and it moves
    assert not list(tmp_path.glob(".a.*"))  # no temporary left behind


def test_scene_layers(run):
    label, sc, res = run
    s = scene(res, sc, frames=5)
    names = {ly.name for ly in s.layers}
    assert s.dim == (3 if label.startswith("quad") else 2)
    assert any(n.endswith("desired") for n in names) and any(n.endswith("path") for n in names)
    if label.startswith("quad"):
        assert {"payload", "rotors", "quadrotor arms"} <= names
    else:
        assert "arm" in names
        assert ("object" if label == "dual_arm sharing" else "payload") in names
    d = s.to_dict()
    assert len(d["time"]) == 5 and d["layers"][0]["data"]


def test_joint_positions_end_at_the_forward_kinematics():
    arm = PlanarArm()
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, (20, 3)):
        pts = arm.joint_positions(q)
        np.testing.assert_allclose(pts[3], arm.forward_kinematics(q)[:2], atol=1e-14)
        lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        np.testing.assert_allclose(lengths, arm.params.lengths, atol=1e-14)


def test_cli_run_animate_writes_the_gif(tmp_path):
    from cooplift.cli import main

    out = tmp_path / "run"
    rc = main(["run", "single-arm-line", "--set", "sim.t_final=0.2", "--out", str(out),
               "--no-plots", "-q", "--animate"])  # fmt: skip
    assert rc == 0
    assert (out / "animation.gif").stat().st_size > 1000
    assert (out / "scenario.toml").is_file()
    assert (out / "animation.mp4").is_file() == bool(shutil.which("ffmpeg"))


@pytest.mark.skipif(not shutil.which("ffmpeg"), reason="ffmpeg is not installed: no MP4 writer")
def test_mp4_where_ffmpeg_is_present(tmp_path):
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.1})
    files = animate(sc.run(), sc, tmp_path / "a.gif", frames=4, dpi=40)
    assert [f.suffix for f in files] == [".gif", ".mp4"]
    assert files[1].stat().st_size > 1000


def test_bad_requests_are_one_line_errors(tmp_path):
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.05})
    res = sc.run()
    with pytest.raises(ConfigError, match="gif"):
        animate(res, sc, tmp_path / "a.png")
    with pytest.raises(ConfigError, match="frames"):
        scene(res, sc, frames=0)
    other = with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.05})
    with pytest.raises(ConfigError, match="result"):
        scene(res, other)
