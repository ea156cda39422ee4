"""Reproduction of Paper B (robust SDRE for two cooperating 3-DoF arms): ``reproduce(out_dir)``.

Runs the paper's cases as built-in scenarios, writes per-case figures (joint
positions and rates of both arms, inputs with their torque-speed envelope,
the tracked path, end-effector error norms, input norms), a robust-vs-MiSS
comparison figure, ``metrics.json`` and ``report.md`` (our numbers beside
the paper's, the paper's claims checked as orderings, and a robustness study
over seeds of the parametric uncertainty).  See ``docs/paper_b.md``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.result import SimulationResult
from cooplift_studies import paper_b_hold as _hold
from cooplift_studies._runs import run_or_stop

__all__ = ["PAPER", "ROBUSTNESS_BOUND_M", "case_metrics", "case_scenarios", "reproduce"]

#: The paper's reported values (SPEC §9).
PAPER = {
    "independent": {"left": {"max_error_m": 0.067}, "right": {"max_error_m": 0.043}},
    "cooperative": {
        "left": {"max_error_m": 0.037, "table2_max_error_m": 0.0037, "max_input_norm": 78.79},
        "right": {"max_error_m": 0.035, "table2_max_error_m": 0.0035, "max_input_norm": 78.77},
    },
    "cooperative_miss": {
        "left": {"max_error_m": 0.0100, "max_input_norm": 80.91},
        "right": {"max_error_m": 0.0058, "max_input_norm": 80.97},
    },
}

#: Paper B's gamma0 without the length part (closed-chain extras).
MASS_ONLY_GAMMA0 = [0.0, 0.0, 0.0, 0.5, 0.3, 0.2]

#: Error bound of the robustness study [m] (SPEC §8's end-effector accuracy E_max for arms).
ROBUSTNESS_BOUND_M = 0.04
#: A tighter second bound [m] (ten times the paper's Table 2 error).
ROBUSTNESS_TIGHT_M = 0.01


def case_scenarios(quick: bool = False) -> dict[str, Any]:
    """The scenarios of every reproduced case, by metrics key."""
    coop = load_scenario("paper-b-cooperative")
    cases = {
        "independent": load_scenario("paper-b-independent"),
        "cooperative": coop,
        "cooperative_miss": load_scenario("paper-b-cooperative-miss"),
        "cooperative_sdre": coop.with_controller("sdre"),
        "cooperative_miss_same_weight": with_overrides(
            load_scenario("paper-b-cooperative-miss"),
            {"controller.miss_weight_scale": coop.controller.c**2},
        ),
        "cooperative_closed_chain": with_overrides(coop, {"plant.mode": "closed"}),
        "cooperative_independent_policy": with_overrides(
            coop, {"controller.policy": "independent"}
        ),
        "cooperative_object_space": with_overrides(
            coop,
            {"plant.mode": "closed", "controller.type": "sdre", "controller.policy": "object"},
        ),
        "cooperative_closed_chain_mass_only": with_overrides(
            coop, {"plant.mode": "closed", "uncertainty.gamma0": MASS_ONLY_GAMMA0}
        ),
        "cooperative_object_space_mass_only": with_overrides(
            coop,
            {
                "plant.mode": "closed",
                "controller.type": "sdre",
                "controller.policy": "object",
                "uncertainty.gamma0": MASS_ONLY_GAMMA0,
            },
        ),
    }
    if quick:
        cases = {
            k: with_overrides(v, {"sim.t_final": 1.0})
            for k, v in cases.items()
            if k in ("independent", "cooperative", "cooperative_miss")
        }
    return cases


def case_metrics(res: SimulationResult, sc, wall: float) -> dict[str, Any]:
    """The ``metrics.json`` entry of one case (schema in ``docs/paper_b.md``)."""
    gm = res.group_metrics()
    entry: dict[str, Any] = {}
    for arm in ("left", "right"):
        sl = res.input_groups[arm]
        lo, hi = res.input_lower[:, sl], res.input_upper[:, sl]
        ua, uc = res.input_applied[:, sl], res.input_commanded[:, sl]
        tol = 1e-9 * np.maximum(1.0, np.abs(hi))
        entry[arm] = {
            "max_error_m": gm[arm]["max_error_m"],
            "rms_error_m": gm[arm]["rms_error_m"],
            "max_input_norm": gm[arm]["max_input_norm"],
            "saturated_fraction": gm[arm]["saturated_fraction"],
            "applied_within_bounds": bool(np.all(ua >= lo - tol) and np.all(ua <= hi + tol)),
            "commanded_within_bounds": bool(np.all(uc >= lo - tol) and np.all(uc <= hi + tol)),
        }
    md = res.metadata
    entry.update(
        controller=md.get("controller"),
        policy=md.get("policy"),
        plant_mode=md.get("plant_mode"),
        payload_kg=md.get("payload_kg"),
        seed=sc.uncertainty.seed if sc.uncertainty.seed is not None else sc.seed,
        status=res.status.value,
        t_final_s=float(res.time[-1]) if res.time.size else 0.0,
        run_time_s=round(wall, 3),
        real_time_factor=round(float(res.time[-1]) / wall, 3)
        if res.time.size and wall > 0
        else None,
    )
    if "constraint_position_m" in res.extras:
        entry["max_constraint_violation_m"] = float(np.nanmax(res.extras["constraint_position_m"]))
    if "theorem_margin" in res.extras:
        entry["theorem_margin_min"] = float(np.nanmin(res.extras["theorem_margin"]))
    return entry


# ----------------------------------------------------------------------------- figures
def _figures(key: str, res: SimulationResult, directory: Path) -> list[str]:
    from cooplift.sim.plots import new_figure, save_figure

    t = res.time
    out = []
    names = ("q1", "q2", "q3")
    fig, axes = new_figure(2, 2, size=(11, 7))
    for col, arm in enumerate(("left", "right")):
        o = 3 * col  # plant state [qL, qR, qdL, qdR]
        for i in range(3):
            axes[0, col].plot(t, res.states[:, o + i], color=f"C{i}", label=names[i])
            axes[0, col].plot(
                t, res.reference_position[:, 3 * col + i], color=f"C{i}", ls="--", lw=0.8
            )
            axes[1, col].plot(t, res.states[:, 6 + o + i], color=f"C{i}", label=f"d{names[i]}")
            axes[1, col].plot(
                t, res.reference_velocity[:, 3 * col + i], color=f"C{i}", ls="--", lw=0.8
            )
        axes[0, col].set_title(f"{arm} arm: joint angles [rad] (dashed: desired)", fontsize=9)
        axes[1, col].set_title(f"{arm} arm: joint rates [rad/s]", fontsize=9)
        axes[1, col].set_xlabel("t [s]")
        for r in (0, 1):
            axes[r, col].grid(True, alpha=0.3)
            axes[r, col].legend(fontsize=7)
    out.append(save_figure(fig, directory / f"{key}_joints.png"))

    fig, axes = new_figure(2, 3, size=(12, 6))
    for k in range(6):
        ax = axes[k // 3, k % 3]
        ax.plot(t, res.input_commanded[:, k], color="0.6", lw=0.7, label="commanded")
        ax.plot(t, res.input_applied[:, k], color="C0", lw=1.0, label="applied")
        ax.plot(t, res.input_lower[:, k], color="C3", ls=":", lw=0.8, label="u_min, u_max")
        ax.plot(t, res.input_upper[:, k], color="C3", ls=":", lw=0.8)
        ax.set_title(res.input_names[k], fontsize=9)
        ax.grid(True, alpha=0.3)
        if k == 0:
            ax.legend(fontsize=7)
    out.append(save_figure(fig, directory / f"{key}_inputs.png"))

    fig, axes = new_figure(1, 3, size=(14, 4.5))
    ax = axes[0, 0]
    for gi, arm in enumerate(("left", "right")):
        sl = res.task_groups[arm]
        idx = list(range(4))[sl]
        ax.plot(res.task[:, idx[0]], res.task[:, idx[1]], color=f"C{gi}", label=arm)
        ax.plot(
            res.task_reference[:, idx[0]], res.task_reference[:, idx[1]], color="k", ls="--", lw=0.8
        )
    ax.set_title("end-effector paths (dashed: desired)", fontsize=9)
    ax.tick_params(axis="x", labelrotation=45)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    for arm in ("left", "right"):
        axes[0, 1].plot(t, 1e3 * res.error_norm(arm), label=arm)
        axes[0, 2].plot(t, res.input_norm(arm), label=arm)
    axes[0, 1].set_title("end-effector error norm [mm]", fontsize=9)
    axes[0, 2].set_title("input norm ||u|| [N m]", fontsize=9)
    for ax in axes[0, 1:]:
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    out.append(save_figure(fig, directory / f"{key}_path_errors_norms.png"))
    return [p.name for p in out]


def _comparison_figure(runs: dict[str, SimulationResult], directory: Path) -> str | None:
    from cooplift.sim.plots import new_figure, save_figure

    if "cooperative" not in runs or "cooperative_miss" not in runs:
        return None
    fig, axes = new_figure(2, 2, size=(11, 7))
    for col, arm in enumerate(("left", "right")):
        for key, lab in (("cooperative", "robust SDRE"), ("cooperative_miss", "MiSS")):
            r = runs[key]
            axes[0, col].plot(r.time, 1e3 * r.error_norm(arm), label=lab)
            axes[1, col].plot(r.time, r.input_norm(arm), label=lab)
        axes[0, col].set_title(f"{arm}: error norm [mm]", fontsize=9)
        axes[1, col].set_title(f"{arm}: input norm [N m]", fontsize=9)
        for r_ in (0, 1):
            axes[r_, col].grid(True, alpha=0.3)
            axes[r_, col].legend(fontsize=7)
    return save_figure(fig, directory / "robust_vs_miss.png").name


# ----------------------------------------------------------------------------- robustness
def robustness_study(seeds: list[int], t_final: float | None = None) -> dict[str, Any]:
    """Max end-effector errors of Case 2 over seeds of gamma, for each controller."""
    base = load_scenario("paper-b-cooperative")
    miss = load_scenario("paper-b-cooperative-miss")
    ctrls = {"robust_sdre": base, "miss": miss, "sdre": base.with_controller("sdre")}
    out: dict[str, Any] = {
        "seeds": seeds,
        "bound_m": ROBUSTNESS_BOUND_M,
        "tight_bound_m": ROBUSTNESS_TIGHT_M,
        "controllers": {},
    }
    for name, sc0 in ctrls.items():
        errs, inputs, statuses, per_arm = [], [], [], []
        for s in seeds:
            ov: dict[str, Any] = {"uncertainty.seed": s}
            if t_final is not None:
                ov["sim.t_final"] = t_final
            sc = with_overrides(sc0, ov)
            res = run_or_stop(sc)
            gm = res.group_metrics()
            e = max(gm["left"]["max_error_m"], gm["right"]["max_error_m"])
            errs.append(e if res.status.ok else math.inf)
            per_arm.append(
                [gm[a]["max_error_m"] if res.status.ok else math.inf for a in ("left", "right")]
            )
            inputs.append(max(gm["left"]["max_input_norm"], gm["right"]["max_input_norm"]))
            statuses.append(res.status.value)
        ea = np.asarray(errs)
        out["controllers"][name] = {
            "max_error_m": [float(v) if math.isfinite(v) else None for v in ea],
            "max_error_left_right_m": per_arm,
            "max_input_norm": inputs,
            "status": statuses,
            "fraction_below_bound": float(np.mean(ea < ROBUSTNESS_BOUND_M)),
            "fraction_below_tight_bound": float(np.mean(ea < ROBUSTNESS_TIGHT_M)),
            "median_max_error_m": float(np.median(ea)),
            "worst_max_error_m": float(np.max(ea)) if np.all(np.isfinite(ea)) else None,
        }
    c = out["controllers"]
    if seeds:
        rob_arms = np.asarray(c["robust_sdre"]["max_error_left_right_m"])
        for other in ("miss", "sdre"):
            oth = np.asarray(c[other]["max_error_left_right_m"])
            out[f"fraction_robust_below_{other}_both_arms"] = float(
                np.mean(np.all(rob_arms < oth, axis=1))
            )
    return out


# ----------------------------------------------------------------------------- report
def _mm(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{1e3 * v:.2f}"


def _checks(m: dict[str, Any]) -> list[tuple[str, bool | None, str]]:
    out: list[tuple[str, bool | None, str]] = []

    def have(*keys: str) -> bool:
        return all(k in m for k in keys)

    if have("independent", "cooperative"):
        for arm in ("left", "right"):
            a, b = m["cooperative"][arm]["max_error_m"], m["independent"][arm]["max_error_m"]
            out.append(
                (
                    f"cooperative error < independent error ({arm})",
                    a < b,
                    f"{_mm(a)} mm vs {_mm(b)} mm",
                )
            )
    if have("cooperative", "cooperative_miss"):
        for arm in ("left", "right"):
            a, b = m["cooperative"][arm]["max_error_m"], m["cooperative_miss"][arm]["max_error_m"]
            out.append(
                (f"robust SDRE error < MiSS error ({arm})", a < b, f"{_mm(a)} mm vs {_mm(b)} mm")
            )
            ua = m["cooperative"][arm]["max_input_norm"]
            ub = m["cooperative_miss"][arm]["max_input_norm"]
            out.append(
                (
                    f"robust SDRE max input norm <= MiSS's ({arm})",
                    ua <= ub,
                    f"{ua:.2f} vs {ub:.2f} N m",
                )
            )
    for key, e in m.items():
        if isinstance(e, dict) and "left" in e:
            ok = e["left"]["applied_within_bounds"] and e["right"]["applied_within_bounds"]
            cmd = e["left"]["commanded_within_bounds"] and e["right"]["commanded_within_bounds"]
            detail = "commands inside too" if cmd else "some commands were clipped"
            out.append((f"{key}: every applied torque inside its bound", ok, detail))
    return out


def _report(
    m: dict[str, Any], figures: dict[str, list[str]], rob: dict[str, Any] | None, quick: bool
) -> str:
    L: list[str] = []
    L.append("# Paper B reproduction: robust SDRE for two cooperating 3-DoF arms\n")
    if quick:
        L.append(
            "**Quick mode**: 1 s runs and 3 seeds. The numbers below are a smoke test, "
            "not comparable to the paper's 5 s runs.\n"
        )
    L.append(
        "Generated by `cooplift reproduce paper-b`. Models, parameters and their sources: "
        "`docs/paper_b.md` and SPEC §5-§9. Every case is a built-in scenario "
        "(`cooplift scenarios show paper-b-cooperative`).\n"
    )
    L.append("## Ours beside the paper\n")
    L.append(
        "| case | arm | max‖e‖ ours [mm] | max‖e‖ paper [mm] | max‖u‖ ours [N m] | "
        "max‖u‖ paper [N m] | saturated fraction | run time [s] |"
    )
    L.append("|---|---|---|---|---|---|---|---|")
    for key in m:
        e = m[key]
        if not (isinstance(e, dict) and "left" in e):
            continue
        for arm in ("left", "right"):
            p = PAPER.get(key, {}).get(arm, {})
            pe = p.get("max_error_m")
            pe_s = _mm(pe) if pe is not None else "-"
            if "table2_max_error_m" in p:
                pe_s += f" (Table 2: {_mm(p['table2_max_error_m'])})"
            pu = p.get("max_input_norm")
            L.append(
                f"| {key} | {arm} | {_mm(e[arm]['max_error_m'])} | {pe_s} | "
                f"{e[arm]['max_input_norm']:.2f} | {'-' if pu is None else f'{pu:.2f}'} | "
                f"{e[arm]['saturated_fraction']:.3f} | {e['run_time_s']:.1f} |"
            )
    L.append("")
    L.append("## The paper's claims as orderings (same seed, same parameters)\n")
    for name, ok, detail in _checks(m):
        mark = "held" if ok else "**did not hold**"
        L.append(f"- {name}: {mark} ({detail})")
    L.append("")
    L.append("## Differences, one by one\n")
    L.extend(_differences(m))
    if rob is not None:
        L.append("\n## Robustness beyond the paper\n")
        L.append(
            f"Case 2 over {len(rob['seeds'])} seeds of gamma = diag(rand(6)) gamma0 (one draw "
            "per arm), controllers built on the nominal model. Fraction of runs whose max "
            "end-effector error (worse arm) stays below the bound:\n"
        )
        b1, b2 = 1e3 * rob["bound_m"], 1e3 * rob["tight_bound_m"]
        L.append(
            f"| controller | below {b1:.0f} mm | below {b2:.0f} mm | "
            "median max error [mm] | worst [mm] |"
        )
        L.append("|---|---|---|---|---|")
        for name, c in rob["controllers"].items():
            L.append(
                f"| {name} | {c['fraction_below_bound']:.2f} | "
                f"{c['fraction_below_tight_bound']:.2f} | {_mm(c['median_max_error_m'])} | "
                f"{_mm(c['worst_max_error_m'])} |"
            )
        L.append("")
        for other in ("miss", "sdre"):
            key = f"fraction_robust_below_{other}_both_arms"
            if key in rob:
                L.append(
                    f"- Seeds on which the robust SDRE's max error is below {other}'s for "
                    f"both arms: {rob[key]:.2f}."
                )
        L.append("")
    L.append("## Calibrations\n")
    L.append(calibration_note(m, m.get("weight_sweep_m")))
    L.append("\n## Figures\n")
    for key, figs in figures.items():
        L.append(f"- {key}: " + ", ".join(f"[{f}]({f})" for f in figs))
    return "\n".join(L) + "\n"


CALIBRATION_NOTE = """\
The paper's arm and motor data (its reference [12]) are not available; SPEC §6 gives
placeholders. With them (link inertias m l^2/12, so the third joint sees 0.013 kg m^2), the
auxiliary-system weight a^2 M (a = 15, alpha = 0.5) puts about 1e5 on the joint rates and the
robust SDRE's closed loop has poles far above 1 kHz: a 1 kHz zero-order-hold controller is
unstable (discrete spectral radius {spec_radius} at the start pose, left/right arm, with SPEC's
p = 4; the SPEC-default runs end saturated all the time or diverged). We kept every design
value of the paper (a = 15, b = 30, c = 5, alpha = 0.5, the shapes of Qhat and Rhat, Rhat's
exponent q = -2) and calibrated:

1. link centroidal inertias (1.0, 0.5, 0.2) kg m^2 for both arms (a link plus its reflected
   motor inertia; SPEC: uniform bars) and viscous friction (0.1, 0.1, 0.05) N m s/rad (SPEC:
   0.5, 0.4, 0.2). With these the discrete spectral radius at the start pose is
   {calibrated_radius} with SPEC's p = 4. Chosen for 1 kHz stability, not to match any
   reported number.
2. the weight exponent p of Qhat = 5 x 10^p blkdiag(I3, 0): p = 1 (SPEC proposes p = 4 and
   says to tune p towards the paper's few-mm errors). In the Case 2 run (seed 0), p = 4, 3,
   2, 1 give robust-SDRE max errors of {p_sweep} mm
   (left/right); p = 1 is the integer exponent closest, in ratio, to Table 2's {table2} mm.
   The same Qhat, Rhat serve every case and controller (MiSS uses Qhat itself, SPEC §7).

Masses, lengths, motors, the path and the object are SPEC's values. The input norms
({norms} N m against the paper's {paper_norms}) are set by gravity and the load, so they are
not calibrated."""

#: the exponents p of Qhat = 5 x 10^p blkdiag(I3, 0) the calibration note compares
WEIGHT_EXPONENTS = (4, 3, 2, 1)


def weight_sweep(sc: Any, exponents: tuple[int, ...] = WEIGHT_EXPONENTS) -> dict[str, Any]:
    """Max end-effector error per arm [m] of ``sc`` (Case 2) with q = 5 x 10^p, per ``p``."""
    out: dict[str, Any] = {}
    for p in exponents:
        q = 5.0 * 10.0**p
        res = run_or_stop(with_overrides(sc, {"controller.left.q": q, "controller.right.q": q}))
        gm = res.group_metrics()
        out[str(p)] = {a: gm[a]["max_error_m"] for a in ("left", "right")}
    return out


def spectral_radii(sc: Any) -> dict[str, float]:
    """Spectral radius of each arm's sampled closed loop at the start pose of ``sc``.

    The nominal arm's SDC model at the start state (``PlanarArm.sdc``), held over
    ``sim.dt_control`` by a zero-order hold (``Phi = e^(A dt)``, ``Gamma =
    int_0^dt e^(A s) ds B``), closed by the controller's applied gain
    (``gains(x0)``, e.g. the robust SDRE's ``Rhat^-1 B' K``): the radius of
    ``Phi - Gamma K``.  Above 1 the 1 kHz loop is unstable at the start.
    """
    import scipy.linalg as sla

    from cooplift.errors import ConfigError

    prep = sc.prepare()
    ctrl = prep.controller
    if not (hasattr(ctrl, "gains") and hasattr(ctrl, "arms")):
        raise ConfigError(
            "controller.type", "a per-arm gain law (robust_sdre or sdre)", type(ctrl).__name__
        )
    x = np.asarray(prep.x0, float)
    n = len(ctrl.arms)
    dt = float(prep.settings.dt_control)
    out = {}
    for k, (arm, K) in enumerate(zip(ctrl.arms, ctrl.gains(x), strict=True)):
        A, B = arm.sdc(x[3 * k : 3 * k + 3], x[3 * n + 3 * k : 3 * n + 3 * k + 3])
        aug = np.zeros((9, 9))
        aug[:6, :6], aug[:6, 6:] = A, B
        E = sla.expm(aug * dt)
        closed = E[:6, :6] - E[:6, 6:] @ np.asarray(K, float)
        out[("left", "right")[k] if n == 2 else f"arm{k}"] = float(
            np.max(np.abs(np.linalg.eigvals(closed)))
        )
    return out


def calibration_radii(sc: Any) -> dict[str, dict[str, float]]:
    """:func:`spectral_radii` of Case 2 at SPEC's ``p = 4``: ``"spec"`` with SPEC's
    placeholder inertias (uniform bars) and viscous friction (the ``ArmParams``
    defaults), ``"calibrated"`` with ``sc``'s arms."""
    from cooplift.plants.arm import ArmParams

    q = 5.0 * 10.0**4
    p4 = with_overrides(sc, {"controller.left.q": q, "controller.right.q": q})
    spec = ArmParams()
    value = {
        f: None if getattr(spec, f) is None else list(getattr(spec, f))
        for f in ("inertias", "viscous")
    }
    arms = {
        f"{side}_arm.{f}": value[f] for side in ("left", "right") for f in ("inertias", "viscous")
    }
    return {"spec": spectral_radii(with_overrides(p4, arms)), "calibrated": spectral_radii(p4)}


def calibration_note(m: dict[str, Any], sweep: dict[str, Any] | None) -> str:
    """:data:`CALIBRATION_NOTE` with this run's weight sweep and input norms."""

    def pair(d: dict[str, float]) -> str:
        return f"{_mm(d['left'])}/{_mm(d['right'])}"

    paper = PAPER["cooperative"]
    coop = m.get("cooperative")
    radii = m.get("spectral_radius")

    def radius(key: str, fmt: str) -> str:
        if not radii:
            return "(not computed)"
        return "/".join(format(radii[key][a], fmt) for a in sorted(radii[key]))

    return CALIBRATION_NOTE.format(
        spec_radius=radius("spec", ".0f"),
        calibrated_radius=radius("calibrated", ".2f"),
        p_sweep=", ".join(pair(sweep[str(p)]) for p in WEIGHT_EXPONENTS) if sweep else "(not run)",
        table2=pair({a: paper[a]["table2_max_error_m"] for a in ("left", "right")}),
        norms="-"
        if coop is None
        else "/".join(f"{coop[a]['max_input_norm']:.0f}" for a in ("left", "right")),
        paper_norms="/".join(f"{paper[a]['max_input_norm']:.0f}" for a in ("left", "right")),
    )


def _differences(m: dict[str, Any]) -> list[str]:
    why = {
        "independent": "the paper's 67/43 mm come from its own arm data, which we do not have; "
        "our calibrated placeholder arms carry the point masses with {smaller} errors",
        "cooperative": "compared with Table 2 (3.7/3.5 mm; the text's 37/35 mm is ten times "
        "larger, SPEC §9 ambiguity 3); p was calibrated towards this magnitude (one integer "
        "exponent, not a fit)",
        "cooperative_miss": "MiSS's gains of [19] are unknown (SPEC [P] K_sigma, Phi); it uses "
        "Qhat, a position weight c^2 = 25 times smaller than the robust design's",
    }
    out = []
    for key in ("independent", "cooperative", "cooperative_miss"):
        if key not in m:
            continue
        for arm in ("left", "right"):
            ours = m[key][arm]["max_error_m"]
            p = PAPER[key][arm]
            ref = p.get("table2_max_error_m", p["max_error_m"])
            ratio = ours / ref if ref else math.nan
            text = why[key].format(smaller="smaller" if ratio < 1 else "larger")
            out.append(
                f"- {key}, {arm}: {_mm(ours)} mm against {_mm(ref)} mm "
                f"({ratio:.2g} times the paper's): {text}."
            )
        pu = [PAPER[key][a].get("max_input_norm") for a in ("left", "right")]
        if pu[0] is not None:
            ou = [m[key][a]["max_input_norm"] for a in ("left", "right")]
            out.append(
                f"- {key}, input norms: {ou[0]:.1f}/{ou[1]:.1f} N m against "
                f"{pu[0]:.2f}/{pu[1]:.2f}: the norm is set by gravity and the load on "
                "SPEC's placeholder masses, not by the feedback."
            )
    extra = {
        "cooperative_sdre": "the nominal SDRE with Q = c^2 Qhat (no H, M): what the auxiliary "
        "system adds to the certainty-equivalent design",
        "cooperative_miss_same_weight": "MiSS with the robust design's position weight "
        "c^2 Qhat instead of Qhat: separates the effect of the weights from that of the laws",
        "cooperative_closed_chain": "Case 2 on the exact closed chain (SPEC mode C) instead of "
        "the load-sharing model; with length uncertainty the true chain cannot match both "
        "arms' nominal targets, so the arms fight through the object",
        "cooperative_independent_policy": "Case 2 with one Riccati equation per arm: the same "
        "gains as the overall policy (block-diagonal model), {same}",
        "cooperative_object_space": "cooplift's own policy (object pose as the state, six "
        "torques as inputs, redundancy resolved by R) on the closed chain, nominal SDRE",
        "cooperative_closed_chain_mass_only": "the closed chain with the mass part of gamma0 "
        "only (lengths exact): the grasp no longer contradicts the nominal joint targets",
        "cooperative_object_space_mass_only": "the object-space policy with the mass part of "
        "gamma0 only",
    }
    for key, text in extra.items():
        if key in m:
            e = m[key]
            if "{same}" in text:
                ref = m.get("cooperative")
                same = ref is not None and all(
                    abs(e[a]["max_error_m"] - ref[a]["max_error_m"]) <= 1e-9
                    for a in ("left", "right")
                )
                text = text.format(
                    same="hence the same run" if same else "yet a different run (a defect)"
                )
            line = (
                f"- {key}: {text}. Max errors {_mm(e['left']['max_error_m'])}/"
                f"{_mm(e['right']['max_error_m'])} mm, max input norms "
                f"{e['left']['max_input_norm']:.1f}/{e['right']['max_input_norm']:.1f} N m"
            )
            if "max_constraint_violation_m" in e and e.get("plant_mode") == "closed":
                line += f", grasp constraint kept to {e['max_constraint_violation_m']:.1e} m"
            out.append(line + ".")
    out.extend(_findings(m))
    if "cooperative" in m and "cooperative_miss" in m:
        for arm in ("left", "right"):
            r_ours = (
                m["cooperative_miss"][arm]["max_error_m"] / m["cooperative"][arm]["max_error_m"]
            )
            r_pap = (
                PAPER["cooperative_miss"][arm]["max_error_m"]
                / PAPER["cooperative"][arm]["table2_max_error_m"]
            )
            u_ours = (
                m["cooperative_miss"][arm]["max_input_norm"]
                / m["cooperative"][arm]["max_input_norm"]
            )
            out.append(
                f"- MiSS/robust ratios, {arm}: error {r_ours:.2f} (paper {r_pap:.2f}), "
                f"input norm {u_ours:.3f} (paper about 1.027)."
            )
    return out


def robust_vs_nominal_sentence(robust: tuple[float, float], nominal: tuple[float, float]) -> str:
    """Finding on the robust SDRE against the nominal SDRE with the same weight (max errors [m])."""
    (rl, rr), (nl, nr) = robust, nominal
    head = (
        f"- Finding: the robust SDRE's errors ({_mm(rl)}/{_mm(rr)} mm) are "
        f"{{}} than the nominal SDRE's with the same Q = c^2 Qhat ({_mm(nl)}/{_mm(nr)} mm)"
    )
    if rl < nl and rr < nr:
        return head.format("smaller") + (
            ": on this model the auxiliary-system terms H + a^2 M, which weight the joint "
            "rates, buy accuracy."
        )
    if rl > nl and rr > nr:
        return head.format("larger") + (
            ": on this model the auxiliary-system terms H + a^2 M, which weight the joint "
            "rates, cost accuracy."
        )
    return head.format("neither smaller nor larger on both arms") + (
        ": on this model the auxiliary-system terms H + a^2 M do not change the accuracy "
        "consistently."
    )


def miss_weight_sentence(
    miss: tuple[float, float], miss_same_weight: tuple[float, float], robust: tuple[float, float]
) -> str:
    """How much of the MiSS-versus-robust error gap the larger position weight explains."""
    ml, mr = miss
    wl, wr = miss_same_weight
    gap = max(ml, mr) - max(robust)
    by_weight = max(ml, mr) - max(wl, wr)
    head = (
        f"- Finding: MiSS with Qhat gives {_mm(ml)}/{_mm(mr)} mm, "
        f"with c^2 Qhat {_mm(wl)}/{_mm(wr)} mm"
    )
    if gap <= 0:
        return head + (
            "; MiSS is not less accurate than the robust SDRE here, so there is no gap to explain."
        )
    share = by_weight / gap
    if share > 0.5:
        return head + (
            f"; most ({min(share, 1.0):.0%}) of the robust-versus-MiSS gap in the worst arm's "
            "error comes from the 25 times larger position weight of the robust design "
            "(SPEC §7 gives MiSS Qhat), not from the auxiliary system."
        )
    return head + (
        f"; the 25 times larger position weight of the robust design explains only "
        f"{max(share, 0.0):.0%} of the robust-versus-MiSS gap in the worst arm's error: "
        "most of it comes from elsewhere (the auxiliary system or the switching law)."
    )


def closed_chain_sentence(
    full: tuple[float, float], mass_only: tuple[float, float], saturated: float
) -> str:
    """Whether length uncertainty hurts on the exact closed chain (max errors [m])."""
    (cl, cr), (ol, orr) = full, mass_only
    nums = (
        f"{_mm(cl)}/{_mm(cr)} mm with up to {saturated:.0%} of samples saturated, against "
        f"{_mm(ol)}/{_mm(orr)} mm with mass uncertainty only"
    )
    if max(cl, cr) > 1.5 * max(ol, orr):
        return (
            f"- Finding: on the exact closed chain the length uncertainty is what hurts: {nums}. "
            "Nominal joint targets of two arms whose true lengths differ cannot both be met "
            "on a rigid grasp, so the joint-space controllers squeeze the object; the "
            "load-sharing model (mode P) cannot show this."
        )
    return (
        f"- Finding: on the exact closed chain the length uncertainty adds little: {nums} "
        "(less than 1.5 times the worst arm's error)."
    )


def _findings(m: dict[str, Any]) -> list[str]:
    """Comparisons that go beyond the paper's claims, each sentence chosen from the numbers."""
    out: list[str] = []

    def pair(key: str) -> tuple[float, float]:
        return m[key]["left"]["max_error_m"], m[key]["right"]["max_error_m"]

    if "cooperative" in m and "cooperative_sdre" in m:
        out.append(robust_vs_nominal_sentence(pair("cooperative"), pair("cooperative_sdre")))
    if "cooperative_miss" in m and "cooperative_miss_same_weight" in m and "cooperative" in m:
        out.append(
            miss_weight_sentence(
                pair("cooperative_miss"), pair("cooperative_miss_same_weight"), pair("cooperative")
            )
        )
    if "cooperative_closed_chain" in m and "cooperative_closed_chain_mass_only" in m:
        sat = max(m["cooperative_closed_chain"][a]["saturated_fraction"] for a in ("left", "right"))
        out.append(
            closed_chain_sentence(
                pair("cooperative_closed_chain"), pair("cooperative_closed_chain_mass_only"), sat
            )
        )
    return out


def reproduce(
    out_dir: Path,
    quick: bool = False,
    *,
    t_final: float | None = None,
    seeds: list[int] | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Run Paper B's cases and write figures, ``metrics.json`` and ``report.md`` under ``out_dir``.

    Parameters
    ----------
    out_dir
        Output directory (created).
    quick
        1 s runs of the three paper cases and a 3-seed robustness study.
    t_final
        Override the duration of every run (tests) [s].
    seeds
        Override the seeds of the robustness study (``[]`` skips it).
    figures
        Write the PNG figures (tests switch them off).

    Returns
    -------
    dict
        The content of ``metrics.json``.
    """
    from cooplift.sim.outdir import atomic_directory, check_output_directory

    out_dir = Path(out_dir)
    check_output_directory(out_dir)
    metrics: dict[str, Any] = {}
    figs: dict[str, list[str]] = {}
    runs: dict[str, SimulationResult] = {}
    scs = {}
    for key, sc in case_scenarios(quick).items():
        if t_final is not None:
            sc = with_overrides(sc, {"sim.t_final": t_final})
        scs[key] = sc
        t0 = time.perf_counter()
        res = run_or_stop(sc)
        wall = time.perf_counter() - t0
        runs[key] = res
        metrics[key] = case_metrics(res, sc, wall)
    if seeds is None:
        seeds = list(range(3)) if quick else list(range(50))
    rob = None
    if seeds:
        rob = robustness_study(
            seeds, t_final=t_final if t_final is not None else (1.0 if quick else None)
        )
        metrics["robustness"] = rob
    # the calibration note's weight exponents, on this run's Case 2 scenario
    metrics["weight_sweep_m"] = weight_sweep(scs["cooperative"]) if "cooperative" in scs else None
    if "cooperative" in scs:
        metrics["spectral_radius"] = calibration_radii(scs["cooperative"])
    # after the path: a hold phase (cooplift_studies.paper_b_hold); not with a t_final override
    hold = _hold.hold_study(quick) if t_final is None else None
    if hold is not None:
        metrics["hold"] = hold
    metrics["checks"] = [{"claim": c, "held": ok, "detail": d} for c, ok, d in _checks(metrics)]
    with atomic_directory(out_dir, kind="reproduce") as tmp:
        if figures:
            for key, res in runs.items():
                figs[key] = _figures(key, res, tmp)
            cmp = _comparison_figure(runs, tmp)
            if cmp:
                figs["comparison"] = [cmp]
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float) + "\n")
        (tmp / "report.md").write_text(_report(metrics, figs, rob, quick) + _hold.hold_report(hold))
        from cooplift.report.html import write_report

        key = next(iter(runs))
        write_report(tmp, replay=(runs[key], scs[key]), title=f"Paper B reproduction ({key})")
    return metrics
