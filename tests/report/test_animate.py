"""Animations: a GIF per scenario kind (and `cooplift run --animate`), geometry from the plants."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cooplift.errors import ConfigError
from cooplift.plants.arm import PlanarArm
from cooplift.report.animate import animate, ffmpeg_executable, scene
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
    rc = main(
        [
            "run",
            "single-arm-line",
            "--set",
            "sim.t_final=0.2",
            "--out",
            str(out),
            "--no-plots",
            "-q",
            "--animate",
        ]
    )
    assert rc == 0
    assert (out / "animation.gif").stat().st_size > 1000
    assert (out / "scenario.toml").is_file()
    assert (out / "animation.mp4").is_file() == (ffmpeg_executable() is not None)


def _boxes(data: bytes, start: int, end: int):
    """``(type, payload_start, payload_end)`` of the ISO-BMFF boxes in ``data[start:end]``."""
    pos = start
    while pos + 8 <= end:
        size, kind = struct.unpack(">I4s", data[pos : pos + 8])
        head = 8
        if size == 1:  # 64-bit size
            size = struct.unpack(">Q", data[pos + 8 : pos + 16])[0]
            head = 16
        elif size == 0:  # to the end of the file
            size = end - pos
        assert size >= head and pos + size <= end, "a box runs past its parent"
        yield kind.decode("latin-1"), pos + head, pos + size
        pos += size
    assert pos == end, "trailing bytes after the last box"


def _mp4_video_samples(path: Path) -> tuple[str, int]:
    """The ``ftyp`` major brand and the sample (frame) count of the first video track."""
    data = path.read_bytes()
    top = {k: (a, b) for k, a, b in _boxes(data, 0, len(data))}
    assert {"ftyp", "moov", "mdat"} <= set(top), sorted(top)
    a, _ = top["ftyp"]
    brand = data[a : a + 4].decode("latin-1")
    for kind, a, b in _boxes(data, *top["moov"]):
        if kind != "trak":
            continue
        mdia = {k: (x, y) for k, x, y in _boxes(data, a, b)}["mdia"]
        inner = {k: (x, y) for k, x, y in _boxes(data, *mdia)}
        hdlr = inner["hdlr"][0]
        if data[hdlr + 8 : hdlr + 12] != b"vide":  # version/flags, pre_defined, handler
            continue
        minf = {k: (x, y) for k, x, y in _boxes(data, *inner["minf"])}
        stbl = {k: (x, y) for k, x, y in _boxes(data, *minf["stbl"])}
        s = stbl["stsz"][0]
        return brand, struct.unpack(">I", data[s + 8 : s + 12])[0]  # after sample_size
    raise AssertionError("no video track")


@pytest.mark.skipif(ffmpeg_executable() is None, reason="no ffmpeg: pip install 'cooplift[video]'")
def test_mp4_is_a_valid_container_with_every_frame(tmp_path):
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.1})
    files = animate(sc.run(), sc, tmp_path / "a.gif", frames=5, dpi=40)
    assert [f.suffix for f in files] == [".gif", ".mp4"]
    brand, samples = _mp4_video_samples(files[1])
    assert brand in {"isom", "mp41", "mp42", "iso5"}
    assert samples == 5
    assert not list(tmp_path.glob(".*")), "a temporary file was left behind"


def test_mp4_requested_without_an_ffmpeg_is_one_clear_error(tmp_path, monkeypatch):
    import cooplift.report.animate as A

    monkeypatch.setattr(A, "ffmpeg_executable", lambda: None)
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.05})
    res = sc.run()
    with pytest.raises(ConfigError, match=r"cooplift\[video\]"):
        A.animate(res, sc, tmp_path / "a.gif", frames=3, dpi=30, mp4=True)
    assert not list(tmp_path.iterdir())
    # without mp4 the GIF alone is written, whether or not an ffmpeg is there
    files = A.animate(res, sc, tmp_path / "a.gif", frames=3, dpi=30)
    assert [f.name for f in files] == ["a.gif"]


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
