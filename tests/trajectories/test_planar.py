"""The joint-space reference of a planar arm: its sampled anchor and the anchor cache."""

import numpy as np
import pytest

from cooplift.errors import UnreachablePoseError
from cooplift.plants.arm import ArmParams, PlanarArm
from cooplift.trajectories import planar
from cooplift.trajectories.planar import ArmJointReference, StraightLine
from cooplift.trajectories.profiles import Quintic

LINE = StraightLine((0.0, -0.5), (0.0, 0.5), 0.0, Quintic(5.0))


@pytest.fixture(autouse=True)
def _empty_cache():
    planar._ANCHORS.clear()
    yield
    planar._ANCHORS.clear()


def _ref(arm, line=LINE, t_check=60.0):
    return ArmJointReference(arm, line, elbow="up", t_check=t_check)


def test_a_reused_anchor_equals_a_sampled_one_and_is_the_references_own():
    arm = PlanarArm(ArmParams(payload=1.0))
    first = _ref(arm)
    again = _ref(PlanarArm(ArmParams(payload=1.0)))  # an equal arm built anew: a cache hit
    planar._ANCHORS.clear()
    fresh = _ref(arm)
    assert first.anchor.tobytes() == again.anchor.tobytes() == fresh.anchor.tobytes()
    assert first.anchor_dt == again.anchor_dt == fresh.anchor_dt
    assert again.anchor is not first.anchor  # a kernel parameter each reference owns
    again.anchor[:] = 0.0
    assert _ref(arm).anchor.tobytes() == fresh.anchor.tobytes()
    for t in (0.0, 1.3, 2.5, 4.9, 37.0):
        a, b = first(t), fresh(t)
        assert a.position.tobytes() == b.position.tobytes()


def test_the_anchor_is_keyed_on_arm_path_branch_and_horizon():
    arm = PlanarArm(ArmParams(payload=1.0))
    base = _ref(arm)
    other_line = StraightLine((0.1, -0.5), (0.1, 0.5), 0.0, Quintic(5.0))
    longer = _ref(arm, t_check=120.0)
    moved = _ref(arm, other_line)
    down = ArmJointReference(arm, LINE, elbow="down", t_check=60.0)
    assert len(planar._ANCHORS) == 4
    assert longer.anchor.shape[0] > base.anchor.shape[0]
    assert not np.array_equal(moved.anchor, base.anchor[: moved.anchor.shape[0]])
    assert not np.array_equal(down.anchor, base.anchor)


def test_a_path_that_is_not_a_known_value_is_sampled_each_time():
    arm = PlanarArm(ArmParams(payload=1.0))
    calls = []

    def path(t):
        calls.append(t)
        return LINE(t)

    ArmJointReference(arm, path, t_check=10.0)
    n = len(calls)
    ArmJointReference(arm, path, t_check=10.0)
    assert len(calls) == 2 * n and not planar._ANCHORS


def test_an_unreachable_path_raises_every_time_and_is_not_kept():
    arm = PlanarArm(ArmParams(payload=1.0))
    far = StraightLine((0.0, -0.5), (0.0, 5.0), 0.0, Quintic(5.0))
    for _ in range(2):
        with pytest.raises(UnreachablePoseError):
            _ref(arm, far)
    assert not planar._ANCHORS


def test_the_cache_is_bounded():
    arm = PlanarArm(ArmParams(payload=1.0))
    for k in range(planar._ANCHORS_KEPT + 5):
        _ref(arm, t_check=10.0 + k)
    assert len(planar._ANCHORS) == planar._ANCHORS_KEPT
