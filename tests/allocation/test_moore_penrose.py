"""Moore–Penrose allocation: exactness, closed form, clipping, rank checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cooplift.allocation import (
    Allocator,
    allocation_matrix,
    clip_report,
    closed_form_allocation,
    weighted_pinv_allocation,
)
from cooplift.errors import ConfigError
from cooplift.plants.quad_team import TeamParams, cross_layout, cross_payload
from cooplift.plants.quadrotor import SET_B


def _layout(n, radius=0.5, yaw=0.0):
    atts = cross_layout(n, radius, yaw)
    return np.array([a.position for a in atts]), np.array([a.yaw for a in atts])


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 7),
    seed=st.integers(0, 10_000),
    wF=st.floats(0.1, 10),
    wM=st.floats(0.1, 10),
    wpsi=st.floats(0.1, 10),
)
def test_allocation_reproduces_the_commanded_wrench(n, seed, wF, wM, wpsi):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-1, 1, (n, 3))
    yaw = rng.uniform(-math.pi, math.pi, n)
    H = allocation_matrix(pos, yaw)
    U = rng.normal(size=4) * [10, 1, 1, 0.1]
    w = np.tile([wF, wM, wM, wpsi], n)
    u = weighted_pinv_allocation(U, H, w)
    np.testing.assert_allclose(H @ u, U, rtol=1e-10, atol=1e-10)
    # minimum weighted norm: any other solution u + null-space vector costs more
    N = np.linalg.svd(H)[2][4:].T
    if N.size:
        other = u + N @ rng.normal(size=N.shape[1])
        assert other @ (w * other) >= u @ (w * u) - 1e-9


def test_unweighted_is_the_pseudo_inverse():
    pos, yaw = _layout(5, 0.7, 0.2)
    H = allocation_matrix(pos, yaw)
    U = np.array([20.0, 0.3, -0.2, 0.05])
    np.testing.assert_allclose(weighted_pinv_allocation(U, H), np.linalg.pinv(H) @ U, atol=1e-12)


@pytest.mark.parametrize("n, yaw", [(4, 0.0), (4, 0.3), (6, 0.0), (6, -0.7), (8, 1.1)])
@pytest.mark.parametrize("wF, wM, wpsi", [(1, 1, 1), (1, 5, 2), (3, 0.2, 1)])
def test_closed_form_equals_the_weighted_pseudo_inverse(n, yaw, wF, wM, wpsi):
    pos, yaws = _layout(n, 0.6, yaw)
    yaws = yaws + np.linspace(0, 1, n) * (yaw != 0)  # different yaw offsets per vehicle
    H = allocation_matrix(pos, yaws)
    U = np.array([30.0, 0.7, -0.4, 0.06])
    pinv = weighted_pinv_allocation(U, H, np.tile([wF, wM, wM, wpsi], n))
    closed = closed_form_allocation(U, pos, yaws, wF, wM)
    np.testing.assert_allclose(closed, pinv, rtol=1e-10, atol=1e-12)


def test_thrust_only_limit():
    pos, yaw = _layout(4)
    U = np.array([24.0, 0.5, -0.3, 0.02])
    u = closed_form_allocation(U, pos, yaw, 1.0, math.inf)
    x, y = pos[:, 0], pos[:, 1]
    np.testing.assert_allclose(u[0::4], U[0] / 4 + y * U[1] / (y @ y) - x * U[2] / (x @ x))
    np.testing.assert_allclose(u[1::4], 0.0)
    H = allocation_matrix(pos, yaw)
    np.testing.assert_allclose(H @ u, U, atol=1e-12)


def test_closed_form_rejects_asymmetric_layouts():
    pos = np.array([[0.5, 0.1, 0], [-0.4, 0.0, 0], [0.0, 0.6, 0]])
    with pytest.raises(ConfigError, match="symmetric"):
        closed_form_allocation(np.ones(4), pos, np.zeros(3))


def test_rank_deficient_layout_is_a_config_error():
    # thrust-only split (no individual body moments) with every vehicle on the x axis:
    # nothing can produce a roll moment
    pos = np.array([[0.6, 0, 0], [-0.6, 0, 0]])
    gam = np.array([SET_B.gamma] * 2)
    with pytest.raises(ConfigError, match=r"quadrotors\[\*\]\.position") as err:
        Allocator(pos, np.zeros(2), gam, weights=(1.0, math.inf, math.inf, 1.0))
    assert "\n" not in str(err.value)
    Allocator(pos, np.zeros(2), gam)  # with body moments allowed the layout is fine


def test_rotor_speeds_deliver_the_wrench_and_clipping_is_reported():
    tp = TeamParams((SET_B,) * 4, cross_layout(4), cross_payload())
    alloc = Allocator(tp.positions, tp.yaws, np.array([q.gamma for q in tp.quadrotors]))
    U = np.array([tp.mass * 9.81, 0.2, -0.1, 0.01])
    w2 = np.concatenate([alloc.rotor_speed_squares(q, alloc.share(q, U)) for q in range(4)])
    rep = clip_report(w2, tp.omega_max, tp.wrench_map)
    assert not rep.any_clipped
    np.testing.assert_allclose(rep.wrench_delivered, U, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(
        alloc.split(U), np.concatenate([alloc.share(q, U) for q in range(4)])
    )
    # a wrench beyond the rotors' reach: clipped, and the delivered wrench says how much
    big = np.array([4 * SET_B.max_thrust * 1.2, 0.0, 0.0, 0.0])
    w2 = np.concatenate([alloc.rotor_speed_squares(q, alloc.share(q, big)) for q in range(4)])
    rep = clip_report(w2, tp.omega_max, tp.wrench_map)
    assert rep.clipped.all()
    assert rep.wrench_delivered[0] == pytest.approx(4 * SET_B.max_thrust)
    assert rep.wrench_error[0] == pytest.approx(-0.2 * 4 * SET_B.max_thrust)
    np.testing.assert_allclose(rep.applied, tp.omega_max)
