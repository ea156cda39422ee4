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
can never feed a search evaluations it did not make.  A search with a
confidence bound journals its single draws instead, as lines with a
``"draw"`` index (:meth:`EvaluationJournal.record_draw`).  Floats are written with
``repr`` precision (``inf`` and ``nan`` included), so a journaled evaluation
is bit-identical to the one it records.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cooplift._files import read_regular, write_atomic
from cooplift.capacity.search import Evaluation
from cooplift.errors import ConfigError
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


#: Largest journal read back [bytes] (a line is about 400 bytes).
MAX_JOURNAL_BYTES = 256 * 2**20


class EvaluationJournal:
    """An append-only JSON-lines file of evaluations, keyed by search.

    The file is created (or, for a new search, replaced by an empty one) when
    the first evaluation is recorded, so a command refused before any work
    leaves none behind.  Only a regular file that is a journal is read,
    replaced or appended to: a symbolic link, a FIFO or a file of someone
    else's at the journal's name is refused with a one-line
    :class:`~cooplift.errors.ConfigError` and left as it is.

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
        #: Per search, the single draws of a search with a confidence bound:
        #: ``{(mass, draw index): Evaluation}`` (lines with a ``"draw"`` key).
        self._draws: dict[str, dict[tuple[float, int], Evaluation]] = {}
        self._fh: Any = None
        self._fresh = not resume
        st = self._lstat()
        if st is not None:
            if not stat.S_ISREG(st.st_mode):
                raise self._refuse("a regular file (it is a symbolic link, FIFO or directory)")
            if resume:
                self._read()
            elif not self._is_journal():
                raise self._refuse("a DLCC journal cooplift wrote, or no file (it is another file)")

    def _refuse(self, expected: str) -> ConfigError:
        return ConfigError("journal", f"{expected}; nothing was changed", str(self.path))

    def _lstat(self) -> os.stat_result | None:
        try:
            return os.lstat(self.path)
        except FileNotFoundError:
            return None
        except OSError as err:
            raise self._refuse(f"a readable path ({err.strerror})") from None

    def _lines(self) -> list[str]:
        def fail(expected: str) -> ConfigError:
            return self._refuse(expected)

        raw = read_regular(self.path, limit=MAX_JOURNAL_BYTES, fail=fail, follow=False)
        return raw.decode("utf-8", errors="replace").splitlines()

    def _is_journal(self) -> bool:
        lines = self._lines()
        if not lines:
            return True
        try:
            return json.loads(lines[0]).get("format") == FORMAT
        except (ValueError, AttributeError, RecursionError):
            return False

    def _read(self) -> None:
        for line in self._lines():
            try:  # a line cut short by a kill is skipped: that evaluation is run again
                doc = json.loads(line)
                if doc.get("format") != FORMAT:
                    continue
                ev = _evaluation(doc["evaluation"])
                draw = doc.get("draw")
                if draw is not None:
                    if isinstance(draw, int) and not isinstance(draw, bool) and draw >= 0:
                        key = (round(ev.mass_kg, 9), draw)
                        self._draws.setdefault(str(doc["search"]), {})[key] = ev
                    continue
            except (ValueError, KeyError, TypeError, AttributeError, RecursionError):
                continue
            self._known.setdefault(str(doc["search"]), {})[round(ev.mass_kg, 9)] = ev

    def _open(self) -> None:
        """Create (or start again) the file and open it for appending, never through a link."""
        if self._fh is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self._fresh:  # a new search: an empty journal replaces the earlier one (checked)
            write_atomic(self.path, b"")
            self._fresh = False
        flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
        try:
            fd = os.open(self.path, flags | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as err:
            raise self._refuse(f"a regular file cooplift can append to ({err.strerror})") from None
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            os.close(fd)
            raise self._refuse("a regular file (not a FIFO or device)")
        if st.st_size > 0 and os.pread(fd, 1, st.st_size - 1) != b"\n":
            os.write(fd, b"\n")  # a line cut short by a kill: end it
        self._fh = os.fdopen(fd, "a", encoding="utf-8")

    def known(self, search: str) -> list[Evaluation]:
        """Evaluations of ``search`` already journaled (in mass order)."""
        return [e for _, e in sorted(self._known.get(search, {}).items())]

    @property
    def n_known(self) -> int:
        return sum(len(v) for v in self._known.values())

    def known_draws(self, search: str) -> dict[tuple[float, int], Evaluation]:
        """Draws of ``search`` already journaled: ``{(mass, draw index): Evaluation}``."""
        return dict(self._draws.get(search, {}))

    @property
    def n_draws(self) -> int:
        """Draws journaled (all searches)."""
        return sum(len(v) for v in self._draws.values())

    def record_draw(self, search: str, mass_kg: float, index: int, ev: Evaluation) -> None:
        """Append one draw of a search with a confidence bound (durably), unless journaled."""
        seen = self._draws.setdefault(search, {})
        key = (round(mass_kg, 9), int(index))
        if key in seen:
            return
        seen[key] = ev
        line = {
            "format": FORMAT,
            "search": search,
            "draw": int(index),
            "evaluation": _evaluation_doc(ev),
        }
        self._write(line)

    def record(self, search: str, ev: Evaluation) -> None:
        """Append one evaluation (durably) unless it is journaled already."""
        seen = self._known.setdefault(search, {})
        key = round(ev.mass_kg, 9)
        if key in seen:
            return
        seen[key] = ev
        line = {"format": FORMAT, "search": search, "evaluation": _evaluation_doc(ev)}
        self._write(line)

    def _write(self, line: dict[str, Any]) -> None:
        self._open()
        self._fh.write(json.dumps(line) + "\n")
        self._fh.flush()
        with contextlib.suppress(OSError):
            os.fsync(self._fh.fileno())

    def close(self) -> None:
        if self._fh is not None:
            with contextlib.suppress(OSError):
                self._fh.close()

    def remove(self) -> None:
        """Close and delete the journal (the search finished and its result is saved).

        Only the file this journal wrote is deleted (the same file, not one put
        at its name since).
        """
        fh, self._fh = self._fh, None
        if fh is None:  # nothing appended in this process: the journal read on --resume
            st = self._lstat()
            if st is not None and stat.S_ISREG(st.st_mode) and self._is_journal():
                self.path.unlink(missing_ok=True)
            return
        try:
            mine = os.fstat(fh.fileno())
            st = os.lstat(self.path)
            if (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino):
                self.path.unlink()
        except OSError:
            pass
        finally:
            with contextlib.suppress(OSError):
                fh.close()
