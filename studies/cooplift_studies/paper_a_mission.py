"""Paper A's continuous mission in ``cooplift reproduce paper-a``: the ``mission`` case's
metrics entry, its claims, figures, animation and report section (SPEC §10).

Hooked into :mod:`cooplift_studies.paper_a` (case key ``mission``, scenario
``paper-a-mission``); keys of the entry are documented in docs/paper_a.md.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from cooplift.sim import SimulationResult

__all__ = [
    "ARRIVAL_SPREAD_TOLERANCE_S",
    "MISSION_KEYS",
    "mission_animation",
    "mission_checks",
    "mission_entry",
    "mission_figures",
    "mission_report",
]

#: the stated tolerance on the mission's arrival spread [s] ([P]: our bound, not Paper A's)
ARRIVAL_SPREAD_TOLERANCE_S = 0.05

#: keys of the run's extra metrics copied into the ``mission`` case
MISSION_KEYS = (
    "mission_status",
    "phases",
    "initial_distances_m",
    "contact_time_s",
    "contact_radius_m",
    "arrival_times_s",
    "arrival_time_spread_s",
    "arrival_spread_bound_s",
    "docking_tracking_error_m",
    "contact_speeds_m_s",
    "contact_speed_max_m_s",
    "liftoff_time_s",
    "touchdown_time_s",
    "payload_weight_N",
    "normal_force_initial_N",
    "normal_force_before_release_N",
    "max_normal_force_N",
    "ground_contact_transitions",
    "final_payload_height_m",
    "payload_rest_height_m",
    "final_payload_speed_m_s",
    "release_payload_position_m",
    "max_position_error_m",
    "max_rotor_speed_rad_s",
    "min_rotor_speed_rad_s",
    "rotor_speed_limit_rad_s",
    "rotor_saturated_fraction",
    "engine",
)


def mission_entry(res: SimulationResult) -> dict[str, Any]:
    """The mission keys of one run, plus the grasp record (momenta, attitudes)."""
    m = res.extra_metrics
    out = {k: m.get(k) for k in MISSION_KEYS}
    att = m.get("attach")
    if att is not None:
        out["attach"] = {
            k: att[k]
            for k in (
                "vehicle_attitudes_rad",
                "payload_attitude_rad",
                "grasp_offsets_m",
                "linear_momentum_before",
                "linear_momentum_after",
                "angular_momentum_before",
                "angular_momentum_after",
                "kinetic_energy_lost_J",
            )
        }
    return out


def mission_checks(c: dict[str, Any]) -> list[dict[str, str]]:
    """Paper A's mission claims against the ``mission`` case."""
    m = c.get("mission")
    if m is None:
        return []
    out = []
    sp = m.get("arrival_time_spread_s")
    d = m.get("initial_distances_m") or []
    out.append(
        {
            "claim": "terminal stability: all quadrotors touch the object at the same time "
            "(continuous mission)",
            "measured": (
                f"from {min(d):.2f} to {max(d):.2f} m away, arrival spread {sp:.3f} s "
                f"(bound from the tracking error {_num(m.get('arrival_spread_bound_s'), 3)} s), "
                f"contact speeds at most {m['contact_speed_max_m_s'] * 1e3:.1f} mm/s"
            )
            if sp is not None and d
            else "not all vehicles reached their grasp points",
            "verdict": "yes" if sp is not None and sp <= ARRIVAL_SPREAD_TOLERANCE_S else "no",
        }
    )
    ok = m.get("mission_status") == "completed"
    out.append(
        {
            "claim": "the quadrotors lift up and put down the object; a stable grasp",
            "measured": f"mission {m.get('mission_status')}; lift-off at "
            f"{_num(m.get('liftoff_time_s'), 2)} s, touchdown at "
            f"{_num(m.get('touchdown_time_s'), 2)} s, final payload height "
            f"{_num(m.get('final_payload_height_m'), 4)} m (rest "
            f"{_num(m.get('payload_rest_height_m'), 4)} m); worst phase error "
            f"{max((p['max_position_error_m'] or 0) for p in m['phases']) * 1e3:.1f} mm",
            "verdict": "yes" if ok else "no",
        }
    )
    return out


def _num(v: Any, digits: int) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{digits}f}"


def mission_report(m: dict[str, Any] | None) -> str:
    """Markdown section of the report."""
    if m is None:
        return ""
    lines = [
        "\n## Continuous mission (`paper-a-mission`)\n\n",
        "One run: approach on time-scaled references to one contact time, inelastic grasp, "
        "lift off the ground, carry, put down, release, hover (SPEC §10; the phase "
        f"formulas are in `cooplift.scenarios.quad_mission`).  Status: "
        f"**{m.get('mission_status')}**; engine {m.get('engine')}.\n\n",
        "| phase | start [s] | end [s] | max position error [mm] |\n|---|---|---|---|\n",
    ]
    for p in m["phases"]:
        e = p["max_position_error_m"]
        lines.append(
            f"| {p['name']} | {p['start_s']:.3f} | {p['end_s']:.3f} | "
            f"{'n/a' if e is None else f'{e * 1e3:.2f}'} |\n"
        )
    arr = m.get("arrival_times_s") or []
    lines += [
        "\n",
        f"- Initial distances {', '.join(f'{v:.2f}' for v in m['initial_distances_m'])} m; "
        f"arrivals (inside {m['contact_radius_m'] * 1e3:.0f} mm for good) at "
        f"{', '.join(_num(a, 3) for a in arr)} s; spread "
        f"{_num(m.get('arrival_time_spread_s'), 3)} s (commanded contact "
        f"{m['contact_time_s']:g} s).\n",
        f"- Contact speeds {', '.join(f'{v * 1e3:.1f}' for v in m.get('contact_speeds_m_s') or [])}"
        " mm/s.\n",
        f"- Normal force: {_num(m.get('normal_force_initial_N'), 3)} N at rest (payload weight "
        f"{_num(m.get('payload_weight_N'), 3)} N), "
        f"{_num(m.get('normal_force_before_release_N'), 3)} N just before release; "
        f"lift-off {_num(m.get('liftoff_time_s'), 3)} s, touchdown "
        f"{_num(m.get('touchdown_time_s'), 3)} s.\n",
        f"- Final payload height {_num(m.get('final_payload_height_m'), 4)} m (rest height "
        f"{_num(m.get('payload_rest_height_m'), 4)} m), speed "
        f"{_num(m.get('final_payload_speed_m_s'), 5)} m/s.\n",
    ]
    att = m.get("attach")
    if att:
        lines.append(
            f"- Grasp: kinetic energy lost {att['kinetic_energy_lost_J'] * 1e3:.2f} mJ; linear "
            "momentum before/after "
            f"{np.round(att['linear_momentum_before'], 5).tolist()} / "
            f"{np.round(att['linear_momentum_after'], 5).tolist()} kg m/s.\n"
        )
    return "".join(lines)


# ------------------------------------------------------------------ figures
def _phase_spans(m: dict[str, Any]) -> list[tuple[str, float, float]]:
    return [(p["name"], p["start_s"], p["end_s"]) for p in m["phases"] if p["end_s"] > p["start_s"]]


def _shade(ax, spans) -> None:
    for j, (name, a, b) in enumerate(spans):
        ax.axvspan(a, b, color=f"C{j % 10}", alpha=0.08, lw=0)
        ax.text(
            (a + b) / 2,
            1.0,
            name,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=6,
        )


def mission_figures(res: SimulationResult, m: dict[str, Any], d: Path) -> list[str]:
    """3-D paths coloured by phase, per-phase errors, rotor speeds, normal force."""
    from cooplift_studies.paper_a import _fig, _save

    n = (res.task.shape[1] - 3) // 3
    t = res.time
    spans = _phase_spans(m)
    names = []
    # 1. 3-D paths of the vehicles and the payload, coloured by phase
    fig, ax = _fig(size=(8, 7), projection="3d")
    a = ax[0, 0]
    for j, (name, t0, t1) in enumerate(spans):
        sel = (t >= t0) & (t <= t1)
        if not np.any(sel):
            continue
        for k in range(n + 1):
            P = res.task[sel, 3 * k : 3 * k + 3]
            a.plot(
                P[:, 0],
                P[:, 1],
                P[:, 2],
                color=f"C{j % 10}",
                lw=1.6 if k == n else 0.8,
                label=name if k == n else None,
            )
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_zlabel("z [m]")
    a.legend(fontsize=7, loc="upper left")
    a.set_title("mission: vehicles (thin) and payload (thick), coloured by phase")
    names.append(_save(fig, d / "mission_path3d.png"))
    # 2. per-phase errors: bars and the time series
    fig, ax = _fig(2, 1, (9, 7))
    ph = [p for p in m["phases"] if p["max_position_error_m"] is not None]
    ax[0, 0].bar(
        [p["name"] for p in ph],
        [1e3 * p["max_position_error_m"] for p in ph],
        color=[f"C{j % 10}" for j in range(len(ph))],
    )
    ax[0, 0].set_ylabel("max position error [mm]")
    ax[0, 0].set_title("per-phase maximum error (vehicles: approach, hover; payload: else)")
    b = ax[1, 0]
    for k in range(n):
        b.plot(t, 1e3 * res.error_norm(f"quad{k}"), lw=0.6, label=f"quad {k}")
    b.plot(t, 1e3 * res.error_norm("payload"), color="k", lw=1.0, label="payload")
    b.set_yscale("log")
    b.set_ylim(1e-3, None)
    b.set_xlabel("t [s]")
    b.set_ylabel("position error [mm]")
    b.legend(fontsize=7, ncol=n + 1)
    _shade(b, spans)
    names.append(_save(fig, d / "mission_errors.png"))
    # 3. rotor speeds
    fig, ax = _fig(1, 1, (9, 4.5))
    a = ax[0, 0]
    a.plot(t, res.input_applied, lw=0.5)
    a.axhline(float(np.max(res.input_upper)), color="k", ls="--", lw=0.8, label="speed limit")
    a.set_xlabel("t [s]")
    a.set_ylabel("rotor speed [rad/s]")
    a.legend(fontsize=7)
    _shade(a, spans)
    names.append(_save(fig, d / "mission_rotors.png"))
    # 4. ground normal force and payload height
    nf = res.extras.get("normal_force_N")
    fig, ax = _fig(2, 1, (9, 6))
    if nf is not None:
        ax[0, 0].plot(t, nf[:, 0], lw=0.8)
    ax[0, 0].axhline(m["payload_weight_N"], color="k", ls="--", lw=0.8, label="payload weight")
    ax[0, 0].set_ylabel("normal force [N]")
    ax[0, 0].legend(fontsize=7)
    _shade(ax[0, 0], spans)
    ax[1, 0].plot(t, res.task[:, 3 * n + 2], lw=0.8)
    ax[1, 0].set_ylabel("payload centre z [m]")
    ax[1, 0].set_xlabel("t [s]")
    names.append(_save(fig, d / "mission_ground.png"))
    return names


def mission_animation(res: SimulationResult, path: Path, frames: int = 80) -> str:
    """Animated GIF: vehicles as crosses, the payload's cross, trails (matplotlib + pillow)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    from cooplift.plants.quad_team import rotation_matrix
    from cooplift_studies.paper_a import _fig

    n = (res.task.shape[1] - 3) // 3
    idx = np.linspace(0, len(res.time) - 1, frames).astype(int)
    fig, ax = _fig(size=(5.5, 5), projection="3d")
    a = ax[0, 0]
    lo = np.min(res.task.reshape(len(res.time), n + 1, 3), axis=(0, 1)) - 0.5
    hi = np.max(res.task.reshape(len(res.time), n + 1, 3), axis=(0, 1)) + 0.5
    a.set_xlim(lo[0], hi[0])
    a.set_ylim(lo[1], hi[1])
    a.set_zlim(min(lo[2], 0.0), hi[2])
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_zlabel("z [m]")
    (bars,) = a.plot([], [], [], color="saddlebrown", lw=2.5)
    (quads,) = a.plot([], [], [], "o", color="C3", ms=4)
    (trail,) = a.plot([], [], [], color="C0", lw=0.8)
    title = a.set_title("")
    L = 0.5

    def draw(j: int):
        i = idx[j]
        x = res.states[i]
        R = rotation_matrix(x[12 * n + 6 : 12 * n + 10])
        c = x[12 * n : 12 * n + 3]
        pts = []
        for v in ([L, 0, 0], [-L, 0, 0], [0, L, 0], [0, -L, 0]):
            pts += [c, c + R @ np.array(v), [np.nan] * 3]
        P = np.array(pts)
        bars.set_data_3d(P[:, 0], P[:, 1], P[:, 2])
        Q = res.task[i, : 3 * n].reshape(n, 3)
        quads.set_data_3d(Q[:, 0], Q[:, 1], Q[:, 2])
        tr = res.task[: i + 1, 3 * n :]
        trail.set_data_3d(tr[:, 0], tr[:, 1], tr[:, 2])
        title.set_text(f"mission: t = {res.time[i]:.1f} s")
        return [bars, quads, trail]

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=10), dpi=70)
    return path.name
