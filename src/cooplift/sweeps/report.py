"""Summaries and figures of a sweep store (what ``cooplift sweep report`` prints and draws)."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SweepSummary", "empirical_capacity", "group_rows", "summarize", "write_plots"]

QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)


def _quantiles(values: Sequence[float | None]) -> dict[str, float | None]:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    names = ("min", "p5", "median", "p95", "max")
    if v.size == 0:
        return dict.fromkeys(names)
    return {n: float(np.quantile(v, q)) for n, q in zip(names, QUANTILES)}


def empirical_capacity(rows: Sequence[dict[str, Any]], flag: str = "feasible") -> float | None:
    """The largest payload such that every case at that payload and below has ``flag`` set.

    Over a sweep of uncertainty seeds this is a robust capacity estimate: the
    heaviest payload carried in *every* sampled case.  ``None`` when the
    lightest payload already fails in some case (or no row has a payload).
    """
    by_mass: dict[float, list[bool]] = defaultdict(list)
    for r in rows:
        m = r.get("payload_kg")
        if m is not None:
            by_mass[float(m)].append(bool(r.get(flag)))
    best = None
    for m in sorted(by_mass):
        if not all(by_mass[m]):
            break
        best = m
    return best


def group_rows(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Rows by controller, sorted by label.

    The label is the controller type (``robust_sdre``), with its policy
    (``robust_sdre / independent``) when the sweep runs one type under
    several policies.
    """
    policies: dict[str, set[str]] = defaultdict(set)
    for r in rows:
        policies[str(r.get("controller"))].add(str(r.get("policy") or ""))
    by: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        c = str(r.get("controller"))
        label = f"{c} / {r.get('policy')}" if len(policies[c]) > 1 else c
        by[label].append(r)
    return dict(sorted(by.items()))


@dataclass
class SweepSummary:
    """Counts, pass rate and distributions of a set of case rows."""

    planned: int
    stored: int
    error_bound: float
    statuses: dict[str, int]
    pass_rate: float | None
    feasible_rate: float | None
    max_error_m: dict[str, float | None]
    max_input_norm: dict[str, float | None]
    by_controller: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(self.__dict__)


def summarize(rows: Sequence[dict[str, Any]], *, planned: int, error_bound: float) -> SweepSummary:
    """Summary of stored case rows.

    ``pass_rate`` is the fraction of cases that completed with every task error
    within ``error_bound``; ``feasible_rate`` also requires every commanded
    input inside its envelope (the DLCC constraints C1-C3).
    """
    statuses: dict[str, int] = defaultdict(int)
    for r in rows:
        statuses[str(r["status"])] += 1
    n = len(rows)

    def rate(rs: Sequence[dict[str, Any]], key: str) -> float | None:
        return (sum(int(r[key]) for r in rs) / len(rs)) if rs else None

    completed = [r for r in rows if r.get("status") == "completed"]
    per = {}
    for c, rs in group_rows(rows).items():
        done = [r for r in rs if r.get("status") == "completed"]
        q = _quantiles([r["max_error_m"] for r in done])
        per[c] = {
            "cases": len(rs),
            "pass_rate": rate(rs, "passed"),
            "feasible_rate": rate(rs, "feasible"),
            "median_max_error_m": q["median"],
            "max_error_m": q,
            "rms_error_m": _quantiles([r["rms_error_m"] for r in done]),
            "capacity_kg": empirical_capacity(rs),
        }
    return SweepSummary(
        planned=planned,
        stored=n,
        error_bound=error_bound,
        statuses=dict(sorted(statuses.items())),
        pass_rate=rate(rows, "passed"),
        feasible_rate=rate(rows, "feasible"),
        # distributions over completed runs only: a run cut short has a truncated maximum
        max_error_m=_quantiles([r["max_error_m"] for r in completed]),
        max_input_norm=_quantiles([r["max_input_norm"] for r in completed]),
        by_controller=per,
    )


def write_plots(
    rows: Sequence[dict[str, Any]], directory: Path, *, error_bound: float, title: str = ""
) -> list[Path]:
    """The error distributions per controller, histograms, and capacity against controller.

    Files: ``error_by_controller.png`` (per controller: the max and RMS task
    error of every completed case as a box of its 5-95 % range with the cases
    drawn over it, and the empirical distribution function of the max error,
    with E_max), ``max_error_hist.png``, ``input_norm_hist.png`` and, when
    the payload varies, ``capacity_by_controller.png`` (fraction of feasible
    cases against payload per controller, and the empirical capacity of each).
    """
    from cooplift.sim.plots import new_figure, save_figure

    directory = Path(directory)
    out: list[Path] = []
    by = group_rows(rows)
    out.append(_error_by_controller(by, directory, error_bound=error_bound, title=title))

    for key, fname, xlabel, scale, line in (
        ("max_error_m", "max_error_hist.png", "max task error [mm]", 1e3, error_bound * 1e3),
        ("max_input_norm", "input_norm_hist.png", "max input norm", 1.0, None),
    ):
        fig, axes = new_figure(size=(7, 4))
        ax = axes[0, 0]
        allv = [r[key] * scale for r in rows if r[key] is not None and math.isfinite(r[key])]
        if allv:
            lo, hi = min(allv), max(allv)
            bins = np.linspace(lo, hi if hi > lo else lo + 1.0, 21)
            for c, rs in sorted(by.items()):
                v = [r[key] * scale for r in rs if r[key] is not None and math.isfinite(r[key])]
                ax.hist(v, bins=bins, alpha=0.6, label=f"{c} ({len(v)})")
            if line is not None:
                ax.axvline(line, color="k", ls="--", lw=1, label=f"E_max = {line:g} mm")
            ax.legend(fontsize=8)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("cases")
        ax.set_title(title)
        out.append(save_figure(fig, directory / fname))

    masses = {r.get("payload_kg") for r in rows if r.get("payload_kg") is not None}
    if len(masses) > 1:
        fig, axes = new_figure(1, 2, size=(11, 4))
        ax, bx = axes[0, 0], axes[0, 1]
        names, caps = [], []
        for c, rs in sorted(by.items()):
            grp: dict[float, list[int]] = defaultdict(list)
            for r in rs:
                if r.get("payload_kg") is not None:
                    grp[float(r["payload_kg"])].append(int(r["feasible"]))
            ms = sorted(grp)
            ax.plot(ms, [np.mean(grp[m]) for m in ms], marker="o", label=c)
            names.append(c)
            caps.append(empirical_capacity(rs) or 0.0)
        ax.set_xlabel("payload [kg]")
        ax.set_ylabel("fraction of cases feasible (C1-C3)")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=8)
        bx.bar(names, caps, color=[f"C{i}" for i in range(len(names))])
        bx.set_ylabel("empirical capacity [kg]\n(feasible in every case up to it)")
        bx.set_title(title)
        out.append(save_figure(fig, directory / "capacity_by_controller.png"))
    return out


def _finite_mm(rs: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    v = [r[key] for r in rs if r.get("status") == "completed" and r.get(key) is not None]
    return np.array([x * 1e3 for x in v if math.isfinite(x)], dtype=float)


def _log_if_wide(ax: Any, data: Sequence[np.ndarray], axis: str) -> None:
    """A log axis when the errors span more than a factor of 5 (one law far from the others)."""
    v = np.concatenate([d for d in data if d.size]) if any(d.size for d in data) else np.array([])
    v = v[v > 0]
    if v.size and v.max() > 5 * v.min():
        from matplotlib.ticker import FuncFormatter

        (ax.set_yscale if axis == "y" else ax.set_xscale)("log")
        target = ax.yaxis if axis == "y" else ax.xaxis
        target.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        # minor ticks: label 2, 3 and 5 of each decade only (the others crowd the axis)
        lead = lambda x: f"{x:.0e}"[0]  # noqa: E731
        target.set_minor_formatter(FuncFormatter(lambda x, _: f"{x:g}" if lead(x) in "235" else ""))


def _error_by_controller(
    by: dict[str, list[dict[str, Any]]], directory: Path, *, error_bound: float, title: str
) -> Path:
    from cooplift.sim.plots import new_figure, save_figure

    fig, axes = new_figure(1, 3, size=(15, 4.8))
    names = list(by)
    rng = np.random.default_rng(0)  # jitter of the drawn cases only
    for ax, key, label in (
        (axes[0, 0], "max_error_m", "max task error [mm]"),
        (axes[0, 1], "rms_error_m", "RMS task error [mm]"),
    ):
        data = [_finite_mm(by[c], key) for c in names]
        pos = [i + 1 for i, d in enumerate(data) if d.size]
        if pos:
            ax.boxplot(
                [d for d in data if d.size],
                positions=pos,
                whis=(5, 95),
                showfliers=False,
                widths=0.5,
            )
        for i, d in enumerate(data):
            if d.size:
                x = i + 1 + rng.uniform(-0.18, 0.18, d.size)
                ax.plot(x, d, ".", ms=2, alpha=0.35, color=f"C{i}")
        if key == "max_error_m" and math.isfinite(error_bound):
            ax.axhline(
                error_bound * 1e3,
                color="k",
                ls="--",
                lw=1,
                label=f"E_max = {error_bound * 1e3:g} mm",
            )
            ax.legend(fontsize=8, loc="upper left")
        _log_if_wide(ax, data, "y")
        ax.set_xticks(range(1, len(names) + 1))
        ax.set_xticklabels(
            [f"{c.replace(' / ', chr(10))}\n({len(by[c])} cases)" for c in names], fontsize=8
        )
        ax.set_ylabel(label)
        ax.set_title("box: quartiles, whiskers: 5-95 %, line: median; dots: cases", fontsize=9)
    cx = axes[0, 2]
    for i, c in enumerate(names):
        d = np.sort(_finite_mm(by[c], "max_error_m"))
        if d.size:
            cx.step(
                d,
                np.arange(1, d.size + 1) / d.size,
                where="post",
                color=f"C{i}",
                ls=("-", "--", ":", "-.")[i % 4],  # equal distributions stay visible
                label=c,
            )
    if math.isfinite(error_bound):
        cx.axvline(
            error_bound * 1e3, color="k", ls="--", lw=1, label=f"E_max = {error_bound * 1e3:g} mm"
        )
    _log_if_wide(cx, [_finite_mm(by[c], "max_error_m") for c in names], "x")
    cx.set_xlabel("max task error [mm]")
    cx.set_ylabel("fraction of completed cases below")
    cx.set_ylim(0, 1.02)
    cx.legend(fontsize=8)
    cx.set_title(title or "error distribution per controller")
    return save_figure(fig, directory / "error_by_controller.png")


def params_of(row: dict[str, Any]) -> dict[str, Any]:
    """The axis values of a stored row."""
    return json.loads(row["params"])
