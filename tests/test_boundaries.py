"""Package boundaries: which cooplift packages may import which (read from the source, AST)."""

from __future__ import annotations

import ast
from pathlib import Path

import cooplift

SRC = Path(cooplift.__file__).parent

#: (importing package or module, package it must not import from)
FORBIDDEN = [
    ("capacity", "cooplift.sweeps"),
    ("parallel.py", "cooplift.sweeps"),
    ("parallel.py", "cooplift.capacity"),
    ("sim", "cooplift.report"),
]


def imported_modules(path: Path) -> set[str]:
    """Every absolute module name a file imports (top level, lazy and TYPE_CHECKING alike)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{alias.name}" for alias in node.names)
    return out


def _files(where: str) -> list[Path]:
    p = SRC / where
    return [p] if p.is_file() else sorted(p.rglob("*.py"))


def test_forbidden_imports_are_absent():
    bad = []
    for where, target in FORBIDDEN:
        for f in _files(where):
            for mod in imported_modules(f):
                if mod == target or mod.startswith(target + "."):
                    bad.append(f"{f.relative_to(SRC)} imports {mod}")
    assert not bad, bad


def test_the_checker_sees_a_lazy_import(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from cooplift.sweeps.executors import spawn_pool\n")
    assert "cooplift.sweeps.executors" in imported_modules(f)


def test_sweeps_and_capacity_share_one_pool():
    from cooplift import parallel
    from cooplift.capacity import scenario
    from cooplift.sweeps import executors

    assert executors.spawn_pool is parallel.spawn_pool
    assert "cooplift.parallel" in imported_modules(Path(scenario.__file__))
