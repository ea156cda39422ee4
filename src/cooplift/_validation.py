"""A pydantic validation error as one line naming the field: :class:`ConfigError`.

Shared by the scenario files, the sweep specs and the plugins' parameter models,
so that every input file reports a mistake the same way
(``arm.masses[1]: expected a number > 0.0, got 0.0``).
"""

from __future__ import annotations

import collections
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import ValidationError

from cooplift.errors import ConfigError

__all__ = ["format_loc", "validation_to_config_error"]


def format_loc(loc: Sequence[Any]) -> str:
    """``("arms", 1, "lengths", 2)`` -> ``"arms[1].lengths[2]"``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            name = str(part)
            if not name.isprintable():  # a key with a line break stays on one line
                name = repr(name)[1:-1]
            out += ("." if out else "") + name
    return out or "(document)"


#: What a pydantic error type expects, as a template over the error's ``ctx``.
_EXPECTED = {
    "extra_forbidden": "a known key (check the spelling; `cooplift schema` lists them)",
    "missing": "a value (this key is required)",
    "finite_number": "a finite number",
    "greater_than": "a number > {gt}",
    "greater_than_equal": "a number >= {ge}",
    "less_than_equal": "a number <= {le}",
    "less_than": "a number < {lt}",
    "too_short": "a list of at least {min_length} items",
    "too_long": "a list of at most {max_length} items",
    "model_type": "a table of keys",
    "dict_type": "a table of keys",
    "model_attributes_type": "a table of keys",
    "list_type": "a list",
}


def _explain(err: Mapping[str, Any]) -> str:
    typ = err.get("type", "")
    msg = str(err.get("msg", "invalid value"))
    ctx = err.get("ctx") or {}
    if typ in _EXPECTED:
        return _EXPECTED[typ].format_map(collections.defaultdict(lambda: None, ctx))
    if typ == "literal_error":
        return msg.replace("Input should be ", "")
    if typ == "value_error":
        return msg.removeprefix("Value error, ")
    return msg.replace("Input should be ", "").replace("input should be ", "")


def validation_to_config_error(err: ValidationError, prefix: Sequence[Any] = ()) -> ConfigError:
    """The first pydantic error as a :class:`ConfigError` naming the field path."""
    first = err.errors()[0]
    cause = (first.get("ctx") or {}).get("error")
    if isinstance(cause, ConfigError) and not prefix:  # a validator's own error, whole
        return cause
    loc = [*prefix, *[p for p in first["loc"] if not _is_union_tag(p)]]
    got = first.get("input", ...)
    if first.get("type") in ("missing",):
        got = ...
    # a model-level check that names the field it is about (see cooplift.sweeps.spec)
    exc = (first.get("ctx") or {}).get("error")
    sub = getattr(exc, "field_path", None)
    if isinstance(sub, tuple):
        loc += list(sub)
        got = getattr(exc, "got", ...)
    if isinstance(got, dict | list) and len(repr(got)) > 60:
        got = ...
    return ConfigError(format_loc(loc), _explain(first), got)


def _is_union_tag(p: Any) -> bool:
    return isinstance(p, str) and (p.startswith("function-") or ("[" in p and p.endswith("]")))
