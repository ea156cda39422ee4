"""Serial arms read from URDF into the parameter arrays of :mod:`cooplift.plants._chain_kernels`.

Pinocchio (PyPI ``pin``, the ``urdf`` extra) reads the file once; cooplift keeps
only plain arrays from it, and its own compiled kernels run in the loop.  What
is read, for the joints from the arm's base to its tip frame (the other joints,
e.g. a gripper's fingers, are locked at Pinocchio's neutral configuration and
their bodies merged into the link that carries them, by
``pinocchio.buildReducedModel``):

- joint kinds and axes (revolute, continuous, prismatic; other kinds are refused),
  parents, joint placements, the spatial inertia of each link (URDF ``fixed``
  joints are merged into their parent link by Pinocchio's reader);
- limits from ``<limit>``: position, velocity [rad/s or m/s], effort [N m or N];
- friction from ``<dynamics damping= friction=>``: viscous [N m s/rad] and
  Coulomb [N m].  Where a joint has no such attribute, the documented defaults
  :data:`DEFAULT_DAMPING` and :data:`DEFAULT_FRICTION` are used (zero: a file that
  states no friction gets none invented) and :attr:`ArmModel.friction_source`
  says which value came from where.

Robots shipped by the ``example-robot-data`` package are named in :data:`ROBOTS`;
their files are installed with the package (never downloaded at run time).
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cooplift.errors import ConfigError
from cooplift.plants._chain_kernels import (
    AXIS,
    BODY_COLS,
    COM,
    IC,
    MASS,
    PRISMATIC,
    PT,
    REVOLUTE,
    RT,
)

__all__ = [
    "DEFAULT_DAMPING",
    "DEFAULT_FRICTION",
    "ROBOTS",
    "ArmModel",
    "read_urdf",
    "robot_file",
    "stack_arms",
]

#: Viscous friction [N m s/rad] of a joint whose URDF ``<dynamics>`` has no ``damping``.
DEFAULT_DAMPING = 0.0
#: Coulomb friction [N m] of a joint whose URDF ``<dynamics>`` has no ``friction``.
DEFAULT_FRICTION = 0.0

#: Robots shipped by ``example-robot-data`` (6.0.0): file under its ``robots/`` folder and the
#: tip frame used when an arm names none (the flange or tool centre point of the file).
ROBOTS: dict[str, tuple[str, str]] = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
}

_REVOLUTE_KINDS = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}
_PRISMATIC_KINDS = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


def _pinocchio(field: str):
    try:
        import pinocchio
    except ImportError as err:
        raise ConfigError(
            field, "the 'urdf' extra installed to read URDF (pip install 'cooplift[urdf]')"
        ) from err
    return pinocchio


def robot_file(name: str, field: str = "urdf") -> Path:
    """Path of the URDF of a robot in :data:`ROBOTS`, from the installed ``example-robot-data``."""
    if name not in ROBOTS:
        raise ConfigError(field, f"a URDF file or one of {sorted(ROBOTS)}", name)
    root = _robots_folder(field, name)
    path = root / ROBOTS[name][0]
    if not path.is_file():
        raise ConfigError(field, f"example-robot-data to hold {ROBOTS[name][0]}", name)
    return path


@functools.lru_cache(maxsize=1)
def _robots_dir() -> Path | None:
    """The ``robots`` folder of the installed ``example-robot-data`` (None: not installed)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    marker = "share/example-robot-data/package.xml"
    for f in dist.files or ():
        if str(f).replace("\\", "/").endswith(marker):
            return Path(str(dist.locate_file(f))).parent / "robots"
    return None


def _robots_folder(field: str, name: str) -> Path:
    root = _robots_dir()
    if root is None:
        raise ConfigError(
            field,
            f"the 'urdf' extra installed for the shipped robot {name!r}"
            " (pip install 'cooplift[urdf]')",
        )
    return root


def _frozen(a) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ArmModel:
    """One serial arm from its base to its tip frame, as kernel arrays.

    Attributes
    ----------
    name
        The robot's name (a :data:`ROBOTS` key or the file's stem).
    urdf
        The file read.
    tip_frame
        Name of the tip frame in the file.
    joint_names
        The actuated joints, base to tip.
    topo, body
        The tree arrays of :mod:`cooplift.plants._chain_kernels` (root joint placement in
        the arm's base frame, or in the world after :meth:`placed`).
    tip_joint, tip_R, tip_p
        The tip frame: its joint (index into the joints) and placement in that joint's
        frame [-, m].
    lower, upper
        Position limits [rad or m] (infinite for continuous joints).
    velocity_limit, effort_limit
        From the URDF's ``<limit>`` [rad/s or m/s], [N m or N].
    damping, friction
        Viscous [N m s/rad] and Coulomb [N m] joint friction.
    friction_source
        Per joint, ``"urdf"`` or ``"default"`` for ``(damping, friction)``.
    continuous
        Per joint, whether it is an unbounded revolute joint (Pinocchio stores those as
        ``(cos, sin)``; cooplift as the angle).
    """

    name: str
    urdf: str
    tip_frame: str
    joint_names: tuple[str, ...]
    topo: np.ndarray
    body: np.ndarray
    tip_joint: int
    tip_R: np.ndarray
    tip_p: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    damping: np.ndarray
    friction: np.ndarray
    friction_source: tuple[tuple[str, str], ...]
    continuous: np.ndarray

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return int(self.topo.shape[0])

    @property
    def total_mass(self) -> float:
        """Mass of the links moved by the joints [kg] (the base link excluded)."""
        return float(self.body[:, MASS].sum())

    def placed(self, R, p) -> ArmModel:
        """The same arm with its base at world placement ``(R, p)`` (rotation, position [m])."""
        R = np.asarray(R, dtype=float).reshape(3, 3)
        p = np.asarray(p, dtype=float).reshape(3)
        body = np.array(self.body)
        for i in range(self.n):
            if self.topo[i, 1] < 0:
                Rt = body[i, RT : RT + 9].reshape(3, 3)
                body[i, RT : RT + 9] = (R @ Rt).ravel()
                body[i, PT : PT + 3] = R @ body[i, PT : PT + 3] + p
        return replace(self, body=_frozen(body))

    def to_pinocchio_q(self, q) -> np.ndarray:
        """Pinocchio's configuration of joint angles ``q`` (continuous joints as cos, sin)."""
        out: list[float] = []
        for qi, c in zip(np.asarray(q, dtype=float), self.continuous):
            out.extend((math.cos(qi), math.sin(qi)) if c else (qi,))
        return np.array(out)


def stack_arms(arms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One tree of several arms: ``(topo, body, offsets)``, arm ``k``'s joints at
    ``offsets[k]:offsets[k + 1]`` (parents shifted, roots stay ``-1``)."""
    topo, body, offsets = [], [], [0]
    for arm in arms:
        t = np.array(arm.topo)
        t[:, 1] = np.where(t[:, 1] >= 0, t[:, 1] + offsets[-1], -1)
        topo.append(t)
        body.append(arm.body)
        offsets.append(offsets[-1] + arm.n)
    return (
        np.ascontiguousarray(np.concatenate(topo), dtype=np.int64),
        np.ascontiguousarray(np.concatenate(body)),
        np.array(offsets, dtype=np.int64),
    )


def _dynamics_attributes(path: Path) -> dict[str, set[str]]:
    """For each joint name, the attributes its URDF ``<dynamics>`` element states."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return {}
    out: dict[str, set[str]] = {}
    for joint in root.findall("joint"):  # not the <joint> of <transmission>
        dyn = joint.find("dynamics")
        out[joint.get("name", "")] = set(dyn.attrib) if dyn is not None else set()
    return out


def reduced_pinocchio_model(path: Path, tip: str, *, field: str = "urdf", tip_field: str = "tip"):
    """Pinocchio model of the joints from the root to frame ``tip`` (others locked at neutral).

    This is what :func:`read_urdf` reads its arrays from, and the tests' oracle.
    """
    pin = _pinocchio(field)
    path = Path(path)
    if not path.is_file():
        raise ConfigError(field, f"an existing URDF file or one of {sorted(ROBOTS)}", str(path))
    try:
        ET.parse(path)
        model = pin.buildModelFromUrdf(str(path))
    except Exception as err:  # the reader's own exception types vary with the fault
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ConfigError(field, f"a URDF file that parses ({reason[:120]})", str(path)) from err
    if not model.existFrame(tip):
        names = sorted({f.name for f in model.frames if f.name != "universe"})
        hint = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
        raise ConfigError(tip_field, f"a frame of {path.name} (e.g. {hint})", tip)
    frame = model.frames[model.getFrameId(tip)]
    support = set(model.supports[frame.parentJoint])
    for j in sorted(support - {0}):
        kind = model.joints[j].shortname()
        if kind not in _REVOLUTE_KINDS | _PRISMATIC_KINDS:
            raise ConfigError(
                tip_field,
                f"a frame reached through revolute, continuous or prismatic joints only"
                f" ({model.names[j]!r} is {kind})",
                tip,
            )
    if frame.parentJoint == 0:
        raise ConfigError(tip_field, "a frame moved by at least one joint", tip)
    if support & set(getattr(model, "mimicking_joints", None) or ()):
        raise ConfigError(tip_field, "a frame reached without mimic joints", tip)
    lock = [j for j in range(1, model.njoints) if j not in support]
    if lock:
        model = pin.buildReducedModel(model, lock, pin.neutral(model))
    return model


def read_urdf(
    source: str | Path,
    tip: str | None = None,
    *,
    field: str = "urdf",
    tip_field: str = "tip",
    default_damping: float = DEFAULT_DAMPING,
    default_friction: float = DEFAULT_FRICTION,
) -> ArmModel:
    """Read one arm from a URDF file or a :data:`ROBOTS` name into an :class:`ArmModel`.

    Parameters
    ----------
    source
        A file path, or the name of a robot shipped by ``example-robot-data``.
    tip
        The tip frame's name; ``None`` takes the :data:`ROBOTS` default (files: required).
    field, tip_field
        Names of the fields in error messages.
    default_damping, default_friction
        Friction of joints whose URDF states none [N m s/rad], [N m].

    Raises
    ------
    ConfigError
        The file is missing or does not parse, the frame is absent, or a joint on the way
        to it is of a kind cooplift does not model.
    """
    src = str(source)
    if src in ROBOTS:
        path, name = robot_file(src, field), src
        tip = ROBOTS[src][1] if tip is None else tip
    else:
        path, name = Path(src).expanduser(), Path(src).stem
        if not path.is_file():  # a mistyped robot name is a bad `urdf`, not a missing `tip`
            raise ConfigError(field, f"an existing URDF file or one of {sorted(ROBOTS)}", src)
        if tip is None:
            raise ConfigError(tip_field, "the name of the tip frame in the URDF file")
    try:
        stamp = path.stat().st_mtime_ns
    except OSError:
        stamp = -1  # reduced_pinocchio_model names the missing file
    return _read(str(path), stamp, name, tip, field, tip_field, default_damping, default_friction)


@functools.lru_cache(maxsize=32)
def _read(
    path_str: str,
    stamp: int,
    name: str,
    tip: str,
    field: str,
    tip_field: str,
    default_damping: float,
    default_friction: float,
) -> ArmModel:
    """:func:`read_urdf`'s work, once per file version, tip and defaults in a process (the
    model is immutable)."""
    path = Path(path_str)
    model = reduced_pinocchio_model(path, tip, field=field, tip_field=tip_field)
    pin = _pinocchio(field)
    stated = _dynamics_attributes(path)
    n = model.njoints - 1
    topo = np.zeros((n, 2), dtype=np.int64)
    body = np.zeros((n, BODY_COLS))
    continuous = np.zeros(n, dtype=bool)
    lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    damping, friction = np.zeros(n), np.zeros(n)
    sources = []
    q0 = pin.neutral(model)
    for i in range(n):
        j = i + 1
        jm = model.joints[j]
        kind = jm.shortname()
        jd = jm.createData()
        jm.calc(jd, q0)
        S = np.array(jd.S).reshape(6)
        revolute = kind in _REVOLUTE_KINDS
        topo[i] = (REVOLUTE if revolute else PRISMATIC, model.parents[j] - 1)
        axis = S[3:6] if revolute else S[0:3]
        body[i, AXIS : AXIS + 3] = axis / np.linalg.norm(axis)
        placement = model.jointPlacements[j]
        body[i, RT : RT + 9] = np.array(placement.rotation).ravel()
        body[i, PT : PT + 3] = np.array(placement.translation)
        inertia = model.inertias[j]
        body[i, MASS] = inertia.mass
        body[i, COM : COM + 3] = np.array(inertia.lever)
        body[i, IC : IC + 9] = np.array(inertia.inertia).ravel()
        continuous[i] = jm.nq == 2
        if not continuous[i]:
            lower[i] = model.lowerPositionLimit[jm.idx_q]
            upper[i] = model.upperPositionLimit[jm.idx_q]
        attrs = stated.get(model.names[j], set())
        has_d, has_f = "damping" in attrs, "friction" in attrs
        damping[i] = model.damping[jm.idx_v] if has_d else default_damping
        friction[i] = model.friction[jm.idx_v] if has_f else default_friction
        sources.append(("urdf" if has_d else "default", "urdf" if has_f else "default"))
    fr = model.frames[model.getFrameId(tip)]
    return ArmModel(
        name=name,
        urdf=str(path),
        tip_frame=tip,
        joint_names=tuple(model.names[1:]),
        topo=_frozen(topo),
        body=_frozen(body),
        tip_joint=int(fr.parentJoint) - 1,
        tip_R=_frozen(np.array(fr.placement.rotation)),
        tip_p=_frozen(np.array(fr.placement.translation)),
        lower=_frozen(lower),
        upper=_frozen(upper),
        velocity_limit=_frozen(np.array(model.velocityLimit)),
        effort_limit=_frozen(np.array(model.effortLimit)),
        damping=_frozen(damping),
        friction=_frozen(friction),
        friction_source=tuple(sources),
        continuous=_frozen(continuous),
    )
