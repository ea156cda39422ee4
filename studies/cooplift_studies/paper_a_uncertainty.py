"""Paper A's robustness to parameter errors in ``cooplift reproduce paper-a``.

Mass and inertia errors of every body (each vehicle and the payload) drawn
uniformly within ``±MASS_ERROR`` / ``±INERTIA_ERROR`` (plant only; the controllers
keep the nominal values), one draw per seed, on top of the built-ins' ±25 % drag
error.  ROSMC and the nominal SDRE fly the same draws (paired seeds) on the
point-to-point and spiral paths.  The measure is the post-transient error (from
``t = 5 s`` on).  Keys of ``metrics.json["uncertainty"]`` are documented in
docs/paper_a.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cooplift_studies._runs import run_or_stop

__all__ = [
    "INERTIA_ERROR",
    "MASS_ERROR",
    "PATHS",
    "SEEDS",
    "uncertainty_checks",
    "uncertainty_figure",
    "uncertainty_report",
    "uncertainty_study",
]

#: relative half-widths of the uniform mass and inertia errors (our study; Paper A gives no level)
MASS_ERROR = 0.3
INERTIA_ERROR = 0.3
#: Ground height of the study's runs [m].  The carry paths start at rest at z = 0, where the
#: built-in scenarios' ground is; with +-30 % mass error a team sags up to about 0.15 m in
#: its first second (measured: ``min_height_m``), which would end the run as ground contact
#: before the post-transient window.  The study lowers the ground by 1 m so that the error
#: after 5 s is measured, and reports the sag itself per seed.
GROUND_Z_M = -1.0
#: seeds per (path, law): full run and --quick
SEEDS = {"full": 50, "quick": 10}
#: path key -> built-in scenario
PATHS = {"point_to_point": "paper-a-point-to-point", "spiral": "paper-a-spiral"}
LAWS = ("rosmc", "sdre")
#: --quick shortens the runs (s); the full study keeps the built-ins' durations
QUICK_T_FINAL = 12.0


def _summary(v: list[float | None]) -> dict[str, float | int | None]:
    a = np.array([x for x in v if x is not None], dtype=float)
    if a.size == 0:
        return {"n": 0, "median": None, "mean": None, "p90": None, "max": None, "min": None}
    return {
        "n": int(a.size),
        "median": float(np.median(a)),
        "mean": float(np.mean(a)),
        "p90": float(np.percentile(a, 90)),
        "max": float(np.max(a)),
        "min": float(np.min(a)),
    }


def uncertainty_study(
    quick: bool = False, log: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run the study; return the ``uncertainty`` entry of ``metrics.json``."""
    from cooplift.scenarios import load_scenario, with_overrides

    n_seeds = SEEDS["quick" if quick else "full"]
    t0 = time.perf_counter()
    out: dict[str, Any] = {
        "mass_error": MASS_ERROR,
        "inertia_error": INERTIA_ERROR,
        "seeds": list(range(n_seeds)),
        "measure": "position error of the payload centre from t = 5 s on",
        "ground_z_m": GROUND_Z_M,
        "paths": {},
    }
    for path, name in PATHS.items():
        entry: dict[str, Any] = {"scenario": name}
        base = load_scenario(name)
        for law in LAWS:
            per: dict[str, list[Any]] = {
                "max_position_error_after_5s_m": [],
                "rms_position_error_after_5s_m": [],
                "status": [],
                "rotor_saturated_fraction": [],
                "team_mass_error": [],
                "min_height_m": [],
            }
            for seed in range(n_seeds):
                ov: dict[str, Any] = {
                    "uncertainty.mass": MASS_ERROR,
                    "uncertainty.inertia": INERTIA_ERROR,
                    "seed": seed,
                    "controller.type": law,
                    "requirements.ground_z": GROUND_Z_M,
                }
                if quick:
                    ov["sim.t_final"] = QUICK_T_FINAL
                sc = with_overrides(base, ov)
                res = run_or_stop(sc)
                m = res.extra_metrics
                ok = res.status.ok
                per["max_position_error_after_5s_m"].append(
                    m.get("max_position_error_after_5s_m") if ok else None
                )
                per["rms_position_error_after_5s_m"].append(
                    m.get("rms_position_error_after_5s_m") if ok else None
                )
                per["status"].append(res.status.value)
                z = res.task[:, res.task_names.index("z [m]")]
                per["min_height_m"].append(float(np.min(z)))
                per["rotor_saturated_fraction"].append(m.get("rotor_saturated_fraction"))
                true_mass = sc.prepare().plant.params.mass
                per["team_mass_error"].append(true_mass / sc.team_params().mass - 1.0)
            entry[law] = {
                "per_seed": per,
                "summary_max_after_5s_m": _summary(per["max_position_error_after_5s_m"]),
                "summary_rms_after_5s_m": _summary(per["rms_position_error_after_5s_m"]),
                "failed_runs": int(sum(s != "completed" for s in per["status"])),
            }
            if log is not None:
                med = entry[law]["summary_max_after_5s_m"]["median"]
                log(f"uncertainty {path} {law}: {n_seeds} seeds, median max after 5 s {med}")
        a = entry["rosmc"]["per_seed"]["max_position_error_after_5s_m"]
        b = entry["sdre"]["per_seed"]["max_position_error_after_5s_m"]
        pairs = [(x, y) for x, y in zip(a, b) if x is not None and y is not None]
        entry["rosmc_lower_fraction"] = float(np.mean([x < y for x, y in pairs])) if pairs else None
        out["paths"][path] = entry
    out["t_final_s"] = QUICK_T_FINAL if quick else None
    out["run_time_s"] = round(time.perf_counter() - t0, 1)
    return out


def uncertainty_checks(u: dict[str, Any] | None) -> list[dict[str, str]]:
    """The claim "robust to parameter errors" against the study."""
    if not u:
        return []
    out = []
    for path, e in u["paths"].items():
        r, s = e["rosmc"]["summary_max_after_5s_m"], e["sdre"]["summary_max_after_5s_m"]
        frac = e["rosmc_lower_fraction"]
        if r["median"] is None or s["median"] is None:
            continue
        ok = r["median"] < s["median"] and r["p90"] < s["p90"]
        out.append(
            {
                "claim": f"robust to parameter errors ({path}, ±{MASS_ERROR:.0%} mass and "
                f"±{INERTIA_ERROR:.0%} inertia, {len(u['seeds'])} seeds): ROSMC below SDRE",
                "measured": f"max error after 5 s, median {r['median'] * 1e3:.1f} vs "
                f"{s['median'] * 1e3:.1f} mm, 90th percentile {r['p90'] * 1e3:.1f} vs "
                f"{s['p90'] * 1e3:.1f} mm; ROSMC lower in {frac:.0%} of the seeds; failed runs "
                f"{e['rosmc']['failed_runs']} / {e['sdre']['failed_runs']}",
                "verdict": "yes" if ok else "no",
            }
        )
    return out


def _lowest(u: dict[str, Any]) -> float:
    zs = [
        z
        for e in u["paths"].values()
        for law in LAWS
        for z in e[law]["per_seed"].get("min_height_m", [])
        if z is not None
    ]
    return min(zs) if zs else float("nan")


def uncertainty_report(u: dict[str, Any] | None) -> str:
    """Markdown section of the report."""
    if not u:
        return ""
    lines = [
        "\n## Parameter errors (ROSMC against SDRE)\n\n",
        f"Every body's mass within ±{MASS_ERROR:.0%} and inertia within ±{INERTIA_ERROR:.0%} "
        f"(uniform, seeds 0–{len(u['seeds']) - 1}, plant only), plus the built-ins' ±25 % "
        "drag error; the same draws for both laws.  Post-transient error (from 5 s on), mm"
        + (f"; runs shortened to {u['t_final_s']:g} s (--quick)" if u.get("t_final_s") else "")
        + f".  Study time {u['run_time_s']} s.  The paths start at rest at z = 0; the "
        f"runs put the ground at z = {u.get('ground_z_m', GROUND_Z_M):g} m, because a team "
        f"with a mass error sags below its start (down to {_lowest(u) * 1e3:.0f} mm) in its "
        "first second, which with the ground at z = 0 ends the run as ground contact.\n\n",
        "| path | law | median max | 90 % max | worst max | median RMS | failed | "
        "ROSMC lower |\n|---|---|---|---|---|---|---|---|\n",
    ]
    for path, e in u["paths"].items():
        for law in LAWS:
            sm, sr = e[law]["summary_max_after_5s_m"], e[law]["summary_rms_after_5s_m"]

            def mm(v):
                return "n/a" if v is None else f"{v * 1e3:.1f}"

            lines.append(
                f"| {path} | {law} | {mm(sm['median'])} | {mm(sm['p90'])} | {mm(sm['max'])} | "
                f"{mm(sr['median'])} | {e[law]['failed_runs']} | "
                + (f"{e['rosmc_lower_fraction']:.0%}" if law == "rosmc" else "")
                + " |\n"
            )
    lines.append(
        "\nThe nominal SDRE has no integral action, so the steady offsets the errors cause "
        "(thrust from the wrong mass, a centre of mass away from where the allocation "
        "assumes it) stay; the ROSMC's integral surface accumulates them and its reaching "
        "term works them off.  The lower panels of `paper_a_uncertainty.png` show that the "
        "SDRE's error is not set by the team's mass error alone.\n"
    )
    return "".join(lines)


def uncertainty_figure(u: dict[str, Any], path: Path) -> str:
    """Distributions of the post-transient max error per law and path, and the error
    against the team's mass error."""
    from cooplift_studies.paper_a import _fig, _save

    paths = list(u["paths"])
    fig, ax = _fig(2, len(paths), (5.5 * len(paths), 8))
    for j, p in enumerate(paths):
        e = u["paths"][p]
        data = [
            [1e3 * v for v in e[law]["per_seed"]["max_position_error_after_5s_m"] if v is not None]
            for law in LAWS
        ]
        ax[0, j].boxplot(data, tick_labels=[law.upper() for law in LAWS])
        for k, d in enumerate(data):
            ax[0, j].scatter(np.full(len(d), k + 1.15), d, s=6, alpha=0.5)
        ax[0, j].set_ylabel("max error after 5 s [mm]")
        ax[0, j].set_title(f"{p}: {len(u['seeds'])} seeds, ±30 % mass and inertia")
        for law in LAWS:
            per = e[law]["per_seed"]
            xs = [
                100 * dm
                for dm, v in zip(per["team_mass_error"], per["max_position_error_after_5s_m"])
                if v is not None
            ]
            ys = [1e3 * v for v in per["max_position_error_after_5s_m"] if v is not None]
            ax[1, j].scatter(xs, ys, s=8, label=law.upper())
        ax[1, j].set_xlabel("team mass error [%]")
        ax[1, j].set_ylabel("max error after 5 s [mm]")
        ax[1, j].legend(fontsize=7)
    return _save(fig, path)
