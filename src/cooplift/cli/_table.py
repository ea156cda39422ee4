"""The run's answer as plain text: a boxed table and coloured words, without rich.

``cooplift run`` prints its verdict as soon as its loop ends; importing rich's
console and table for that one table is about a quarter of what the command
adds to the floor of ``bench/bench_answer.py`` (``python -X importtime``), so the
answer is laid out here instead.  The table looks as rich draws one with its
default box (heavy head, light body) and a centred title; its cells are what
the caller gives, with control characters escaped (:func:`cooplift.cli.plain`).
Colour is used only on a terminal, and never with ``NO_COLOR`` set
(https://no-color.org) or ``TERM=dumb``.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from typing import TextIO

from cooplift.cli import plain

__all__ = ["box_table", "red", "uses_colour"]

#: Box characters: (top, head row, head rule, body row, bottom), each left, fill, join, right.
_UNICODE = ("┏━┳┓", "┃ ┃┃", "┡━╇┩", "│ ││", "└─┴┘")
_ASCII = ("+-++", "| ||", "+=++", "| ||", "+-++")


def box_table(
    title: str,
    headers: Sequence[str],
    rows: Sequence[Sequence[str]],
    *,
    right: Sequence[bool],
    stream: TextIO | None = None,
) -> str:
    """The table as lines of text (no trailing newline), ``title`` centred above it.

    ``right[j]``: column ``j`` is right-justified.  Box-drawing characters are
    used where ``stream`` (default standard output) can encode them, else ASCII.
    """
    head = [plain(h) for h in headers]
    body = [[plain(c) for c in row] for row in rows]
    if any(len(row) != len(head) for row in body) or len(right) != len(head):
        raise ValueError("box_table: every row and `right` need one entry per header")
    widths = [max([len(h)] + [len(row[j]) for row in body]) for j, h in enumerate(head)]
    top, head_row, rule, body_row, bottom = _UNICODE if _encodes(stream) else _ASCII

    def line(chars: str, cells: Sequence[str] | None = None) -> str:
        left, fill, join, end = chars[0], chars[1], chars[2], chars[3]
        if cells is None:
            return left + join.join(fill * (w + 2) for w in widths) + end
        parts = [
            f" {c.rjust(w) if r else c.ljust(w)} "
            for c, w, r in zip(cells, widths, right, strict=True)
        ]
        return left + join.join(parts) + end

    lines = [line(top), line(head_row, head), line(rule)]
    lines += [line(body_row, row) for row in body]
    lines.append(line(bottom))
    width = len(lines[0])
    caption = plain(title)
    lines.insert(0, caption.center(width).rstrip() if len(caption) < width else caption)
    return "\n".join(lines)


def uses_colour(stream: TextIO | None = None) -> bool:
    """Whether ``stream`` (default standard output) is a terminal that takes colour."""
    stream = sys.stdout if stream is None else stream
    if os.environ.get("NO_COLOR") or os.environ.get("TERM") == "dumb":
        return False
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def red(text: str, stream: TextIO | None = None) -> str:
    """``text`` in red on a terminal that takes colour (:func:`uses_colour`), else as it is."""
    return f"\x1b[31m{text}\x1b[0m" if uses_colour(stream) else text


def _encodes(stream: TextIO | None) -> bool:
    encoding = getattr(sys.stdout if stream is None else stream, "encoding", None) or "ascii"
    try:
        "".join(_UNICODE).encode(encoding)
    except (UnicodeEncodeError, LookupError):
        return False
    return True
