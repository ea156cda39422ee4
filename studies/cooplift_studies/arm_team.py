"""DLCC of ``two-panda-box`` under both policies, quoted in docs/arm_team.md.

``cooplift dlcc two-panda-box --compare`` searches every controller and policy; this
study computes its rows of the SDRE (the scenario's own controller), the robust SDRE and
MiSS (:data:`CONTROLLERS`), both policies, on the compiled engine, with a coarser search
than the CLI's defaults (:data:`SEARCH`): the default search stops at twice the payload
(6 kg), which every row carries.  For the SDRE's mass that fails first it reruns the
heaviest failing probe and records, per joint, the largest commanded torque relative to
its torque-speed envelope, and when: what makes the binding joint bind.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["SEARCH", "study_arm_team"]

#: The search of the study: ``dlcc --max-mass 40 --step 4 --tol 0.1`` (kg).
SEARCH: dict[str, float] = {"max_mass": 40.0, "step": 4.0, "tol": 0.1}
SCENARIO = "two-panda-box"
#: The controllers of the study's rows (``results``: the SDRE; ``other_controllers``: the rest).
CONTROLLERS = ("sdre", "robust_sdre", "miss")


def _joint_loads(sc, mass_kg: float) -> dict[str, Any]:
    """The four joints with the highest peak of ``u_cmd / envelope`` (on the side each
    pushes) in one run: the peak, when, and the highest ratio while the object is held
    still before the move (``hold_ratio``)."""
    res = sc.with_payload(mass_kg).run()
    u = res.input_commanded
    lo, hi = res.input_lower, res.input_upper
    ratio = np.where(u >= 0, u / np.where(hi > 0, hi, np.inf), u / np.where(lo < 0, lo, -np.inf))
    ratio = np.abs(ratio)
    peak = ratio.max(axis=0)
    order = np.argsort(-peak)
    hold = res.time < sc.path.t_start
    rows = []
    for j in order[:4]:
        i = int(np.argmax(ratio[:, j]))
        rows.append(
            {
                "input": res.input_names[j],
                "peak_ratio": float(peak[j]),
                "time_s": float(res.time[i]),
                "torque_nm": float(u[i, j]),
                "limit_nm": float(hi[i, j] if u[i, j] >= 0 else lo[i, j]),
                "hold_ratio": float(ratio[hold, j].max()),
            }
        )
    assert res.verdict is not None
    return {"mass_kg": mass_kg, "passed": bool(res.verdict.passed), "joints": rows}


def study_arm_team() -> dict[str, Any]:
    """The capacities, binding constraints and the heaviest loads (see the module)."""
    from cooplift.capacity import compare_capacity
    from cooplift.scenarios import load_scenario

    sc = load_scenario(SCENARIO)
    results = compare_capacity(sc, controllers=list(CONTROLLERS), workers=1, **SEARCH)
    table: dict[str, dict[str, Any]] = {}
    for controller in CONTROLLERS:
        table[controller] = {}
        for policy, r in results[controller].items():
            loads = None
            if controller == "sdre" and r.upper_kg is not None:
                loads = _joint_loads(sc.with_policy(policy), float(r.upper_kg))
            table[controller][policy] = {
                "capacity_kg": r.capacity_kg,
                "upper_kg": r.upper_kg,
                "bounded": r.bounded,
                "binding_constraint": r.binding_constraint,
                "binding_time_s": r.binding_time_s,
                "runs": len(r.evaluations),
                "loads_at_upper": loads,
            }
    rows = table.pop("sdre")
    path = sc.path
    t_peak = path.t_start + path.duration * (0.5 - np.sqrt(3.0) / 6.0)
    return {
        "scenario": SCENARIO,
        "controller": "sdre",
        "search": SEARCH,
        "payload_kg": sc.payload_kg,
        "move_start_s": path.t_start,
        "move_duration_s": path.duration,
        # the quintic time scaling's acceleration peaks at t_start + (1/2 - sqrt(3)/6) T
        "peak_acceleration_time_s": float(t_peak),
        "results": rows,
        "other_controllers": table,
    }
