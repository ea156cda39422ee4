"""Standard figures of a :class:`~cooplift.sim.SimulationResult`, written as PNG files.

Uses :class:`matplotlib.figure.Figure` directly (no pyplot state, no display
needed), so it is safe in worker processes and headless CI.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from cooplift.sim.result import SimulationResult

from cooplift.sim.result import publish

__all__ = ["new_figure", "plot_result", "save_figure"]


def new_figure(rows: int = 1, cols: int = 1, *, size: tuple[float, float] = (8.0, 5.0)):
    """A fresh figure and its axes array (``squeeze=False``)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def save_figure(fig: Figure, path: Path, *, dpi: int = 110) -> Path:
    """Save ``fig`` to ``path`` atomically (temporary file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi)
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _mark_status(ax, res: SimulationResult) -> None:
    if res.partial and np.isfinite(res.status_time):
        ax.axvline(res.status_time, color="red", lw=1, ls="--")
        ax.text(res.status_time, ax.get_ylim()[1], f" {res.status.value}", color="red",
                va="top", fontsize=8)  # fmt: skip


def plot_result(res: SimulationResult, directory: Path, *, prefix: str = "") -> list[Path]:
    """Write the standard figures of a run into ``directory``.

    Figures: ``states.png`` (each position-like state against its reference,
    and the rates), ``inputs.png`` (commanded and applied input with the
    actuator envelope), ``path.png`` (task-space path against the desired
    one), ``errors.png`` (task error norm per group) and ``input_norms.png``.
    """
    directory = Path(directory)
    t = res.time
    out: list[Path] = []
    nq = res.reference_position.shape[1]
    n = res.states.shape[1]

    # states against references
    fig, axes = new_figure(2, 1, size=(9, 6))
    ax_p, ax_v = axes[0, 0], axes[1, 0]
    colours = [f"C{i % 10}" for i in range(max(nq, 1))]
    for i in range(min(nq, n)):
        ax_p.plot(t, res.states[:, i], color=colours[i], label=res.state_names[i])
        ax_p.plot(t, res.reference_position[:, i], color=colours[i], ls="--", lw=0.8)
        if nq + i < n:
            ax_v.plot(t, res.states[:, nq + i], color=colours[i], label=res.state_names[nq + i])
            ax_v.plot(t, res.reference_velocity[:, i], color=colours[i], ls="--", lw=0.8)
    ax_p.set_ylabel("position (solid) / reference (dashed)")
    ax_v.set_ylabel("rate (solid) / reference (dashed)")
    ax_v.set_xlabel("t [s]")
    for ax in (ax_p, ax_v):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="best")
        _mark_status(ax, res)
    out.append(save_figure(fig, directory / f"{prefix}states.png"))

    # inputs with envelope
    m = res.input_applied.shape[1]
    cols = min(m, 3)
    rows = int(np.ceil(m / cols)) if m else 1
    fig, axes = new_figure(rows, cols, size=(3.4 * cols, 2.4 * rows + 0.6))
    for i in range(m):
        ax = axes[i // cols, i % cols]
        ax.plot(t, res.input_commanded[:, i], color="0.6", lw=0.8, label="commanded")
        ax.plot(t, res.input_applied[:, i], color="C0", lw=1.0, label="applied")
        lo, hi = res.input_lower[:, i], res.input_upper[:, i]
        if np.all(np.isfinite(lo)):
            ax.plot(t, lo, color="C3", lw=0.8, ls=":", label="envelope")
        if np.all(np.isfinite(hi)):
            ax.plot(t, hi, color="C3", lw=0.8, ls=":")
        ax.set_title(res.input_names[i], fontsize=9)
        ax.grid(True, alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7)
    for j in range(m, rows * cols):
        axes[j // cols, j % cols].set_visible(False)
    out.append(save_figure(fig, directory / f"{prefix}inputs.png"))

    # task-space path per group (first two coordinates of each group)
    if res.task.shape[1] >= 2:
        fig, axes = new_figure(1, 1, size=(6, 6))
        ax = axes[0, 0]
        for gi, (name, sl) in enumerate(res.task_groups.items()):
            idx = list(range(res.task.shape[1]))[sl]
            if len(idx) < 2:
                continue
            ax.plot(res.task[:, idx[0]], res.task[:, idx[1]], color=f"C{gi}", label=f"{name}")
            ax.plot(res.task_reference[:, idx[0]], res.task_reference[:, idx[1]],
                    color=f"C{gi}", ls="--", lw=0.8, label=f"{name} desired")  # fmt: skip
        ax.set_xlabel(res.task_names[0])
        ax.set_ylabel(res.task_names[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        out.append(save_figure(fig, directory / f"{prefix}path.png"))

    # error norms
    fig, axes = new_figure(1, 1, size=(8, 4))
    ax = axes[0, 0]
    for name in res.task_groups:
        ax.plot(t, 1e3 * res.error_norm(name), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("task error norm [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _mark_status(ax, res)
    out.append(save_figure(fig, directory / f"{prefix}errors.png"))

    # input norms
    fig, axes = new_figure(1, 1, size=(8, 4))
    ax = axes[0, 0]
    for name in res.input_groups:
        ax.plot(t, res.input_norm(name), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("applied input norm")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    out.append(save_figure(fig, directory / f"{prefix}input_norms.png"))
    return out
