"""The tests mirror the source: ``tests/<package>/test_<module>[_<aspect>].py``.

A test file lives in the folder of the package it tests and is named after one of that
package's modules (a module may have several files, each an aspect of it).  Three kinds of
file are exempt, each listed here with its reason: the whole-package checks at the top, the
pages of ``docs/`` (``tests/docs/``, named after the page), and a few files per package that
check one property across all of its modules.
"""

from __future__ import annotations

from pathlib import Path

import cooplift

TESTS = Path(__file__).resolve().parent
SRC = Path(cooplift.__file__).resolve().parent
STUDIES = TESTS.parent / "studies" / "cooplift_studies"

#: Folders under ``tests/`` that mirror no package, and what they hold.
OTHER_FOLDERS = {
    "data": "fixtures and sample files, read by the tests",
    "docs": "README.md and docs/ pages: their snippets and commands run as the pages say",
    "studies": "the papers' studies (studies/cooplift_studies)",
}

#: Files that test one property across a package rather than one module.
ACROSS = {
    "": {
        "boundaries": "the import-linter layers of the whole package",
        "packaging": "pyproject.toml against the repository",
        "layout": "this file",
        "imports": "no private module or name read across packages; one alias per module",
        "typecheck": "mypy on the whole of src/",
    },
    "scenarios": {
        "defaults": "every kind's defaults against its built-in files",
        "malformed": "every kind's bad-input messages, from tests/data/malformed",
        "zero_payload": "the zero-mass limit of every built-in scenario with a payload",
    },
    "sim": {
        "engine_census": "which engine every built-in and combination runs on; both agree",
    },
    "studies": {"conclusions": "the judging sentences of every study"},
}


def _modules(folder: Path) -> set[str]:
    names = {p.stem.lstrip("_") for p in folder.glob("*.py") if p.stem != "__init__"}
    names |= {p.name for p in folder.iterdir() if (p / "__init__.py").exists()}
    return names


def _test_files() -> list[Path]:
    return sorted(p for p in TESTS.rglob("test_*.py") if "data" not in p.relative_to(TESTS).parts)


def test_every_test_folder_is_a_package_of_the_source_or_is_listed():
    for folder in sorted(p for p in TESTS.rglob("*") if p.is_dir() and p.name != "__pycache__"):
        rel = folder.relative_to(TESTS)
        if rel.parts[0] in OTHER_FOLDERS:
            continue
        assert (SRC / rel / "__init__.py").exists(), f"tests/{rel} mirrors no package of cooplift"
        assert (folder / "__init__.py").exists(), f"tests/{rel} needs an __init__.py"


def test_every_test_file_names_a_module_of_its_package():
    for path in _test_files():
        rel = path.relative_to(TESTS)
        package = "/".join(rel.parts[:-1])
        if rel.parts[0] == "docs":
            continue
        topic = path.stem.removeprefix("test_")
        if topic in ACROSS.get(package, {}):
            continue
        source = STUDIES if rel.parts[0] == "studies" else SRC / package
        modules = _modules(source)
        assert any(topic == m or topic.startswith(m + "_") for m in modules), (
            f"tests/{rel}: no module of {source.name} is called {topic!r} (or a prefix of it); "
            f"modules: {sorted(modules)}"
        )


def test_the_listed_exceptions_exist():
    for package, topics in ACROSS.items():
        for topic in topics:
            assert (TESTS / package / f"test_{topic}.py").exists(), (package, topic)
