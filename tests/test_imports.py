"""Import conventions of ``src/cooplift``, read from the source (an AST scan, no imports).

- **No private module or name of another package.**  A name that starts with one
  underscore belongs to the package that defines it (``cooplift.plants`` owns
  ``cooplift.plants._arm_kernels``); another package
  imports the public module (``cooplift.plants.arm_kernels``) instead.  The private modules
  directly under ``cooplift`` (``_kernelcache``, ``_arguments``, ...) are the package's own
  plumbing and may be imported from anywhere inside it.
- **One alias per module.**  ``import x as A`` names one module with one alias across the
  source, and an alias names one module, so ``RK`` reads the same in every file.

The checks run on a tree given as an argument, so the tests can show they catch a breach.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"

#: (importing module, imported private dotted name) pairs still allowed, with the reason.
PRIVATE_EXCEPTIONS: dict[tuple[str, str], str] = {}

#: (alias, module) pairs allowed to share an alias with another module, with the reason.
ALIAS_EXCEPTIONS: dict[tuple[str, str], str] = {}


def _module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(src: Path):
    """``(module, lineno, imported dotted name, alias or None, is_from)`` of every import."""
    for path in sorted(src.rglob("*.py")):
        mod = _module_name(path, src)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    yield mod, node.lineno, f"{node.module}.{a.name}", a.asname, True
            elif isinstance(node, ast.Import):
                for a in node.names:
                    yield mod, node.lineno, a.name, a.asname, False


def _is_module(src: Path, dotted: str) -> bool:
    rel = Path(*dotted.split("."))
    return (src / rel).with_suffix(".py").is_file() or (src / rel / "__init__.py").is_file()


def _package(src: Path, dotted: str) -> str:
    """The package below ``cooplift`` that ``dotted`` lies in (``cooplift`` for a top module)."""
    parts = dotted.split(".")
    if len(parts) > 1 and (src / parts[0] / parts[1] / "__init__.py").is_file():
        return f"cooplift.{parts[1]}"
    return "cooplift"


def private_breaches(src: Path) -> list[str]:
    """Imports of a private module or name of another ``cooplift`` package."""
    out = []
    for mod, line, name, _alias, _ in _imports(src):
        parts = name.split(".")
        if parts[0] != "cooplift":
            continue
        for i in range(2, len(parts)):
            if parts[i].startswith("_") and not parts[i].startswith("__"):
                owner = _package(src, name)  # the package that defines the name
                private = ".".join(parts[: i + 1])
                if _package(src, mod) != owner and (mod, private) not in PRIVATE_EXCEPTIONS:
                    out.append(f"{mod}:{line} imports {private} of {owner}")
                break
    out += _private_attribute_reads(src)
    return out


def _private_attribute_reads(src: Path) -> list[str]:
    """``M._name`` where ``M`` is a module of another package imported under a name."""
    out = []
    for path in sorted(src.rglob("*.py")):
        mod = _module_name(path, src)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        modules: dict[str, str] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    full = f"{node.module}.{a.name}"
                    if full.startswith("cooplift.") and _is_module(src, full):
                        modules[a.asname or a.name] = full
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in modules
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                owner = _package(src, modules[node.value.id])
                if _package(src, mod) != owner:
                    out.append(f"{mod}:{node.lineno} reads {node.value.id}.{node.attr} of {owner}")
    return out


def alias_clashes(src: Path) -> list[str]:
    """Modules imported under two aliases, and aliases naming two modules."""
    by_alias: dict[str, set[str]] = defaultdict(set)
    by_module: dict[str, set[str]] = defaultdict(set)
    for _mod, _line, name, alias, _ in _imports(src):
        if alias is None or alias == name.rsplit(".", 1)[-1]:
            continue
        if not name.startswith("cooplift.") or not _is_module(src, name):
            continue
        if (alias, name) in ALIAS_EXCEPTIONS:
            continue
        by_alias[alias].add(name)
        by_module[name].add(alias)
    out = [f"alias {a} names {sorted(m)}" for a, m in by_alias.items() if len(m) > 1]
    out += [f"module {m} has aliases {sorted(a)}" for m, a in by_module.items() if len(a) > 1]
    return sorted(out)


def test_no_package_imports_a_private_module_of_another():
    assert private_breaches(SRC) == []


def test_each_module_has_one_alias():
    assert alias_clashes(SRC) == []


def test_the_exceptions_are_still_needed():
    found = {
        (mod, n) for mod, _l, name, _a, _ in _imports(SRC) for n in [name, name.rsplit(".", 1)[0]]
    }
    assert set(PRIVATE_EXCEPTIONS) <= found
    aliased = {(a, name) for _m, _l, name, a, _ in _imports(SRC)}
    assert set(ALIAS_EXCEPTIONS) <= aliased


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path


def test_the_scan_catches_a_private_import_across_packages(tmp_path):
    src = _tree(
        tmp_path,
        {
            "cooplift/__init__.py": "",
            "cooplift/_plumbing.py": "",
            "cooplift/plants/__init__.py": "",
            "cooplift/plants/_k.py": "",
            "cooplift/plants/arm.py": "from cooplift.plants import _k as K\n",
            "cooplift/controllers/__init__.py": "",
            "cooplift/controllers/law.py": (
                "from cooplift import _plumbing\n"
                "from cooplift.plants import _k as K\n"
                "from cooplift.plants.arm import _helper\n"
                "from cooplift.plants import arm\n"
                "x = arm._helper\n"
            ),
        },
    )
    assert private_breaches(src) == [
        "cooplift.controllers.law:2 imports cooplift.plants._k of cooplift.plants",
        "cooplift.controllers.law:3 imports cooplift.plants.arm._helper of cooplift.plants",
        "cooplift.controllers.law:5 reads arm._helper of cooplift.plants",
    ]


def test_the_scan_catches_an_alias_clash(tmp_path):
    src = _tree(
        tmp_path,
        {
            "cooplift/__init__.py": "",
            "cooplift/a.py": "",
            "cooplift/b.py": "",
            "cooplift/x.py": "from cooplift import a as K\nimport numpy as np\n",
            "cooplift/y.py": "from cooplift import b as K\nfrom cooplift import a as AK\n",
        },
    )
    assert alias_clashes(src) == [
        "alias K names ['cooplift.a', 'cooplift.b']",
        "module cooplift.a has aliases ['AK', 'K']",
    ]
