"""The SDRE cable controller's warm-started Riccati solve (:mod:`cooplift.controllers.cable`).

References: the cold Schur solve (:func:`cooplift.riccati.care.lqr_gain`) at the same
data, and the CARE residual itself.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cooplift.controllers.cable import SDRECableController
from cooplift.plants.cable_team import BODY
from cooplift.riccati.care import lqr_gain, solve_care
from cooplift.scenarios.base import load_scenario, with_overrides


class ColdSDRE(SDRECableController):
    """The same law with a cold solve every control step (the reference)."""

    def attitude_gain(self, w):
        A, B = self.attitude_sdc(w)
        return lqr_gain(A, B, self._Qr, self._Rw)


@pytest.fixture(scope="module")
def lift():
    """The first 3.5 s of ``cable-lift-4`` (lift-off and climb): scenario, result."""
    sc = with_overrides(load_scenario("cable-lift-4"), {"sim.t_final": 3.5})
    return sc, sc.prepare().run()


def _rates(res, n: int) -> np.ndarray:
    o = BODY * n
    return res.states[:, o + 10 : o + 13]


def test_warm_gain_equals_the_cold_solve_along_a_recorded_trajectory(lift):
    sc, res = lift
    params = sc.team_params()
    ctrl = SDRECableController(params, sc.gains(params))
    W = _rates(res, params.n)
    assert float(np.max(np.abs(W))) > 1e-3  # the payload turns: A changes along the run
    worst = 0.0
    worst_res = 0.0
    for w in W:
        K = ctrl.attitude_gain(w).copy()
        A, B, Q, R = ctrl._A, ctrl._B, ctrl._Qr, ctrl._Rw
        K0 = lqr_gain(A, B, Q, R)
        worst = max(worst, float(np.max(np.abs(K - K0)) / np.max(np.abs(K0))))
        # the warm solution solves the CARE: A'P + PA - P B R^-1 B' P + Q = 0
        P = ctrl.solver.solve(A, B, Q, R)  # the same data: the step's solution again
        G = B @ np.linalg.solve(R, B.T)
        r = A.T @ P + P @ A - P @ G @ P + Q
        worst_res = max(
            worst_res, float(np.linalg.norm(r) / (np.linalg.norm(Q) + np.linalg.norm(P @ G @ P)))
        )
    st = ctrl.solver.stats
    assert st.cold_solves == 1 and st.fallbacks == 0  # warm from the second step on
    assert st.newton_iterations > 0
    assert worst <= 1e-9
    assert worst_res <= 1e-8  # the warm path's acceptance bound (that of the cold solver)


def test_warm_solution_matches_the_cold_riccati_solution_at_a_fast_spin():
    """Far from the data of the last solve (a 3 rad/s spin after rest) the warm path
    still returns the stabilising solution (or falls back to the cold one)."""
    sc = load_scenario("cable-lift-4")
    params = sc.team_params()
    ctrl = SDRECableController(params, sc.gains(params))
    for w in (np.zeros(3), np.array([0.01, 0.0, 0.0]), np.array([3.0, -2.0, 1.0])):
        ctrl.attitude_gain(w)
        P = ctrl.solver.solve(ctrl._A, ctrl._B, ctrl._Qr, ctrl._Rw)
        P0 = solve_care(ctrl._A, ctrl._B, ctrl._Qr, ctrl._Rw)
        assert np.max(np.abs(P - P0)) <= 1e-8 * np.max(np.abs(P0))


def test_closed_loop_with_the_warm_solve_equals_the_cold_one(lift):
    """The built-in's run with the warm gain against the same run with a cold solve
    every step: tensions and errors agree far below anything the docs print."""
    sc, res = lift
    prep = sc.prepare()
    params = sc.team_params()
    cold = dataclasses.replace(prep, controller=ColdSDRE(params, sc.gains(params)))
    ref = cold.run()
    assert res.status == ref.status
    assert res.extra_metrics["taut_events"] == ref.extra_metrics["taut_events"]
    dT = np.max(np.abs(res.extras["cable.tension"] - ref.extras["cable.tension"]))
    de = np.max(np.abs(res.error_norm() - ref.error_norm()))
    assert dT <= 1e-6
    assert de <= 1e-9
