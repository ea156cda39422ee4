"""Paper B after the path: a hold phase in ``cooplift reproduce paper-b``.

Paper B discusses the motion after the end of its 5 s path; the built-in runs stop
there.  This study reruns the three paper cases with ``sim.t_final`` extended by
``HOLD_S`` (the path's quintic holds its end point, zero rates) and reports each
arm's errors on the path and in the hold separately.  Keys of
``metrics.json["hold"]`` are documented in docs/paper_b.md.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from cooplift_studies._runs import run_or_stop

__all__ = ["CASES", "HOLD_S", "hold_report", "hold_study"]

#: length of the hold after the path ends [s] ([P])
HOLD_S = 2.0
#: --quick: the same paths with a shorter hold [s]
QUICK_HOLD_S = 0.5
#: metrics key -> built-in scenario
CASES = {
    "independent": "paper-b-independent",
    "cooperative": "paper-b-cooperative",
    "cooperative_miss": "paper-b-cooperative-miss",
}


def _arm(res, arm: str, t_end: float) -> dict[str, Any]:
    e = res.error_norm(arm)
    u = res.input_norm(arm)
    sat = np.any(res.saturated[:, res.input_groups[arm]], axis=1)
    path, hold = res.time <= t_end + 1e-12, res.time > t_end + 1e-12

    def mx(a, sel):
        return float(np.max(a[sel])) if np.any(sel) else None

    return {
        "path_max_error_m": mx(e, path),
        "hold_max_error_m": mx(e, hold),
        "hold_rms_error_m": float(np.sqrt(np.mean(e[hold] ** 2))) if np.any(hold) else None,
        "final_error_m": float(e[-1]) if e.size else None,
        "hold_max_input_norm": mx(u, hold),
        "hold_saturated_fraction": float(np.mean(sat[hold])) if np.any(hold) else None,
    }


def hold_study(quick: bool = False) -> dict[str, Any]:
    """Run the three paper cases with a hold after the path."""
    from cooplift.scenarios import load_scenario, with_overrides

    t0 = time.perf_counter()
    out: dict[str, Any] = {"hold_s": QUICK_HOLD_S if quick else HOLD_S, "cases": {}}
    for key, name in CASES.items():
        sc = load_scenario(name)
        dur = sc.path.duration
        sc = with_overrides(sc, {"sim.t_final": dur + out["hold_s"]})
        res = run_or_stop(sc)
        entry = {"scenario": name, "path_duration_s": dur, "status": res.status.value}
        for arm in ("left", "right"):
            entry[arm] = _arm(res, arm, dur)
        out["cases"][key] = entry
    out["run_time_s"] = round(time.perf_counter() - t0, 1)
    return out


def hold_report(h: dict[str, Any] | None) -> str:
    """Markdown section of the report."""
    if not h:
        return ""

    def mm(v):
        return "n/a" if v is None else f"{v * 1e3:.2f}"

    L = [
        "\n## After the path: a hold\n",
        f"The three paper cases rerun with the path's end point held for {h['hold_s']:g} s "
        "after the path ends (`cooplift_studies.paper_b_hold`).  Errors in mm.\n",
        "| case | arm | status | max on the path | max in the hold | RMS in the hold | final | "
        "max‖u‖ in the hold [N m] | saturated in the hold |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, e in h["cases"].items():
        for arm in ("left", "right"):
            a = e[arm]
            sat = a["hold_saturated_fraction"]
            L.append(
                f"| {key} | {arm} | {e['status']} | {mm(a['path_max_error_m'])} | "
                f"{mm(a['hold_max_error_m'])} | {mm(a['hold_rms_error_m'])} | "
                f"{mm(a['final_error_m'])} | "
                + ("n/a" if a["hold_max_input_norm"] is None else f"{a['hold_max_input_norm']:.1f}")
                + " | "
                + ("n/a" if sat is None else f"{sat * 100:.1f} %")
                + " |"
            )
    L.append(f"\nStudy time {h['run_time_s']} s.\n")
    return "\n".join(L) + "\n"
