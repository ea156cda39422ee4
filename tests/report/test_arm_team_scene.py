"""The ``arm_team`` replay and animation (:mod:`cooplift.report.arm_team_scene`).

Oracles: Pinocchio's ``updateGeometryPlacements`` for every mesh instance's placement,
the decimation budget, and a real headless browser (WebGL through three.js, offline).
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from cooplift.budgets import REPLAY_MESH_TRIANGLES  # noqa: E402
from cooplift.cli import main  # noqa: E402
from cooplift.plants.urdf_model import reduced_pinocchio_model  # noqa: E402
from cooplift.report.animate import animate, scene  # noqa: E402
from cooplift.report.arm_team_scene import _package_dirs  # noqa: E402
from cooplift.scenarios import load_scenario, with_overrides  # noqa: E402


@pytest.fixture(scope="module")
def short_run():
    sc = with_overrides(load_scenario("two-panda-box"), {"sim.t_final": 0.6})
    return sc, sc.run()


def _oracle_placements(sc, q_arm, k):
    """World placements of arm k's visual geometries from Pinocchio (in its own order)."""
    team = sc.team()
    arm = team.arms[k]
    full = pin.buildModelFromUrdf(arm.urdf)
    geom = pin.buildGeomFromUrdf(
        full, arm.urdf, pin.GeometryType.VISUAL, package_dirs=_package_dirs(Path(arm.urdf))
    )
    red = reduced_pinocchio_model(arm.urdf, arm.tip_frame)
    keep = {full.getJointId(n) for n in red.names[1:]}
    lock = [j for j in range(1, full.njoints) if j not in keep]
    model, geom = pin.buildReducedModel(full, geom, lock, pin.neutral(full))
    data, gdata = model.createData(), geom.createData()
    pin.forwardKinematics(model, data, arm.to_pinocchio_q(q_arm))
    pin.updateGeometryPlacements(model, data, geom, gdata)
    R_b, p_b = sc.arms[k].base.matrix()
    base = pin.SE3(R_b, p_b)
    return [base * M for M in gdata.oMg]


def test_mesh_placements_equal_pinocchio(short_run):
    from scipy.spatial.transform import Rotation

    sc, res = short_run
    s = scene(res, sc, frames=5, meshes=True)
    m = s.meshes
    assert m is not None and m["notes"] == []
    team = sc.team()
    per_arm = [[i for i in m["instances"] if i["arm"] == k] for k in range(team.n_arms)]
    assert [len(p) for p in per_arm] == [11, 11]  # link0..7, hand, two fingers
    # both Pandas share one copy of each mesh (the two fingers share one too)
    assert len(m["geometries"]) == 10
    idx = np.unique(np.linspace(0, res.time.size - 1, 5).astype(int))
    for j, i in enumerate(idx):
        q = res.states[i, : team.n]
        for k in range(team.n_arms):
            ref = _oracle_placements(sc, q[team.arm_slice(k)], k)
            for inst, M in zip(per_arm[k], ref):
                f = np.array(inst["frames"][j])
                assert np.abs(f[:3] - M.translation).max() < 2e-5  # rounded to 1e-5 m
                R = Rotation.from_quat(f[3:]).as_matrix()
                assert np.abs(R - M.rotation).max() < 5e-5


def test_meshes_are_decimated_to_the_budget(short_run):
    sc, res = short_run
    m = scene(res, sc, frames=2, meshes=True).meshes
    tris = [len(g["indices"]) // 3 for g in m["geometries"]]
    assert max(tris) <= REPLAY_MESH_TRIANGLES
    assert m["triangles"] == sum(tris)
    for g in m["geometries"]:
        n_vertices = len(g["positions"]) // 3
        assert 0 <= min(g["indices"]) and max(g["indices"]) < n_vertices
    # the decimated link keeps its extent (a Panda link is some 0.1-0.3 m long)
    link1 = next(g for g in m["geometries"] if g["name"] == "link1")
    P = np.array(link1["positions"]).reshape(-1, 3)
    assert 0.1 < np.ptp(P, axis=0).max() < 0.5


def test_animate_writes_the_gif(short_run, tmp_path):
    sc, res = short_run
    files = animate(res, sc, tmp_path / "a.gif", frames=4, mp4=False)
    assert [f.name for f in files] == ["a.gif"] and files[0].stat().st_size > 1000
    layers = {ly.name for ly in scene(res, sc, frames=3).layers}
    assert {"arm0 panda", "arm1 panda", "object", "object desired", "object path"} <= layers


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("arm_report") / "run"
    assert (
        main(
            [
                "run",
                "two-panda-box",
                "--set",
                "sim.t_final=0.2",
                "--out",
                str(d),
                "-q",
                "--no-plots",
            ]
        )
        == 0
    )
    assert main(["report", str(d)]) == 0
    return d


def test_report_holds_the_meshes_and_three_js(report_dir):
    page = (report_dir / "report.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:|#)""", page)
    assert '<script type="importmap">' in page and "data:text/javascript;base64," in page
    data = json.loads(re.search(r'id="replay-data">(.*?)</script>', page, re.S).group(1))
    assert len(data["meshes"]["instances"]) == 22
    assert len(page) < 4_000_000  # three.js (0.9 MB as base64) + decimated meshes


def test_report_draws_the_meshes_offline_in_a_browser(report_dir):
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    exe = next(
        (
            shutil.which(n)
            for n in ("chromium", "chromium-browser", "google-chrome")
            if shutil.which(n)
        ),
        None,
    )
    if exe is None:
        pytest.skip("no chromium on this machine")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(
            executable_path=exe,
            headless=True,
            args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
        )
        page = b.new_page(viewport={"width": 1100, "height": 1400})
        errors: list[str] = []
        requests: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url))
        page.goto((report_dir / "report.html").as_uri())
        page.wait_for_function("document.body.dataset.replay3d !== undefined", timeout=30_000)
        state = page.evaluate("document.body.dataset.replay3d")
        assert errors == [] and state == "meshes 22", (errors, state)
        assert all(u.startswith(("file:", "data:")) for u in requests), requests  # offline
        # the WebGL view is not blank: some pixels are the meshes' grey, not the background
        from io import BytesIO

        from PIL import Image

        shot = page.locator("#replay3d canvas").screenshot()
        img = np.asarray(Image.open(BytesIO(shot)).convert("RGB"), dtype=float)
        assert img.std() > 5 and np.mean(np.min(img, axis=2) < 200) > 0.01
        b.close()


def test_kept_replay_with_meshes_is_read_back(short_run, tmp_path):
    """``write_replay`` keeps the meshes in replay.json; the report reads them back."""
    from cooplift.report.html import _kept_replay, write_replay

    sc, res = short_run
    path = write_replay(res, sc, tmp_path, frames=3)
    doc = _kept_replay(path)
    assert len(doc["meshes"]["instances"]) == 22 and len(doc["time"]) == 3
