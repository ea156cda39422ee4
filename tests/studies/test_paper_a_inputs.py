"""Paper A's input figures: per-vehicle wrenches agree with the composite wrench map."""

from __future__ import annotations

import numpy as np

from cooplift.allocation.moore_penrose import allocation_matrix
from cooplift.plants.quad_team import QuadTeam
from cooplift.scenarios import load_scenario, with_overrides
from cooplift_studies.paper_a_inputs import input_figures, vehicle_wrenches, wind_figure


def test_vehicle_wrenches_sum_to_the_team_wrench_and_figures_are_written(tmp_path):
    sc = with_overrides(load_scenario("paper-a-point-to-point"), {"sim.t_final": 0.5})
    res = sc.run()
    U = vehicle_wrenches(res, sc)
    team = QuadTeam(sc.team_params())
    H = allocation_matrix(team.params.positions, team.params.yaws)  # SPEC §2: U = sum H_q u_q
    for i in (0, len(res.time) // 2, len(res.time) - 1):
        np.testing.assert_allclose(
            H @ U[i].reshape(-1), team.delivered_wrench(res.input_applied[i]), atol=1e-10
        )
    names = [*input_figures("p2p", res, sc, tmp_path), wind_figure("p2p", res, sc, tmp_path)]
    for name in names:
        assert (tmp_path / name).stat().st_size > 0
