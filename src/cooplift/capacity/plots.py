"""Figure of a DLCC search: the margin of each constraint against payload mass."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from cooplift.capacity.search import CapacityResult

__all__ = ["plot_margins"]

#: Margins below this are drawn at this value (a diverged run's error margin is huge).
FLOOR = -1.0


def plot_margins(result: CapacityResult, path: Path, *, title: str = "") -> Path:
    """Write ``path`` (PNG): each constraint's margin at every evaluated mass.

    Margins are normalised (1 = far from the limit, 0 = on it, < 0 violated)
    and clipped below at -1; the capacity and the bracket above it are marked.
    C3 (the run's exit status) is drawn as crosses at the masses where a run
    stopped early.
    """
    from cooplift.sim.plots import new_figure, save_figure

    series: dict[str, list[tuple[float, float]]] = defaultdict(list)
    stopped: list[tuple[float, str]] = []
    for ev in result.evaluations:
        for m in ev.margins:
            if m.name == "status":
                if m.violated:
                    stopped.append((ev.mass_kg, m.label))
                continue
            if math.isfinite(m.value):
                series[m.name].append((ev.mass_kg, max(m.value, FLOOR)))
    fig, axes = new_figure(size=(9, 5))
    ax = axes[0, 0]
    for i, (name, pts) in enumerate(sorted(series.items())):
        pts.sort()
        x, y = np.array(pts).T
        ls = "--" if name.startswith("error_bound") else "-"
        ax.plot(x, y, ls=ls, marker=".", color=f"C{i % 10}", label=name)
    for j, (mass, label) in enumerate(stopped):
        ax.plot(
            [mass],
            [FLOOR],
            "x",
            color="red",
            ms=9,
            label=f"run stopped: {label}" if not j else None,
        )
    ax.axhline(0.0, color="k", lw=0.8)
    if result.capacity_kg is not None:
        ax.axvline(
            result.capacity_kg,
            color="black",
            ls="-.",
            lw=1.2,
            label=f"capacity {result.capacity_kg:.3f} kg",
        )
    if result.upper_kg is not None:
        hi = max(ev.mass_kg for ev in result.evaluations)
        ax.axvspan(result.upper_kg, max(hi, result.upper_kg), color="red", alpha=0.07)
    ax.set_xlabel("payload mass [kg]")
    ax.set_ylabel("normalised margin (< 0: violated)")
    ax.set_ylim(FLOOR - 0.08, 1.05)
    sub = f"binding: {result.binding_constraint}"
    if result.binding_time_s is not None:
        sub += f" at t = {result.binding_time_s:.3f} s"
    ax.set_title(f"{title}\n{sub}" if title else sub, fontsize=10)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return save_figure(fig, Path(path))
