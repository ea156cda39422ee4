"""Processes of a sweep, read from ``/proc``: shared by the tests and ``bench/soak_sweep.py``.

Linux only (callers skip without ``/proc``).  A zombie (state ``Z``: ended, not yet
reaped by its parent) counts as gone everywhere here.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["alive", "cmdline", "descendants", "parents", "rss_kb", "spawn_workers"]


def _stat(pid: int | str) -> list[str] | None:
    """The fields of ``/proc/PID/stat`` after the command name: [state, ppid, ...]."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def parents() -> dict[int, int]:
    """pid -> parent pid of every live process."""
    out: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            fields = _stat(d.name)
            if fields is not None and fields[0] != "Z":
                out[int(d.name)] = int(fields[1])
    return out


def descendants(pid: int) -> set[int]:
    """Every live descendant of ``pid`` (children, their children, ...)."""
    parent = parents()
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parent.items() if p in frontier} - out
        out |= frontier
    return out


def alive(pids: set[int]) -> set[int]:
    """The ones of ``pids`` that still run."""
    live = set()
    for p in pids:
        fields = _stat(p)
        if fields is not None and fields[0] != "Z":
            live.add(p)
    return live


def cmdline(pid: int) -> bytes:
    """The NUL-separated command line of ``pid`` (``b""`` once it is gone)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def spawn_workers(pid: int, *, children_only: bool = False) -> list[int]:
    """Worker processes started by ``pid`` with multiprocessing's spawn method, sorted.

    These run ``spawn_main``; the resource tracker is left out.  With
    ``children_only`` only direct children count (a Dask ``LocalCluster`` started
    in ``pid``: its nannies are threads of ``pid``, its workers are children).
    """
    if children_only:
        parent = parents()
        pids = {c for c, p in parent.items() if p == pid}
    else:
        pids = descendants(pid)
    return sorted(
        p for p in pids if b"spawn_main" in cmdline(p) and b"resource_tracker" not in cmdline(p)
    )


def rss_kb(pid: int) -> int | None:
    """Resident memory of ``pid`` [kB] (``VmRSS``), or ``None`` once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None
