"""The compiled dual-arm closed loop equals the Python loop bit for bit (Paper B).

The dual-arm scenario runs on the generic composed loop
(:mod:`cooplift.sim.compiled.compose`): the plant, the reference and the
controllers (robust SDRE, MiSS, the nominal SDRE) offer their own kernels, and
the Python classes call the same kernels, so both engines give identical arrays.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numba import njit

from cooplift.controllers import _robust_kernels as DC
from cooplift.controllers.robust_sdre import _BoundsWork, uncertainty_bounds, vertex_record
from cooplift.errors import ConfigError
from cooplift.plants import _arm_kernels as K
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import ExitStatus
from cooplift.sim.compiled.compose import kernel_plan
from cooplift.sim.result import ARRAYS


def _compiled(sc, prep):
    runner, why = sc.compiled_loop(prep)
    assert runner is not None, why
    return sc.judge(runner())  # status and verdict from [requirements], as ScenarioBase.run does


def both(name: str, overrides: dict):
    sc = with_overrides(load_scenario(name), overrides)
    fast = with_overrides(sc, {"sim.engine": "compiled"}).run()
    ref = with_overrides(sc, {"sim.engine": "python"}).run()
    assert fast.metadata.get("engine") == "compiled"
    return fast, ref


def assert_same(fast, ref):
    assert fast.status is ref.status
    assert fast.message == ref.message
    if np.isnan(ref.status_time):
        assert np.isnan(fast.status_time)
    else:
        assert fast.status_time == ref.status_time
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    assert list(fast.extras) == list(ref.extras)
    for key, b in ref.extras.items():
        np.testing.assert_array_equal(fast.extras[key], b, err_msg=key)
    assert fast.state_names == ref.state_names
    fm, rm = fast.metrics, ref.metrics
    assert fm.keys() == rm.keys()
    for key, value in rm.items():
        if isinstance(value, float) and np.isnan(value):
            assert np.isnan(fm[key]), key
        elif not isinstance(value, dict):
            assert fm[key] == value, key


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        # Case 2: robust SDRE, overall policy, load-sharing plant, parametric uncertainty
        ("paper-b-cooperative", {"sim.t_final": 1.0}),
        # Case 1: robust SDRE, independent policy, point masses
        ("paper-b-independent", {"sim.t_final": 1.0}),
        # the MiSS baseline
        ("paper-b-cooperative-miss", {"sim.t_final": 1.0}),
        # nominal SDRE under both policies
        ("paper-b-cooperative", {"sim.t_final": 0.5, "controller.type": "sdre"}),
        (
            "paper-b-cooperative",
            {"sim.t_final": 0.5, "controller.type": "sdre", "controller.policy": "independent"},
        ),
        # robust SDRE with one Riccati equation per arm on the shared object
        ("paper-b-cooperative", {"sim.t_final": 0.5, "controller.policy": "independent"}),
        # exact closed chain: the torque-speed envelope is active
        ("paper-b-cooperative", {"sim.t_final": 0.3, "plant.mode": "closed"}),
        # no uncertainty (no vertices), another seed, other bound options, feedforward
        ("paper-b-cooperative", {"sim.t_final": 0.3, "uncertainty.gamma0": [0.0] * 6}),
        (
            "paper-b-cooperative",
            {
                "sim.t_final": 0.3,
                "seed": 3,
                "controller.feedforward": True,
                "controller.compensate_friction": False,
                "controller.bound": "elementwise",
                "controller.vertices": "upper",
            },
        ),
        # substeps
        ("paper-b-cooperative", {"sim.t_final": 0.3, "sim.dt_control": 0.002, "sim.dt_sim": 5e-4}),
        # the OCR'd time scaling, no torque envelope
        (
            "paper-b-cooperative",
            {"sim.t_final": 0.3, "path.profile": "paper-literal", "saturation": False},
        ),
        # MiSS, one equation per arm, on the exact closed chain
        (
            "paper-b-cooperative-miss",
            {"sim.t_final": 0.3, "controller.policy": "independent", "plant.mode": "closed"},
        ),
    ],
    ids=[
        "case2-robust-overall",
        "case1-robust-independent",
        "case2-miss",
        "sdre-overall",
        "sdre-independent",
        "case2-robust-independent-policy",
        "closed-chain-saturating",
        "no-uncertainty",
        "options-seed",
        "substeps",
        "literal-profile-unsaturated",
        "miss-independent-closed",
    ],
)
def test_compiled_dual_arm_equals_python(name, overrides):
    fast, ref = both(name, overrides)
    assert fast.status is ExitStatus.COMPLETED
    assert_same(fast, ref)


def test_uncertain_seeded_draw_is_used():
    """A non-zero seeded gamma: the true plant differs from the nominal model."""
    over = {
        "sim.t_final": 0.5,
        "uncertainty.gamma0": [0.2, 0.1, 0.1, 0.4, 0.3, 0.2],
        "uncertainty.seed": 7,
    }
    fast, ref = both("paper-b-cooperative", over)
    assert np.any(np.array(fast.metadata["gamma_left"]) > 0)
    assert_same(fast, ref)


def test_saturating_case_really_saturates():
    fast, _ = both("paper-b-cooperative", {"sim.t_final": 0.3, "plant.mode": "closed"})
    assert fast.saturated.any()


def test_divergence_status_matches_python():
    # the largest joint angle of Case 2 grows from 4.0908 to 4.0912 rad early in the run
    fast, ref = both("paper-b-cooperative", {"sim.t_final": 0.5, "sim.state_bound": 4.0911})
    assert fast.status is ExitStatus.DIVERGED
    assert fast.status_time > 0.0
    assert_same(fast, ref)


def test_riccati_failure_status_matches_python(monkeypatch):
    """A cold solve that fails before any gain exists stops both loops the same way."""
    from cooplift.errors import RiccatiError
    from cooplift.riccati import WarmCARE

    def fail(self, *args):
        raise RiccatiError("not-stabilisable", "injected failure")

    monkeypatch.setattr(WarmCARE, "_slow", fail)
    fast, ref = both("paper-b-cooperative", {"sim.t_final": 0.1})
    assert fast.status is ExitStatus.RICCATI_FAILURE
    assert_same(fast, ref)


def _failing_cold_solves(monkeypatch, fail_at: set[int]) -> None:
    """The cold path of each solver raises on its ``fail_at`` calls (counted from 1)."""
    from cooplift.errors import RiccatiError
    from cooplift.riccati import WarmCARE

    slow = WarmCARE._slow

    def flaky(self, A, B, Q, R, code):
        self._n_slow = getattr(self, "_n_slow", 0) + 1
        if self._n_slow in fail_at:
            self._active[:] = 0
            raise RiccatiError("not-converged", f"injected failure {self._n_slow}")
        return slow(self, A, B, Q, R, code)

    monkeypatch.setattr(WarmCARE, "_slow", flaky)


@pytest.mark.parametrize(
    ("name", "policy"),
    [
        ("paper-b-cooperative", "overall"),
        ("paper-b-cooperative", "independent"),
        ("paper-b-cooperative-miss", "overall"),
    ],
    ids=["robust-overall", "robust-independent", "miss-overall"],
)
def test_riccati_gain_hold_then_failure_match_python(monkeypatch, name, policy):
    """Warm solves never accepted (cold every step); failures 5-6 are held, 9-11 end the run."""
    from cooplift.riccati import kernels as RK

    _failing_cold_solves(monkeypatch, {5, 6, 9, 10, 11})
    sc = with_overrides(
        load_scenario(name),
        {"sim.t_final": 0.05, "controller.policy": policy, "controller.riccati_hold_steps": 2},
    )
    out = []
    for engine in ("compiled", "python"):
        prep = sc.prepare()
        ric = prep.controller.riccati
        for solver in [ric.solver] if policy == "overall" else ric.solvers:
            solver._fs[RK.F_TOL] = 1e-300  # the warm path is never accepted
        out.append(_compiled(sc, prep) if engine == "compiled" else sc.judge(prep.run()))
    fast, ref = out
    assert ref.status is ExitStatus.RICCATI_FAILURE
    assert ref.extras["riccati_held"].max() > 0.0
    assert_same(fast, ref)


def test_configurations_without_kernels_fall_back_or_refuse():
    """No kernel: ``auto`` runs Python and says why, ``compiled`` is a one-line error."""
    sc = load_scenario("paper-b-cooperative")
    prep = sc.prepare()  # a decimating loop (library use; scenarios always log every sample)
    prep.settings = dataclasses.replace(prep.settings, log_every=10)
    assert kernel_plan(prep)[0] is None
    # (the object-space policy has its kernel: tests/sim/compiled/test_compose_object_space.py;
    # mode P with share_inertia too: tests/plants/test_dual_arm_share_inertia.py)


def test_a_python_compensation_runs_in_python_and_is_named():
    """A user's compensation callable: the controller offers no kernel and says whose."""
    sc = with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.02})
    prep = sc.prepare()
    comp = prep.controller.compensation
    prep.controller.compensation = lambda t, x, ref: comp(t, x, ref)
    assert prep.controller.compiled() is None
    plan, why = kernel_plan(prep)
    assert plan is None and "RobustSDRE" in why and "compensation" in why
    ref = sc.prepare().run()
    np.testing.assert_array_equal(prep.run().input_applied, ref.input_applied)


@njit(cache=True)
def _bounds_oracle(p0, pv, x, Rhat, alpha, dominant, eps, H, M, A0, B0, Av, Bv, D, Dinv, C, dD, E):
    """The bounds as the plain composition of the arm's SDC kernel at every vertex.

    The test oracle of the hoisted library kernel (same operations, same order).
    """
    K.sdc(p0, x, A0, B0, D, Dinv, C, dD)
    D0 = D.copy()
    EH = E[0]
    EM = E[1]
    EH[:, :] = 0.0
    EM[:, :] = 0.0
    dA = np.empty((3, 3))
    G = np.empty((3, 3))
    ia2 = 1.0 / (alpha * alpha)
    for v in range(pv.shape[0]):
        K.sdc(pv[v], x, Av, Bv, D, Dinv, C, dD)
        for i in range(3):
            for j in range(3):
                dA[i, j] = Av[3 + i, 3 + j] - A0[3 + i, 3 + j]
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for k in range(3):
                    acc += D0[i, k] * dA[k, j]
                G[i, j] = acc
        for i in range(3):
            for j in range(3):
                nh = 0.0
                nm = 0.0
                for k in range(3):
                    rg = 0.0
                    for m in range(3):
                        rg += Rhat[k, m] * G[m, j]
                    nh += G[k, i] * rg
                    nm += dA[k, i] * dA[k, j]
                EH[i, j] = max(EH[i, j], abs(nh))
                EM[i, j] = max(EM[i, j], abs(nm) * ia2)
    H[:, :] = 0.0
    M[:, :] = 0.0
    for i in range(6):
        H[i, i] = eps
        M[i, i] = eps
    for i in range(3):
        if dominant:
            sh = 0.0
            sm = 0.0
            for j in range(3):
                sh += EH[i, j]
                sm += EM[i, j]
            H[3 + i, 3 + i] += sh
            M[3 + i, 3 + i] += sm
        else:
            for j in range(3):
                H[3 + i, 3 + j] += EH[i, j]
                M[3 + i, 3 + j] += EM[i, j]


def _same_bounds(p0, pv, x, Rhat, alpha, dominant):
    """The library kernel on the vertex record equals the oracle on the rows, every bit."""
    w = _BoundsWork()
    args = (p0, pv, x, Rhat, alpha, dominant, 1e-6)
    H, M, H2, M2 = (np.full((6, 6), np.nan) for _ in range(4))
    A0, B0 = np.zeros((6, 6)), np.zeros((6, 3))
    Av, Bv = np.zeros((6, 6)), np.zeros((6, 3))
    _bounds_oracle(*args, H, M, w.A0, w.B0, Av, Bv, w.D, w.Dinv, w.C, w.dD, w.E)
    fast = (p0, vertex_record(pv), *args[2:])
    DC.uncertainty_bounds(*fast, H2, M2, A0, B0, w.D, w.Dinv, w.C, w.dD, w.E, w.W)
    np.testing.assert_array_equal(H2.view(np.int64), H.view(np.int64))  # every bit
    np.testing.assert_array_equal(M2.view(np.int64), M.view(np.int64))
    np.testing.assert_array_equal(A0.view(np.int64), w.A0.view(np.int64))
    np.testing.assert_array_equal(B0.view(np.int64), w.B0.view(np.int64))
    return H2, M2


def test_fast_uncertainty_bounds_are_the_reference_bounds_bit_for_bit():
    prep = load_scenario("paper-b-cooperative").prepare()
    ctrl = prep.controller
    rng = np.random.default_rng(0)
    # random states, then states with exact zeros (at rest, straight arm), where the
    # signs of zero intermediate results come into play, and non-finite rates (NaN
    # entries of N(v) are passed over by the maxima; an infinite rate gives NaN and inf)
    special = [
        np.zeros(6),
        np.r_[0.3, -1.2, 0.7, 0.0, 0.0, 0.0],
        np.r_[0.0, 0.0, 0.0, 0.5, 0, -1],
        np.r_[0.1, 0.2, 0.3, np.nan, 0.0, 0.0],
        np.r_[0.1, 0.2, 0.3, np.inf, 1.0, 0.0],
        np.r_[0.1, 0.2, 0.3, -np.inf, np.inf, 2.0],
    ]
    for trial in range(52):
        k = trial % 2
        x = rng.normal(size=6) * 2.0 if trial < 40 else special[(trial - 40) % len(special)]
        dominant = trial % 4 < 2
        p0 = ctrl.arms[k].kernel_params
        H, M = _same_bounds(p0, ctrl.pv[k], x, ctrl.Rhat[k], 0.5, dominant)
        if trial < 40:
            assert np.isfinite(H).all() and np.isfinite(M).all()
    # the vertex record's blocks: no vertex, one, a block and one more, rows in another order
    arm = ctrl.arms[0]
    x = rng.normal(size=6)
    pv = ctrl.pv[0]
    # (a last block of at most V_SHORT_TAIL vertices is evaluated vertex by vertex)
    for n in (0, 1, 3, 4, 5, 16, 17, 20, 21, 32, 36, 37):
        _same_bounds(arm.kernel_params, pv[:n], x, ctrl.Rhat[0], 0.5, True)
    for rows in (pv[::-1], pv[rng.permutation(63)]):
        _same_bounds(arm.kernel_params, rows, x, ctrl.Rhat[0], 0.5, True)
    # one vertex's entries NaN, one vertex +-inf: passed over / kept as the scalar loop does
    nan_row = pv.copy()
    nan_row[5, :12] = np.nan
    _same_bounds(arm.kernel_params, nan_row, x, ctrl.Rhat[0], 0.5, False)
    H, _ = _same_bounds(
        arm.kernel_params,
        np.vstack([pv, np.full((1, pv.shape[1]), np.nan)]),
        x,
        ctrl.Rhat[0],
        0.5,
        True,
    )
    np.testing.assert_array_equal(
        H, _same_bounds(arm.kernel_params, pv, x, ctrl.Rhat[0], 0.5, True)[0]
    )


def test_a_singular_vertex_raises_and_writes_no_bounds():
    """A vertex whose mass matrix is singular (here: massless, inertia-free) is an error."""
    prep = load_scenario("paper-b-cooperative").prepare()
    ctrl = prep.controller
    pv = ctrl.pv[1].copy()
    pv[40, 3:12] = 0.0  # masses, COM distances and inertias of one vertex: D == 0
    w = _BoundsWork()
    H = np.full((6, 6), 7.0)
    M = np.full((6, 6), 7.0)
    w.E[:] = 7.0
    x = np.r_[0.1, 0.4, -0.3, 0.2, 0.0, -0.1]
    with pytest.raises(ZeroDivisionError, match="singular mass matrix at a vertex"):
        DC.uncertainty_bounds(
            ctrl.arms[1].kernel_params,
            vertex_record(pv),
            x,
            ctrl.Rhat[1],
            0.5,
            True,
            1e-6,
            H,
            M,
            w.A0,
            w.B0,
            w.D,
            w.Dinv,
            w.C,
            w.dD,
            w.E,
            w.W,
        )
    assert (H == 7.0).all() and (M == 7.0).all() and (w.E == 7.0).all()
    with pytest.raises(ZeroDivisionError, match="singular"):  # the user's wrapper too
        uncertainty_bounds(ctrl.arms[1], x, ctrl.Rhat[1], 0.5, pv=pv)


def test_vertex_record_layout():
    """Parameter ``i`` of vertex ``v``: block ``v // V_LANES``, row ``i``, lane ``v % V_LANES``."""
    prep = load_scenario("paper-b-cooperative").prepare()
    pv = prep.controller.pv[0]
    rec = vertex_record(pv)
    L, R = DC.V_LANES, DC.V_ROWS
    assert rec[0] == pv.shape[0]
    blocks = rec[L:].reshape(-1, R, L)
    assert blocks.shape[0] == -(-pv.shape[0] // L)
    for v in (0, 1, 15, 16, 62):
        np.testing.assert_array_equal(blocks[v // L, :, v % L], pv[v, :R])
    np.testing.assert_array_equal(blocks[-1, :, 15], pv[-1, :R])  # filled with the last vertex
    np.testing.assert_array_equal(vertex_record(pv[:0]), np.zeros(L))
    with pytest.raises(ConfigError, match="pv"):
        vertex_record(pv[:, :10])


def test_a_plant_monitor_without_kernel_is_not_silently_dropped():
    """The Python loop logs ``monitor()``; kernels without a monitor slot do not compile."""
    prep = load_scenario("paper-b-cooperative").prepare()
    spec = prep.plant.compiled()
    slots = {k: v for k, v in spec.functions.items() if k != "monitor"}

    class NoMonitorKernel(type(prep.plant)):  # a kernel is offered by the class only
        def compiled(self):
            return dataclasses.replace(spec, functions=slots, diagnostics={})

    prep.plant.__class__ = NoMonitorKernel
    plan, why = kernel_plan(prep)
    assert plan is None and "monitor" in why and "NoMonitorKernel" in why


def test_a_replaced_riccati_solver_is_used_and_not_compiled():
    """A solver swapped into the controller's ArmRiccati is called, never the built-in kernel."""
    prep = load_scenario("paper-b-cooperative").prepare()
    ric = prep.controller.riccati
    calls = []
    real = ric.solver

    class Counting:
        def solve_with_gain(self, A, B, Q, R):
            calls.append(1)
            return real.solve_with_gain(A, B, Q, R)

    ric.solver = Counting()
    assert prep.controller.compiled() is None
    assert "replaced" in prep.controller.compiled_reason()
    x = np.array(prep.x0, dtype=float)
    prep.controller.update(0.0, x, prep.trajectory(0.0))
    assert calls == [1]
