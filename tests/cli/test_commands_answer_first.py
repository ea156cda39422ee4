"""``cooplift run`` prints its answer before it writes any file or figure, flushed.

No timings (bench/bench_answer.py measures them): these check the order of
what the command does, that its output has left the process before the
figures are drawn (also when standard output is a file), and that the
console script's quick exit keeps what an ordinary exit does (exit code,
``atexit`` functions, threads, flushed output).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import pytest

from cooplift._console import exit_code


def test_the_verdict_is_printed_before_any_figure_is_drawn(tmp_path, monkeypatch, capsys):
    import cooplift.sim.plots as P
    from cooplift.cli import main

    seen = []
    real = P.plot_result
    out = tmp_path / "r"

    def watched(*args, **kwargs):
        seen.append(capsys.readouterr().out)
        assert not (out / "metrics.json").exists() and not list(out.glob("*.png"))  # not yet
        return real(*args, **kwargs)

    monkeypatch.setattr(P, "plot_result", watched)
    monkeypatch.setenv("COOPLIFT_PLOT_WORKERS", "1")  # drawn in this process
    assert main(["run", "single-arm-line", "--set", "sim.t_final=0.2", "--out", str(out)]) == 0
    assert len(seen) == 1
    first = seen[0].splitlines()
    assert "single-arm-line: status completed" in first[0]
    assert "max error (mm)" in seen[0] and "results:" not in seen[0]
    rest = capsys.readouterr().out
    assert rest.startswith("results: ") and "plots: " in rest
    assert sorted(p.name for p in out.glob("*.png"))


_DRIVER = textwrap.dedent(
    """
    import os, sys
    import cooplift.sim.plots as P
    real = P.plot_result
    def watched(*args, **kwargs):
        sys.stderr.write(f"stdout bytes before the figures: {os.fstat(1).st_size}\\n")
        return real(*args, **kwargs)
    P.plot_result = watched
    from cooplift._console import main
    sys.argv = ["cooplift", *sys.argv[1:]]
    main()
    """
)


@pytest.mark.parametrize("quiet", [False, True])
def test_the_answer_has_left_the_process_before_the_figures_when_stdout_is_a_file(tmp_path, quiet):
    out = tmp_path / "r"
    log = tmp_path / "stdout.txt"
    args = ["run", "single-arm-line", "--set", "sim.t_final=0.2", "--out", str(out)]
    env = dict(os.environ, MPLBACKEND="Agg", COOPLIFT_PLOT_WORKERS="1")
    with log.open("wb") as fh:
        p = subprocess.run(
            [sys.executable, "-c", _DRIVER, *args, *(["-q"] if quiet else [])],
            stdout=fh,
            stderr=subprocess.PIPE,
            env=env,
            text=True,
            timeout=300,
        )
    assert p.returncode == 0, p.stderr
    before = [line for line in p.stderr.splitlines() if line.startswith("stdout bytes")]
    assert len(before) == 1
    size = int(before[0].rsplit(" ", 1)[1])
    text = log.read_text()
    first = text.splitlines()[0]
    if quiet:
        assert first == f"completed, verdict pass: {out}/metrics.json" and size == len(first) + 1
    else:
        assert "status completed" in first
        assert 0 < size < len(text.encode()) and "results:" not in text.encode()[:size].decode()


_PIPE_DRIVER = textwrap.dedent(
    """
    import fcntl, struct, sys, termios
    import cooplift.sim.plots as P
    real = P.plot_result
    def watched(*args, **kwargs):  # bytes written to the pipe and not yet read by anyone
        n = struct.unpack("i", fcntl.ioctl(1, termios.FIONREAD, b"\\0" * 4))[0]
        sys.stderr.write(f"stdout bytes before the figures: {n}\\n")
        return real(*args, **kwargs)
    P.plot_result = watched
    from cooplift._console import main
    sys.argv = ["cooplift", *sys.argv[1:]]
    main()
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="FIONREAD on a pipe: Linux")
def test_the_answer_is_in_the_pipe_before_the_figures_are_drawn(tmp_path):
    """Standard output is a pipe (a script, CI): the table is in the pipe, flushed, when the
    figures start; the parent reads nothing until the command has ended."""
    out = tmp_path / "r"
    args = ["run", "single-arm-line", "--set", "sim.t_final=0.2", "--out", str(out)]
    env = dict(os.environ, MPLBACKEND="Agg", COOPLIFT_PLOT_WORKERS="1")
    p = subprocess.Popen(
        [sys.executable, "-c", _PIPE_DRIVER, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    assert p.stderr is not None and p.stdout is not None
    err = p.stderr.read().decode()  # until the command ends; its stdout (small) waits in the pipe
    text = p.stdout.read().decode()
    assert p.wait(timeout=300) == 0, err
    before = [line for line in err.splitlines() if line.startswith("stdout bytes")]
    assert len(before) == 1, err
    size = int(before[0].rsplit(" ", 1)[1])
    answer = text.encode()[:size].decode()
    assert text.splitlines()[0].strip() == "single-arm-line: status completed, verdict pass"
    assert "max error (mm)" in answer and "real time" in answer and "results:" not in answer
    assert 0 < size < len(text.encode())


def test_loop_speed_prints_what_the_run_recorded_and_nothing_without_it():
    from cooplift.cli._commands import loop_speed

    def res(**meta):
        return SimpleNamespace(metadata=meta)

    assert loop_speed(res()) == ""
    assert loop_speed(res(real_time_factor=None)) == ""
    assert loop_speed(res(real_time_factor=float("nan"))) == ""
    assert loop_speed(res(real_time_factor=True)) == ""
    assert loop_speed(res(real_time_factor=33.4)) == "loop 33x real time"
    assert loop_speed(res(real_time_factor=4.56)) == "loop 4.6x real time"
    full = res(real_time_factor=1234.5, loop_steps_per_second=6600.2)
    assert loop_speed(full) == "loop 1,234x real time (6,600 steps/s)"


def test_exit_codes_follow_the_interpreters_rules(capsys):
    assert exit_code(None) == 0
    assert exit_code(3) == 3
    assert exit_code("bad") == 1
    assert capsys.readouterr().err == "bad\n"


_EXIT = textwrap.dedent(
    """
    import atexit, sys, threading, time
    from concurrent.futures import ThreadPoolExecutor
    atexit.register(lambda: print("atexit ran"))
    pool = ThreadPoolExecutor(1)  # left running: the exit must stop it, not hang
    pool.submit(time.sleep, 0.05)
    def late():
        time.sleep(0.2)
        print("thread finished")
    threading.Thread(target=late).start()
    sys.stdout.write("buffered, no newline")
    from cooplift._console import main
    sys.argv = ["cooplift", *sys.argv[1:]]
    main()
    """
)


@pytest.mark.parametrize("full", [False, True])
def test_the_quick_exit_keeps_exit_code_atexit_threads_and_output(full):
    env = dict(os.environ)
    env.pop("COOPLIFT_FULL_EXIT", None)
    if full:
        env["COOPLIFT_FULL_EXIT"] = "1"
    for argv, code in ((["--version"], 0), (["run", "no-such-scenario"], 2)):
        p = subprocess.run(
            [sys.executable, "-c", _EXIT, *argv],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
        )
        assert p.returncode == code, p.stderr
        assert p.stdout.startswith("buffered, no newline")
        assert "thread finished\n" in p.stdout
        assert p.stdout.endswith("atexit ran\n")  # after the threads, as the interpreter does
        if code == 2:
            assert "no-such-scenario" in p.stderr and "Traceback" not in p.stderr


def test_the_command_line_objects_are_frozen_while_the_run_and_figures_last(tmp_path, monkeypatch):
    """Frozen (no collection rewrites their pages after the figure process's fork) while
    the run lasts, handed back to the collector after it; a freeze made by someone else
    before is left as it was."""
    import gc

    import cooplift.sim.plots as P
    from cooplift.cli import main

    seen = []
    real = P.plot_result

    def watched(*args, **kwargs):
        seen.append(gc.get_freeze_count())
        return real(*args, **kwargs)

    monkeypatch.setattr(P, "plot_result", watched)
    monkeypatch.setenv("COOPLIFT_PLOT_WORKERS", "1")
    assert gc.get_freeze_count() == 0
    args = ["run", "single-arm-line", "--set", "sim.t_final=0.2", "--out"]
    assert main([*args, str(tmp_path / "a")]) == 0
    assert seen[-1] > 0 and gc.get_freeze_count() == 0
    gc.freeze()
    try:
        before = gc.get_freeze_count()
        assert main([*args, str(tmp_path / "b")]) == 0
        assert gc.get_freeze_count() > before // 2  # (some freed by their refcounts)
    finally:
        gc.unfreeze()
    assert main([*args, str(tmp_path / "c"), "--no-plots"]) == 0
    assert gc.get_freeze_count() == 0
