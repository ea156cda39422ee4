"""Regenerate docs/img/report.png: `cooplift run` + `cooplift report`, shot in headless chromium.

Needs playwright (``pip install playwright``, no browser download) and a
chromium on the PATH (Debian: ``apt-get install chromium``).  Run
``python examples/report_screenshot.py`` (``--out PNG`` writes elsewhere; the test suite
runs it so).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from cooplift.cli import main as cooplift

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "docs" / "img" / "report.png"


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=TARGET, help=f"PNG to write (default {TARGET})")
    target = ap.parse_args(argv).out
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        print("no chromium on the PATH", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        cooplift(
            ["run", "paper-a-point-to-point", "--set", "sim.t_final=6.0", "--out", str(run), "-q"]
        )
        cooplift(["report", str(run)])
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1000, "height": 900})
            page.goto((run / "report.html").as_uri())
            page.wait_for_function("window.coopliftReplay && window.coopliftReplay.draws > 0")
            n = page.evaluate("window.coopliftReplay.frames")
            page.eval_on_selector(
                "#replay-slider",
                f"(s) => {{ s.value = '{int(n * 0.6)}'; s.dispatchEvent(new Event('input')); }}",
            )
            target.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(target), clip={"x": 0, "y": 0, "width": 1000, "height": 900})
            browser.close()
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
