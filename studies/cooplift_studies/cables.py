"""The cable team's numbers and figure for ``docs/cables.md``.

``study_cables()`` runs the built-in cable scenarios with both controllers and
returns what the page quotes (event counts and times, tensions, swing, errors, the
constraint residual, the wall time is left out: machine-dependent).
``tension_figure(path)`` draws the tensions of ``cable-lift-4`` with every located
event marked.  ``python -m cooplift_studies.cables FIGURE.png`` writes the figure.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

__all__ = ["study_cables", "tension_figure"]

CASES = (
    ("cable-lift-4", "sdre"),
    ("cable-lift-4", "geometric"),
    ("cable-point-3", "sdre"),
    ("cable-point-3", "geometric"),
)


def _run(name: str, controller: str):
    from cooplift.scenarios import load_scenario

    sc = load_scenario(name).with_controller(controller)
    return sc.run()


def study_cables() -> dict[str, Any]:
    """Every case of :data:`CASES`: status, verdict, events, extremes."""
    out: dict[str, Any] = {}
    for name, ctrl in CASES:
        res = _run(name, ctrl)
        m = res.extra_metrics
        taut = [e["time_s"] for e in m["events"] if e["kind"] == "taut"]
        out.setdefault(name, {})[ctrl] = {
            "status": res.status.value,
            "verdict": bool(res.verdict.passed) if res.verdict is not None else None,
            "taut_events": m["taut_events"],
            "slack_events": m["slack_events"],
            "liftoff_s": m["liftoff_times_s"][0] if m["liftoff_times_s"] else None,
            "touchdown_s": m["touchdown_times_s"][0] if m["touchdown_times_s"] else None,
            "first_taut_s": min(taut, default=None),
            "last_taut_s": max(taut, default=None),
            "max_tension_N": m["max_tension_N"],
            "max_swing_deg": m["max_swing_rad"] * 57.29577951308232,
            "max_error_mm": 1e3 * m["max_position_error_m"],
            "rms_error_mm": 1e3 * m["rms_position_error_m"],
            "max_residual_m": m["max_constraint_residual_m"],
        }
    out["dlcc"] = capacity()
    # without the tension bound the rotors bind
    out["dlcc_no_tension_bound"] = capacity(overrides={"requirements.tension_bound": None})
    return out


def capacity(
    name: str = "cable-lift-4", tol: float = 0.05, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """``cooplift dlcc NAME --tol TOL [--set ...]`` (one process): capacity, binding
    constraint, its time, the feasible intervals."""
    from cooplift.capacity.scenario import scenario_capacity
    from cooplift.scenarios import load_scenario, with_overrides

    sc = with_overrides(load_scenario(name), overrides or {})
    r = scenario_capacity(sc, tol=tol, workers=1)
    return {
        "scenario": name,
        "tol_kg": tol,
        **r.summary(),
        "feasible_intervals_kg": [list(iv) for iv in r.intervals],
        "runs": len(r.evaluations),
    }


def tension_figure(path: str | Path, name: str = "cable-lift-4", controller: str = "sdre"):
    """Tensions of every cable against time, the located events marked; saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    res = _run(name, controller)
    T = res.extras["cable.tension"]
    fig = plt.figure(figsize=(9, 6))
    gs = fig.add_gridspec(2, 2, height_ratios=[2, 1.2])
    ax = fig.add_subplot(gs[0, :])
    az = fig.add_subplot(gs[1, 0], sharex=ax)
    zoom = fig.add_subplot(gs[1, 1])
    events = res.extra_metrics["events"]
    style = {
        "taut": ("tab:green", "--"),
        "slack": ("tab:red", ":"),
        "liftoff": ("k", "-"),
        "touchdown": ("tab:purple", "-"),
    }
    for a in (ax, zoom):
        for i in range(T.shape[1]):
            a.plot(res.time, T[:, i], lw=1.0, label=f"cable {i}" if a is ax else None)
    seen = set()
    for e in events:
        c, ls = style[e["kind"]]
        lab = e["kind"] if e["kind"] not in seen else None
        seen.add(e["kind"])
        for a in (ax, az, zoom):
            a.axvline(e["time_s"], color=c, ls=ls, lw=0.8, label=lab if a is ax else None)
    ax.set_ylabel("tension [N]")
    ax.legend(ncol=4, fontsize=8, loc="center right")
    ax.set_title(f"{name} ({controller}): cable tensions and located events")
    n = T.shape[1]
    az.plot(res.time, res.states[:, 13 * n + 2], "k", lw=1.0, label="payload z")
    az.plot(res.time, res.reference_position[:, 2], "k--", lw=0.8, label="reference z")
    az.set_xlabel("t [s]")
    az.set_ylabel("z [m]")
    az.legend(fontsize=8, loc="upper right")
    lift = [e["time_s"] for e in events if e["kind"] in ("taut", "liftoff")]
    if lift:
        zoom.set_xlim(min(lift) - 0.02, max(lift) + 0.03)
    zoom.set_xlabel("t [s] (the lift-off)")
    zoom.set_ylabel("tension [N]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":  # pragma: no cover - the docs' figure
    tension_figure(sys.argv[1] if len(sys.argv) > 1 else "docs/img/cable-lift-4-tensions.png")
