"""Figures drawn on two processes: the same files as on one, failures reported, no leftovers."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim import _fork, plots

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork (POSIX)")


@pytest.fixture(scope="module")
def res():
    return with_overrides(load_scenario("paper-b-cooperative"), {"sim.t_final": 0.2}).run()


@pytest.fixture(autouse=True)
def _a_core_is_free(request, monkeypatch):
    """The early figure process is started whatever the machine's load (see core_free)."""
    if "busy" not in request.node.name:
        monkeypatch.setattr(plots, "core_free", lambda: True)


def _files(directory):
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def test_two_processes_write_the_same_files_as_one(res, tmp_path):
    one = plots.plot_result(res, tmp_path / "one", workers=1)
    two = plots.plot_result(res, tmp_path / "two", workers=2)
    assert (
        [p.name for p in one]
        == [p.name for p in two]
        == ["states.png", "inputs.png", "path.png", "errors.png", "input_norms.png"]
    )
    assert _files(tmp_path / "one") == _files(tmp_path / "two")


def test_a_failing_figure_in_the_child_is_raised_here_and_leaves_no_temporary_file(
    res, tmp_path, monkeypatch
):
    def broken(r):
        raise ValueError("states figure: broken on purpose")

    child = plots._order(res)[1]  # the figure the forked child draws first
    monkeypatch.setitem(plots._FIGURES, child, broken)
    with pytest.raises(ValueError, match="broken on purpose"):
        plots.plot_result(res, tmp_path, workers=2)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert not [n for n in names if n.startswith(".")], names  # no half-written file
    assert f"{child}.png" not in names


def test_a_figure_process_started_early_draws_the_same_files(res, tmp_path):
    if not _fork.can_fork():
        pytest.skip("this machine has one usable CPU or runs other threads")
    plots.plot_result(res, tmp_path / "here", workers=1)
    with plots.prestarted():
        server = plots._PRESTARTED[-1]
        paths = plots.plot_result(res, tmp_path / "there")
        assert os.waitpid(server.pid, os.WNOHANG) == (0, 0)  # still serving
    assert not plots._PRESTARTED
    with plots.prestarted():  # the next block (a second command) finds it warm
        assert plots._PRESTARTED[-1] is server
        plots.plot_result(res, tmp_path / "again")
    plots.close_figure_process()
    with pytest.raises(ChildProcessError):  # ended and reaped
        os.waitpid(server.pid, os.WNOHANG)
    assert [p.parent.name for p in paths] == ["there"] * 5
    assert _files(tmp_path / "here") == _files(tmp_path / "there") == _files(tmp_path / "again")


def test_a_dead_figure_process_is_replaced_and_the_figures_still_written(res, tmp_path):
    if not _fork.can_fork():
        pytest.skip("this machine has one usable CPU or runs other threads")
    with plots.prestarted():
        server = plots._PRESTARTED[-1]
        os.kill(server.pid, signal.SIGKILL)
        assert len(plots.plot_result(res, tmp_path / "a")) == 5  # drawn here instead
    with plots.prestarted():
        assert plots._PRESTARTED[-1] is not server  # a new one
    plots.close_figure_process()


def test_an_error_in_the_early_process_is_raised_here(res, tmp_path):
    if not _fork.can_fork():
        pytest.skip("this machine has one usable CPU or runs other threads")
    with plots.prestarted():
        server = plots._PRESTARTED[-1]
        with pytest.raises(ValueError, match="workers: expected a positive number"):
            server.call(_zero_workers, res, tmp_path)
        assert server.call(_square, 3) == 9  # and it goes on serving
    plots.close_figure_process()


def _zero_workers(res, directory):
    return plots.plot_result(res, directory, workers=0)


def test_the_figures_are_queued_longest_first_each_once():
    for name in ("paper-b-cooperative", "paper-a-spiral", "single-arm-line"):
        over = {"sim.t_final": 0.05, "requirements.error_after": 0.0}
        r = with_overrides(load_scenario(name), over).run()
        order = plots._order(r)
        assert sorted(order) == sorted(plots._FIGURES)
        costs = [plots._cost(r, key) for key in order]
        assert costs == sorted(costs, reverse=True)


def test_two_processes_reading_one_queue_draw_every_figure_once(res, tmp_path, monkeypatch):
    """Each figure is drawn by exactly one of the two processes, whatever their speeds:
    while this process is held on the longest, the child takes every other one."""
    if not _fork.can_fork():
        pytest.skip("this machine has one usable CPU or runs other threads")
    parent, first = os.getpid(), plots._order(res)[0]
    drawn = tmp_path / "drawn"
    drawn.mkdir()
    for key, build in list(plots._FIGURES.items()):

        def logged(r, key=key, build=build):
            if os.getpid() == parent and key == first:  # held until the others are drawn
                deadline = time.monotonic() + 300.0
                while len(list(drawn.iterdir())) < len(plots._FIGURES) - 1:
                    assert time.monotonic() < deadline, "the child drew nothing"
                    time.sleep(0.01)
            (drawn / f"{key}.{os.getpid()}").touch()
            return build(r)

        monkeypatch.setitem(plots._FIGURES, key, logged)
    plots.plot_result(res, tmp_path / "out", workers=2)
    by = {m.split(".")[0]: int(m.split(".")[1]) for m in (p.name for p in drawn.iterdir())}
    assert len(list(drawn.iterdir())) == len(plots._FIGURES) == len(by)
    assert by.pop(first) == parent
    assert set(by.values()) == {set(by.values()).pop()} != {parent}, by  # the child drew the rest


def _square(x):
    return x * x


def _kill_self():
    os.kill(os.getpid(), signal.SIGKILL)


def test_fork_call_returns_raises_and_reports_a_killed_child():
    assert _fork.fork_call(_square, 7).result() == 49
    with pytest.raises(TypeError):
        _fork.fork_call(_square, None).result()
    with pytest.raises(RuntimeError, match="without a result"):
        _fork.fork_call(_kill_self).result()


def test_the_environment_can_keep_the_figures_in_this_process(res, tmp_path, monkeypatch):
    from cooplift.errors import ConfigError

    monkeypatch.setenv("COOPLIFT_PLOT_WORKERS", "1")
    with plots.prestarted():
        assert not plots._PRESTARTED  # no early process
        assert len(plots.plot_result(res, tmp_path)) == 5
    monkeypatch.setenv("COOPLIFT_PLOT_WORKERS", "two")
    with pytest.raises(ConfigError, match="COOPLIFT_PLOT_WORKERS"):
        plots.plot_result(res, tmp_path)


def test_cli_refuses_a_bad_worker_count_in_one_line_before_running(tmp_path):
    import subprocess
    import sys

    env = dict(os.environ, COOPLIFT_PLOT_WORKERS="0", MPLBACKEND="Agg")
    p = subprocess.run(
        [sys.executable, "-m", "cooplift", "run", "single-arm-line", "--out", str(tmp_path / "r")],
        env=env,
        capture_output=True,
        text=True,
    )
    assert p.returncode == 2, p.stderr
    assert "COOPLIFT_PLOT_WORKERS" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "r").exists()


def _png(data: bytes):
    """(pixels, resolution in dpi, text chunks) of a PNG file, decoded by Pillow."""
    import io

    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        return np.asarray(im.convert("RGBA")), im.info.get("dpi"), dict(im.text)


def test_save_figure_writes_the_pixels_savefig_writes(res, tmp_path):
    import io

    import matplotlib as mpl

    for key in plots.build_figures(res):  # drawn once here, twice by savefig
        path = plots.save_figure(plots._FIGURES[key](res), tmp_path / f"{key}.png")
        ref = io.BytesIO()
        plots._FIGURES[key](res).savefig(ref, dpi=110, format="png")
        mine, theirs = _png(path.read_bytes()), _png(ref.getvalue())
        assert mine[0].shape == theirs[0].shape and np.array_equal(mine[0], theirs[0]), key
        assert mine[1:] == theirs[1:], key  # the same dpi and Software text
    # savefig settings the single draw does not honour send it through savefig
    with mpl.rc_context({"savefig.facecolor": "yellow"}):
        assert not plots._default_savefig()
        path = plots.save_figure(plots._FIGURES["errors"](res), tmp_path / "yellow.png")
        ref = io.BytesIO()
        plots._FIGURES["errors"](res).savefig(ref, dpi=110, format="png")
        assert path.read_bytes() == ref.getvalue()
    svg = plots.save_figure(plots._FIGURES["errors"](res), tmp_path / "errors.svg")
    assert svg.read_text().lstrip().startswith("<?xml")


def test_write_png_round_trips_any_image_and_refuses_other_shapes(tmp_path):
    import io

    rng = np.random.default_rng(7)
    for h, w in ((1, 1), (3, 5), (17, 2)):
        img = rng.integers(0, 256, size=(h, w, 4), dtype=np.uint8)
        buf = io.BytesIO()
        plots.write_png(buf, img, dpi=96)
        pixels, dpi, _ = _png(buf.getvalue())
        assert np.array_equal(pixels, img)
        assert dpi is not None and abs(dpi[0] - 96) <= 0.0254 / 2  # whole pixels per metre
    plots.write_png(tmp_path / "x.png", img, dpi=110)
    assert np.array_equal(_png((tmp_path / "x.png").read_bytes())[0], img)
    for bad in (np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2, 4)), np.zeros((4, 4), np.uint8)):
        with pytest.raises(ValueError, match="uint8"):
            plots.write_png(io.BytesIO(), bad, dpi=110)


def test_on_a_busy_machine_the_figures_are_drawn_in_this_process(res, tmp_path, monkeypatch):
    monkeypatch.setattr(os, "getloadavg", lambda: (float(_fork.usable_cpus()), 0.0, 0.0))
    assert plots.core_free() is False
    monkeypatch.setattr(os, "getloadavg", lambda: (_fork.usable_cpus() - 0.6, 0.0, 0.0))
    assert plots.core_free() is True
    monkeypatch.setattr(plots, "core_free", lambda: False)

    def no_fork(*args, **kwargs):
        raise AssertionError("forked on a busy machine")

    monkeypatch.setattr(_fork, "fork_call", no_fork)
    monkeypatch.setattr(_fork.Server, "start", no_fork)
    plots.close_figure_process()
    with plots.prestarted():
        assert not plots._PRESTARTED  # no early process
        assert len(plots.plot_result(res, tmp_path)) == 5


def _laid_out() -> dict:
    """In the figure process: the figures it has made ahead, by grid."""
    return {grid: len(made) for grid, made in plots._LAID_OUT.items()}


def test_the_figure_process_lays_out_the_figures_while_the_run_goes_on(tmp_path):
    if not _fork.can_fork():
        pytest.skip("this machine has one usable CPU or runs other threads")
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.1})
    with plots.prestarted():
        res = sc.run()
        server = plots._kept_server()
        assert server is not None
        made = server.call(_laid_out)  # served after what the run posted
    assert made == {g: plots._grids(res).count(g) for g in plots._grids(res)}
    plots.close_figure_process()


_POSTED: list = []


def _remember(x):
    _POSTED.append(x)


def _recalled():
    return list(_POSTED)


def test_a_posted_call_runs_before_the_next_call_and_its_failure_is_dropped():
    if not _fork.can_fork():
        pytest.skip("this machine has one usable CPU or runs other threads")
    server = _fork.Server.start()
    try:
        server.post(_remember, 1)
        server.post(_square, "not a number")  # fails in the child: nothing comes back
        server.post(_remember, 2)
        assert server.call(_recalled) == [1, 2]
        assert server.call(_square, 3) == 9  # answers stay in step with their calls
    finally:
        server.close()
    assert not server.alive
    with pytest.raises(_fork.ServerGone):
        server.post(_remember, 3)


def test_a_frame_the_figures_cannot_lay_out_does_not_stop_the_run(monkeypatch):
    """Laying out ahead is an optimisation: a failure in it is not the run's failure."""
    if not _fork.can_fork():
        pytest.skip("this machine has one usable CPU or runs other threads")

    def broken(frame):
        raise ValueError("no grid for this frame")

    monkeypatch.setattr(plots, "_grids", broken)
    sc = with_overrides(load_scenario("single-arm-line"), {"sim.t_final": 0.1})
    with plots.prestarted():
        res = sc.run()
        server = plots._kept_server()
        assert server is not None and server.call(_laid_out) == {}
    assert res.status.ok
    plots.close_figure_process()
