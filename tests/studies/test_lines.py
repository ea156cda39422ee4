"""The lines-per-folder table: counted with git at a commit and in the working tree."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from cooplift_studies import docs_numbers as dn
from cooplift_studies import lines as L


def _git(root: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(root), *args],
        check=True,
        capture_output=True,
        text=True,
        env={
            "GIT_AUTHOR_NAME": "t",
            "GIT_AUTHOR_EMAIL": "t@t",
            "GIT_COMMITTER_NAME": "t",
            "GIT_COMMITTER_EMAIL": "t@t",
            "PATH": "/usr/bin:/bin",
        },
    ).stdout.strip()


def _write(root: Path, rel: str, n: int) -> None:
    p = root / L.PACKAGE / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("x = 1\n" * n)


def test_counts_per_folder_at_a_commit_and_in_the_tree(tmp_path):
    _git(tmp_path, "init", "-q")
    _write(tmp_path, "errors.py", 3)
    _write(tmp_path, "sim/loop.py", 10)
    _write(tmp_path, "sim/compiled/a.py", 7)
    _write(tmp_path, "plants/arm.py", 5)
    (tmp_path / L.PACKAGE / "plants" / "notes.txt").write_text("not\ncounted\n")
    _git(tmp_path, "add", "-A")
    _git(tmp_path, "commit", "-qm", "one")
    first = _git(tmp_path, "rev-parse", "--short", "HEAD")
    want = {L.TOP: 3, "sim": 17, "sim/compiled": 7, "plants": 5, "total": 25}
    assert L.count_commit(first, tmp_path) == want
    assert L.count_tree(tmp_path) == want
    # the tree moves on; the commit's count does not
    _write(tmp_path, "sim/compiled/a.py", 2)
    _write(tmp_path, "envs/new.py", 4)
    assert L.count_commit(first, tmp_path) == want
    now = L.count_tree(tmp_path)
    assert now == {L.TOP: 3, "sim": 12, "sim/compiled": 2, "plants": 5, "envs": 4, "total": 24}
    table = L.render_lines_table(
        {
            "lines": {
                "before": {"commit": first, "lines": want},
                "after": {"commit": first, "uncommitted_changes": True, "lines": now},
            }
        }
    )
    rows = table.splitlines()
    assert "+ changes" in rows[0]
    assert "| `envs/` | 0 | 4 | +4 |" in rows
    assert "| of which `sim/compiled/` | 7 | 2 | -5 |" in rows
    assert rows[-1] == "| total | 25 | 24 | -1 |"


def _has_commit(commit: str) -> bool:
    r = subprocess.run(
        ["git", "-C", str(L.ROOT), "cat-file", "-e", f"{commit}^{{commit}}"], capture_output=True
    )
    return r.returncode == 0


def test_the_committed_table_agrees_with_git_and_the_issue():
    data = dn.load_numbers()["lines"]
    if not _has_commit(L.BASE_COMMIT):
        pytest.skip(f"this clone has no history back to {L.BASE_COMMIT} (shallow)")
    before = L.count_commit(L.BASE_COMMIT)
    assert before["sim/compiled"] == 2927  # the figure the issue quotes
    assert data["before"]["lines"] == before
    after = data["after"]
    if not after["uncommitted_changes"] and _has_commit(after["commit"]):
        assert after["lines"] == L.count_commit(after["commit"])


def test_the_readme_renders_the_table():
    text = (dn.ROOT / "README.md").read_text()
    assert "<!-- numbers: lines-table -->" in text
    assert L.render_lines_table(dn.load_numbers()) in text
