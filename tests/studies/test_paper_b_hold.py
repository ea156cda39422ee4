"""Paper B after the path: the hold study splits the errors at the path's end."""

from __future__ import annotations

import numpy as np

from cooplift.scenarios import load_scenario, with_overrides
from cooplift_studies import paper_b_hold as hold


def test_hold_study_splits_path_and_hold(monkeypatch):
    monkeypatch.setattr(hold, "CASES", {"cooperative": "paper-b-cooperative"})
    monkeypatch.setattr(hold, "QUICK_HOLD_S", 0.2)
    h = hold.hold_study(quick=True)
    e = h["cases"]["cooperative"]
    assert h["hold_s"] == 0.2 and e["status"] == "completed"
    # independent check against one direct run of the same length
    sc = load_scenario("paper-b-cooperative")
    res = with_overrides(sc, {"sim.t_final": sc.path.duration + 0.2}).run()
    err = res.error_norm("left")
    after = res.time > sc.path.duration
    assert np.isclose(e["left"]["hold_max_error_m"], np.max(err[after]))
    assert np.isclose(e["left"]["path_max_error_m"], np.max(err[~after]))
    assert e["left"]["final_error_m"] == err[-1]
    assert "| cooperative | left |" in hold.hold_report(h)
