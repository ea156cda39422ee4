"""The one way cooplift writes a file, and the one way it opens a file it reads.

Writing (:func:`write_atomic`): the content goes into a new file made by
:func:`tempfile.mkstemp` in the target's own folder (``O_CREAT | O_EXCL``: a
name nobody else holds, never reached through a symbolic link, never a file
someone else made), which is renamed to its name once complete.  A rename
replaces the directory entry, so a symbolic link standing at the name is
replaced, never written through; with ``replace=False`` the file is published
with ``link``, which refuses any existing entry (a dangling link included), so
cooplift never replaces a file it was not asked to.  An interrupted write
leaves the name as it was and removes its temporary file.

Reading (:func:`open_regular`, :func:`read_regular`, :func:`loads_json`): a
file is opened without blocking (``O_NONBLOCK``: a FIFO does not wait for a
writer), checked to be a regular file (not a FIFO, device, socket or directory)
of at most a given size before any byte is parsed, and JSON is refused when it
is nested deeper than a limit or gives a key twice.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

__all__ = [
    "MAX_JSON_DEPTH",
    "TEMP_PREFIX",
    "is_temporary",
    "loads_json",
    "open_regular",
    "path_problem",
    "read_regular",
    "size_text",
    "umask",
    "write_atomic",
]

#: Deepest nesting of objects and arrays accepted in a JSON file cooplift reads.
MAX_JSON_DEPTH = 64

#: How a caller turns a refusal into its own one-line error: ``fail(expected)``.
Fail = Callable[[str], BaseException]


def umask() -> int:
    """The process's umask (read without changing it for longer than one call)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: How the name of every temporary file :func:`write_atomic` makes begins.
TEMP_PREFIX = ".cooplift-tmp."


def _temp_prefix(name: str) -> str:
    # a short prefix: a name near the file system's limit still leaves room for the suffix
    return f"{TEMP_PREFIX}{name[:32]}."


def is_temporary(name: str) -> bool:
    """True for a name :func:`write_atomic` gives its temporary files (one a killed
    process may have left behind): such a file is never taken for a user's own."""
    return name.startswith(TEMP_PREFIX) and name.endswith(".tmp")


def write_atomic(
    path: str | os.PathLike[str],
    data: bytes | str | Callable[[BinaryIO], object],
    *,
    replace: bool = True,
) -> Path:
    """Write ``path`` through a unique temporary file in its folder and a rename.

    Parameters
    ----------
    path
        The file to write.  Its folder must exist.
    data
        The bytes, a text (written as UTF-8), or a function that writes into
        the binary file object it is given.
    replace
        Replace an existing entry at ``path`` (the entry itself: a symbolic
        link there is replaced, its target is not touched).  With ``False`` an
        existing entry is left alone and :class:`FileExistsError` is raised.

    Returns
    -------
    Path
        ``path``.  The file has ordinary permissions (``0o666`` less the umask).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_temp_prefix(path.name), suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            if isinstance(data, str):
                fh.write(data.encode("utf-8"))
            elif isinstance(data, bytes | bytearray | memoryview):
                fh.write(data)
            else:
                data(fh)
            os.fchmod(fh.fileno(), 0o666 & ~umask())
        if replace:
            os.replace(tmp, path)
        else:
            _publish_new(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def _publish_new(tmp: str, path: Path) -> None:
    """Give ``tmp`` the name ``path`` only if nothing holds that name (atomically)."""
    try:
        os.link(tmp, path, follow_symlinks=False)
    except FileExistsError:
        raise
    except OSError as err:  # a file system without hard links: check, then rename
        if err.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
            raise
        if os.path.lexists(path):
            raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST), str(path)) from None
        os.rename(tmp, path)
        return
    os.unlink(tmp)


def path_problem(err: OSError) -> str:
    """What a path that failed with ``err`` should have been, in words (for a one-line error)."""
    if err.errno == errno.ENAMETOOLONG:
        return "a shorter path (a name in it is longer than the file system allows)"
    if err.errno == errno.ENOTDIR:
        return "a path whose parents are directories"
    if err.errno in (errno.EACCES, errno.EPERM):
        return "a path you may access (permission denied)"
    if err.errno == errno.ELOOP:
        return "a path without a loop of symbolic links"
    return f"a usable path ({err.strerror})"


def size_text(n: int) -> str:
    """``n`` bytes in words (``16 MiB``)."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("kiB", 2**10)):
        if n >= scale:
            return f"{n / scale:g} {unit}"
    return f"{n} bytes"


def open_regular(
    path: str | os.PathLike[str], *, limit: int, fail: Fail, follow: bool = True
) -> BinaryIO:
    """Open ``path`` for reading once it is known to be a regular file of at most ``limit`` bytes.

    A FIFO, a device, a socket or a directory is refused without waiting
    (``fail("a regular file ...")`` is raised); ``follow=False`` also refuses a
    symbolic link.  The caller closes the returned file.
    """
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= os.O_NOFOLLOW
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise fail("an existing file") from None
    except OSError as err:
        if err.errno == errno.ELOOP and not follow:
            raise fail("a regular file, not a symbolic link") from None
        raise fail(f"a readable file ({err.strerror})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise fail("a file, not a directory")
        if not stat.S_ISREG(st.st_mode):
            raise fail("a regular file (not a FIFO, device or socket)")
        if st.st_size > limit:
            raise fail(f"a file of at most {size_text(limit)} ({st.st_size:,} bytes)")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(
    path: str | os.PathLike[str], *, limit: int, fail: Fail, follow: bool = True
) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (see :func:`open_regular`)."""
    with open_regular(path, limit=limit, fail=fail, follow=follow) as fh:
        try:
            raw = fh.read(limit + 1)
        except OSError as err:
            raise fail(f"a readable file ({err.strerror})") from None
    if len(raw) > limit:  # it grew since it was checked
        raise fail(f"a file of at most {size_text(limit)}")
    return raw


class _Object(dict):
    """A JSON object that remembers the first key its text gave twice."""

    twice: str | None = None


def _pairs(pairs: list[tuple[str, Any]]) -> _Object:
    obj = _Object()
    for key, value in pairs:
        if key in obj and obj.twice is None:
            obj.twice = key
        obj[key] = value
    return obj


def loads_json(raw: bytes | str, *, fail: Fail, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Parse JSON text, refusing (with ``fail``) bad UTF-8, bad JSON, deep nesting, repeated keys.

    The refusal of a repeated key names its path (``groups.arm.max_error_m``).
    """
    if isinstance(raw, bytes):
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise fail("a UTF-8 JSON text") from None
    else:
        text = raw
    try:
        doc = json.loads(text, object_pairs_hook=_pairs)
    except RecursionError:
        raise fail(f"JSON nested at most {max_depth} deep") from None
    except ValueError as err:  # JSONDecodeError, or an integer of too many digits
        raise fail(f"valid JSON ({str(err).splitlines()[0]})") from None
    stack: list[tuple[Any, str, int]] = [(doc, "", 1)]
    while stack:
        value, where, depth = stack.pop()
        if isinstance(value, dict | list) and depth > max_depth:
            raise fail(f"JSON nested at most {max_depth} deep")
        if isinstance(value, dict):
            if isinstance(value, _Object) and value.twice is not None:
                raise fail(f"each key once ({where}{value.twice} is given twice)")
            stack.extend((v, f"{where}{k}.", depth + 1) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, f"{where.rstrip('.')}[{i}].", depth + 1) for i, v in enumerate(value))
    return doc
