"""Interrupted DLCC searches keep their evaluations: SIGINT, then --resume (issue 15, item 8)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from cooplift.capacity.journal import EvaluationJournal, journal_path
from cooplift.cli import main

ARGS = [
    "single-arm-line",
    "--set",
    "sim.engine=python",
    "--set",
    "sim.t_final=2.5",
    "--workers",
    "1",
    "--no-plots",
    "-q",
]


def _default_sigint() -> None:
    """In the child: SIGINT back to its default, so Python turns it into KeyboardInterrupt.

    A shell starts background jobs with SIGINT ignored and children inherit that; a
    test suite run in the background would otherwise test nothing.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _answer(out: Path) -> tuple[dict, list]:
    summary = json.loads((out / "dlcc.json").read_text())
    details = json.loads((out / "dlcc_details.json").read_text())
    (per,) = details.values()
    (d,) = per.values()
    evs = [(e["mass_kg"], e["feasible"], e["binding"], e["margins"]) for e in d["evaluations"]]
    (s,) = summary.values()
    (s,) = s.values()
    return {k: v for k, v in s.items() if "wall" not in k and "time_s" != k}, sorted(evs)


def _journal_lines(path: Path) -> int:
    try:
        return sum(1 for line in path.read_text().splitlines() if line.endswith("}"))
    except OSError:
        return 0


def test_sigint_then_resume_gives_the_uninterrupted_answer(tmp_path):
    ref = tmp_path / "ref"
    assert main(["dlcc", *ARGS, "--out", str(ref)]) == 0
    assert not journal_path(ref).exists()  # removed once the result is saved

    out = tmp_path / "cut"
    jpath = journal_path(out)
    proc = subprocess.Popen(
        [sys.executable, "-m", "cooplift", "dlcc", *ARGS, "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_default_sigint,
    )
    deadline = time.time() + 120
    while _journal_lines(jpath) < 3:
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and not out.exists()
    kept = _journal_lines(jpath)
    assert kept >= 3

    assert main(["dlcc", *ARGS, "--out", str(out), "--resume"]) == 0
    assert _answer(out) == _answer(ref)
    assert not jpath.exists()
    n_total = len(_answer(ref)[1])
    assert kept < n_total  # the resumed search really had work left


def test_a_journal_of_another_search_is_not_used(tmp_path):
    out = tmp_path / "a"
    jpath = journal_path(out)
    j = EvaluationJournal(jpath, resume=False)
    from cooplift.capacity.search import Evaluation

    j.record("another-search", Evaluation(0.0, False, (), 1.0, "made up"))
    j.close()
    args = ["single-arm-line", "--set", "sim.t_final=0.5", "--workers", "1", "--no-plots", "-q"]
    assert main(["dlcc", *args, "--out", str(out), "--resume"]) == 0
    (per,) = json.loads((out / "dlcc_details.json").read_text()).values()
    (d,) = per.values()
    assert all(e["message"] != "made up" for e in d["evaluations"])
    assert d["evaluations"][0]["feasible"]  # m = 0 really run


def test_a_line_cut_short_is_run_again(tmp_path):
    from cooplift.capacity.search import Evaluation
    from cooplift.requirements import Margin

    p = tmp_path / "j.jsonl"
    j = EvaluationJournal(p, resume=False)
    ev = Evaluation(1.5, True, (Margin("m", float("inf"), 0.1, float("nan"), ""),), 0.2, "")
    j.record("s", ev)
    j.record("s", Evaluation(2.5, False, (), 0.1, "x"))
    j.close()
    p.write_text(p.read_text()[:-20])  # the second line was being written when killed
    again = EvaluationJournal(p, resume=True)
    (back,) = again.known("s")
    assert back.mass_kg == 1.5 and back.margins[0].value == float("inf")
    assert back.margins[0].violation_time != back.margins[0].violation_time  # nan kept
    again.record("s", Evaluation(2.5, False, (), 0.1, "y"))  # appended on a line of its own
    again.close()
    assert [e.message for e in EvaluationJournal(p, resume=True).known("s")] == ["", "y"]
