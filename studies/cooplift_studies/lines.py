"""Lines of Python per package folder, at the issue's base commit and now (for the docs).

``python -m cooplift_studies.docs_numbers lines`` runs :func:`study_lines` and
re-renders the table marked ``<!-- numbers: lines-table -->`` in the README.
The *before* column is read from git at :data:`BASE_COMMIT` (``git show``, so
it never changes); the *after* column is the working tree when the study ran,
with the commit it was based on, so the table says what it counts.

Counted: newline characters of every ``*.py`` file under ``src/cooplift``, per
first-level folder (``sim/compiled`` also on its own row, and inside ``sim``),
the top-level modules as one row, and the total.
"""

from __future__ import annotations

import subprocess
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["BASE_COMMIT", "count_commit", "count_tree", "render_lines_table", "study_lines"]

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "src/cooplift"
#: The commit the one-source-of-truth work started from: every file:line reference of the
#: issue text (compiled/dual_arm.py:168, robust_sdre.py:107, capacity/scenario.py:192, ...)
#: points into it, and there sim/compiled holds 2,927 lines.
BASE_COMMIT = "6855709"
#: Folders listed separately inside their parent's row.
SUBFOLDERS = ("sim/compiled",)
TOP = "(top-level modules)"


def _rows(files: Mapping[str, int]) -> dict[str, int]:
    """``{row: lines}`` from ``{path relative to the package: lines}``."""
    rows: Counter[str] = Counter()
    for rel, n in files.items():
        parts = rel.split("/")
        rows[parts[0] if len(parts) > 1 else TOP] += n
        for sub in SUBFOLDERS:
            if rel.startswith(sub + "/"):
                rows[sub] += n
    rows["total"] = sum(files.values())
    return dict(rows)


def _git(*args: str, root: Path = ROOT) -> bytes:
    return subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True).stdout


def count_commit(commit: str, root: Path = ROOT) -> dict[str, int]:
    """Lines per row at ``commit`` (read with git, whatever the working tree holds)."""
    names = _git("ls-tree", "-r", "--name-only", commit, "--", PACKAGE, root=root).decode()
    files = {}
    for path in names.splitlines():
        if path.endswith(".py"):
            text = _git("show", f"{commit}:{path}", root=root)
            files[path.removeprefix(PACKAGE + "/")] = text.count(b"\n")
    return _rows(files)


def count_tree(root: Path = ROOT) -> dict[str, int]:
    """Lines per row in the working tree under ``root``."""
    base = root / PACKAGE
    files = {
        p.relative_to(base).as_posix(): p.read_bytes().count(b"\n")
        for p in sorted(base.rglob("*.py"))
    }
    return _rows(files)


def study_lines(root: Path = ROOT) -> dict[str, Any]:
    """Lines per folder at :data:`BASE_COMMIT` and in the working tree."""
    head = _git("rev-parse", "--short", "HEAD", root=root).decode().strip()
    dirty = bool(_git("status", "--porcelain", "--", PACKAGE, root=root).strip())
    return {
        "before": {"commit": BASE_COMMIT, "lines": count_commit(BASE_COMMIT, root)},
        "after": {"commit": head, "uncommitted_changes": dirty, "lines": count_tree(root)},
    }


def render_lines_table(data: Mapping[str, Any]) -> str:
    """The lines-per-folder table (``<!-- numbers: lines-table -->``)."""
    d = data["lines"]
    before, after = d["before"]["lines"], d["after"]["lines"]
    head = d["after"]["commit"] + (" + changes" if d["after"]["uncommitted_changes"] else "")
    out = [
        f"| folder (`src/cooplift`) | lines at `{d['before']['commit']}` | lines at `{head}` "
        "| change |",
        "|---|---:|---:|---:|",
    ]
    names = sorted((set(before) | set(after)) - {"total", TOP}, key=lambda n: (n.split("/"), n))
    for name in [*names, TOP, "total"]:
        b, a = before.get(name, 0), after.get(name, 0)
        label = f"`{name}/`" if name not in (TOP, "total") else name
        if name in SUBFOLDERS:
            label = f"of which `{name}/`"
        out.append(f"| {label} | {b:,} | {a:,} | {a - b:+,} |")
    return "\n".join(out)
