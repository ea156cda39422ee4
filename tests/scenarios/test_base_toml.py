"""TOML written by cooplift (tomli-w) parses back, with ``tomllib``, to what was written.

The oracle is the standard library's TOML parser: any key (quotes, dots, ``]``, ``=``,
spaces, control characters, non-ASCII, the empty key) and any string or number that
``dumps_toml`` or ``commented_toml`` writes must read back equal, floats bit for bit.
"""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cooplift.errors import CoopliftError
from cooplift.scenarios import load_scenario
from cooplift.scenarios.base import commented_toml, dumps_toml, parse_scenario

# any Unicode scalar value (TOML strings cannot hold surrogates)
TEXT = st.text(st.characters(exclude_categories=("Cs",)), max_size=12)
SCALARS = (
    st.booleans()
    | st.integers(-(2**63), 2**63 - 1)
    | st.floats(allow_nan=False, allow_infinity=False)
    | TEXT
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(TEXT, inner, max_size=4),
    max_leaves=12,
)
DOCS = st.dictionaries(TEXT, VALUES, max_size=6)


def bits(v):
    """``v`` with every float as its exact bit pattern (so -0.0 != 0.0, 1e-300 exact)."""
    if isinstance(v, float):
        return ("float", v.hex() if v else math.copysign(1.0, v))
    if isinstance(v, dict):
        return {k: bits(x) for k, x in v.items()}
    if isinstance(v, list):
        return [bits(x) for x in v]
    return v


@settings(max_examples=300, deadline=None)
@given(DOCS)
def test_any_document_round_trips(doc):
    assert bits(tomllib.loads(dumps_toml(doc))) == bits(doc)


ODD = {
    "a key": 1,
    "x]y": "v",
    "k=v": 'q"\\\n\t\x01\x7f\u2028',
    "dotted.key": [1.0, 2.5e-300, -0.0, 1.7976931348623157e308],
    "ünï 😀": "ünï 😀",
    "": True,
    "#": "# not a comment",
    "[table]": {"nested = 1": "]]", "[[x]]": [{"a": 1}, {"b": [1, 2]}], "empty": {}},
    "list of tables": [{"k": 1}, {"k": 2, "sub": {"z": "\\"}}],
}


def test_keys_and_values_that_need_quoting_round_trip():
    assert bits(tomllib.loads(dumps_toml({"top": ODD, **ODD}))) == bits({"top": ODD, **ODD})


def _plugin_scenario():
    doc = load_scenario("single-arm-line").model_dump(mode="json", exclude_none=True)
    doc["controller"] = {"type": "some_module:factory", "params": ODD}
    return parse_scenario(doc)  # names a plugin; nothing is imported


def test_a_saved_scenario_with_odd_plugin_keys_reads_back_the_same():
    sc = _plugin_scenario()
    assert tomllib.loads(sc.to_toml())["controller"]["params"] == ODD
    assert parse_scenario(tomllib.loads(sc.to_toml())) == sc


@pytest.mark.parametrize("name", ["single-arm-line", "paper-b-cooperative", "paper-a-spiral"])
def test_the_commented_file_reads_back_the_same(name):
    sc = load_scenario(name)
    text = commented_toml(sc, header="from a file named x\x1b[31m\nline\u2028two\x7f")
    assert parse_scenario(tomllib.loads(text)) == sc
    assert text.startswith("# from a file named x\\x1b[31m\n# line\\u2028two\\x7f\n")


def test_commented_plugin_params_read_back_the_same():
    sc = _plugin_scenario()
    text = commented_toml(sc, header="plugin")
    assert tomllib.loads(text)["controller"]["params"] == ODD
    assert parse_scenario(tomllib.loads(text)) == sc


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_number_is_refused(bad):
    with pytest.raises(CoopliftError, match="non-finite"):
        dumps_toml({"sim": {"t_final": bad}})


def test_a_value_toml_has_no_type_for_is_refused():
    with pytest.raises(CoopliftError, match="NoneType"):
        dumps_toml({"a": None})
