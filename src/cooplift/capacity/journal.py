"""A journal of DLCC evaluations, so an interrupted search resumes where it stopped.

``cooplift dlcc`` appends every :class:`~cooplift.capacity.search.Evaluation`
to a JSON-lines file as soon as it arrives (one line, flushed and fsynced).
``cooplift dlcc --resume`` reads it back and hands the evaluations of the same
search to :func:`~cooplift.capacity.scenario_capacity` as already known, so
they are not run again.  The search is deterministic in its evaluations, so
the resumed search asks for the same masses, finds the first ones answered,
and ends with the answer an uninterrupted search gives.

A search is identified by :func:`search_id`: the SHA-256 of the scenario
document, the controller and policy, and every search setting.  Lines of
another search (another ``--set``, ``--tol`` ...) are ignored, so a journal
can never feed a search evaluations it did not make.  Floats are written with
``repr`` precision (``inf`` and ``nan`` included), so a journaled evaluation
is bit-identical to the one it records.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cooplift.capacity.search import Evaluation
from cooplift.requirements import Margin

__all__ = ["FORMAT", "EvaluationJournal", "journal_path", "search_id"]

FORMAT = "cooplift-dlcc-journal/1"


def journal_path(target: Path) -> Path:
    """Where the journal of a DLCC written to ``target`` lives: a hidden sibling."""
    target = Path(os.path.abspath(target))
    return target.with_name(f".{target.name}.dlcc-journal.jsonl")


def search_id(scenario_doc: Mapping[str, Any], controller: str, policy: str, **search: Any) -> str:
    """Identity of one capacity search (scenario, controller, policy, settings)."""
    ident = {
        "format": FORMAT,
        "scenario": scenario_doc,
        "controller": controller,
        "policy": policy,
        "search": {k: search[k] for k in sorted(search)},
    }
    text = json.dumps(ident, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _margin_doc(m: Margin) -> dict[str, Any]:
    return {
        "name": m.name,
        "value": m.value,
        "time": m.time,
        "violation_time": m.violation_time,
        "cause": m.cause,
    }


def _evaluation_doc(ev: Evaluation) -> dict[str, Any]:
    return {
        "mass_kg": ev.mass_kg,
        "feasible": ev.feasible,
        "margins": [_margin_doc(m) for m in ev.margins],
        "wall_s": ev.wall_s,
        "message": ev.message,
    }


def _evaluation(doc: Mapping[str, Any]) -> Evaluation:
    margins = tuple(
        Margin(
            str(m["name"]),
            float(m["value"]),
            float(m["time"]),
            float(m["violation_time"]),
            str(m["cause"]),
        )
        for m in doc["margins"]
    )
    return Evaluation(
        float(doc["mass_kg"]),
        bool(doc["feasible"]),
        margins,
        float(doc["wall_s"]),
        str(doc["message"]),
    )


class EvaluationJournal:
    """An append-only JSON-lines file of evaluations, keyed by search.

    Parameters
    ----------
    path
        The journal file.
    resume
        Read the evaluations already in ``path``; otherwise an existing
        journal is replaced by an empty one (a new search).
    """

    def __init__(self, path: Path, *, resume: bool) -> None:
        self.path = Path(path)
        self._known: dict[str, dict[float, Evaluation]] = {}
        if resume and self.path.is_file():
            self._read()
        elif self.path.exists() and not resume:
            self.path.unlink()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("a", encoding="utf-8")
        if self._fh.tell() > 0:
            with self.path.open("rb") as fh:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":  # a line cut short by a kill: end it
                    self._fh.write("\n")

    def _read(self) -> None:
        with self.path.open(encoding="utf-8", errors="replace") as fh:
            for line in fh:
                try:  # a line cut short by a kill is skipped: that evaluation is run again
                    doc = json.loads(line)
                    if doc.get("format") != FORMAT:
                        continue
                    ev = _evaluation(doc["evaluation"])
                except (ValueError, KeyError, TypeError, RecursionError):
                    continue
                self._known.setdefault(str(doc["search"]), {})[round(ev.mass_kg, 9)] = ev

    def known(self, search: str) -> list[Evaluation]:
        """Evaluations of ``search`` already journaled (in mass order)."""
        return [e for _, e in sorted(self._known.get(search, {}).items())]

    @property
    def n_known(self) -> int:
        return sum(len(v) for v in self._known.values())

    def record(self, search: str, ev: Evaluation) -> None:
        """Append one evaluation (durably) unless it is journaled already."""
        seen = self._known.setdefault(search, {})
        key = round(ev.mass_kg, 9)
        if key in seen:
            return
        seen[key] = ev
        line = {"format": FORMAT, "search": search, "evaluation": _evaluation_doc(ev)}
        self._fh.write(json.dumps(line) + "\n")
        self._fh.flush()
        with contextlib.suppress(OSError):
            os.fsync(self._fh.fileno())

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._fh.close()

    def remove(self) -> None:
        """Close and delete the journal (the search finished and its result is saved)."""
        self.close()
        self.path.unlink(missing_ok=True)
