"""`cooplift report`: one self-contained report.html, tested in a real headless browser."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cooplift.cli import main
from cooplift.errors import ConfigError, ResultError
from cooplift.report.html import replay_script, write_report
from cooplift.sim.output import save_result


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory):
    base = tmp_path_factory.mktemp("report")
    out = {}
    for name, t_final in (("single-arm-line", "0.5"), ("paper-a-point-to-point", "1.0")):
        d = base / name
        rc = main(["run", name, "--set", f"sim.t_final={t_final}", "--out", str(d), "-q"])
        assert rc == 0
        assert main(["report", str(d)]) == 0
        out[name] = d
    return out


def test_report_is_one_self_contained_file(run_dirs):
    d = run_dirs["single-arm-line"]
    page = (d / "report.html").read_text()
    # nothing is fetched: no external src/href, every image inline
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:|#)""", page)
    pngs = sorted(p.name for p in d.glob("*.png"))
    assert pngs and all(f'alt="{n}"' in page for n in pngs)
    for uri in re.findall(r'src="data:image/png;base64,([^"]+)"', page):
        Image.open(io.BytesIO(base64.b64decode(uri))).verify()
    assert replay_script() in page  # the shipped renderer, inlined
    metrics = json.loads((d / "metrics.json").read_text())
    assert f"{metrics['groups']['arm']['max_error_m'] * 1e3:.6g}" in page
    data = json.loads(re.search(r'id="replay-data">(.*?)</script>', page, re.S).group(1))
    assert data["dim"] == 2 and len(data["time"]) > 10


def test_report_without_time_series_says_why(tmp_path):
    d = tmp_path / "none"
    assert (
        main(
            [
                "run",
                "single-arm-line",
                "--set",
                "sim.t_final=0.1",
                "--out",
                str(d),
                "-q",
                "--timeseries",
                "none",
                "--no-plots",
            ]
        )
        == 0
    )
    page = write_report(d).read_text()
    assert "No replay" in page and "--timeseries none" in page
    with pytest.raises(ConfigError, match="metrics.json"):
        write_report(tmp_path)
    # a damaged result (a layout of another version): one error naming the file, no page
    d2 = tmp_path / "broken"
    assert (
        main(
            [
                "run",
                "single-arm-line",
                "--set",
                "sim.t_final=0.1",
                "--out",
                str(d2),
                "-q",
                "--no-plots",
            ]
        )
        == 0
    )
    (d2 / "layout.json").write_text('{"layout_version": 99}')
    with pytest.raises(ResultError, match=r"layout\.json:layout_version"):
        write_report(d2)
    assert not (d2 / "report.html").exists()


def test_reproduce_writes_the_report_with_a_replay(tmp_path):
    from cooplift_studies import paper_b

    paper_b.reproduce(tmp_path, quick=True, t_final=0.05, seeds=[], figures=False)
    page = (tmp_path / "report.html").read_text()
    assert 'id="replay-data"' in page and "Paper B reproduction" in page
    # `cooplift report` on the paper's directory redraws the kept replay
    (tmp_path / "report.html").unlink()
    assert main(["report", str(tmp_path)]) == 0
    assert 'id="replay-data"' in (tmp_path / "report.html").read_text()


def test_cli_report_bad_directory_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "DIR" in capsys.readouterr().err


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium on this machine (.ci/run installs it with apt where it can)")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"], headless=True)
        yield b
        b.close()


def _canvas_png(page) -> np.ndarray:
    shot = page.locator("#replay-canvas").screenshot()
    return np.asarray(Image.open(io.BytesIO(shot)).convert("RGB"), dtype=float)


@pytest.mark.parametrize("name", ["single-arm-line", "paper-a-point-to-point"])
def test_replay_in_a_headless_browser(browser, run_dirs, name, tmp_path):
    d = run_dirs[name]
    page = browser.new_page(viewport={"width": 1100, "height": 900})
    errors: list[str] = []
    requests: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: requests.append(r.url))
    page.goto((d / "report.html").as_uri())
    page.wait_for_function("window.coopliftReplay && window.coopliftReplay.draws > 0")
    assert errors == []
    assert all(u.startswith(("file:", "data:")) for u in requests), requests  # offline

    # the replay draws: the canvas is not blank
    img = _canvas_png(page)
    dark = np.mean(np.min(img, axis=2) < 200)
    assert img.std() > 5 and dark > 0.003, (img.std(), dark)

    # play advances the frame, pause stops it
    page.click("#replay-play")
    page.wait_for_function("window.coopliftReplay.frame > 2", timeout=10_000)
    page.click("#replay-play")
    assert page.evaluate("window.coopliftReplay.playing") is False

    # scrub to the last frame
    n = page.evaluate("window.coopliftReplay.frames")
    page.eval_on_selector(
        "#replay-slider",
        f"(s) => {{ s.value = '{n - 1}'; s.dispatchEvent(new Event('input')); }}",
    )
    assert page.evaluate("window.coopliftReplay.frame") == n - 1
    before = _canvas_png(page)

    # orbit: drag on the canvas changes the view and the picture
    box = page.locator("#replay-canvas").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    yaw0 = page.evaluate("window.coopliftReplay.yaw")
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 120, cy + 40, steps=6)
    page.mouse.up()
    assert page.evaluate("window.coopliftReplay.yaw") != yaw0
    after = _canvas_png(page)
    assert np.abs(after - before).mean() > 0.5
    assert errors == []
    if os.environ.get("COOPLIFT_SCREENSHOT_DIR"):
        page.screenshot(path=str(Path(os.environ["COOPLIFT_SCREENSHOT_DIR"]) / f"{name}.png"))
    page.close()


def test_a_name_that_opens_a_comment_and_a_script_does_not_swallow_the_page(browser, tmp_path):
    """A scenario named ``</script><!--<script>``: the browser still parses the whole page.

    Before, the name put the replay's JSON script element into HTML's double-escaped
    state, and everything after it (the metrics, the figures, the replay's code) was
    swallowed as script text.
    """
    d = tmp_path / "r"
    name = "</script><!--<script>evil"
    assert (
        main(
            [
                "run",
                "single-arm-line",
                "--set",
                "sim.t_final=0.2",
                "--set",
                f'name="{name}"',
                "--out",
                str(d),
                "-q",
                "--no-plots",
            ]
        )
        == 0
    )
    assert main(["report", str(d)]) == 0
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((d / "report.html").as_uri())
    page.wait_for_function("window.coopliftReplay && window.coopliftReplay.draws > 0")
    assert errors == []
    assert page.locator("h2").all_inner_texts() == ["Replay", "Metrics", "Figures"]
    assert page.locator("h1").inner_text() == f"cooplift report: {name}"
    assert page.evaluate("document.scripts.length") == 2  # the data and the replay's code
    page.close()


def test_report_and_run_extras_are_listed_as_cooplift_files(tmp_path):
    from cooplift.sim.outdir import read_marker

    d = tmp_path / "run"
    args = [
        "run",
        "single-arm-line",
        "--set",
        "sim.t_final=0.1",
        "--out",
        str(d),
        "-q",
        "--no-plots",
    ]
    assert main([*args, "--animate"]) == 0
    assert main(["report", str(d)]) == 0
    files = set(read_marker(d)["files"])
    assert {"scenario.toml", "animation.gif", "report.html", "layout.json"} <= files
    assert main(["report", str(d)]) == 0  # its own report.html is replaced
    # a new run replaces the result: the old animation and report go with it
    assert main(args) == 0
    assert not (d / "animation.gif").exists() and not (d / "report.html").exists()


def test_files_cooplift_did_not_write_are_never_replaced(tmp_path, capsys):
    d = tmp_path / "run"
    args = [
        "run",
        "single-arm-line",
        "--set",
        "sim.t_final=0.1",
        "--out",
        str(d),
        "-q",
        "--no-plots",
    ]
    assert main(args) == 0
    (d / "report.html").write_text("my notes")
    assert main(["report", str(d)]) == 2
    assert (d / "report.html").read_text() == "my notes"
    # a result saved by the library (no scenario.toml) with the user's own scenario.toml
    from cooplift.scenarios import load_scenario, with_overrides

    lib = tmp_path / "lib"
    save_result(
        with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.05}).run(),
        lib,
        plots=False,
    )
    (lib / "scenario.toml").write_text("# my own scenario\n")
    assert (
        main(
            [
                "run",
                "single-arm-line",
                "--set",
                "sim.t_final=0.1",
                "--out",
                str(lib),
                "-q",
                "--no-plots",
            ]
        )
        == 2
    )
    assert (lib / "scenario.toml").read_text() == "# my own scenario\n"
    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / "metrics.json").write_text('{"status": "completed"}')
    (plain / "report.html").write_text("mine")
    with pytest.raises(ConfigError, match="report.html"):
        write_report(plain)
    assert (plain / "report.html").read_text() == "mine"
    capsys.readouterr()
