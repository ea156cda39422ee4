"""Paper A reproduction: ``cooplift reproduce paper-a --out DIR``.

Runs the built-in scenarios ``paper-a-grasp``, ``paper-a-point-to-point`` and
``paper-a-spiral`` with the proposed controller (decentralised ROSMC) and the
comparison controllers under the same gust and seed, then writes

* the paper's figures (``<case>_angles.png``, ``_positions.png``, ``_top.png``,
  ``_path3d.png``, ``_errors.png``, ``_rotors.png``, ``_motor_torque.png``),
* ``team_<case>.gif``: the team carrying the payload,
* ``metrics.json`` (one entry per case key, schema in ``docs/paper_a.md``),
* ``report.md``: what the paper claims next to what we measured.

Everything is written into a temporary directory that is renamed to ``out_dir``
at the end, so an interrupted run leaves no half-written report.
"""

from __future__ import annotations

import json
import math
import platform
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cooplift.sim import SimulationResult, atomic_directory
from cooplift.sim.outdir import check_output_directory
from cooplift_studies import paper_a_inputs as _inputs
from cooplift_studies import paper_a_mission as _mission
from cooplift_studies import paper_a_uncertainty as _unc
from cooplift_studies._runs import run_or_stop

__all__ = ["CASES", "reproduce", "run_cases"]

SPEC_GAINS = {
    "controller.translational.k_s": 2.0,
    "controller.translational.eta0": 0.1,
    "controller.translational.boundary_layer": 0.05,
}
HIGH_DRAG = {
    # Variant Z's K_ft on every vehicle and the payload (SPEC §1): 57x set B
    "quadrotor.translational_drag": [0.032, 0.032, 0.048],
    "payload.translational_drag": [0.032, 0.032, 0.048],
}
RATE_FF = {"controller.attitude_rate_feedforward": True}
NOISE = {
    "controller.sensor_noise.position": 0.005,
    "controller.sensor_noise.velocity": 0.02,
    "controller.sensor_noise.attitude": 0.005,
    "controller.sensor_noise.rate": 0.02,
    "sim.t_final": 20.0,
    # with the SPEC attitude bandwidth on yaw (8 rad/s) this noise saturates the team's
    # small yaw authority (case spiral_noise_spec_yaw); 2 rad/s on yaw
    "controller.yaw_bandwidth": 2.0,
}
NOISE_SPEC_YAW = {**NOISE, "controller.yaw_bandwidth": 8.0, "sim.t_final": 12.0}

#: case key -> (built-in scenario, overrides, in quick mode?)
CASES: dict[str, tuple[str, dict[str, Any], bool]] = {
    "grasp": ("paper-a-grasp", {}, True),
    "grasp_sdre": ("paper-a-grasp", {"controller.type": "sdre"}, True),
    "grasp_rosmc_spec_gains": ("paper-a-grasp", SPEC_GAINS, False),
    "point_to_point": ("paper-a-point-to-point", {}, True),
    "point_to_point_sdre": ("paper-a-point-to-point", {"controller.type": "sdre"}, True),
    "point_to_point_lqr": ("paper-a-point-to-point", {"controller.type": "lqr"}, False),
    "spiral": ("paper-a-spiral", {}, True),
    "spiral_sdre": ("paper-a-spiral", {"controller.type": "sdre"}, True),
    "spiral_lqr": ("paper-a-spiral", {"controller.type": "lqr"}, False),
    "spiral_rosmc_spec_gains": ("paper-a-spiral", SPEC_GAINS, False),
    "spiral_rate_ff": ("paper-a-spiral", RATE_FF, False),
    "spiral_rate_ff_sdre": ("paper-a-spiral", {**RATE_FF, "controller.type": "sdre"}, False),
    "spiral_high_drag": ("paper-a-spiral", HIGH_DRAG, False),
    "spiral_high_drag_sdre": ("paper-a-spiral", {**HIGH_DRAG, "controller.type": "sdre"}, False),
    "spiral_noise": ("paper-a-spiral", NOISE, False),
    "spiral_noise_sdre": ("paper-a-spiral", {**NOISE, "controller.type": "sdre"}, False),
    "spiral_noise_spec_yaw": ("paper-a-spiral", NOISE_SPEC_YAW, False),
    "spiral_noise_spec_yaw_sdre": (
        "paper-a-spiral",
        {**NOISE_SPEC_YAW, "controller.type": "sdre"},
        False,
    ),
    # the whole mission in one run (cooplift_studies.paper_a_mission); full length in quick too
    "mission": ("paper-a-mission", {}, True),
}
QUICK_T_FINAL = {"paper-a-grasp": 6.0, "paper-a-point-to-point": 12.0, "paper-a-spiral": 12.0}

#: metric keys copied into metrics.json for every case
METRIC_KEYS = (
    "max_position_error_m",
    "rms_position_error_m",
    "max_position_error_after_5s_m",
    "rms_position_error_after_5s_m",
    "final_position_error_m",
    "max_attitude_error_rad",
    "max_tilt_rad",
    "max_body_rate_rad_s",
    "max_rotor_speed_rad_s",
    "min_rotor_speed_rad_s",
    "rotor_speed_limit_rad_s",
    "rotor_saturated_fraction",
    "rotor_clipped_samples",
    "max_wrench_clip_error",
    "max_motor_torque_Nm",
    "motor_envelope_exceeded_fraction",
    "chattering_rad_s2",
    "max_abs_sliding",
    "arrival_times_s",
    "arrival_time_spread_s",
    "arrival_radius_m",
    "planned_arrival_s",
    "controller",
    "payload_kg",
    "seed",
)

#: the stated tolerance on the grasp arrival-time spread [s] ([P]: 2 % of the 5 s approach)
ARRIVAL_TOLERANCE_S = 0.1
#: "bounded" error after the start-up: SPEC §8's accuracy bound for quadrotors [m]
ERROR_BOUND_M = 0.1
#: run the parameter-error study (cooplift_studies.paper_a_uncertainty) in reproduce
UNCERTAINTY_STUDY = True
#: the cases that stand for the paper's own figures
PAPER_CASES = ("grasp", "point_to_point", "spiral")


def run_cases(
    keys: list[str] | None = None,
    *,
    quick: bool = False,
    log: Callable[[str], None] | None = None,
) -> dict[str, tuple[SimulationResult, Any, float]]:
    """Run the Paper A cases; return ``key -> (result, scenario, wall time [s])``."""
    from cooplift.scenarios import load_scenario, with_overrides

    out: dict[str, tuple[SimulationResult, Any, float]] = {}
    for key, (name, overrides, in_quick) in CASES.items():
        if keys is not None and key not in keys:
            continue
        if keys is None and quick and not in_quick:
            continue
        ov = dict(overrides)
        if quick and name in QUICK_T_FINAL:
            ov["sim.t_final"] = QUICK_T_FINAL[name]
        sc = with_overrides(load_scenario(name), ov) if ov else load_scenario(name)
        t0 = time.perf_counter()
        res = run_or_stop(sc)
        wall = time.perf_counter() - t0
        if log is not None:
            log(f"{key}: {res.status.value} in {wall:.1f} s")
        out[key] = (res, sc, wall)
    return out


def _case_entry(res: SimulationResult, sc, wall: float) -> dict[str, Any]:
    m = res.extra_metrics
    entry = {k: m.get(k) for k in METRIC_KEYS if k in m}
    entry.update(
        {
            "scenario": sc.name,
            "status": res.status.value,
            "t_final_s": float(res.time[-1]) if res.time.size else 0.0,
            "dt_control_s": sc.sim.dt_control,
            "run_time_s": round(wall, 2),
            "n_quadrotors": len(sc.quadrotors),
        }
    )
    if getattr(sc, "mode", None) == "mission":
        from cooplift_studies.paper_a_mission import mission_entry

        entry.update(mission_entry(res))
    return _clean(entry)


def _clean(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return None if not math.isfinite(v) else v
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


# ---------------------------------------------------------------- figures
def _fig(rows=1, cols=1, size=(8.0, 5.0), projection=None):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    if projection:
        return fig, np.array([[fig.add_subplot(1, 1, 1, projection=projection)]])
    return fig, fig.subplots(rows, cols, squeeze=False)


def _save(fig, path: Path) -> str:
    fig.savefig(path, dpi=100)
    return path.name


def _team_series(res: SimulationResult) -> dict[str, np.ndarray]:
    from cooplift.plants.quad_team import euler_from_quaternion

    X = res.states
    eul = np.array([euler_from_quaternion(x[6:10]) for x in X])
    ref = res.extras.get("attitude_ref", np.full_like(eul, np.nan))
    return {"euler": eul, "euler_ref": ref}


def _figures(
    key: str, res: SimulationResult, cmp: SimulationResult | None, sc, d: Path
) -> list[str]:
    from cooplift.plants.quadrotor import motor_available_torque, motor_torque

    names: list[str] = []
    t = res.time
    carry = sc.mode == "carry"
    n = len(sc.quadrotors)
    label = res.metadata.get("controller", "")
    clabel = cmp.metadata.get("controller", "") if cmp is not None else ""
    # 1. Euler angles against their references
    fig, ax = _fig(3, 1, (8, 7))
    if carry:
        s = _team_series(res)
        for i, nm in enumerate(("phi", "theta", "psi")):
            ax[i, 0].plot(t, s["euler"][:, i], label=f"{nm} ({label})")
            ax[i, 0].plot(t, s["euler_ref"][:, i], "--", label=f"{nm} reference")
            ax[i, 0].set_ylabel(f"{nm} [rad]")
            ax[i, 0].legend(loc="upper right", fontsize=7)
    else:
        for k in range(n):
            for i, nm in enumerate(("phi", "theta", "psi")):
                ax[i, 0].plot(t, res.states[:, 12 * k + 2 * i], label=f"quad {k}")
                ref = res.extras.get(f"q{k}.attitude_ref")
                if ref is not None:
                    ax[i, 0].plot(t, ref[:, i], "--", lw=0.8, color="gray")
                ax[i, 0].set_ylabel(f"{nm} [rad]")
        ax[0, 0].legend(loc="upper right", fontsize=7, ncol=n)
    ax[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{key}: Euler angles (dashed: references)")
    names.append(_save(fig, d / f"{key}_angles.png"))
    # 2. positions against references
    fig, ax = _fig(3, 1, (8, 7))
    k3 = 1 if carry else n
    for k in range(k3):
        for i, nm in enumerate("xyz"):
            ax[i, 0].plot(
                t, res.task[:, 3 * k + i], label=f"{nm}" + ("" if carry else f" quad {k}")
            )
            ax[i, 0].plot(t, res.task_reference[:, 3 * k + i], "--", color="gray", lw=0.8)
            ax[i, 0].set_ylabel(f"{nm} [m]")
    ax[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{key}: positions (dashed: references)")
    names.append(_save(fig, d / f"{key}_positions.png"))
    # 3. top view, 4. 3-D path
    fig, ax = _fig(1, 1, (6, 6))
    a = ax[0, 0]
    for k in range(k3):
        a.plot(res.task[:, 3 * k], res.task[:, 3 * k + 1], label="actual" if k == 0 else None)
        a.plot(
            res.task_reference[:, 3 * k],
            res.task_reference[:, 3 * k + 1],
            "--",
            color="gray",
            label="reference" if k == 0 else None,
        )
    if carry:
        from cooplift.plants.quad_team import QuadTeam

        team = QuadTeam(sc.team_params())
        Q = np.array([team.quad_positions(x) for x in res.states[:: max(1, len(t) // 400)]])
        for k in range(n):
            a.plot(Q[:, k, 0], Q[:, k, 1], lw=0.6, alpha=0.6, label=f"quad {k}")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend(fontsize=7)
    a.set_title(f"{key}: top view")
    names.append(_save(fig, d / f"{key}_top.png"))
    fig, ax = _fig(size=(7, 6), projection="3d")
    a = ax[0, 0]
    for k in range(k3):
        a.plot(res.task[:, 3 * k], res.task[:, 3 * k + 1], res.task[:, 3 * k + 2])
        a.plot(
            res.task_reference[:, 3 * k],
            res.task_reference[:, 3 * k + 1],
            res.task_reference[:, 3 * k + 2],
            "--",
            color="gray",
        )
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_zlabel("z [m]")
    a.set_title(f"{key}: 3-D path (dashed: reference)")
    names.append(_save(fig, d / f"{key}_path3d.png"))
    # 5. position errors, with the comparison controller
    fig, ax = _fig(3, 1, (8, 7))
    for i, nm in enumerate("xyz"):
        for k in range(k3):
            e = res.task_error[:, 3 * k + i]
            ax[i, 0].plot(t, 1e3 * e, label=label if k == 0 else None, color="C0")
            if cmp is not None:
                ec = cmp.task_error[:, 3 * k + i]
                ax[i, 0].plot(
                    cmp.time, 1e3 * ec, label=clabel if k == 0 else None, color="C1", alpha=0.8
                )
        ax[i, 0].set_ylabel(f"e_{nm} [mm]")
        ax[i, 0].legend(fontsize=7, loc="upper right")
    ax[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{key}: position errors")
    names.append(_save(fig, d / f"{key}_errors.png"))
    # 6. rotor speeds
    fig, ax = _fig(1, 1, (8, 4.5))
    a = ax[0, 0]
    a.plot(t, res.input_applied, lw=0.6)
    a.axhline(float(np.max(res.input_upper)), color="k", ls="--", lw=0.8, label="speed limit")
    a.set_xlabel("t [s]")
    a.set_ylabel("rotor speed [rad/s]")
    a.set_title(f"{key}: all {res.input_applied.shape[1]} rotor speeds")
    a.legend(fontsize=7)
    names.append(_save(fig, d / f"{key}_rotors.png"))
    # 7. motor torque against the torque-speed envelope (SPEC §8 C1)
    qp = sc.quadrotor.params()
    W = res.input_applied
    wdot = np.gradient(W, t, axis=0)
    tau = motor_torque(W, wdot, qp)
    fig, ax = _fig(1, 2, (11, 4.5))
    a = ax[0, 0]
    a.plot(t, tau, lw=0.5)
    a.set_xlabel("t [s]")
    a.set_ylabel("motor torque [N m]")
    a.set_title("J_r dw/dt + k_D w^2")
    b = ax[0, 1]
    b.scatter(W.ravel()[::7], tau.ravel()[::7], s=2, alpha=0.4, label="operating points")
    ws = np.linspace(0, qp.motor_no_load_speed, 100)
    b.plot(ws, motor_available_torque(ws, qp), "k", label="envelope tau_s (1 - w/w_nl)")
    b.plot(ws, qp.drag_coefficient * ws**2, "r--", lw=0.8, label="steady drag k_D w^2")
    b.set_xlim(0, 1.1 * qp.omega_max)
    b.set_ylim(0, 1.2 * qp.motor_stall_torque)
    b.set_xlabel("rotor speed [rad/s]")
    b.set_ylabel("torque [N m]")
    b.legend(fontsize=7)
    fig.suptitle(f"{key}: motor torque and its saturation envelope")
    names.append(_save(fig, d / f"{key}_motor_torque.png"))
    return names


def _animation(key: str, res: SimulationResult, sc, path: Path, frames: int = 60) -> str:
    """Animated GIF of the team carrying the payload (:func:`cooplift.report.animate.animate`)."""
    from cooplift.report.animate import animate

    animate(res, sc, path, frames=frames, title=key, mp4=False)
    return path.name


# ---------------------------------------------------------------- report
def _fmt(v: Any, scale: float = 1.0, digits: int = 1) -> str:
    if v is None:
        return "n/a"
    return f"{v * scale:.{digits}f}"


def _report(metrics: dict[str, Any], figures: list[str], quick: bool) -> str:
    c = metrics["cases"]

    def row(key: str) -> str:
        m = c.get(key)
        if m is None:
            return ""
        return (
            f"| `{key}` | {m.get('controller')} | {_fmt(m.get('max_position_error_m'), 1e3)} | "
            f"{_fmt(m.get('rms_position_error_m'), 1e3)} | "
            f"{_fmt(m.get('max_position_error_after_5s_m'), 1e3)} | "
            f"{_fmt(m.get('rms_position_error_after_5s_m'), 1e3)} | "
            f"{_fmt(m.get('max_attitude_error_rad'), 1.0, 3)} | "
            f"{_fmt(m.get('max_rotor_speed_rad_s'), 1.0, 0)} | "
            f"{_fmt(m.get('rotor_saturated_fraction'), 100.0, 1)} % | {m.get('run_time_s')} |\n"
        )

    chk = metrics["checks"]
    lines = [
        "# Paper A reproduction: cooperative quadrotors with ROSMC\n\n",
        "Generated by `cooplift reproduce paper-a`"
        + (" --quick (shortened runs)" if quick else "")
        + f". Seed {metrics['seed']}; control period {metrics['dt_control_s'] * 1e3:g} ms, "
        "fixed-step RK4 at the same step.  Paper A's tables (parameters, gains, initial "
        "conditions) are lost; every such value is a SPEC [P] placeholder, named in the "
        "scenario files (`cooplift scenarios show paper-a-spiral`).\n\n",
        "## Claims and measurements\n\n",
        "| Paper A claims | We measured | Holds? |\n|---|---|---|\n",
    ]
    for claim in chk:
        lines.append(f"| {claim['claim']} | {claim['measured']} | {claim['verdict']} |\n")
    lines += [
        "\n## All cases\n\n",
        'Errors in mm (payload centre; grasp: worst vehicle).  "after 5 s" leaves out the '
        "start-up transient (the spiral reference starts at 0.5 m/s while the team is at "
        "rest; the grasp vehicles start with tilts of 0.1 rad).\n\n",
        "| case | controller | max | RMS | max after 5 s | RMS after 5 s | max attitude "
        "err [rad] | max rotor [rad/s] | clipped | run [s] |\n",
        "|---|---|---|---|---|---|---|---|---|---|\n",
    ]
    for key in c:
        lines.append(row(key))
    lines += ["\n## Findings\n\n"]
    for f in metrics["findings"]:
        lines.append(f"- {f}\n")
    lines += ["\n## Figures\n\n"]
    for f in figures:
        lines.append(f"- [{f}]({f})\n")
    return "".join(lines)


def _mm(v: float | None, digits: int = 1) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v * 1e3:.{digits}f}"


def tracking_claim(a: Mapping[str, Any], b: Mapping[str, Any]) -> tuple[str, str]:
    """Verdict and measurement of "case ``a`` tracks better than case ``b``".

    Judged over the whole run (max and RMS error) and after the start-up
    transient (max and RMS after 5 s), with rotor clipping counted against a
    case: ``a`` must not clip rotors in more samples than ``b``.  Returns
    ``("yes" | "no" | "partly: ...", measured text)``.
    """
    ma, mb = a["max_position_error_m"], b["max_position_error_m"]
    ra, rb = a["rms_position_error_m"], b["rms_position_error_m"]
    la, lb = a.get("max_position_error_after_5s_m"), b.get("max_position_error_after_5s_m")
    qa, qb = a.get("rms_position_error_after_5s_m"), b.get("rms_position_error_after_5s_m")
    sa = a.get("rotor_saturated_fraction") or 0.0
    sb = b.get("rotor_saturated_fraction") or 0.0
    whole = ma < mb and ra < rb
    late = None if None in (la, lb, qa, qb) else (la < lb and qa < qb)
    clip_ok = sa <= sb
    measured = (
        f"whole run: max {_mm(ma)} vs {_mm(mb)} mm, RMS {_mm(ra, 2)} vs {_mm(rb, 2)} mm; "
        f"after 5 s: max {_mm(la)} vs {_mm(lb)} mm, RMS {_mm(qa, 2)} vs {_mm(qb, 2)} mm; "
        f"rotors clipped in {sa * 100:.1f} % vs {sb * 100:.1f} % of samples"
    )
    parts = {"over the whole run": whole, "after 5 s": late, "without more rotor clipping": clip_ok}
    known = {k: v for k, v in parts.items() if v is not None}
    if all(known.values()):
        return "yes", measured
    if not any(v for k, v in known.items() if k != "without more rotor clipping"):
        return "no", measured
    held = [k for k, v in known.items() if v]
    failed = [k for k, v in known.items() if not v]
    return f"partly: holds {', '.join(held)}; not {', '.join(failed)}", measured


def _checks(c: dict[str, Any]) -> list[dict[str, str]]:
    out = []

    def cmp(key: str, other: str, what: str) -> None:
        a, b = c.get(key), c.get(other)
        if a is None or b is None:
            return
        verdict, measured = tracking_claim(a, b)
        out.append(
            {
                "claim": f"ROSMC tracks better than the nominal SDRE ({what}, same gust and seed)",
                "measured": measured,
                "verdict": verdict,
            }
        )

    cmp("grasp", "grasp_sdre", "grasp approach")
    cmp("point_to_point", "point_to_point_sdre", "point to point")
    cmp("spiral", "spiral_sdre", "spiral")
    cmp("spiral_rate_ff", "spiral_rate_ff_sdre", "spiral, attitude-rate feed-forward")
    cmp("spiral_high_drag", "spiral_high_drag_sdre", "spiral, 57x drag")
    cmp("spiral_noise", "spiral_noise_sdre", "spiral, noisy per-vehicle sensing")
    g = c.get("grasp")
    if g is not None:
        sp = g.get("arrival_time_spread_s")
        out.append(
            {
                "claim": "all quadrotors reach the object at the same time",
                "measured": (
                    f"arrival spread {sp:.3f} s (arrivals {g.get('arrival_times_s')} s, "
                    f"within {g.get('arrival_radius_m', 0) * 1e3:.0f} mm)"
                )
                if sp is not None
                else "not all vehicles arrived within the run",
                "verdict": "yes" if sp is not None and sp <= ARRIVAL_TOLERANCE_S else "no",
            }
        )
    for key in PAPER_CASES:
        m = c.get(key)
        if m is None:
            continue
        late = m.get("max_position_error_after_5s_m")
        ok = m["status"] == "completed" and late is not None and late <= ERROR_BOUND_M
        out.append(
            {
                "claim": f'errors stay bounded ({key}: "oscillate in a bounded neighbourhood")',
                "measured": f"{m['status']}; max error after 5 s "
                + ("n/a" if late is None else f"{late * 1e3:.1f} mm")
                + f" (bound {ERROR_BOUND_M * 1e3:.0f} mm, SPEC §8)",
                "verdict": "yes" if ok else "no",
            }
        )
        top, lim = m.get("max_rotor_speed_rad_s") or 0.0, m.get("rotor_speed_limit_rad_s")
        sat = m.get("rotor_saturated_fraction") or 0.0
        out.append(
            {
                "claim": f"rotor speeds within limits ({key})",
                "measured": f"highest {top:.0f} of {lim:.0f} rad/s; clipped in {sat * 100:.2f} % "
                f"of samples; motor envelope exceeded in "
                f"{(m.get('motor_envelope_exceeded_fraction') or 0) * 100:.2f} %",
                "verdict": "yes" if sat == 0 else "no (clipping reported)",
            }
        )
    clipped = [k for k, m in c.items() if (m.get("rotor_saturated_fraction") or 0) > 0]
    if clipped:
        out.append(
            {
                "claim": "(other cases) rotor clipping",
                "measured": ", ".join(
                    f"`{k}` {c[k]['rotor_saturated_fraction'] * 100:.1f} %" for k in clipped
                ),
                "verdict": "reported",
            }
        )
    return out


def _late(m: Mapping[str, Any]) -> float:
    v = m.get("max_position_error_after_5s_m")
    return math.nan if v is None else float(v)


def spiral_cascade_sentence(sp: Mapping[str, Any], sd: Mapping[str, Any]) -> str:
    """Finding on the spiral after the start-up, ROSMC (``sp``) against SDRE (``sd``)."""
    lr, ls = _late(sp), _late(sd)
    if lr < ls:
        how = (
            "which the position sliding term treats as a matched disturbance and reduces: "
            "after 5 s ROSMC"
        )
    else:
        how = "which the position sliding term does not reduce here: after 5 s ROSMC"
    return (
        "With SPEC set-B drag (K_ft = 5.6e-4 N s/m per body) the 3 m/s gust pushes the "
        "2.44 kg team with about 8 mN: the gust is nearly invisible in the errors. The "
        "spiral's error after the start-up comes from the cascade (attitude references "
        f"are followed with a lag, desired rates taken as zero), {how} {_mm(lr)} mm vs SDRE "
        f"{_mm(ls)} mm. The overall maxima ({_mm(sp['max_position_error_m'], 0)} vs "
        f"{_mm(sd['max_position_error_m'], 0)} mm) are set by the first second (velocity "
        "step of the spiral start)."
    )


def rate_feedforward_sentence(
    sp: Mapping[str, Any], sd: Mapping[str, Any], rf: Mapping[str, Any], rs: Mapping[str, Any]
) -> str:
    """Finding on attitude-rate feed-forward: how much it removes, and who stays ahead."""
    falls_sdre = _late(rs) < _late(sd)
    falls_rosmc = _late(rf) < _late(sp)
    if falls_sdre and falls_rosmc:
        lead = (
            "Most of the spiral error after the start-up is the SPEC §3 simplification of "
            "zero desired roll/pitch rates. With `controller.attitude_rate_feedforward = "
            "true` (filtered differences of the desired angles) the max error after 5 s falls"
        )
    else:
        lead = (
            "The zero desired roll/pitch rates of SPEC §3 are not what limits the spiral "
            "error after the start-up: with `controller.attitude_rate_feedforward = true` "
            "the max error after 5 s goes"
        )
    verdict, _ = tracking_claim(rf, rs)
    ahead = {"yes": "ROSMC stays ahead", "no": "ROSMC does not stay ahead"}.get(
        verdict, f"ROSMC's lead is partial ({verdict.removeprefix('partly: ')})"
    )
    return (
        f"{lead} from {_mm(_late(sd), 2)} to {_mm(_late(rs), 2)} mm (SDRE) and from "
        f"{_mm(_late(sp), 2)} to {_mm(_late(rf), 2)} mm (ROSMC); {ahead} (whole-run max "
        f"{_mm(rf['max_position_error_m'])} vs {_mm(rs['max_position_error_m'])} mm, RMS "
        f"{_mm(rf['rms_position_error_m'])} vs {_mm(rs['rms_position_error_m'])} mm; after "
        f"5 s {_mm(_late(rf), 2)} vs {_mm(_late(rs), 2)} mm)."
    )


def lqr_sentence(lq: Mapping[str, Any], sd: Mapping[str, Any]) -> str:
    """Centralised hover LQR against the decentralised SDRE on the spiral."""
    diff = abs(lq["max_position_error_m"] - sd["max_position_error_m"])
    rate = sd.get("max_body_rate_rad_s")
    rate_s = "n/a" if rate is None else f"{rate:.2f}"
    if diff < 1e-3:
        return (
            f"The centralised hover LQR and the decentralised SDRE differ by only "
            f"{diff * 1e3:.2f} mm in max error on the spiral: the body rates stay below "
            f"{rate_s} rad/s, where the state-dependent coefficients barely move from their "
            "hover values, and with perfect sensing every vehicle reconstructs the structure "
            "state exactly."
        )
    return (
        f"The centralised hover LQR and the decentralised SDRE differ by {diff * 1e3:.2f} mm "
        f"in max error on the spiral (body rates up to {rate_s} rad/s): the state-dependent "
        "gains matter on this path."
    )


def high_drag_sentence(hd: Mapping[str, Any], hs: Mapping[str, Any], sp: Mapping[str, Any]) -> str:
    """Whether the gust matters with variant Z's drag (57x), against set B's."""
    lead = (
        "the gust matters"
        if _late(hd) > 2.0 * _late(sp)
        else "the gust still hardly changes the error"
    )
    return (
        f"With variant Z's drag coefficients (57x) {lead}: ROSMC max after 5 s "
        f"{_mm(_late(hd))} mm (set B: {_mm(_late(sp))} mm) vs SDRE {_mm(_late(hs))} mm."
    )


def spec_yaw_noise_sentence(ny: Mapping[str, Any], nys: Mapping[str, Any]) -> str:
    """Noise with the SPEC yaw bandwidth: clipping explained only when it happens."""
    ca = ny.get("rotor_saturated_fraction") or 0.0
    cb = nys.get("rotor_saturated_fraction") or 0.0
    head = (
        "The same noise with the SPEC attitude bandwidth on yaw (8 rad/s): max error "
        f"ROSMC {ny['max_position_error_m']:.3g} m, SDRE {nys['max_position_error_m']:.3g} m; "
        f"rotors clipped {ca * 100:.0f} % / {cb * 100:.0f} % of samples"
    )
    if max(ca, cb) > 0.1:
        return (
            head + ": yaw-rate noise times the yaw gain exceeds the rotors' drag-torque authority."
        )
    return head + ": the rotors keep enough drag-torque authority for the yaw-rate noise."


def cascade_dampings() -> tuple[float, float]:
    """Least damping ratio of the hover-linearised ROSMC cascade with SPEC §4's switching
    parameters (k_s = 2, eta0 = 0.1, Phi = 0.05) and with the built-ins' (0.5, 0.05, 0.1)."""
    from cooplift.controllers.rosmc import cascade_modes, min_damping

    z_spec = min_damping(cascade_modes(2.0, 8.0, 2.0 + 0.1 / 0.05))
    z_ours = min_damping(cascade_modes(2.0, 8.0, 0.5 + 0.05 / 0.1))
    return z_spec, z_ours


def _findings(c: dict[str, Any]) -> list[str]:
    f = []
    z_spec, z_ours = cascade_dampings()
    f.append(
        "SPEC §4's switching parameters (k_s = 2, eta0 = 0.1, Phi = 0.05) give the "
        "position-loop sliding term a slope of 4 1/s inside the boundary layer. Linearised "
        f"at hover, the position/attitude cascade then has a mode with damping ratio "
        f"{z_spec:.3f} (`cooplift.controllers.rosmc.cascade_modes`): the integral surface "
        "stores the attitude-loop lag of the start-up transient and rings for tens of "
        "seconds. The built-in scenarios therefore use slope 1 1/s in the position loop "
        f"(k_s = 0.5, eta0 = 0.05, Phi = 0.1; damping {z_ours:.2f}); the `*_rosmc_spec_gains` "
        "cases run the SPEC values."
    )
    for key in ("grasp_rosmc_spec_gains", "spiral_rosmc_spec_gains"):
        m = c.get(key)
        base = c.get(key.replace("_rosmc_spec_gains", "_sdre"))
        if m is not None and base is not None:
            f.append(
                f"`{key}`: max error {m['max_position_error_m'] * 1e3:.1f} mm, after 5 s "
                f"{(m.get('max_position_error_after_5s_m') or 0) * 1e3:.1f} mm against the SDRE's "
                f"{(base.get('max_position_error_after_5s_m') or 0) * 1e3:.1f} mm"
                + (
                    "; not every vehicle settled within "
                    f"{(m.get('arrival_radius_m') or 0) * 1e3:.0f} mm of its grasp point "
                    f"during the {m.get('t_final_s', 0):g} s run"
                    if "grasp" in key and m.get("arrival_time_spread_s") is None
                    else ""
                )
                + "."
            )
    sp, sd = c.get("spiral"), c.get("spiral_sdre")
    if sp and sd:
        f.append(spiral_cascade_sentence(sp, sd))
    rf, rs = c.get("spiral_rate_ff"), c.get("spiral_rate_ff_sdre")
    if rf and rs and sp and sd:
        f.append(rate_feedforward_sentence(sp, sd, rf, rs))
    lq = c.get("spiral_lqr")
    if lq and sd:
        f.append(lqr_sentence(lq, sd))
    hd, hs = c.get("spiral_high_drag"), c.get("spiral_high_drag_sdre")
    if hd and hs and sp and sd:
        f.append(high_drag_sentence(hd, hs, sp))
    nz, nzs = c.get("spiral_noise"), c.get("spiral_noise_sdre")
    ny, nys = c.get("spiral_noise_spec_yaw"), c.get("spiral_noise_spec_yaw_sdre")
    if nz and nzs:
        f.append(
            "Per-vehicle sensor noise (5 mm, 0.02 m/s, 5 mrad, 0.02 rad/s; every vehicle "
            "computes its own wrench from its own measurement): with yaw bandwidth 2 rad/s "
            f"ROSMC max after 5 s {(nz.get('max_position_error_after_5s_m') or 0) * 1e3:.1f} mm "
            f"vs SDRE {(nzs.get('max_position_error_after_5s_m') or 0) * 1e3:.1f} mm, "
            + ("but" if _late(nz) < _late(nzs) else "and")
            + " the switching terms pass the noise on (chattering "
            f"{nz.get('chattering_rad_s2') or 0:.0f} vs {nzs.get('chattering_rad_s2') or 0:.0f} "
            f"rad/s^2, rotors clipped {(nz.get('rotor_saturated_fraction') or 0) * 100:.1f} % vs "
            f"{(nzs.get('rotor_saturated_fraction') or 0) * 100:.1f} % of samples)."
        )
    if ny and nys:
        f.append(spec_yaw_noise_sentence(ny, nys))
    f.append(
        "The set-B inertia violates the rigid-body triangle inequality (I_z = 7.6566e-3 > "
        "I_x + I_y = 7.6556e-3 kg m^2) by 1e-6 kg m^2; harmless for the simulation, but no "
        "mass distribution has these moments."
    )
    f.append(
        "The gyroscopic sign: with SPEC's Gamma (yaw row k_D(w1^2 - w2^2 + w3^2 - w4^2)) "
        "angular-momentum conservation requires a3 = +J_r/I_x, a6 = -J_r/I_y, the opposite of "
        "SPEC §1's printed signs; cooplift derives the sign from the rotor momentum "
        "(tested by conservation of total angular momentum)."
    )
    f.append(
        "A team's yaw authority is only the rotors' drag torque (about 0.46 N m for four "
        "set-B vehicles at most), so yaw errors of more than a few centiradians saturate "
        "rotors at the SPEC attitude bandwidth; `controller.yaw_bandwidth` lowers it."
    )
    return f


def reproduce(out_dir: Path, quick: bool = False) -> dict[str, Any]:
    """Run the Paper A cases and write figures, GIFs, ``metrics.json`` and ``report.md``.

    Parameters
    ----------
    out_dir
        Target directory; replaced atomically when everything has been written.
    quick
        Shorter runs and only the main cases (for smoke tests).

    Returns
    -------
    dict
        The content of ``metrics.json``.
    """
    out_dir = Path(out_dir)
    check_output_directory(out_dir)
    t0 = time.perf_counter()
    runs = run_cases(quick=quick)
    cases = {k: _case_entry(res, sc, wall) for k, (res, sc, wall) in runs.items()}
    uncertainty = _unc.uncertainty_study(quick) if UNCERTAINTY_STUDY else None
    first_sc = next(iter(runs.values()))[1]
    metrics: dict[str, Any] = {
        "paper": "A",
        "quick": quick,
        "seed": first_sc.seed,
        "dt_control_s": first_sc.sim.dt_control,
        "cases": cases,
        "checks": _checks(cases)
        + _mission.mission_checks(cases)
        + _unc.uncertainty_checks(uncertainty),
        "findings": _findings(cases),
        "arrival_tolerance_s": ARRIVAL_TOLERANCE_S,
        "uncertainty": uncertainty,
        "python": platform.python_version(),
    }
    with atomic_directory(out_dir, kind="reproduce") as tmp:
        figures: list[str] = []
        for key, other in (
            ("grasp", "grasp_sdre"),
            ("point_to_point", "point_to_point_sdre"),
            ("spiral", "spiral_sdre"),
        ):
            if key in runs:
                res, sc, _ = runs[key]
                cmp = runs[other][0] if other in runs else None
                figures += _figures(key, res, cmp, sc, tmp)
                figures += _inputs.input_figures(key, res, sc, tmp)
        wind_key = next((k for k in ("spiral", "point_to_point", "grasp") if k in runs), None)
        if wind_key is not None:
            res, sc, _ = runs[wind_key]
            figures.append(_inputs.wind_figure(wind_key, res, sc, tmp))
        for key in ("point_to_point", "spiral"):
            if key in runs:
                res, sc, _ = runs[key]
                figures.append(
                    _animation(key, res, sc, tmp / f"team_{key}.gif", frames=30 if quick else 80)
                )
        if "mission" in runs:
            res, _, _ = runs["mission"]
            figures += _mission.mission_figures(res, cases["mission"], tmp)
            figures.append(
                _mission.mission_animation(res, tmp / "mission.gif", frames=30 if quick else 90)
            )
        if uncertainty is not None:
            figures.append(_unc.uncertainty_figure(uncertainty, tmp / "paper_a_uncertainty.png"))
        metrics["total_time_s"] = round(time.perf_counter() - t0, 1)
        metrics["figures"] = figures
        (tmp / "metrics.json").write_text(json.dumps(_clean(metrics), indent=2) + "\n")
        report = (
            _report(metrics, figures, quick)
            + _mission.mission_report(cases.get("mission"))
            + _unc.uncertainty_report(uncertainty)
        )
        (tmp / "report.md").write_text(report)
        from cooplift.report.html import write_report

        key = next(iter(runs))
        write_report(tmp, replay=runs[key][:2], title=f"Paper A reproduction ({key})")
    return _clean(metrics)
