"""Regression fixture for the Paper A point-to-point case (a short run).

The theory checks live in the other test modules; this one only guards against
unnoticed changes of the closed loop.  Regenerate the fixture after an
intended change with::

    MPLBACKEND=Agg .venv/bin/python tests/studies/test_paper_a_regression.py --regenerate

and say in the commit message why the numbers moved.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "paper_a_point_to_point.npz"
OVERRIDES = {"sim.t_final": 3.0, "controller.type": "rosmc"}
EVERY = 20  # keep every 20th control sample (0.1 s)


def _run():
    from cooplift.scenarios import load_scenario, with_overrides

    res = with_overrides(load_scenario("paper-a-point-to-point"), OVERRIDES).run()
    return {
        "time": res.time[::EVERY],
        "task": res.task[::EVERY],
        "rotor_speeds": res.input_applied[::EVERY],
    }


def test_point_to_point_matches_the_fixture():
    ref = np.load(FIXTURE)
    got = _run()
    np.testing.assert_allclose(got["time"], ref["time"], atol=1e-12)
    # Riccati solves converge to ~1e-10 relative: allow small numerical drift
    np.testing.assert_allclose(got["task"], ref["task"], atol=1e-7)
    np.testing.assert_allclose(got["rotor_speeds"], ref["rotor_speeds"], rtol=1e-6, atol=1e-5)


if __name__ == "__main__":
    if "--regenerate" in sys.argv:
        FIXTURE.parent.mkdir(parents=True, exist_ok=True)
        np.savez(FIXTURE, **_run())
        print(f"wrote {FIXTURE}")
