"""Compiled loops run in chunks of control steps: the same numbers whatever the chunk,
and Ctrl-C between chunks keeps the steps already run (status ``interrupted``)."""

from __future__ import annotations

import json
import os
import signal
import types

import numpy as np
import pytest

import cooplift
from cooplift.cli import main
from cooplift.scenarios import load_scenario, with_overrides
from cooplift.sim.compiled import compose
from cooplift.sim.result import ExitStatus
from cooplift_studies._runs import run_or_stop

CASES = {
    "single-arm-line": 0.5,
    "paper-b-cooperative": 0.3,
    "paper-b-cooperative-miss": 0.3,
    "paper-b-independent": 0.3,
    "paper-a-spiral": 2.0,
}


def _arrays(res):
    return (
        res.time,
        res.states,
        res.input_commanded,
        res.input_applied,
        res.task,
        *(np.asarray(v) for _, v in sorted(res.extras.items())),
    )


@pytest.mark.parametrize("name", list(CASES))
def test_a_chunked_run_equals_one_call(name, monkeypatch):
    over = {"sim.t_final": CASES[name], "sim.engine": "compiled", "requirements.error_after": 0.0}
    sc = with_overrides(load_scenario(name), over)
    whole = sc.run()
    for mod in (compose,):
        monkeypatch.setattr(mod, "CHUNK_STEPS", 7)
    chunked = sc.run()
    assert chunked.status is whole.status is ExitStatus.COMPLETED
    for a, b in zip(_arrays(whole), _arrays(chunked), strict=True):
        np.testing.assert_array_equal(a, b)


def _interrupt_after(seconds: float):
    """A real SIGINT to this process after ``seconds`` (as Ctrl-C in a terminal sends)."""

    def handler(signum, frame):
        os.kill(os.getpid(), signal.SIGINT)

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    return old


def _interrupt_inside_the_loop(monkeypatch, seconds: float = 0.3) -> None:
    """Arm :func:`_interrupt_after` when the compiled loop's first chunk starts, so the
    SIGINT lands inside the loop however long building the components takes (on a
    loaded machine a clock started before ``run`` can fire during the set-up)."""
    for mod, name in ((compose, "_call"),):
        inner = getattr(mod, name)

        def first_call(*args, _inner=inner, _mod=mod, _name=name, **kw):
            setattr(_mod, _name, _inner)  # later chunks call the loop directly
            _interrupt_after(seconds)
            return _inner(*args, **kw)

        monkeypatch.setattr(mod, name, first_call)


@pytest.mark.parametrize(
    ("name", "t_final"), [("single-arm-line", 300.0), ("paper-b-cooperative", 60.0)]
)
def test_ctrl_c_in_a_compiled_run_keeps_the_steps_already_run(name, t_final, monkeypatch):
    base = with_overrides(load_scenario(name), {"sim.engine": "compiled"})
    with_overrides(base, {"sim.t_final": 0.01}).run()  # compiled (or loaded) before the clock
    for mod in (compose,):
        monkeypatch.setattr(mod, "CHUNK_STEPS", 200)
    long = with_overrides(base, {"sim.t_final": t_final})
    old = signal.getsignal(signal.SIGALRM)
    _interrupt_inside_the_loop(monkeypatch)  # the loop runs for seconds
    try:
        res = long.run()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert res.status is ExitStatus.INTERRUPTED and res.partial
    assert res.verdict is None  # an interrupted run is not judged
    k = res.time.size
    assert 0 < k < round(t_final / base.sim.dt_control) + 1
    # the kept steps are exactly those of a run that ends there
    dt = base.sim.dt_control
    short = with_overrides(base, {"sim.t_final": (k - 1) * dt}).run()
    np.testing.assert_array_equal(res.states, short.states)
    np.testing.assert_array_equal(res.input_applied, short.input_applied)
    # a study of many runs (reproduce, docs-numbers) stops on it instead of reporting it
    with pytest.raises(KeyboardInterrupt):
        run_or_stop(types.SimpleNamespace(run=lambda: res))


def test_cli_saves_a_loadable_partial_result_of_an_interrupted_compiled_run(tmp_path, monkeypatch):
    args = ["run", "single-arm-line", "--no-plots", "-q", "--set", 'sim.engine="compiled"']
    assert main([*args, "--set", "sim.t_final=0.01", "--out", str(tmp_path / "warm")]) == 0
    old = signal.getsignal(signal.SIGALRM)
    _interrupt_inside_the_loop(monkeypatch)  # the loop runs for about 4 s
    try:
        code = main([*args, "--set", "sim.t_final=400.0", "--out", str(tmp_path / "r")])
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert code == 130
    saved = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert saved["status"] == "interrupted" and saved["partial"] is True
    back = cooplift.load_result(tmp_path / "r")
    assert back.status is ExitStatus.INTERRUPTED
    assert 0 < back.time.size == saved["samples"] < 400_001
