"""Output directories that cooplift writes: checked before any work, published safely.

A directory cooplift wrote holds a marker file, :data:`MARKER`
(``.cooplift-result.json``), with a format name, a format version and the list
of the entries cooplift wrote there.  That marker, never a file name a user
might also have (such as ``metrics.json``), is what makes a directory "an
earlier result".  The rules, for every command with ``--out``:

- a missing directory is created, an empty one is filled;
- an earlier result (a valid marker) is updated: the entries its marker lists
  are replaced or removed, anything else in it (a note the user added) is kept;
- any other non-empty directory, a file, ``.`` or an ancestor of the working
  directory, a dangling symlink or a directory cooplift cannot write is refused
  with a one-line :class:`~cooplift.errors.ConfigError` before any work starts;
- a symlink to a directory is written through (the link is kept, its target
  receives the files).

New content is first written into a staging directory (a sibling of a missing
target, or a hidden subdirectory of an existing one) which holds its own small
marker, so a staging directory left by a killed process is recognised and
removed by the next writer.  A missing target gets the staging directory by a
single ``rename`` (atomic); an existing one is updated entry by entry under an
exclusive ``flock`` of the directory, so two writers publishing at once
serialise instead of failing.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cooplift._files import is_temporary, path_problem, umask, write_atomic
from cooplift.errors import ConfigError

__all__ = [
    "MARKER",
    "MARKER_FORMAT",
    "MARKER_VERSION",
    "add_to_result",
    "atomic_directory",
    "check_creatable",
    "check_output_directory",
    "read_marker",
    "resolve_output",
]

MARKER = ".cooplift-result.json"
MARKER_FORMAT = "cooplift-result"
MARKER_VERSION = 1
STAGING_MARKER = ".cooplift-staging"
_STAGING_PREFIX = ".cooplift-staging-"


_umask = umask


def read_marker(directory: Path) -> dict[str, Any] | None:
    """The marker of an earlier result in ``directory``, or None if it has no valid one.

    A marker is valid when it is a regular file of at most 1 MB holding a JSON
    object with ``format == MARKER_FORMAT``, ``version == MARKER_VERSION`` and a
    list of plain entry names in ``files``.
    """
    from cooplift._files import loads_json, read_regular

    class _Invalid(Exception):
        pass

    def fail(expected: str) -> _Invalid:
        return _Invalid(expected)

    try:
        raw = read_regular(directory / MARKER, limit=1_000_000, fail=fail, follow=False)
        doc = loads_json(raw, fail=fail)
    except _Invalid:
        return None
    if not isinstance(doc, dict) or doc.get("format") != MARKER_FORMAT:
        return None
    if doc.get("version") != MARKER_VERSION:
        return None
    files = doc.get("files")
    if not isinstance(files, list) or not all(_plain_name(f) for f in files):
        return None
    return doc


def _plain_name(name: Any) -> bool:
    return (
        isinstance(name, str)
        and name not in ("", ".", "..", MARKER)
        and "/" not in name
        and "\0" not in name
    )


def _is_staging(entry: Path) -> bool:
    return (
        entry.name.startswith(_STAGING_PREFIX)
        and entry.is_dir()
        and not entry.is_symlink()
        and (entry / STAGING_MARKER).is_file()
    )


def _foreign_entries(directory: Path, ignore: frozenset[str] = frozenset()) -> list[str]:
    """Entries of an existing directory that cooplift may not replace."""
    marker = read_marker(directory)
    ours = set(marker["files"]) if marker is not None else set()
    out = []
    for entry in sorted(directory.iterdir()):
        if entry.name == MARKER and marker is not None:
            continue
        if entry.name in ours or entry.name in ignore or _is_staging(entry):
            continue
        if is_temporary(entry.name) and entry.is_file() and not entry.is_symlink():
            continue  # a temporary file of a killed write (kept, never replaced)
        out.append(entry.name)
    return out


def resolve_output(target: str | os.PathLike[str], *, option: str = "--out") -> Path:
    """The directory ``target`` names, with a symlink followed; refuse what cannot be one."""
    try:
        return _resolve_output(target, option)
    except OSError as err:  # a name too long, a file where a folder should be, no permission
        raise ConfigError(option, path_problem(err), str(target)) from None


def _resolve_output(target: str | os.PathLike[str], option: str) -> Path:
    raw = Path(target)
    if str(raw) in ("", ".", "..") or raw.name in ("", ".", ".."):
        raise ConfigError(option, "a directory of its own, not '.' or '..'", str(raw))
    if raw.is_symlink():
        real = Path(os.path.realpath(raw))
        if not real.is_dir():
            raise ConfigError(
                option, "a symlink to an existing directory, or a real path", str(raw)
            )
        path = real
    else:
        path = Path(os.path.abspath(raw))
    cwd = Path(os.path.realpath(os.getcwd()))
    real = Path(os.path.realpath(path))
    if real == cwd or real in cwd.parents:
        raise ConfigError(
            option, "a directory of its own, not the working directory or its parent", str(raw)
        )
    return path


def check_output_directory(
    target: str | os.PathLike[str], *, option: str = "--out", overwrite: bool = True
) -> Path:
    """Check, before any work, that cooplift may write a result to ``target``.

    Returns the directory that will receive the files (a symlink resolved).
    Raises a one-line :class:`ConfigError` naming ``option`` otherwise.
    """
    path = resolve_output(target, option=option)
    try:
        return _check_output_directory(path, str(target), option, overwrite)
    except OSError as err:
        raise ConfigError(option, path_problem(err), str(target)) from None


def _check_output_directory(path: Path, shown: str, option: str, overwrite: bool) -> Path:
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise ConfigError(option, "a directory path, not an existing file", shown)
        try:
            foreign = _foreign_entries(path)
            nonempty = any(True for _ in path.iterdir())
        except OSError as err:
            raise ConfigError(option, f"a readable directory ({err.strerror})", shown) from None
        if nonempty and not overwrite:
            raise ConfigError(option, "a directory that does not exist yet or is empty", shown)
        if foreign and read_marker(path) is None:
            names = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise ConfigError(
                option,
                "a new or empty directory, or an earlier cooplift result (with "
                f"{MARKER}); it holds files cooplift did not write ({names})",
                shown,
            )
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(option, "a directory you can write to", shown)
        return path
    check_creatable(path, option=option)
    return path


def check_creatable(path: str | os.PathLike[str], *, option: str) -> None:
    """Refuse a new ``path`` whose nearest existing parent is a file or not writable."""
    try:
        _check_creatable(path, option)
    except OSError as err:
        raise ConfigError(option, path_problem(err), str(path)) from None


def _check_creatable(path: str | os.PathLike[str], option: str) -> None:
    for parent in Path(os.path.abspath(path)).parents:
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError(option, "a path whose parents are directories", str(parent))
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ConfigError(option, "a path under a directory you can write to", str(parent))
            break


def _marker_doc(kind: str, files: list[str], state: str) -> dict[str, Any]:
    from cooplift import __version__

    return {
        "format": MARKER_FORMAT,
        "version": MARKER_VERSION,
        "kind": kind,
        "state": state,
        "cooplift": __version__,
        "written": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "files": sorted(files),
    }


def _write_marker(directory: Path, doc: dict[str, Any]) -> None:
    write_atomic(directory / MARKER, json.dumps(doc, indent=2) + "\n")


@contextlib.contextmanager
def _locked(directory: Path) -> Iterator[None]:
    import fcntl

    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


class atomic_directory:
    """Context manager: a staging directory published to ``target`` on success.

    On an exception inside the block the staging directory is removed and
    ``target`` is left untouched.  On success the block's files become the
    content cooplift owns in ``target`` (see the module docstring for what is
    replaced and what is refused); a marker (:data:`MARKER`) listing them is
    written last.

    Parameters
    ----------
    target
        The output directory.
    overwrite
        Allow updating an earlier result (otherwise only a missing or empty
        directory is accepted).
    kind
        What the result is (``"run"``, ``"reproduce"``, ``"dlcc"``,
        ``"sweep-report"``), recorded in the marker.
    option
        The option named in error messages.
    """

    def __init__(
        self,
        target: str | os.PathLike[str],
        *,
        overwrite: bool = True,
        kind: str = "run",
        option: str = "--out",
    ) -> None:
        self.shown = Path(target)
        self.overwrite = overwrite
        self.kind = kind
        self.option = option
        self.target: Path = Path(target)
        self.tmp: Path | None = None

    def __enter__(self) -> Path:
        self.target = check_output_directory(
            self.shown, option=self.option, overwrite=self.overwrite
        )
        where = self.target if self.target.is_dir() else self.target.parent
        try:
            where.mkdir(parents=True, exist_ok=True)
            if where is self.target:
                self._clean_stale()
            self.tmp = Path(tempfile.mkdtemp(dir=where, prefix=_STAGING_PREFIX, suffix=".tmp"))
            (self.tmp / STAGING_MARKER).write_text("cooplift staging directory\n")
        except OSError as err:
            if self.tmp is not None:
                shutil.rmtree(self.tmp, ignore_errors=True)
            raise ConfigError(
                self.option, f"a directory cooplift can write ({err.strerror})", str(self.shown)
            ) from None
        return self.tmp

    def _clean_stale(self) -> None:
        """Remove staging directories a killed writer left (recognised by their marker)."""
        for entry in self.target.iterdir():
            if _is_staging(entry):
                with contextlib.suppress(OSError):
                    # only if no live writer holds it: staging dirs older than a minute
                    import time

                    if time.time() - entry.stat().st_mtime > 60:
                        shutil.rmtree(entry, ignore_errors=True)

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self.tmp is not None
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        try:
            self._publish()
        finally:
            shutil.rmtree(self.tmp, ignore_errors=True)

    def _publish(self) -> None:
        assert self.tmp is not None
        (self.tmp / STAGING_MARKER).unlink()
        files = [p.name for p in self.tmp.iterdir()]
        _write_marker(self.tmp, _marker_doc(self.kind, files, "complete"))
        os.chmod(self.tmp, 0o777 & ~_umask())
        if self.tmp.parent != self.target:
            try:
                os.rename(self.tmp, self.target)  # the target did not exist: atomic
                return
            except OSError as err:
                if err.errno not in (errno.ENOTEMPTY, errno.EEXIST, errno.EISDIR):
                    raise
            # another writer created the target meanwhile: update it like an earlier result
        self._merge(files)

    def _merge(self, files: list[str]) -> None:
        assert self.tmp is not None
        target = self.target
        with _locked(target):
            foreign = _foreign_entries(target, frozenset({self.tmp.name}))
            marker = read_marker(target)
            # in an earlier result, a user's own file is kept unless a new file has its name
            clash = sorted(set(foreign) & set(files)) if marker is not None else foreign
            if clash:
                raise ConfigError(
                    self.option,
                    "a new or empty directory, or an earlier cooplift result; it now holds "
                    f"files cooplift did not write ({', '.join(clash[:3])}); nothing replaced",
                    str(self.shown),
                )
            old = set(marker["files"]) if marker is not None else set()
            new = set(files) - {MARKER}
            # a crash from here on leaves a marker that lists every entry that may be ours
            _write_marker(target, _marker_doc(self.kind, sorted(old | new), "replacing"))
            trash = Path(tempfile.mkdtemp(dir=target, prefix=_STAGING_PREFIX, suffix=".old"))
            (trash / STAGING_MARKER).write_text("cooplift staging directory\n")
            try:
                for name in sorted(new):
                    src, dst = self.tmp / name, target / name
                    if (dst.exists() or dst.is_symlink()) and (
                        dst.is_dir() != src.is_dir() or (src.is_dir() and not dst.is_symlink())
                    ):
                        os.rename(dst, trash / name)
                    os.replace(src, dst)
                for name in sorted(old - new):
                    dst = target / name
                    if dst.exists() or dst.is_symlink():
                        os.rename(dst, trash / name)
                os.replace(self.tmp / MARKER, target / MARKER)
            finally:
                shutil.rmtree(trash, ignore_errors=True)


def add_to_result(directory: str | os.PathLike[str], name: str, data: bytes) -> Path:
    """Write one file into an earlier result and list it in the result's marker.

    For a file derived from a result after it was published (``cooplift report``
    writes ``report.html``).  ``directory`` must hold a valid marker; a file of
    that name cooplift did not write (not listed in the marker) is refused with
    a one-line :class:`ConfigError` and left alone.  The file is written to a
    temporary name and renamed, then the marker is updated, under the
    directory's lock.
    """
    d = Path(directory)
    if not _plain_name(name):
        raise ConfigError("name", "a plain file name", name)
    with _locked(d):
        marker = read_marker(d)
        if marker is None:
            raise ConfigError("DIR", f"a directory cooplift wrote (with {MARKER})", str(d))
        target = d / name
        if (target.exists() or target.is_symlink()) and name not in marker["files"]:
            raise ConfigError(
                "DIR", f"a result without a {name} of its own (cooplift did not write it)", str(d)
            )
        doc = dict(marker)
        doc["files"] = sorted({*marker["files"], name})
        write_atomic(target, data)
        _write_marker(d, doc)
    return target
