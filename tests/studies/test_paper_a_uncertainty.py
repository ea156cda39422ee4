"""Paper A's parameter-error study (ROSMC against SDRE, paired seeds): a tiny grid."""

from __future__ import annotations

import numpy as np

from cooplift.scenarios import load_scenario, with_overrides
from cooplift_studies import paper_a_uncertainty as unc


def test_study_pairs_the_draws_and_matches_a_direct_run(monkeypatch):
    monkeypatch.setitem(unc.SEEDS, "quick", 2)
    monkeypatch.setattr(unc, "QUICK_T_FINAL", 6.0)
    monkeypatch.setattr(unc, "PATHS", {"point_to_point": "paper-a-point-to-point"})
    u = unc.uncertainty_study(quick=True)
    e = u["paths"]["point_to_point"]
    r, s = e["rosmc"]["per_seed"], e["sdre"]["per_seed"]
    assert u["seeds"] == [0, 1]
    assert len(r["max_position_error_after_5s_m"]) == len(s["rms_position_error_after_5s_m"]) == 2
    # the same draw for both laws, a different one per seed, within the +-30 % band
    assert r["team_mass_error"] == s["team_mass_error"]
    assert r["team_mass_error"][0] != r["team_mass_error"][1]
    assert all(abs(v) <= unc.MASS_ERROR for v in r["team_mass_error"])
    # independent check: seed 1, SDRE, run directly
    sc = with_overrides(
        load_scenario("paper-a-point-to-point"),
        {
            "uncertainty.mass": 0.3,
            "uncertainty.inertia": 0.3,
            "seed": 1,
            "controller.type": "sdre",
            "sim.t_final": 6.0,
            "requirements.ground_z": unc.GROUND_Z_M,
        },
    )
    run = sc.run()
    assert run.status.ok, run.message
    direct = run.extra_metrics["max_position_error_after_5s_m"]
    assert np.isclose(s["max_position_error_after_5s_m"][1], direct, rtol=1e-12)
    assert e["rosmc_lower_fraction"] is not None
    # the sag below the start that the lowered ground lets the study measure
    assert min(s["min_height_m"]) < 0
    assert e["sdre"]["summary_max_after_5s_m"]["n"] == 2
    checks = unc.uncertainty_checks(u)
    assert len(checks) == 1 and checks[0]["verdict"] in ("yes", "no")
    text = unc.uncertainty_report(u)
    assert "| point_to_point | sdre |" in text
