"""Figures: states paired with their own references, every state shown, titles and units."""

from __future__ import annotations

import re

import pytest

from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.plots import build_figures, plot_result, state_pairs

_UNIT = re.compile(r"\[[^\]]+\]")


def _run(name: str, t: float):
    over = {"sim.t_final": t, "requirements.error_after": 0.0}
    return with_overrides(load_scenario(name), over).run()


def test_team_states_pair_with_the_matching_references():
    res = _run("paper-a-spiral", 0.5)
    pos, vel = state_pairs(res)
    names = res.state_names
    # references (x, y, z, psi): x, y, z are states 0-2; yaw lives in the quaternion
    assert [(names[j] if j is not None else None) for j, _ in pos] == [
        "x [m]",
        "y [m]",
        "z [m]",
        None,
    ]
    assert [(names[j] if j is not None else None) for j, _ in vel] == [
        "vx [m/s]",
        "vy [m/s]",
        "vz [m/s]",
        None,
    ]
    grasp = _run("paper-a-grasp", 0.1)
    pos, vel = state_pairs(grasp)
    assert grasp.state_names[pos[4][0]] == "q1.x [m]" and pos[4][1] == 4
    assert grasp.state_names[vel[7][0]] == "q1.dpsi [rad/s]"
    arm = _run("single-arm-line", 0.1)
    assert state_pairs(arm) == ([(0, 0), (1, 1), (2, 2)], [(3, 0), (4, 1), (5, 2)])


@pytest.mark.parametrize("name", ["paper-a-spiral", "paper-b-cooperative", "single-arm-line"])
def test_every_state_is_drawn_and_every_axis_has_a_unit_and_a_title(name):
    res = _run(name, 0.2)
    figs = build_figures(res)
    assert set(figs) == {"states", "inputs", "path", "errors", "input_norms"}
    drawn = {ln.get_label() for ax in figs["states"].axes for ln in ax.get_lines()}
    assert set(res.state_names) <= drawn
    for key, fig in figs.items():
        assert fig._suptitle is not None and fig._suptitle.get_text(), key
        for ax in fig.axes:
            if not ax.get_visible():
                continue
            if ax.get_ylabel():  # shared-row panels label the first column
                assert _UNIT.search(ax.get_ylabel()), (key, ax.get_ylabel())
            if ax.get_xlabel():
                assert _UNIT.search(ax.get_xlabel()), (key, ax.get_xlabel())
        assert any(ax.get_xlabel() for ax in fig.axes), key
    unit = "[rad/s]" if name.startswith("paper-a") else "[N m]"
    assert figs["input_norms"].axes[0].get_ylabel().endswith(unit)


def test_team_path_is_3d_and_dual_arm_path_is_not_labelled_left():
    team = build_figures(_run("paper-a-spiral", 0.2))["path"].axes[0]
    assert team.name == "3d" and team.get_zlabel() == "z [m]"
    arms = build_figures(_run("paper-b-cooperative", 0.2))["path"].axes[0]
    assert (arms.get_xlabel(), arms.get_ylabel()) == ("x [m]", "y [m]")
    assert {t.get_text() for t in arms.get_legend().get_texts()} >= {"left", "right"}


def test_plot_result_writes_png_files(tmp_path):
    paths = plot_result(_run("single-arm-line", 0.1), tmp_path)
    assert [p.name for p in paths] == [
        "states.png",
        "inputs.png",
        "path.png",
        "errors.png",
        "input_norms.png",
    ]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_a_line_decimated_to_the_pixel_columns_spans_the_same_extent_in_every_column():
    """M4 (Jugel et al. 2014): with one run of samples per pixel column, the polyline through
    the first, last, smallest and largest sample of each run spans, in every column, the same
    values as the polyline through all samples (its extremes there: the samples inside and
    the line's values where it crosses the column's edges)."""
    import numpy as np

    from cooplift.sim.plots import decimate

    columns, per = 300, 40
    n = columns * per
    rng = np.random.default_rng(7)
    t = (np.arange(n) + 0.5) / n  # sample k lies in pixel column k // per
    y = np.sin(9.0 * t) + 0.6 * rng.standard_normal(n)
    y[4321] = 3.5  # a single spike survives
    td, yd = decimate(t, y, columns)
    assert td.size <= 4 * columns and np.all(np.diff(td) > 0)
    assert yd.max() == y.max() and yd.min() == y.min()
    for k in range(columns):  # every run keeps its extremes and ends
        run = slice(k * per, (k + 1) * per)
        inside = (td >= t[run][0]) & (td <= t[run][-1])
        assert yd[inside].max() == y[run].max() and yd[inside].min() == y[run].min()
        assert td[inside][0] == t[run][0] and td[inside][-1] == t[run][-1]
    edges = np.arange(columns + 1) / columns

    def spans(tt, yy):
        at_edges = np.interp(edges, tt, yy)
        out = []
        for k in range(columns):
            inside = yy[(tt >= edges[k]) & (tt <= edges[k + 1])]
            vals = np.concatenate([inside, at_edges[k : k + 2]])
            out.append((vals.min(), vals.max()))
        return np.array(out)

    np.testing.assert_array_equal(spans(td, yd), spans(t, y))
    # short lines and lines with gaps are drawn as they are
    assert decimate(t[:1200], y[:1200], columns)[1].size == 1200
    gap = y.copy()
    gap[100] = np.nan
    assert decimate(t, gap, columns)[1].size == n


@pytest.mark.parametrize(
    "name", ["paper-a-spiral", "paper-a-grasp", "paper-b-cooperative", "single-arm-line"]
)
def test_the_fixed_layout_keeps_every_label_inside_the_figure_and_off_the_other_panels(name):
    """The standard figures run no layout engine (``Margins``); drawn, every panel's labels
    and tick labels lie inside the figure, clear of every other panel and of the title."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    res = _run(name, 0.5)
    for key, fig in build_figures(res).items():
        assert fig.get_layout_engine() is None, key
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        renderer = canvas.get_renderer()
        page = fig.bbox
        title = fig._suptitle.get_window_extent(renderer)
        panels = [ax for ax in fig.axes if ax.get_visible()]
        boxes = [ax.get_tightbbox(renderer) for ax in panels]
        for ax, box in zip(panels, boxes, strict=True):
            where = (key, ax.get_title() or ax.get_ylabel())
            assert box.x0 >= page.x0 - 1 and box.x1 <= page.x1 + 1, where
            assert box.y0 >= page.y0 - 1 and box.y1 <= page.y1 + 1, where
            assert not box.overlaps(title), where
            for other in panels:
                if other is not ax and ax.name != "3d":
                    assert not box.overlaps(other.bbox), (where, other.get_title())
        assert title.y1 <= page.y1 + 1, key


def _pixels(fig):
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig.set_dpi(110)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


@pytest.mark.parametrize("name", ["paper-b-cooperative", "paper-a-spiral"])
def test_the_shortcuts_draw_the_pixels_of_matplotlibs_own_legend_and_title_search(
    name, monkeypatch
):
    """The legend's "best" place searched once per draw and the panel titles placed without
    matplotlib's search for a higher place change no pixel of any figure."""
    import numpy as np
    from matplotlib.legend import Legend

    res = _run(name, 0.5)
    ours = {key: _pixels(fig) for key, fig in build_figures(res).items()}
    monkeypatch.setattr("cooplift.sim.plots._legend_class", lambda: Legend)
    for key, fig in build_figures(res).items():
        for ax in fig.axes:
            ax._autotitlepos = None  # matplotlib's own search for each title's height
        assert type(fig.axes[0].get_legend() or Legend) is Legend
        assert np.array_equal(_pixels(fig), ours[key]), key


def test_a_panel_title_stays_clear_of_its_axis_offset_text():
    """Inputs of micro newton metres put an offset text ("1e-6") above each input panel's
    y axis, where matplotlib would have searched for a higher title; the titles, at their
    default height, do not meet it."""
    import dataclasses

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    res = _run("paper-b-cooperative", 0.5)
    tiny = dataclasses.replace(
        res,
        **{
            k: 1e-6 * getattr(res, k)
            for k in ("input_applied", "input_commanded", "input_lower", "input_upper")
        },
    )
    fig = build_figures(tiny)["inputs"]
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    panels = [ax for ax in fig.axes if ax.get_visible()]
    offsets = [ax for ax in panels if ax.yaxis.offsetText.get_text()]
    assert offsets  # (panels whose envelope spans more show plain tick labels)
    for ax in offsets:
        text = ax.yaxis.offsetText.get_window_extent(renderer)
        assert not text.overlaps(ax.title.get_window_extent(renderer)), ax.get_title()


@pytest.mark.parametrize("name", ["paper-b-cooperative", "paper-a-spiral", "single-arm-line"])
def test_figures_drawn_on_figures_laid_out_ahead_have_the_pixels_of_new_ones(name):
    import io

    from cooplift.sim import plots

    res = plots._for_plots(_run(name, 0.5))

    def pngs():
        out = {}
        for key, build in plots._FIGURES.items():
            fig = build(res)
            if fig is not None:
                buf = io.BytesIO()
                plots._draw_png_once(fig, buf, plots.DPI)
                out[key] = buf.getvalue()
        return out

    new = pngs()
    plots._lay_out(plots._grids(res))
    laid = {grid: len(made) for grid, made in plots._LAID_OUT.items()}
    assert sum(laid.values()) == len(plots._GRIDS)
    ahead = pngs()
    assert not plots._LAID_OUT  # each figure took the one made for it
    assert ahead == new


@pytest.mark.parametrize(
    "name", ["single-arm-line", "paper-b-cooperative", "paper-a-spiral", "paper-a-mission"]
)
def test_the_frame_a_run_announces_gives_the_grids_of_its_figures(name):
    """What the figure process lays out while the loop runs is what the figures then take
    (a mission announces a frame per phase, each with the final result's names)."""
    from cooplift.sim import period, plots

    sc = load_scenario(name)
    if name != "paper-a-mission":
        sc = with_overrides(sc, {"sim.t_final": 0.1, "requirements.error_after": 0.0})
    frames: list = []
    period.FRAME_LISTENERS.append(frames.append)
    try:
        res = sc.run()
    finally:
        period.FRAME_LISTENERS.remove(frames.append)
    assert frames and all(len(f.time) == 0 for f in frames)
    for frame in frames:
        assert plots._grids(frame) == plots._grids(plots._for_plots(res))
