"""Paper B scenarios: loading, determinism, a Case 2 regression fixture, the report schema.

Regenerate the fixture (after an intended change of the model or the controller)::

    MPLBACKEND=Agg .venv/bin/python tests/studies/test_paper_b.py --regenerate

It stores ``tests/data/paper_b_case2.npz``: the first 0.3 s of
``paper-b-cooperative`` (seed 0), every 10th control sample.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from cooplift.scenarios import builtin_text, load_scenario, parse_scenario, with_overrides

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "paper_b_case2.npz"
NAMES = ("paper-b-independent", "paper-b-cooperative", "paper-b-cooperative-miss")


def _case2_short():
    sc = with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.3})
    res = sc.run()
    sl = slice(None, None, 10)
    return {
        "time": res.time[sl],
        "task_error": res.task_error[sl],
        "input_applied": res.input_applied[sl],
        "states": res.states[sl],
    }, res


@pytest.mark.parametrize("name", NAMES)
def test_builtin_scenarios_load_show_and_round_trip(name):
    sc = load_scenario(name)
    assert sc.kind == "dual_arm"
    assert 'kind = "dual_arm"' in builtin_text(name)
    again = parse_scenario(__import__("tomllib").loads(sc.to_toml()))
    assert again == sc


def test_case_controllers_and_payloads():
    assert load_scenario("paper-b-cooperative").controller.type == "robust_sdre"
    assert load_scenario("paper-b-cooperative-miss").controller.type == "miss"
    ind = load_scenario("paper-b-independent")
    assert ind.plant.mode == "independent"
    assert ind.payload_kg == pytest.approx(5.3)
    heavier = ind.with_payload(6.0)
    assert heavier.payload.left / heavier.payload.right == pytest.approx(3.1 / 2.2)
    assert load_scenario("paper-b-cooperative").with_payload(4.0).object.mass == 4.0
    # same arms, path, seed and weights between the robust and the MiSS case
    a = load_scenario("paper-b-cooperative").model_dump()
    b = load_scenario("paper-b-cooperative-miss").model_dump()
    for key in ("left_arm", "right_arm", "object", "path", "uncertainty", "seed", "plant"):
        assert a[key] == b[key]
    for key in ("left", "right", "a", "b", "c", "alpha"):
        assert a["controller"][key] == b["controller"][key]


def test_same_seed_same_run_and_seeds_differ():
    sc = with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.05})
    r1, r2 = sc.run(), sc.run()
    np.testing.assert_array_equal(r1.states, r2.states)
    g1 = sc.gammas()
    g2 = with_overrides(sc, {"uncertainty.seed": 1}).gammas()
    assert not np.allclose(g1[0], g2[0])
    assert np.all(g1[0] <= np.asarray(sc.uncertainty.gamma0))


def test_case2_regression_fixture():
    if not FIXTURE.exists():
        pytest.fail(f"missing {FIXTURE}; regenerate: python {Path(__file__)} --regenerate")
    ref = np.load(FIXTURE, allow_pickle=False)
    got, res = _case2_short()
    assert res.status.ok
    np.testing.assert_allclose(got["time"], ref["time"], atol=1e-12)
    np.testing.assert_allclose(got["task_error"], ref["task_error"], rtol=0, atol=1e-7)  # m
    np.testing.assert_allclose(got["input_applied"], ref["input_applied"], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(got["states"], ref["states"], rtol=0, atol=1e-7)


def test_closed_chain_scenario_keeps_constraint():
    sc = with_overrides(
        load_scenario("paper-b-cooperative"), {"plant.mode": "closed", "sim.t_final": 0.3}
    )
    res = sc.run()
    assert res.status.ok
    assert np.nanmax(res.extras["constraint_position_m"]) < 1e-6


def test_report_metrics_schema(tmp_path):
    from cooplift_studies import paper_b

    m = paper_b.reproduce(tmp_path, quick=True, t_final=0.05, seeds=[], figures=False)
    for key in ("independent", "cooperative", "cooperative_miss"):
        for arm in ("left", "right"):
            assert set(m[key][arm]) >= {
                "max_error_m",
                "rms_error_m",
                "max_input_norm",
                "saturated_fraction",
            }
        for f in ("controller", "policy", "payload_kg", "seed"):
            assert f in m[key]
    assert m["cooperative"]["controller"] == "robust_sdre"
    assert m["cooperative_miss"]["controller"] == "miss"
    assert (tmp_path / "report.md").read_text().startswith("# Paper B")
    assert (tmp_path / "metrics.json").exists()


def test_case_figures_are_written(tmp_path):
    from cooplift_studies.paper_b import _figures

    res = with_overrides(load_scenario("paper-b-independent"), {"sim.t_final": 0.02}).run()
    names = _figures("independent", res, tmp_path)
    assert len(names) == 3
    assert all((tmp_path / n).stat().st_size > 0 for n in names)


if __name__ == "__main__":
    if "--regenerate" in sys.argv:
        data, res = _case2_short()
        assert res.status.ok, res.message
        FIXTURE.parent.mkdir(parents=True, exist_ok=True)
        np.savez(FIXTURE, **data)
        print(f"wrote {FIXTURE} ({len(data['time'])} samples)")


def test_the_start_pose_spectral_radii_are_the_zero_order_hold_closed_loops():
    """docs/paper_b.md's calibration argument: at SPEC's p = 4, SPEC's placeholder arms give
    a 1 kHz sampled loop that is unstable at the start pose and the calibrated arms one that
    is stable; each radius equals that of scipy's zero-order-hold discretisation."""
    import scipy.signal

    from cooplift.scenarios import load_scenario, with_overrides
    from cooplift_studies.paper_b import calibration_radii, spectral_radii

    sc = load_scenario("paper-b-cooperative")
    radii = calibration_radii(sc)
    assert set(radii) == {"spec", "calibrated"}
    assert min(radii["spec"].values()) > 10.0
    assert max(radii["calibrated"].values()) < 1.0
    # independent: scipy's ZOH of the same SDC model and the controller's own gains
    prep = sc.prepare()
    ctrl, x = prep.controller, prep.x0
    dt = prep.settings.dt_control
    want = {}
    for k, (arm, K) in enumerate(zip(ctrl.arms, ctrl.gains(x), strict=True)):
        A, B = arm.sdc(x[3 * k : 3 * k + 3], x[6 + 3 * k : 9 + 3 * k])
        Phi, Gam, *_ = scipy.signal.cont2discrete((A, B, np.eye(6), np.zeros((6, 3))), dt)
        want[("left", "right")[k]] = max(abs(np.linalg.eigvals(Phi - Gam @ K)))
    got = spectral_radii(with_overrides(sc, {}))
    for arm in ("left", "right"):
        assert got[arm] == pytest.approx(want[arm], rel=1e-9)
