"""The run's plain-text answer table against rich's own rendering of the same table."""

from __future__ import annotations

import io

import pytest

from cooplift.cli._table import box_table, red, uses_colour

HEADERS = ["group", "max error (mm)", "RMS error (mm)", "max input norm (N m)", "saturated"]
ROWS = [["left", "4.88", "3.06", "44.16", "0.0 %"], ["right arm", "12.50", "3.17", "5.56", "-"]]
RIGHT = [False, True, True, True, True]


class _Utf8(io.StringIO):
    encoding = "utf-8"


def _rich(title: str, headers, rows, right) -> str:
    from rich.console import Console
    from rich.table import Table

    out = io.StringIO()
    table = Table(title=title)
    for h, r in zip(headers, right, strict=True):
        table.add_column(h, justify="right" if r else "left")
    for row in rows:
        table.add_row(*row)
    Console(file=out, width=500, color_system=None).print(table)
    return "\n".join(line.rstrip() for line in out.getvalue().splitlines())


@pytest.mark.parametrize(
    "title",
    ["paper-b-cooperative: status completed, verdict pass", "x", "a title longer than the table"],
)
def test_the_table_is_drawn_as_rich_draws_it(title):
    rows = ROWS[:1] if title == "a title longer than the table" else ROWS
    headers, right = (HEADERS[:1], RIGHT[:1]) if len(rows) == 1 else (HEADERS, RIGHT)
    rows = [row[: len(headers)] for row in rows]
    ours = box_table(title, headers, rows, right=right, stream=_Utf8())
    theirs = _rich(title, headers, rows, right)
    if len(title) > len(ours.splitlines()[1]):  # rich wraps such a title; we keep it whole
        assert ours.splitlines()[0] == title
        table = 4 + len(rows)  # rules, head and rows
        ours, theirs = (
            "\n".join(ours.splitlines()[-table:]),
            "\n".join(theirs.splitlines()[-table:]),
        )
    assert ours == theirs


def test_ascii_where_the_stream_cannot_encode_box_characters_and_control_characters_escaped():
    class Latin1(io.StringIO):
        encoding = "latin-1"

    text = box_table("t\x1b[2J", ["a", "b"], [["x\ny", "1"]], right=[False, True], stream=Latin1())
    assert text.encode("ascii") and "\x1b" not in text and "\n" not in text.split("\n")[2]
    assert text.splitlines() == [
        "  t\\x1b[2J",
        "+------+---+",
        "| a    | b |",
        "+======+===+",
        "| x\\ny | 1 |",
        "+------+---+",
    ]
    with pytest.raises(ValueError, match="one entry per header"):
        box_table("t", ["a", "b"], [["x"]], right=[False, True])


def test_colour_only_on_a_terminal_without_no_color(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.delenv("NO_COLOR", raising=False)
    monkeypatch.setenv("TERM", "xterm")
    assert red("fail", Tty()) == "\x1b[31mfail\x1b[0m" and uses_colour(Tty())
    assert red("fail", io.StringIO()) == "fail"
    monkeypatch.setenv("NO_COLOR", "1")
    assert red("fail", Tty()) == "fail"
    monkeypatch.delenv("NO_COLOR")
    monkeypatch.setenv("TERM", "dumb")
    assert not uses_colour(Tty())
