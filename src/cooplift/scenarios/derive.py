"""Scenario sections derived from the frozen parameter dataclasses they build.

A parameter is stated once, in the dataclass of the component that uses it
(:class:`~cooplift.plants.arm.ArmParams`, ...): its name, type, default, unit
and meaning.  :func:`section_of` turns those fields into the fields of a
:class:`~cooplift.scenarios.base.Strict` pydantic section, so the TOML key,
its default and the description ``cooplift new`` and ``cooplift schema`` show
all come from there.  The section adds only what belongs to the file: the
range a value may take (``bounds``, e.g. ``{"gt": 0}``, applied to every
element of a tuple field) and cross-field rules.

Field docs are read from the dataclass as written: the ``Attributes`` section
of a NumPy-style class docstring, or the string literal under each field.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import itertools
import re
import textwrap
import types
import typing
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Union

from pydantic import Field, create_model

from cooplift.scenarios._strict import Strict

__all__ = ["ParamsSection", "field_docs", "section_of"]


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """``{field: one-line doc}`` of a dataclass (docstring ``Attributes`` or field strings)."""
    docs = _numpy_attributes(inspect.getdoc(cls) or "")
    stmts = _class_body(cls)
    if stmts is None:
        try:
            source = textwrap.dedent(inspect.getsource(cls))
        except (OSError, TypeError):  # pragma: no cover - no source (frozen app)
            source = ""
        stmts = getattr(ast.parse(source).body[0], "body", []) if source else []
    if stmts:
        for a, b in itertools.pairwise(stmts):
            if (
                isinstance(a, ast.AnnAssign)
                and isinstance(a.target, ast.Name)
                and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant)
                and isinstance(b.value.value, str)
            ):
                docs.setdefault(a.target.id, _one_line(b.value.value))
    return docs


@functools.cache
def _module_tree(filename: str) -> ast.Module | None:
    """The parsed source of a module file, once per process (several sections share one)."""
    import linecache

    lines = linecache.getlines(filename)
    try:
        return ast.parse("".join(lines)) if lines else None
    except SyntaxError:  # pragma: no cover - a module that imported parses
        return None


def _class_body(cls: type) -> list[ast.stmt] | None:
    """The statements of ``cls``'s body, found in its module's tree by qualified name.

    The class :func:`inspect.getsource` would return (the first ``class`` of that
    qualified name, functions' classes under ``<locals>``), without parsing the
    module again for each class and the class's own lines once more.
    """
    try:
        filename = inspect.getsourcefile(cls)
    except TypeError:
        return None
    if not filename:
        return None
    quick = _top_level_class_body(filename, cls.__qualname__)
    if quick is not None:
        return quick
    tree = _module_tree(filename)
    if tree is None:
        return None
    want = cls.__qualname__.split(".")
    todo: list[tuple[list[str], ast.AST]] = [([], tree)]
    while todo:  # depth first, in source order, as inspect's class finder
        path, node = todo.pop()
        if isinstance(node, ast.ClassDef):
            path = [*path, node.name]
            if path == want:
                return node.body
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            path = [*path, node.name, "<locals>"]
        todo.extend((path, child) for child in reversed(list(ast.iter_child_nodes(node))))
    return None


def _top_level_class_body(filename: str, qualname: str) -> list[ast.stmt] | None:
    """The body of the module's only ``class qualname``, parsed alone, or None.

    Parsing a whole module for one class costs more than a run's answer may
    (``bench/bench_answer.py``): where the file has exactly one line
    ``class NAME`` and it starts at the margin, that class is the one
    :func:`_class_body`'s search would find, and its lines up to the next line
    at the margin are parsed instead.  Anything else (a nested or repeated
    name, a block that does not parse alone) gives None: the module is parsed.
    """
    import linecache

    if "." in qualname:
        return None
    lines = linecache.getlines(filename)
    heads = re.compile(rf"^\s*class\s+{re.escape(qualname)}\b")
    found = [i for i, line in enumerate(lines) if heads.match(line)]
    if len(found) != 1 or lines[found[0]][:1].isspace():
        return None
    start = found[0]
    end = start + 1
    while end < len(lines) and (
        not lines[end].strip() or lines[end][:1].isspace() or lines[end].startswith("#")
    ):
        end += 1
    try:
        node = ast.parse("".join(lines[start:end])).body[0]
    except (SyntaxError, IndexError):
        return None
    return node.body if isinstance(node, ast.ClassDef) and node.name == qualname else None


def _numpy_attributes(doc: str) -> dict[str, str]:
    m = re.search(r"^Attributes\n-+\n(.*?)(?:\n\S[^\n]*\n-+\n|\Z)", doc, re.S | re.M)
    if m is None:
        return {}
    out: dict[str, str] = {}
    names: list[str] = []
    for line in m.group(1).splitlines():
        if line and not line[0].isspace():
            names = [n.strip() for n in line.split(",")]
            for n in names:
                out[n] = ""
        elif names and line.strip():
            for n in names:
                out[n] = f"{out[n]} {line.strip()}".strip()
    return {k: _one_line(v) for k, v in out.items()}


def _one_line(text: str) -> str:
    text = " ".join(inspect.cleandoc(text).split())
    text = text.replace("``None``", "not set")  # a file never writes None: it leaves the key out
    return re.sub(r"``([^`]*)``", r"\1", text)


class ParamsSection(Strict):
    """Base of a section derived from a parameter dataclass (:func:`section_of`)."""

    source: ClassVar[type]
    """The dataclass the fields come from."""
    derived: ClassVar[tuple[str, ...]]
    """The fields taken from it."""

    def values(self) -> dict[str, Any]:
        """The derived fields as the dataclass takes them (lists become tuples; ``None`` kept)."""
        return {name: _as_param(getattr(self, name)) for name in self.derived}

    def build(self, **extra: Any) -> Any:
        """The dataclass of these values (``extra``: its fields the section does not hold)."""
        return self.source(**self.values(), **extra)


def _as_param(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def section_of(
    cls: type,
    *,
    exclude: tuple[str, ...] = (),
    only: tuple[str, ...] | None = None,
    bounds: Mapping[str, Mapping[str, float]] | None = None,
    optional: bool | Mapping[str, str] = False,
    optional_doc: str = "",
) -> type[ParamsSection]:
    """A :class:`ParamsSection` base whose fields are ``cls``'s init fields.

    Parameters
    ----------
    cls
        A dataclass.
    exclude, only
        Fields left out, or the only ones taken (in the dataclass's order).
    bounds
        Per field, the pydantic constraints of a value (``gt``, ``ge``, ``lt``,
        ``le``); for a tuple field they apply to every element.
    optional
        True: every field defaults to ``None`` ("not given": the section's own rule
        supplies the value, e.g. a preset), and ``optional_doc`` is appended to
        each description.  A mapping ``{field: doc}``: only those fields, each
        with its own ``doc`` of what "not given" means.

    Subclass the result to add the section's docstring, validators and methods.
    """
    bounds = bounds or {}
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init or f.name in exclude or (only is not None and f.name not in only):
            continue
        unknown = set(bounds.get(f.name, {})) - {"gt", "ge", "lt", "le"}
        if unknown:
            raise TypeError(f"{cls.__name__}.{f.name}: unknown bounds {sorted(unknown)}")
        ann = _annotation(hints[f.name], dict(bounds.get(f.name, {})), f"{cls.__name__}.{f.name}")
        doc = docs.get(f.name, "")
        if optional is True or (isinstance(optional, Mapping) and f.name in optional):
            default: Any = None
            if not _allows_none(hints[f.name]):
                ann = ann | None
            note = optional_doc if optional is True else optional[f.name]
            doc = f"{doc} {note}".strip()
        elif f.default is not dataclasses.MISSING:
            default = list(f.default) if isinstance(f.default, tuple) else f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = ...
        fields[f.name] = (ann, Field(default, description=doc or None))
    for name in [*exclude, *(only or ())]:
        if name not in {f.name for f in dataclasses.fields(cls)}:
            raise TypeError(f"{cls.__name__} has no field {name!r}")
    for name in [*bounds, *(optional if isinstance(optional, Mapping) else ())]:
        if name not in fields:
            raise TypeError(f"{name!r} is not a derived field of {cls.__name__}")
    model = create_model(f"{cls.__name__}Fields", __base__=ParamsSection, **fields)
    model.source = cls
    model.derived = tuple(fields)
    return model


def _allows_none(tp: Any) -> bool:
    return _is_union(tp) and type(None) in typing.get_args(tp)


def _is_union(tp: Any) -> bool:
    return typing.get_origin(tp) in (Union, types.UnionType)


def _annotation(tp: Any, bound: dict[str, Any], where: str) -> Any:
    """The pydantic annotation of a dataclass field type, with ``bound`` on its numbers."""
    if _is_union(tp):
        args = typing.get_args(tp)
        rest = [a for a in args if a is not type(None)]
        if len(rest) != 1:
            raise TypeError(f"{where}: only 'X | None' unions are derived, not {tp}")
        inner = _annotation(rest[0], bound, where)
        return inner | None if type(None) in args else inner
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return list[_annotation(args[0], bound, where)]  # type: ignore[misc]  # built at run time
        if len(set(args)) != 1:
            raise TypeError(f"{where}: only tuples of one element type are derived, not {tp}")
        item = _annotation(args[0], bound, where)
        size = Field(min_length=len(args), max_length=len(args))
        return Annotated[list[item], size]  # type: ignore[valid-type]  # built at run time
    if tp in (float, int):
        return Annotated[tp, Field(**bound)] if bound else tp
    if tp in (bool, str):
        if bound:
            raise TypeError(f"{where}: bounds on a {tp.__name__}")
        return tp
    raise TypeError(f"{where}: cannot derive a section field of type {tp}")
