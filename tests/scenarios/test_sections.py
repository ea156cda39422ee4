"""Scenario sections take their keys, defaults and docs from the parameter dataclasses."""

from __future__ import annotations

import dataclasses

import pytest

from cooplift.controllers.quad_sdre import SDREWeights, SensorNoise
from cooplift.controllers.rosmc import SlidingParams
from cooplift.disturbances.uncertainty import QuadUncertainty
from cooplift.errors import ConfigError
from cooplift.plants.arm import ArmParams
from cooplift.plants.dual_arm import ObjectParams
from cooplift.plants.quad_mission import GroundContact
from cooplift.plants.quad_team import Payload
from cooplift.plants.quadrotor import PRESETS, QuadrotorParams
from cooplift.requirements import Requirements
from cooplift.scenarios import parse_scenario
from cooplift.scenarios.base import RequirementsSection, SimSection
from cooplift.scenarios.derive import ParamsSection, field_docs, section_of
from cooplift.scenarios.dual_arm import ObjectSection
from cooplift.scenarios.quad_mission import GroundSection
from cooplift.scenarios.quad_team import (
    ControllerSection,
    NoiseSection,
    PayloadSection,
    QuadrotorSection,
    SlidingSection,
)
from cooplift.scenarios.quad_team import UncertaintySection as QuadUncertaintySection
from cooplift.scenarios.sections import ArmSection
from cooplift.sim import SimSettings

#: section -> (dataclass, the fields it does not take)
DERIVED = {
    ArmSection: (ArmParams, {"payload"}),
    ObjectSection: (ObjectParams, set()),
    GroundSection: (GroundContact, set()),
    SlidingSection: (SlidingParams, set()),
    NoiseSection: (SensorNoise, set()),
    PayloadSection: (Payload, {"inertia"}),  # computed from the shape
    QuadrotorSection: (QuadrotorParams, {"rotor_inertia", "gravity"}),
    SimSection: (SimSettings, set()),
    RequirementsSection: (Requirements, {"envelope", "state_bounds"}),  # from the kind
    ControllerSection: (SDREWeights, {"q_p"}),  # the bandwidths (q_p only scales P)
    QuadUncertaintySection: (QuadUncertainty, set()),
}

#: section -> its fields that default to "not given" (the kind's default)
KIND_DEFAULTS = {QuadrotorSection: "all", RequirementsSection: {"error_bound", "ground_z"}}


def _init_fields(cls):
    return [f for f in dataclasses.fields(cls) if f.init]


@pytest.mark.parametrize("section", list(DERIVED), ids=lambda s: s.__name__)
def test_every_parameter_is_a_key_with_its_default_and_doc(section):
    cls, left_out = DERIVED[section]
    fields = section.model_fields
    docs = field_docs(cls)
    for f in _init_fields(cls):
        if f.name in left_out:
            assert f.name not in section.derived
            continue
        assert f.name in section.derived, f.name
        info = fields[f.name]
        assert info.description and info.description.startswith(docs[f.name]), f.name
        not_given = KIND_DEFAULTS.get(section, set())
        if not_given == "all" or f.name in not_given:  # the preset's or the kind's value
            assert info.default is None
        elif f.default is not dataclasses.MISSING:
            want = list(f.default) if isinstance(f.default, tuple) else f.default
            assert info.default == want, f.name


@pytest.mark.parametrize(
    ("section", "required"),
    [
        (ArmSection, {}),
        (ObjectSection, {}),
        (GroundSection, {}),
        (SlidingSection, {}),
        (NoiseSection, {}),
        (SimSection, {"t_final": 2.0}),
        (QuadUncertaintySection, {}),
    ],
    ids=lambda s: getattr(s, "__name__", ""),
)
def test_the_default_section_builds_the_default_dataclass(section, required):
    cls, _ = DERIVED[section]
    built = section(**required).build(**({"payload": 0.0} if cls is ArmParams else {}))
    assert built == cls(**required)


def test_quadrotor_overrides_fall_back_to_the_preset():
    assert QuadrotorSection().params() == PRESETS["B"]
    assert QuadrotorSection(preset="Z").params() == PRESETS["Z"]
    assert QuadrotorSection(mass=0.6, inertia=[1e-3, 1e-3, 2e-3]).params() == dataclasses.replace(
        PRESETS["B"], mass=0.6, inertia=(1e-3, 1e-3, 2e-3)
    )


def test_requirements_fill_the_kind_defaults_and_keep_the_given_values():
    from cooplift.scenarios.base import scenario_class

    def defaults(kind: str) -> dict:
        cls = scenario_class(kind)  # the kind's facts live on its class
        return {
            "error_bound": cls.default_error_bound,
            "envelope": cls.envelope_kind,
            "ground_z": cls.default_ground_z,
        }

    arm = RequirementsSection().resolve(**defaults("single_arm"))
    assert arm == Requirements(error_bound=0.04, envelope="torque_envelope")
    assert RequirementsSection().resolve(**defaults("dual_arm")) == arm
    quad = RequirementsSection().resolve(**defaults("quad_team"))
    assert quad == Requirements(error_bound=0.1, envelope="rotor_envelope", ground_z=0.0)
    given = RequirementsSection(error_bound=0.2, ground_z=-1.0, workspace_margin=3.0)
    assert given.resolve(**defaults("quad_team")) == Requirements(
        error_bound=0.2, envelope="rotor_envelope", ground_z=-1.0, workspace_margin=3.0
    )


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"arm": {"lengths": [0.5, 0.0, 0.2]}}, "arm.lengths[1]: expected a number > 0.0, got 0.0"),
        ({"arm": {"com": [0.6, 0.1, 0.1]}}, "arm.com: expected distances within the links"),
        ({"arm": {"base": [0.0]}}, "arm.base: expected a list of at least 2 items"),
        ({"arm": {"gravity": -9.81}}, "arm.gravity: expected a number >= 0.0, got -9.81"),
        ({"arm": {"stall": 1.0}}, "arm.stall: expected a known key"),
        ({"sim": {"t_final": 4000.0}}, "sim.t_final: expected a number <= 3600.0, got 4000.0"),
        (
            {"requirements": {"error_bound": 0.0}},
            "requirements.error_bound: expected a number > 0.0, got 0.0",
        ),
        ({"requirements": {"envelope": "x"}}, "requirements.envelope: expected a known key"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_key(doc, message):
    full = {"kind": "single_arm", "sim": {"t_final": 1.0}}
    for k, v in doc.items():
        full[k] = {**full.get(k, {}), **v}
    with pytest.raises(ConfigError) as err:
        parse_scenario(full)
    assert str(err.value).startswith(message)
    assert "\n" not in str(err.value)


# ----------------------------------------------------- the mechanism on its own
@dataclasses.dataclass(frozen=True)
class _Attr:
    """A dataclass documented field by field."""

    gain: float = 2.0
    """Proportional gain [1/s]."""
    offsets: tuple[float, float] = (0.0, 1.0)
    """Offsets ``x`` and ``y`` [m]."""
    limit: float | None = None
    """Upper limit [N]; ``None`` means unlimited."""
    on: bool = True
    """Switch."""
    derived: float = dataclasses.field(default=0.0, init=False)


@dataclasses.dataclass(frozen=True)
class _Numpy:
    """A NumPy-style dataclass.

    Attributes
    ----------
    a, b
        Two lengths sharing one description [m].
    n
        A count
        over two lines.
    """

    a: float
    b: float = 1.0
    n: int = 3


def test_section_of_a_field_documented_dataclass():
    sec = section_of(_Attr, bounds={"gain": {"gt": 0}, "offsets": {"ge": 0}})
    assert issubclass(sec, ParamsSection) and sec.derived == ("gain", "offsets", "limit", "on")
    f = sec.model_fields
    assert f["offsets"].default == [0.0, 1.0]
    assert f["offsets"].description == "Offsets x and y [m]."
    assert f["limit"].description == "Upper limit [N]; not set means unlimited."
    assert sec().build() == _Attr()
    assert sec(limit=3.0, offsets=[1.0, 2.0]).build() == _Attr(limit=3.0, offsets=(1.0, 2.0))
    with pytest.raises(ValueError, match="greater than 0"):
        sec(gain=0.0)
    with pytest.raises(ValueError, match="at least 2 items"):
        sec(offsets=[1.0])
    with pytest.raises(ValueError, match="greater than or equal to 0"):
        sec(offsets=[1.0, -1.0])


def test_section_of_a_numpy_documented_dataclass():
    sec = section_of(_Numpy)
    f = sec.model_fields
    assert f["a"].is_required() and f["b"].default == 1.0
    assert f["a"].description == f["b"].description == "Two lengths sharing one description [m]."
    assert f["n"].description == "A count over two lines."
    assert sec(a=2.0).build() == _Numpy(2.0)


def test_section_of_refuses_what_it_cannot_derive():
    @dataclasses.dataclass
    class Odd:
        pair: tuple[float, str] = (0.0, "x")

    with pytest.raises(TypeError, match="one element type"):
        section_of(Odd)
    with pytest.raises(TypeError, match="unknown bounds"):
        section_of(_Numpy, bounds={"a": {"positive": 1}})
    with pytest.raises(TypeError, match="no field 'nope'"):
        section_of(_Numpy, exclude=("nope",))
    with pytest.raises(TypeError, match="not a derived field"):
        section_of(_Numpy, exclude=("a",), bounds={"a": {"gt": 0}})
    with pytest.raises(TypeError, match="'c' is not a derived field"):
        section_of(_Numpy, optional={"c": "Default: none."})


def test_section_of_with_some_fields_not_given_by_default():
    section = section_of(_Numpy, optional={"b": "Default: twice a."})
    assert section.model_fields["a"].is_required()
    assert section.model_fields["b"].default is None
    assert section.model_fields["b"].description.endswith("[m]. Default: twice a.")
    assert section.model_fields["n"].default == 3
    assert section(a=1.0).values() == {"a": 1.0, "b": None, "n": 3}


def test_field_docs_find_the_class_inspect_finds(tmp_path, monkeypatch):
    """The class body comes from the module's parsed tree (one parse per module), and it is
    the class ``inspect.getsource`` returns: the first of its qualified name, nested or not."""
    import ast
    import importlib
    import inspect
    import sys
    import textwrap

    from cooplift.scenarios import derive

    (tmp_path / "twice_defined.py").write_text(
        textwrap.dedent(
            '''
            import dataclasses
            if True:
                @dataclasses.dataclass
                class P:
                    a: float = 1.0
                    """First a."""
            @dataclasses.dataclass
            class P:  # noqa: F811
                a: float = 2.0
                """Second a."""
            def make():
                @dataclasses.dataclass
                class P:
                    b: int = 0
                    """Local b."""
                return P
            class Outer:
                @dataclasses.dataclass
                class P:
                    c: int = 0
                    """Nested c."""
            '''
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("twice_defined")
    try:
        for cls in (mod.P, mod.make(), mod.Outer.P):
            body = derive._class_body(cls)
            expected = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
            assert [ast.dump(s) for s in body] == [ast.dump(s) for s in expected]
        assert field_docs(mod.P) == {"a": "First a."}  # inspect's choice: the first of its name
        assert field_docs(mod.make()) == {"b": "Local b."}
        assert field_docs(mod.Outer.P) == {"c": "Nested c."}
    finally:
        sys.modules.pop("twice_defined", None)
    for cls in (ArmParams, Requirements, QuadrotorParams, ObjectParams, SDREWeights):
        assert derive._class_body(cls) is not None


def test_a_top_level_class_parsed_alone_has_the_body_the_module_parse_finds(monkeypatch):
    """``_class_body``'s quick path (the class's own lines, parsed alone) gives the body its
    search of the module's parsed tree gives, for the dataclasses built-in sections derive
    from."""
    import ast

    from cooplift.scenarios import derive

    sources = (
        ArmParams,
        Requirements,
        QuadrotorParams,
        ObjectParams,
        SDREWeights,
        SensorNoise,
        SlidingParams,
        QuadUncertainty,
        GroundContact,
        Payload,
        SimSettings,
    )
    quick = {cls: derive._class_body(cls) for cls in sources}
    monkeypatch.setattr(derive, "_top_level_class_body", lambda filename, qualname: None)
    for cls in sources:
        whole = derive._class_body(cls)
        assert whole is not None and quick[cls] is not None, cls
        assert [ast.dump(s) for s in quick[cls]] == [ast.dump(s) for s in whole], cls
