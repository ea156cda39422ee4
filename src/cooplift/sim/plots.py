"""Standard figures of a :class:`~cooplift.sim.SimulationResult`, written as PNG files.

Uses :class:`matplotlib.figure.Figure` directly (no pyplot state, no display
needed), so it is safe in worker processes and headless CI.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from matplotlib.figure import Figure

    from cooplift.sim.result import SimulationResult

from cooplift.sim.result import publish

__all__ = [
    "MAX_PLOT_POINTS",
    "Margins",
    "PendingFigures",
    "begin_plot_result",
    "begin_plot_run",
    "build_figures",
    "decimate",
    "fixed_figure",
    "new_figure",
    "plot_result",
    "plot_run",
    "save_figure",
    "state_pairs",
    "write_png",
]

#: :func:`plot_run` thins a run's series to at most about this many points per line.
MAX_PLOT_POINTS = 20_000

#: The resolution figures are written at (dots per inch, :func:`save_figure`'s default).
DPI = 110


def new_figure(rows: int = 1, cols: int = 1, *, size: tuple[float, float] = (8.0, 5.0)):
    """A fresh figure and its axes array (``squeeze=False``)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


@dataclass(frozen=True)
class Margins:
    """A fixed figure layout, in inches: the space around and between the axes.

    The standard figures of a run are laid out with these, not by a layout
    engine: matplotlib's constrained layout measures every tick label and
    title of every axes on each draw, about half of the drawing time of a
    run's figures (``bench/bench_answer.py``).  The margins hold the tick
    labels, axis labels, panel titles and the figure's title at their default
    sizes (``tests/sim/test_plots.py`` checks that nothing is cut off or
    overlaps a neighbouring panel).
    """

    left: float = 0.95
    right: float = 0.25
    bottom: float = 0.55
    top: float = 0.45
    between_rows: float = 0.35
    between_cols: float = 0.3

    def apply(self, fig: Figure, rows: int, cols: int) -> None:
        """Place ``fig``'s grid of ``rows`` x ``cols`` axes with these margins."""
        width, height = fig.get_size_inches()
        inner_w = width - self.left - self.right
        inner_h = height - self.bottom - self.top
        axes_w = (inner_w - (cols - 1) * self.between_cols) / cols
        axes_h = (inner_h - (rows - 1) * self.between_rows) / rows
        if axes_w <= 0 or axes_h <= 0:
            raise ValueError(f"a {width} x {height} in figure has no room for {rows} x {cols} axes")
        fig.subplots_adjust(
            left=self.left / width,
            right=1.0 - self.right / width,
            bottom=self.bottom / height,
            top=1.0 - self.top / height,
            wspace=self.between_cols / axes_w,
            hspace=self.between_rows / axes_h,
        )


def fixed_figure(
    rows: int = 1, cols: int = 1, *, size: tuple[float, float], margins: Margins = Margins()
):
    """A fresh figure and its axes array (``squeeze=False``), laid out by ``margins``.

    Unlike :func:`new_figure`, no layout engine runs when it is drawn.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=size)
    margins.apply(fig, rows, cols)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def save_figure(fig: Figure, path: Path, *, dpi: int = DPI) -> Path:
    """Save ``fig`` to ``path`` atomically (temporary file, then rename).

    A PNG with matplotlib's default ``savefig.*`` settings is drawn once, with
    the figure's layout engine run inside that draw (as an on-screen canvas
    does): ``Figure.savefig`` draws a figure that has a layout engine twice,
    once without rendering to lay it out, which is about a quarter of its CPU
    time here.  It is written by :func:`write_png`: the pixels, resolution and
    ``Software`` text are ``savefig``'s (checked by a test), the compression is
    lighter.  Other formats, or ``savefig.*`` rcParams changed from their defaults, go
    through ``savefig``.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        if path.suffix.lower() == ".png" and _default_savefig():
            _draw_png_once(fig, tmp, dpi)
        else:
            fig.savefig(tmp, dpi=dpi)
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


#: ``savefig.*`` settings under which :func:`_draw_png_once` equals ``savefig``.
_SAVEFIG_DEFAULTS = {
    "savefig.bbox": (None, "standard"),
    "savefig.facecolor": ("auto",),
    "savefig.edgecolor": ("auto",),
    "savefig.transparent": (False,),
    "savefig.orientation": ("portrait",),
}


def _default_savefig() -> bool:
    import matplotlib as mpl

    return all(mpl.rcParams[k] in ok for k, ok in _SAVEFIG_DEFAULTS.items())  # type: ignore[index]


def _draw_png_once(fig: Figure, filename, dpi: float) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    old_dpi = fig.dpi
    fig.set_dpi(dpi)
    try:
        with _gc_paused():
            canvas = FigureCanvasAgg(fig)
            canvas.draw()  # runs the layout engine, then renders
            write_png(filename, np.asarray(canvas.buffer_rgba()), dpi=fig.dpi)
    finally:
        fig.set_dpi(old_dpi)


@contextlib.contextmanager
def _gc_paused() -> Iterator[None]:
    """No cyclic garbage collection within the block (restored after it).

    Building and drawing a figure makes thousands of small artists and
    transforms; each allocation burst starts a collection that walks every
    object of the process (NumPy, SciPy, numba, pydantic: about 10^5 objects),
    a few percent of the drawing time here.  The figure's own cycles are
    collected by the next collection after the block.
    """
    import gc

    if not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


#: zlib level of :func:`write_png` (3: for the standard figures, files about 13 % larger
#: than Pillow's, in a third of its CPU time).
PNG_LEVEL = 3

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    import zlib

    return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")


def write_png(target, rgba: np.ndarray, *, dpi: float) -> None:
    """Write an ``(h, w, 4)`` ``uint8`` RGBA image as a PNG file (a path or a binary file).

    The pixels are those matplotlib's ``savefig`` writes (a test decodes both),
    with its resolution (``pHYs``) and its ``Software`` text, but the rows are
    stored unfiltered and compressed at :data:`PNG_LEVEL`: Pillow's encoder,
    which ``savefig`` uses, chooses a filter per row and compresses at level 6,
    about three times the CPU time for files about 13 % smaller here.
    """
    import zlib

    import matplotlib as mpl

    rgba = np.asarray(rgba)
    if rgba.dtype != np.uint8 or rgba.ndim != 3 or rgba.shape[2] != 4:
        raise ValueError(f"write_png: expected an (h, w, 4) uint8 image, got {rgba.shape}")
    h, w, _ = rgba.shape
    rows = np.empty((h, 1 + 4 * w), np.uint8)
    rows[:, 0] = 0  # filter type 0 (None) on every row
    rows[:, 1:] = rgba.reshape(h, 4 * w)
    per_metre = int(dpi / 0.0254 + 0.5)
    software = f"Matplotlib version{mpl.__version__}, https://matplotlib.org/"
    data = b"".join(
        [
            _PNG_SIGNATURE,
            _png_chunk(
                b"IHDR", w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([8, 6, 0, 0, 0])
            ),
            _png_chunk(b"pHYs", per_metre.to_bytes(4, "big") * 2 + b"\x01"),
            _png_chunk(b"tEXt", b"Software\x00" + software.encode("latin-1")),
            _png_chunk(b"IDAT", zlib.compress(rows.data, PNG_LEVEL)),
            _png_chunk(b"IEND", b""),
        ]
    )
    if hasattr(target, "write"):
        target.write(data)
    else:
        Path(target).write_bytes(data)


def decimate(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples of the line ``(t, y)`` that a plot ``columns`` pixels wide shows.

    ``t`` increasing.  The samples are cut into ``columns`` runs of equal count
    and of each run the first, the last, the smallest and the largest are
    kept, in order (the M4 aggregation of Jugel et al., "M4: a
    visualization-oriented time series data aggregation", PVLDB 7(10), 2014).
    When the runs are the pixel columns of the plot, the line drawn through
    them covers the same pixels as the line through all samples (a test draws
    both); :func:`_line` takes twice the axes' width, so that runs that do not
    fall on column boundaries differ by less than a pixel.  A line with at most
    ``4 * columns`` samples, or with a non-finite value (a gap the plot
    shows), is returned as it is.
    """
    n = int(y.shape[0])
    if columns < 1 or n <= 4 * columns or not np.all(np.isfinite(y)):
        return t, y
    per = -(-n // columns)
    runs = -(-n // per)
    block: np.ndarray = np.empty(runs * per)
    block[:n] = y
    block[n:] = y[-1]
    block = block.reshape(runs, per)
    start = np.arange(runs) * per
    keep = np.concatenate(
        [start, start + np.argmin(block, axis=1), start + np.argmax(block, axis=1), start + per - 1]
    )
    keep = np.unique(np.minimum(keep, n - 1))
    return t[keep], y[keep]


def _columns(ax) -> int:
    """An upper bound of the axes' width in pixels at :data:`DPI` (its subplot box)."""
    return max(1, int(np.ceil(ax.get_position().width * ax.figure.get_figwidth() * DPI)))


def _line(ax, t, y, **kwargs):
    """``ax.plot(t, y, **kwargs)`` of the samples the axes' pixels show (:func:`decimate`)."""
    td, yd = decimate(np.asarray(t), np.asarray(y), 2 * _columns(ax))
    return ax.plot(td, yd, **kwargs)


@functools.cache
def _legend_class():
    """matplotlib's ``Legend``, with its "best" place searched once per draw."""
    from matplotlib.legend import Legend

    class OnceBestLegend(Legend):
        """A legend whose ``loc="best"`` search runs once per draw, not twice.

        ``Legend.draw`` asks for the legend's place for its frame and again for
        its contents, and each ask with ``loc="best"`` tests every candidate
        place against every vertex of every line: the two searches were about
        a third of the states figure's drawing time (profiled).  Within one draw
        nothing the search reads changes, so the second ask gets the first
        answer (a test draws the figures with matplotlib's own legend: the same
        pixels).
        """

        _best: dict | None = None

        def draw(self, renderer):
            self._best = {}
            try:
                super().draw(renderer)
            finally:
                self._best = None

        def _find_best_position(self, width, height, renderer, *args, **kwargs):
            memo = self._best
            if memo is None or args or kwargs:
                return super()._find_best_position(width, height, renderer, *args, **kwargs)
            key = (width, height, id(renderer))
            if key not in memo:
                memo[key] = super()._find_best_position(width, height, renderer)
            return memo[key]

    return OnceBestLegend


def _legend(ax, **kwargs):
    """``ax.legend(**kwargs)``, its "best" place searched once per draw (:func:`_legend_class`)."""
    legend = ax.legend(**kwargs)
    legend.__class__ = _legend_class()
    return legend


def _mark_status(ax, res: SimulationResult) -> None:
    if res.partial and np.isfinite(res.status_time):
        ax.axvline(res.status_time, color="red", lw=1, ls="--")
        ax.text(
            res.status_time,
            ax.get_ylim()[1],
            f" {res.status.value}",
            color="red",
            va="top",
            fontsize=8,
        )


_UNIT = re.compile(r"\s*\[([^\]]*)\]\s*$")


def _unit(name: str) -> str:
    m = _UNIT.search(name)
    return m.group(1) if m else ""


def _bare(name: str) -> str:
    """``"q0.dx [m/s]"`` -> ``"dx"``; ``"left q1 [rad]"`` -> ``"left q1"``."""
    base = _UNIT.sub("", name).strip()
    return base.rsplit(".", 1)[-1]


def _units_label(what: str, names: list[str]) -> str:
    units = sorted({u for u in (_unit(n) for n in names) if u})
    return f"{what} [{', '.join(units)}]" if units else what


#: Pose references (x, y, z, psi) per vehicle: the state names that match each coordinate.
_POSE = ("x", "y", "z", "psi")


def state_pairs(
    res: SimulationResult,
) -> tuple[list[tuple[int | None, int]], list[tuple[int | None, int]]]:
    """Which state each reference component belongs to: ``(positions, rates)``.

    Each list holds ``(state index or None, reference index)``.  Arms have states
    ``[q, qdot]`` with ``q`` the reference; teams track poses ``(x, y, z, psi)``
    per vehicle, matched by state name (``x``/``vx``/``dx`` ...); a reference
    component without a matching state (the team's yaw, held as a quaternion)
    gets ``None``.
    """
    n = res.states.shape[1]
    nq = res.reference_position.shape[1]
    if n == 2 * nq:
        return [(i, i) for i in range(nq)], [(nq + i, i) for i in range(nq)]
    pos: list[tuple[int | None, int]] = []
    vel: list[tuple[int | None, int]] = []
    if nq % 4 == 0:
        names = [_UNIT.sub("", s).strip() for s in res.state_names]
        k_veh = nq // 4
        for i in range(nq):
            k, c = divmod(i, 4)
            pre = f"q{k}." if k_veh > 1 else ""
            coord = _POSE[c]

            def find(cands: tuple[str, ...], pre=pre) -> int | None:
                for cand in cands:
                    for j, nm in enumerate(names):
                        if nm == pre + cand or (not pre and nm == cand):
                            return j
                return None

            pos.append((find((coord,)), i))
            vel.append((find(("v" + coord, "d" + coord)), i))
        return pos, vel
    return [(None, i) for i in range(nq)], [(None, i) for i in range(nq)]


def _ref_name(res: SimulationResult, i: int) -> str:
    nq = res.reference_position.shape[1]
    if res.states.shape[1] != 2 * nq and nq % 4 == 0:
        k, c = divmod(i, 4)
        return (f"q{k}." if nq > 4 else "") + _POSE[c]
    return f"component {i}"


def _title(fig, res: SimulationResult, what: str) -> None:
    name = res.metadata.get("scenario") or res.metadata.get("kind") or "run"
    ctrl = res.metadata.get("controller")
    extra = f" ({ctrl})" if ctrl else ""
    status = "" if res.status.ok else f", {res.status.value}"
    fig.suptitle(f"{name}{extra}: {what}{status}", fontsize=11)


#: The layouts of the standard figures (inches; :class:`Margins`).
_STATES = Margins(left=1.1, between_rows=0.45)
_INPUTS = Margins(left=0.85, top=0.65, between_rows=0.6, between_cols=0.55)
_ONE = Margins()
_PATH = Margins(left=0.9, top=0.45)
_PATH_3D = Margins(left=0.2, right=0.35, bottom=0.2, top=0.4)


@dataclass(frozen=True)
class _Grid:
    """The empty frame of a standard figure: its size [in], grid of axes and margins.

    It follows from a result's names and shapes alone, so the frame of a run
    announced as its loop starts (:data:`cooplift.sim.period.FRAME_LISTENERS`)
    gives it before any sample exists (:func:`_lay_out`).  ``panels``: the axes
    that are drawn (the first ones; the rest are hidden).
    """

    rows: int
    cols: int
    size: tuple[float, float]
    margins: Margins
    panels: int


def _states_layout(res: SimulationResult):
    """The states figure's grid, its (state, reference) pairs and the other states."""
    pos, vel = state_pairs(res)
    paired = {j for j, _ in pos + vel if j is not None}
    others = [j for j in range(res.states.shape[1]) if j not in paired]
    rows = 2 + (1 if others else 0)
    return _Grid(rows, 1, (9.0, 3.0 * rows), _STATES, rows), pos, vel, others


def _inputs_grid(res: SimulationResult) -> _Grid:
    m = res.input_applied.shape[1]
    cols = min(m, 3)
    rows = int(np.ceil(m / cols)) if m else 1
    return _Grid(rows, cols, (3.4 * cols, 2.4 * rows + 0.8), _INPUTS, m)


_ONE_GRID = _Grid(1, 1, (8.0, 4.0), _ONE, 1)

#: The grid of each standard figure drawn on a fixed grid (the path figure is not).
_GRIDS: dict[str, Callable[[SimulationResult], _Grid]] = {
    "states": lambda res: _states_layout(res)[0],
    "inputs": _inputs_grid,
    "errors": lambda res: _ONE_GRID,
    "input_norms": lambda res: _ONE_GRID,
}

#: Ticks made ahead on each drawn axes by :func:`_lay_out` (x, y): about the fewest the
#: standard figures of the built-in scenarios draw (7-11 on x, 5-11 on y); more are made
#: as the draw needs them, and one made but not drawn costs about a millisecond.
_TICKS_AHEAD = (7, 6)

#: Empty figures made ahead by :func:`_lay_out`, by grid; :func:`_figure` takes them.
_LAID_OUT: dict[_Grid, list[tuple[Figure, np.ndarray]]] = {}


def _figure(grid: _Grid):
    """A figure and its axes for ``grid``: one :func:`_lay_out` made, else a new one."""
    made = _LAID_OUT.get(grid)
    if made:
        figure = made.pop()
        if not made:
            del _LAID_OUT[grid]
        return figure
    return fixed_figure(grid.rows, grid.cols, size=grid.size, margins=grid.margins)


def _grids(frame: SimulationResult) -> list[_Grid]:
    """The grids of the standard figures of a result with ``frame``'s names and shapes."""
    return [grid(frame) for grid in _GRIDS.values()]


def _lay_out(grids: list[_Grid]) -> None:
    """Make the empty figures of ``grids`` now, for the figures drawn later (:func:`_figure`).

    A figure's axes and their first ticks are a fifth to a third of its
    drawing time (the states and the inputs figure of ``paper-b-cooperative``,
    0.28 -> 0.23 s and 0.32 -> 0.22 s here); the figure process of :func:`prestarted`
    makes them while the run's loop goes on.  The figures drawn on them have
    the pixels of figures made afresh (a test compares them).  What was made
    before and not used is dropped.
    """
    _LAID_OUT.clear()
    with _gc_paused():
        for grid in grids:
            fig, axes = fixed_figure(grid.rows, grid.cols, size=grid.size, margins=grid.margins)
            for ax in axes.flat[: grid.panels]:
                ax.xaxis.get_major_ticks(_TICKS_AHEAD[0])
                ax.yaxis.get_major_ticks(_TICKS_AHEAD[1])
            _LAID_OUT.setdefault(grid, []).append((fig, axes))


def _plot_states(res: SimulationResult):
    t = res.time
    grid, pos, vel, others = _states_layout(res)
    fig, axes = _figure(grid)
    labels = []
    for ax, pairs, ref, what in (
        (axes[0, 0], pos, res.reference_position, "position"),
        (axes[1, 0], vel, res.reference_velocity, "rate"),
    ):
        names = []
        for c, (j, i) in enumerate(pairs):
            col = f"C{c % 10}"
            if j is not None:
                _line(ax, t, res.states[:, j], color=col, label=res.state_names[j])
                names.append(res.state_names[j])
                lab = None
            else:
                lab = f"{_ref_name(res, i)} reference (no matching state)"
            _line(ax, t, ref[:, i], color=col, ls="--", lw=0.8, label=lab)
        ax.set_ylabel(f"{_units_label(what, names)}\nsolid; reference dashed")
        labels.append(ax)
    if others:
        ax = axes[2, 0]
        for c, j in enumerate(others):
            _line(ax, t, res.states[:, j], color=f"C{c % 10}", label=res.state_names[j])
        ax.set_ylabel(_units_label("other states", [res.state_names[j] for j in others]))
        labels.append(ax)
    labels[-1].set_xlabel("t [s]")
    for ax in labels:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            _legend(ax, fontsize=7, ncol=4, loc="best")
        _mark_status(ax, res)
    _title(fig, res, "states and references")
    return fig


def _plot_path(res: SimulationResult):
    groups = [(name, list(range(res.task.shape[1]))[sl]) for name, sl in res.task_groups.items()]
    groups = [(g, idx) for g, idx in groups if len(idx) >= 2]
    if not groups:
        return None
    three_d = any(len(idx) >= 3 for _, idx in groups)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 6))
    (_PATH_3D if three_d else _PATH).apply(fig, 1, 1)
    ax = fig.add_subplot(projection="3d" if three_d else None)
    for gi, (name, idx) in enumerate(groups):
        cols = idx[:3] if three_d else idx[:2]
        act = [res.task[:, c] for c in cols]
        ref = [res.task_reference[:, c] for c in cols]
        ax.plot(*act, color=f"C{gi}", label=name)
        ax.plot(*ref, color=f"C{gi}", ls="--", lw=0.8, label=f"{name} desired")
    first = groups[0][1]
    ax.set_xlabel(
        f"{_bare(res.task_names[first[0]]).split()[-1]} [{_unit(res.task_names[first[0]])}]"
    )
    ax.set_ylabel(
        f"{_bare(res.task_names[first[1]]).split()[-1]} [{_unit(res.task_names[first[1]])}]"
    )
    if three_d:
        ax.set_zlabel(  # type: ignore[attr-defined]  # a 3-D Axes
            f"{_bare(res.task_names[first[2]]).split()[-1]} [{_unit(res.task_names[first[2]])}]"
        )
    else:
        ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    _legend(ax, fontsize=8)
    _title(fig, res, "task-space path (solid) and desired (dashed)")
    return fig


def _plot_inputs(res: SimulationResult):
    t = res.time
    grid = _inputs_grid(res)
    m, rows, cols = grid.panels, grid.rows, grid.cols
    fig, axes = _figure(grid)
    for i in range(m):
        ax = axes[i // cols, i % cols]
        _line(ax, t, res.input_commanded[:, i], color="0.6", lw=0.8, label="commanded")
        _line(ax, t, res.input_applied[:, i], color="C0", lw=1.0, label="applied")
        lo, hi = res.input_lower[:, i], res.input_upper[:, i]
        if np.all(np.isfinite(lo)):
            _line(ax, t, lo, color="C3", lw=0.8, ls=":", label="envelope")
        if np.all(np.isfinite(hi)):
            _line(ax, t, hi, color="C3", lw=0.8, ls=":")
        # at its default height (y=1): matplotlib's search for a higher place, against the
        # y axis's offset text, measures every tick label of the panel again (a fifth of
        # this figure's time); a test checks that no title meets an offset text
        ax.set_title(_UNIT.sub("", res.input_names[i]).strip(), fontsize=9, y=1.0)
        unit = _unit(res.input_names[i])
        if i % cols == 0:
            ax.set_ylabel(f"input [{unit}]" if unit else "input")
        if i // cols == rows - 1 or i + cols >= m:
            ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        if i == 0:
            _legend(ax, fontsize=7)
    for j in range(m, rows * cols):
        axes[j // cols, j % cols].set_visible(False)
    _title(fig, res, "commanded and applied inputs, actuator envelope")
    return fig


def _plot_errors(res: SimulationResult):
    fig, axes = _figure(_ONE_GRID)
    ax = axes[0, 0]
    for name in res.task_groups:
        _line(ax, res.time, 1e3 * res.error_norm(name), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("task error norm [mm]")
    ax.grid(True, alpha=0.3)
    _legend(ax, fontsize=8)
    _mark_status(ax, res)
    _title(fig, res, "task error norm per group")
    return fig


def _plot_input_norms(res: SimulationResult):
    fig, axes = _figure(_ONE_GRID)
    ax = axes[0, 0]
    for name in res.input_groups:
        _line(ax, res.time, res.input_norm(name), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(_units_label("applied input norm", list(res.input_names)))
    ax.grid(True, alpha=0.3)
    _legend(ax, fontsize=8)
    _title(fig, res, "applied input norm per group")
    return fig


#: The standard figures by file stem, in the order they are written.  A builder
#: returns None when its figure does not apply (no 2-D task group: no path).
_FIGURES: dict[str, Callable[[SimulationResult], Figure | None]] = {
    "states": _plot_states,
    "inputs": _plot_inputs,
    "path": _plot_path,
    "errors": _plot_errors,
    "input_norms": _plot_input_norms,
}


def _cost(res: SimulationResult, key: str) -> float:
    """Rough CPU seconds to draw figure ``key`` on figures laid out ahead (:func:`_lay_out`),
    fitted to measured draws (Paper B, the Paper A spiral, the single arm, ``cable-lift-4``):
    a states row about 0.035 s and 0.005 s a line (the legend's "best" place is searched
    among all of them), an input panel about 0.024 s, a path about 0.06 s (0.09 s in 3-D),
    a one-axes figure about 0.045 s."""
    if key == "states":
        grid, pos, vel, others = _states_layout(res)
        lines = len(pos) + len(vel) + sum(j is not None for j, _ in pos + vel) + len(others)
        return 0.035 * grid.rows + 0.005 * lines
    if key == "inputs":
        return 0.03 + 0.024 * res.input_applied.shape[1]
    if key == "path":
        sizes = [len(range(res.task.shape[1])[sl]) for sl in res.task_groups.values()]
        return 0.09 if any(n >= 3 for n in sizes) else 0.06
    return 0.045


def _order(res: SimulationResult) -> list[str]:
    """The standard figures, the longest to draw first (:func:`_cost`)."""
    return sorted(_FIGURES, key=lambda k: -_cost(res, k))


def build_figures(res: SimulationResult) -> dict[str, Figure]:
    """The standard figures of a run, by file stem (see :func:`plot_result`)."""
    figs = {key: build(res) for key, build in _FIGURES.items()}
    return {key: fig for key, fig in figs.items() if fig is not None}


def _write(res: SimulationResult, directory: Path, prefix: str, keys) -> dict[str, Path]:
    out = {}
    for key in keys:
        with _gc_paused():
            fig = _FIGURES[key](res)
        if fig is not None:
            out[key] = save_figure(fig, directory / f"{prefix}{key}.png")
    return out


def _write_queued(
    res: SimulationResult, directory: Path, prefix: str, keys: list[str], queue: int, first: int
) -> dict[str, Path]:
    """Write figure ``keys[first]`` (none if negative), then each figure whose index the
    pipe ``queue`` gives, a byte at a time, until it is empty: two processes reading
    one queue share the figures as their drawing times turn out, not as estimated."""
    out: dict[str, Path] = {}
    index = first
    while index >= 0 or (got := os.read(queue, 1)):
        out.update(_write(res, directory, prefix, [keys[index if index >= 0 else got[0]]]))
        index = -1
    return out


def plot_run(
    res: SimulationResult,
    directory: str | os.PathLike[str],
    *,
    prefix: str = "",
    workers: int | None = None,
) -> list[Path]:
    """Write the standard figures of a run as PNG files into ``directory``; return their paths.

    The series drawn keep every ``res.log_every``-th sample (what a saved
    result keeps), thinned further to at most about :data:`MAX_PLOT_POINTS`
    points per line; :func:`plot_result` draws them (``workers`` as there).
    """
    return plot_result(_for_plots(res), Path(directory), prefix=prefix, workers=workers)


def _for_plots(res: SimulationResult) -> SimulationResult:
    """``res`` with every ``res.log_every``-th sample, thinned further to at most about
    :data:`MAX_PLOT_POINTS` points per line (what :func:`plot_run` draws), without its
    ``extras``, which no standard figure draws (sent to the figure process, those of
    ``paper-b-cooperative`` were a third of the 3.2 MB)."""
    import dataclasses

    n = int(res.time.size)
    every = max(res.log_every, -(-n // MAX_PLOT_POINTS) if n else 1)
    return dataclasses.replace(res.thinned(every), extras={})


def plot_result(
    res: SimulationResult, directory: Path, *, prefix: str = "", workers: int | None = None
) -> list[Path]:
    """Write the standard figures of a run into ``directory``.

    Figures: ``states.png`` (each state against its matching reference, and
    every other state), ``inputs.png`` (commanded and applied input with the
    actuator envelope), ``path.png`` (task-space path against the desired
    one; 3-D for teams), ``errors.png`` (task error norm per group) and
    ``input_norms.png``.  Every figure has a title and every axis its unit.

    ``workers``: processes drawing them.  ``None`` (default) takes
    ``COOPLIFT_PLOT_WORKERS`` from the environment if set, else draws on two
    cores when it is safe to fork (:func:`cooplift.sim._fork.can_fork`: POSIX,
    two usable CPUs, no other thread running) and a core is free
    (:func:`core_free`), else in this process; ``1``
    always in this process (a machine busy with other work gains nothing from a
    second process: it costs a few percent more CPU in all).  With two, this
    process draws the longest figure and a forked child the next; then each
    takes the next figure left as it finishes one (:func:`_write_queued`).  The
    child writes with the same atomic writes; its exception is raised here.
    The files are the same either way.
    """
    from cooplift.sim import _fork

    directory = Path(directory)
    if workers is not None and workers < 1:
        raise ValueError(f"workers: expected a positive number of processes, got {workers}")
    server = _kept_server() if _PRESTARTED else None  # (None in a forked child)
    if server is not None and workers is None:  # (only started when the default allows it)
        before = _temporaries(directory, prefix)
        try:
            return server.call(_plot_in_server, res, directory.resolve(), prefix)
        except _fork.ServerGone:  # it was killed: draw here instead
            for tmp in _temporaries(directory, prefix) - before:  # what it left half-written
                tmp.unlink(missing_ok=True)
    if workers is None:
        workers = _env_workers()
    if workers is None:
        parallel = _fork.can_fork() and core_free()
    else:
        parallel = workers >= 2 and hasattr(os, "fork")
    if not parallel:
        done = _write(res, directory, prefix, _FIGURES)
    else:
        _import_matplotlib()  # once, before the fork: the child inherits it
        keys = _order(res)  # this process draws the first, the child starts on the second
        queue, fill = os.pipe()
        try:
            os.write(fill, bytes(range(1, len(keys))))
        finally:
            os.close(fill)
        try:
            child = _fork.fork_call(_write_queued, res, directory, prefix, keys, queue, -1)
            try:
                done = _write_queued(res, directory, prefix, keys, queue, 0)
            except KeyboardInterrupt:
                child.cancel()
                raise
            except BaseException:
                child.wait()  # let it finish its atomic writes, then report ours
                raise
            done.update(child.result())
        finally:
            os.close(queue)
    return [done[key] for key in _FIGURES if key in done]


class PendingFigures:
    """Standard figures being written (:func:`begin_plot_result`); :meth:`finish` waits.

    With a figure process started early (:func:`prestarted`), the figures are
    sent to it at once and drawn there while this process goes on (``cooplift
    run`` writes its other files meanwhile); else :meth:`finish` draws them
    with :func:`plot_result` (its ``workers``).
    """

    def __init__(
        self, res: SimulationResult, directory: Path, prefix: str, workers: int | None
    ) -> None:
        from cooplift.sim import _fork

        self._args = (res, Path(directory), prefix, workers)
        self._server = None
        self._before: set[Path] = set()
        server = _kept_server() if _PRESTARTED else None  # (None in a forked child)
        if server is not None and workers is None:  # (only started when the default allows it)
            self._before = _temporaries(Path(directory), prefix)
            try:
                server.send(_plot_in_server, res, Path(directory).resolve(), prefix)
                self._server = server
            except _fork.ServerGone:  # it was killed: drawn here instead, by finish()
                pass

    def finish(self) -> list[Path]:
        """Wait for the figures (or draw them here); their paths, in the standard order.

        A figure that failed raises its exception here (after the other
        process has finished its own atomic writes).
        """
        from cooplift.sim import _fork

        res, directory, prefix, workers = self._args
        server, self._server = self._server, None
        if server is not None:
            try:
                return server.receive()  # type: ignore[no-any-return]
            except _fork.ServerGone:  # it was killed: draw here instead
                for tmp in _temporaries(directory, prefix) - self._before:  # half-written
                    tmp.unlink(missing_ok=True)
        return plot_result(res, directory, prefix=prefix, workers=workers)

    def cancel(self) -> None:
        """Stop figures being drawn elsewhere (their writes clean up after themselves)."""
        server, self._server = self._server, None
        if server is not None:
            server.close(interrupt=True)


def begin_plot_result(
    res: SimulationResult, directory: Path, *, prefix: str = "", workers: int | None = None
) -> PendingFigures:
    """Start :func:`plot_result`; the returned :class:`PendingFigures` finishes it."""
    if workers is not None and workers < 1:
        raise ValueError(f"workers: expected a positive number of processes, got {workers}")
    return PendingFigures(res, directory, prefix, workers)


def begin_plot_run(
    res: SimulationResult, directory: str | os.PathLike[str], *, prefix: str = ""
) -> PendingFigures:
    """Start :func:`plot_run` (the same thinning); the returned :class:`PendingFigures` ends it."""
    return begin_plot_result(_for_plots(res), Path(directory), prefix=prefix)


def core_free() -> bool:
    """Whether a second drawing process would find a core of its own.

    True when the machine's 1-minute load average is below its usable CPUs
    minus one half (about one core idle on average), or where no load average
    is known.  On a busier machine a second process shares a core with this
    one and with the machine's other work: ``bench/bench_answer.py`` measured,
    at a load of 11-13 on 2 cores, the verdict 3.3 s later and the whole
    command longer with the figure process than without.
    """
    from cooplift.sim import _fork

    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return True
    return load < _fork.usable_cpus() - 0.5


def _temporaries(directory: Path, prefix: str) -> set[Path]:
    """Files named like :func:`save_figure`'s temporary files of the standard figures."""
    if not directory.is_dir():
        return set()
    return {t for key in _FIGURES for t in directory.glob(f".{prefix}{key}.*.png")}


def _env_workers() -> int | None:
    """``COOPLIFT_PLOT_WORKERS`` (a positive integer), or None when unset or empty."""
    raw = os.environ.get("COOPLIFT_PLOT_WORKERS", "").strip()
    if not raw:
        return None
    if not raw.isdigit() or int(raw) < 1:
        from cooplift.errors import ConfigError

        raise ConfigError("COOPLIFT_PLOT_WORKERS", "a positive integer (1: no second process)", raw)
    return int(raw)


def _import_matplotlib() -> None:
    import matplotlib.backends.backend_agg  # what savefig draws with
    import matplotlib.figure  # noqa: F401


def _plot_in_server(res: SimulationResult, directory: Path, prefix: str) -> list[Path]:
    return plot_result(res, directory, prefix=prefix)


def _warm_up() -> None:
    """Import matplotlib and draw one small figure (its first-use costs: fonts, text, ticks)."""
    import io

    _import_matplotlib()
    fig, axes = fixed_figure(size=(2.0, 1.5))  # as the standard figures: no layout engine
    axes[0, 0].plot([0.0, 1.0], [0.0, 1.0], label="x [m]")
    axes[0, 0].set_xlabel("t [s]")
    _legend(axes[0, 0], fontsize=7)
    fig.suptitle("warm-up", fontsize=11)
    _draw_png_once(fig, io.BytesIO(), 110)


#: The figure process of :func:`prestarted` while a block runs (innermost last).
_PRESTARTED: list = []
#: ``(owner pid, server)``: the figure process kept for the next block of this process.
_KEPT: list = []


def _kept_server():
    """The kept figure process, if this process started it and it is still serving."""
    if _KEPT and _KEPT[0][0] == os.getpid() and _KEPT[0][1].alive:
        return _KEPT[0][1]
    return None


def close_figure_process() -> None:
    """End the figure process :func:`prestarted` keeps (also done at interpreter exit)."""
    if _KEPT and _KEPT[0][0] == os.getpid():
        _KEPT.pop()[1].close()
    else:
        _KEPT.clear()  # inherited through a fork: not ours to end


atexit.register(close_figure_process)


@contextlib.contextmanager
def prestarted() -> Iterator[None]:
    """Within the block, :func:`plot_result` draws in a process started at its entry.

    The process forks at once and imports matplotlib (and draws a small figure
    to warm it up) on the second core while this one goes on with the run, so
    the figures at the end cost their drawing only (on two cores, see
    :func:`plot_result`), not the import.  Where forking is not safe
    (:func:`cooplift.sim._fork.can_fork`), no core is free (:func:`core_free`:
    the process would slow the run and its answer), or with
    ``COOPLIFT_PLOT_WORKERS`` set, the block runs as it would without it.  The
    process is kept, idle, for the next block of the same process (a second ``cooplift run`` in one
    interpreter then finds matplotlib imported and warm), and ends at
    interpreter exit or with :func:`close_figure_process`.  ``cooplift run``
    uses it when it writes figures.
    """
    from cooplift.sim import _fork

    if _env_workers() is not None:
        yield
        return
    server = _kept_server()
    if server is None:
        if not (_fork.can_fork() and core_free()):
            yield
            return
        close_figure_process()
        server = _fork.Server.start(_warm_up)
        _KEPT.append((os.getpid(), server))
    from cooplift.sim.period import FRAME_LISTENERS

    told: list[bool] = []

    def lay_out_there(frame: SimulationResult) -> None:  # the block's first run only
        if told:
            return
        told.append(True)
        try:
            grids = _grids(frame)
        except Exception:  # a frame the figures cannot draw: they say so when drawn, not here
            return
        with contextlib.suppress(_fork.ServerGone):  # (then drawn on new figures)
            server.post(_lay_out, grids)

    _PRESTARTED.append(server)
    FRAME_LISTENERS.append(lay_out_there)
    try:
        yield
    finally:
        FRAME_LISTENERS.remove(lay_out_there)
        _PRESTARTED.remove(server)
