"""docs/extending.md section 3: every command of the walkthrough runs as the page says."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "extending.md"


def walkthrough() -> list[tuple[list[str], int]]:
    """``(argv, expected exit code)`` of each ``cooplift`` line of section 3's shell block."""
    section = DOC.read_text().split("## 3.", 1)[1]
    (block,) = re.findall(r"```sh\n(.*?)```", section, flags=re.S)
    out = []
    for line in block.splitlines():
        if not line.startswith("cooplift "):
            continue
        argv = shlex.split(line, comments=True)[1:]
        code = 2 if re.search(r"#.*\bexit 2\b", line) else 0
        out.append((argv, code))
    return out


def test_the_walkthrough_sets_the_plugin_path_and_covers_both_examples():
    text = DOC.read_text().split("## 3.", 1)[1]
    assert "export PYTHONPATH=examples/plugins" in text
    files = {a for argv, _ in walkthrough() for a in argv if a.endswith(".toml")}
    assert {Path(f).name for f in files} == {
        "pd_python.toml",
        "pd_kernel.toml",
        "spring_arm.toml",
        "spring_kernel.toml",
        "dual_pd.toml",
        "quad_geometric.toml",
    }
    assert {code for _, code in walkthrough()} == {0, 2}


@pytest.mark.parametrize(
    ("argv", "code"), walkthrough(), ids=lambda v: " ".join(v) if isinstance(v, list) else str(v)
)
def test_a_walkthrough_command(argv, code, tmp_path):
    argv = [str(ROOT / a) if a.startswith("examples/") else a for a in argv]
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT / "examples" / "plugins")}
    r = subprocess.run(
        [sys.executable, "-m", "cooplift", *argv],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        cwd=tmp_path,
    )
    assert r.returncode == code, r.stderr
    if code == 2:
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("cooplift: error: "), r.stderr
    elif argv[0] == "validate":
        assert "imports: " in r.stdout and "not imported" in r.stdout


#: The commit whose pd_gravity.py had the hand-written kernel form (``compiled()``, ``update``).
BEFORE_NAMED_RECORDS = "a3bf0f8"


def _kernel_form_lines(text: str, start: str) -> int:
    lines = text.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith(start))
    return len(lines) - first


def test_the_page_states_how_much_shorter_the_compiled_controller_example_is():
    now = _kernel_form_lines(
        (ROOT / "examples" / "plugins" / "pd_gravity.py").read_text(), "# -- the kernel form"
    )
    r = subprocess.run(
        ["git", "show", f"{BEFORE_NAMED_RECORDS}:examples/plugins/pd_gravity.py"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    if r.returncode != 0:
        pytest.skip("no git history to count the earlier example in")
    before = _kernel_form_lines(r.stdout, "@njit")  # its kernel, class and factory
    assert now < before
    page = " ".join(DOC.read_text().split())
    assert f"the kernel form is {now} lines, {before - now} fewer" in page
