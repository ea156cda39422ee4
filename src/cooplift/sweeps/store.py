"""The resumable results store of a sweep: one SQLite file (stdlib ``sqlite3``, WAL).

Layout (schema version :data:`SCHEMA_VERSION`, also in ``PRAGMA user_version``;
``PRAGMA application_id`` is :data:`APPLICATION_ID`)::

    meta(key TEXT PRIMARY KEY, value TEXT)     format, schema_version, name, spec,
                                               plan_hash, plan_digest, n_cases, axes,
                                               error_bound, ...
    plan(idx INTEGER PRIMARY KEY, case_key TEXT UNIQUE, params TEXT)
                                               every planned case, written once
    cases(case_key TEXT PRIMARY KEY, idx, <metric columns>, params, metrics,
          wall_s, worker, engine, finished_at) one row per finished case (``engine``:
                                               which ran it, ``compiled-batch``,
                                               ``compiled`` or ``python``; added to a
                                               store written before it existed)
    failures(case_key TEXT PRIMARY KEY, idx, kind, reason, attempts, last_at)
                                               cases that failed and are not stored
                                               (``raised``: the case raised; ``crashed``:
                                               its worker process died running it); the
                                               next run retries them, a stored row
                                               clears its failure
    results (VIEW)                             cases + one column per axis

Rows of ``cases`` are written as their cases finish, a batch of finished
cases per transaction (:meth:`SweepStore.insert_many`), so a sweep killed at
any point (Ctrl-C, SIGKILL of the driver or a worker, a lost Dask worker) keeps
every committed case, and a re-run with the same file runs only the others.
The journal is WAL with ``synchronous=NORMAL``: a commit is a write to the log,
not an ``fsync`` (which limited a loaded machine to about one case a second);
a process killed in any way loses nothing it committed, and an operating-system
crash or power cut may lose the last commits (never the file's consistency),
which the next run simply runs again.  The file is the one output that is not
written via a temporary name: it is append-only by design.

Every open checks the store before it is used (:meth:`SweepStore._validate`): the plan
against ``plan_hash`` and ``plan_digest`` (the SHA-256 of the sweep's settings and every
plan row with its parameters, :func:`_plan_digest`), so an edited plan is refused in one
line.  A sweep checks an existing store through a read-only connection first: a store it
refuses is left as it was, with the ``-wal``/``-shm`` files it had and none added.

Read it from pandas with ``pandas.read_sql("SELECT * FROM results", sqlite3.connect(path))``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import sqlite3
import stat
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from cooplift.errors import StoreError
from cooplift.sweeps.worker import METRIC_COLUMNS

__all__ = [
    "APPLICATION_ID",
    "EXECUTION_COLUMNS",
    "FORMAT",
    "SCHEMA_VERSION",
    "SweepStore",
    "check_db_path",
]

#: Columns of a case row that describe how it ran, not its result (they differ between runs).
EXECUTION_COLUMNS = ("wall_s", "worker", "engine")

FORMAT = "cooplift-sweep"
SCHEMA_VERSION = 1
APPLICATION_ID = 0x436F4C53  # "CoLS"
_HEADER = b"SQLite format 3\x00"


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def check_db_path(path: str | Path, *, option: str = "--db") -> Path:
    """Refuse, before any work, a results-file path that cannot hold a store.

    The file may be missing (its directory must then exist or be creatable
    and writable) or a regular file in a writable directory (SQLite's WAL
    needs to create ``-wal``/``-shm`` files beside it).
    """
    from cooplift._files import path_problem
    from cooplift.errors import ConfigError

    p = Path(path)
    if str(p) in ("", ".", "..") or p.name in ("", ".", ".."):
        raise ConfigError(option, "a file path, e.g. out/sweep.sqlite", str(p))
    try:
        os.lstat(p)
    except FileNotFoundError:
        pass
    except OSError as err:
        raise ConfigError(option, path_problem(err), str(p)) from None
    if p.exists() or p.is_symlink():
        if not p.is_file():
            raise ConfigError(option, "a regular file (or a new path), not a directory", str(p))
        if not os.access(p, os.R_OK | os.W_OK) or not os.access(
            p.resolve().parent, os.W_OK | os.X_OK
        ):
            raise ConfigError(option, "a file in a directory you can write to", str(p))
        return p
    from cooplift.sim.outdir import check_creatable

    check_creatable(p, option=option)
    return p


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


class SweepStore:
    """An open results file.  Use :meth:`create_or_resume` or :meth:`open`.

    Every ``sqlite3`` failure surfaces as a one-line :class:`StoreError`
    naming the file.
    """

    def __init__(self, path: Path, con: sqlite3.Connection, *, readonly: bool) -> None:
        self.path = path
        self.con = con
        self.readonly = readonly
        self._clears_failures = False  # set where the failures table is known to exist

    # ------------------------------------------------------------ opening
    @classmethod
    def open(cls, path: str | Path, *, readonly: bool = True) -> SweepStore:
        """Open an existing store; a missing, corrupt or foreign file is a :class:`StoreError`."""
        p = Path(path)
        try:
            st = os.stat(p)
        except FileNotFoundError:
            raise StoreError(f"{p}: no such file") from None
        except OSError as err:
            from cooplift._files import path_problem

            raise StoreError(f"{p}: expected {path_problem(err)}") from None
        if not stat.S_ISREG(st.st_mode):
            raise StoreError(f"{p}: not a regular file (a directory, FIFO or device)")
        cls._check_header(p, allow_empty=False)
        with _side_files_kept(p):
            store = cls(p, cls._connect(p, readonly=readonly), readonly=readonly)
            try:
                store._validate()
            except BaseException:
                store.close()
                raise
        return store

    @classmethod
    def create_or_resume(
        cls, path: str | Path, *, meta: Mapping[str, Any], plan: Sequence[tuple[int, str, str]]
    ) -> SweepStore:
        """Open ``path`` for a sweep, creating it if needed.

        Parameters
        ----------
        path
            The SQLite file.
        meta
            Sweep description; ``meta["plan_hash"]`` identifies the sweep.
        plan
            ``(index, case_key, params_json)`` of every case.

        Raises
        ------
        StoreError
            If the file is not a cooplift store, is corrupt, or belongs to a
            different sweep (other cases; the same cases in another order are
            the same sweep, and keep the indices the store gave them).
        """
        p = Path(path)
        if p.exists() and not p.is_file():
            raise StoreError(f"{p}: not a file")
        fresh = not p.exists() or p.stat().st_size == 0
        if not fresh:
            cls._check_header(p, allow_empty=True)
            # checked through a read-only connection first: a store that is refused (foreign,
            # damaged, another sweep's) is left as it was, its -wal/-shm included
            with _side_files_kept(p), cls.open(p, readonly=True) as seen:
                have = seen.meta().get("plan_hash")
                same_cases = have == meta["plan_hash"] or set(seen.plan_index()) == {
                    key for _, key, _ in plan
                }  # the same cases listed in another order are the same sweep
                if not same_cases:
                    raise StoreError(
                        f"{p}: holds a different sweep (plan {str(have)[:12]}..., this spec "
                        f"gives {str(meta['plan_hash'])[:12]}...); use another --db file"
                    )
        p.parent.mkdir(parents=True, exist_ok=True)
        store = cls(p, cls._connect(p, readonly=False), readonly=False)
        try:
            if fresh:
                store._set_wal()
                store._create(meta, plan)
            else:
                store._validate()  # the same checks, now under the connection that writes
                store._set_wal()
                with store._guard("adding the failures table"):
                    store.con.execute(_FAILURES_TABLE)  # (a store written before it existed)
                with store._guard("adding the engine column"):
                    cols = {r[1] for r in store.con.execute("PRAGMA table_info(cases)")}
                    if "engine" not in cols:  # (a store written before it existed)
                        store.con.execute("ALTER TABLE cases ADD COLUMN engine TEXT")
            store._clears_failures = True
        except BaseException:
            store.close()
            raise
        return store

    @classmethod
    def existing_plan_hash(cls, path: str | Path) -> str | None:
        """The plan hash of the store at ``path``, or None (missing, empty or unreadable)."""
        p = Path(path)
        try:
            if not p.is_file() or p.stat().st_size == 0:
                return None
            with cls.open(p) as store:
                return store.meta().get("plan_hash")
        except (StoreError, OSError):
            return None

    @staticmethod
    def _check_header(p: Path, *, allow_empty: bool) -> None:
        from cooplift._files import open_regular

        def fail(expected: str) -> StoreError:
            return StoreError(f"{p}: expected {expected}")

        with open_regular(p, limit=2**62, fail=fail) as fh:  # no wait on a FIFO
            try:
                head = fh.read(len(_HEADER))
            except OSError as err:
                raise StoreError(f"{p}: cannot read ({err.strerror})") from None
        if not head and allow_empty:
            return
        if head != _HEADER:
            raise StoreError(f"{p}: not an SQLite file (not a cooplift sweep store)")

    @staticmethod
    def _connect(p: Path, *, readonly: bool) -> sqlite3.Connection:
        try:
            if readonly:
                con = SweepStore._connect_readonly(p)
            else:
                con = sqlite3.connect(str(p), timeout=30)
            con.isolation_level = None  # explicit transactions
            con.row_factory = sqlite3.Row
            return con
        except sqlite3.DatabaseError as err:
            raise StoreError(f"{p}: cannot open as SQLite ({err})") from None

    @staticmethod
    def _connect_readonly(p: Path) -> sqlite3.Connection:
        """A read-only connection (``mode=ro``), also for a store in a read-only directory.

        A WAL database opened ``mode=ro`` needs its ``-shm`` file, which SQLite
        cannot create in a directory it may not write; there the file is
        opened ``immutable=1`` instead (nobody can be writing it either).
        """
        uri = p.resolve().as_uri()
        con = sqlite3.connect(f"{uri}?mode=ro", uri=True, timeout=30)
        try:
            con.execute("SELECT count(*) FROM sqlite_master").fetchone()
            return con
        except sqlite3.OperationalError:
            con.close()
        wal = Path(str(p) + "-wal")
        if wal.exists() and wal.stat().st_size > 0:
            raise StoreError(
                f"{p}: cannot read it here: its write-ahead log ({wal.name}) holds changes and "
                "the directory is not writable (copy both files to a writable directory)"
            )
        return sqlite3.connect(f"{uri}?mode=ro&immutable=1", uri=True, timeout=30)

    def _set_wal(self) -> None:
        with self._guard("setting WAL mode"):
            self.con.execute("PRAGMA journal_mode=WAL")
            # WAL + NORMAL: commits survive the death of any process (SIGKILL, OOM);
            # only an OS crash may drop the newest commits, which a resume reruns
            self.con.execute("PRAGMA synchronous=NORMAL")

    @contextlib.contextmanager
    def _guard(self, what: str) -> Iterator[None]:
        try:
            yield
        except sqlite3.DatabaseError as err:
            raise StoreError(f"{self.path}: {what} failed ({err})") from None

    def _create(self, meta: Mapping[str, Any], plan: Sequence[tuple[int, str, str]]) -> None:
        cols = ",\n  ".join(f"{_quote(c)} {t}" for c, t in METRIC_COLUMNS.items())
        with self._guard("creating the store"):
            self.con.execute("BEGIN IMMEDIATE")
            self.con.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            self.con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            self.con.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            self.con.execute(
                "CREATE TABLE plan (idx INTEGER PRIMARY KEY, case_key TEXT NOT NULL UNIQUE, "
                "params TEXT NOT NULL)"
            )
            self.con.execute(
                f"""CREATE TABLE cases (
  case_key TEXT PRIMARY KEY REFERENCES plan(case_key),
  idx INTEGER NOT NULL UNIQUE,
  params TEXT NOT NULL,
  {cols},
  wall_s REAL,
  worker TEXT,
  engine TEXT,
  finished_at TEXT NOT NULL
)"""
            )
            axes = list(meta.get("axes", []))
            taken = {"case_key", "idx", "params", *METRIC_COLUMNS, *EXECUTION_COLUMNS}
            # an axis named like a result column (a `controller` table axis) gets a prefix
            extra = "".join(
                f", json_extract(params, {_sql_str('$.' + _quote(a))}) AS "
                f"{_quote(a if a not in taken else 'axis:' + a)}"
                for a in axes
            )
            self.con.execute(_FAILURES_TABLE)
            self.con.execute(f"CREATE VIEW results AS SELECT *{extra} FROM cases ORDER BY idx")
            rows = {
                "format": FORMAT,
                "schema_version": str(SCHEMA_VERSION),
                "created": _now(),
                **{k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()},
            }
            rows["plan_digest"] = _plan_digest(rows, [(i, k, q) for i, k, q in plan])
            self.con.executemany("INSERT INTO meta VALUES (?, ?)", sorted(rows.items()))
            self.con.executemany("INSERT INTO plan VALUES (?, ?, ?)", plan)
            self.con.execute("COMMIT")

    def _validate(self) -> None:
        p = self.path
        try:
            app = self.con.execute("PRAGMA application_id").fetchone()[0]
            q = "SELECT name FROM sqlite_master WHERE type IN ('table', 'view')"
            tables = {r[0] for r in self.con.execute(q)}
        except sqlite3.DatabaseError as err:
            raise StoreError(f"{p}: corrupt or not an SQLite database ({err})") from None
        if app != APPLICATION_ID or "meta" not in tables:
            raise StoreError(f"{p}: an SQLite file, but not a cooplift sweep store")
        with self._guard("checking the store"):
            check = self.con.execute("PRAGMA quick_check").fetchone()[0]
        if check != "ok":
            raise StoreError(f"{p}: the database is corrupt ({check})")
        meta = self.meta()
        if meta.get("format") != FORMAT:
            raise StoreError(f"{p}: an SQLite file, but not a cooplift sweep store")
        try:
            version = int(meta.get("schema_version", "0"))
        except ValueError:
            version = -1
        if version != SCHEMA_VERSION:
            raise StoreError(
                f"{p}: store schema version {meta.get('schema_version')!r}, this cooplift "
                f"reads version {SCHEMA_VERSION}"
            )
        missing = {"plan", "cases", "results"} - tables
        if missing:
            raise StoreError(f"{p}: incomplete store (missing {', '.join(sorted(missing))})")
        self._check_meta(meta)
        self._check_plan(meta)

    def _check_meta(self, meta: Mapping[str, str]) -> None:
        """Every value the reports read parses (a hand-edited value is a one-line error)."""
        p = self.path

        def bad(key: str, expected: str) -> StoreError:
            return StoreError(
                f"{p}: damaged store: meta {key!r} should be {expected}, it is "
                f"{_short(meta.get(key))}"
            )

        for key in ("plan_hash", "n_cases", "error_bound"):
            if key not in meta:
                raise StoreError(f"{p}: damaged store: meta {key!r} is missing")
        h = meta["plan_hash"]
        if len(h) != 64 or any(ch not in "0123456789abcdef" for ch in h):
            raise bad("plan_hash", "a SHA-256 hex digest")
        try:
            n = int(meta["n_cases"])
        except ValueError:
            raise bad("n_cases", "an integer") from None
        if n < 1:
            raise bad("n_cases", "an integer >= 1")
        try:
            e = float(meta["error_bound"])
        except ValueError:
            raise bad("error_bound", "a number [m]") from None
        if not (e > 0 and e < float("inf")):
            raise bad("error_bound", "a positive finite number [m]")
        if "error_after" in meta:
            try:
                ea = float(meta["error_after"])
            except ValueError:
                raise bad("error_after", "a number [s]") from None
            if not (ea >= 0 and ea < float("inf")):
                raise bad("error_after", "a finite number >= 0 [s]")
        if "axes" in meta:
            try:
                axes = json.loads(meta["axes"])
            except (ValueError, RecursionError):
                raise bad("axes", "a JSON list of axis paths") from None
            if not (isinstance(axes, list) and all(isinstance(a, str) for a in axes)):
                raise bad("axes", "a JSON list of axis paths")

    def _check_plan(self, meta: Mapping[str, str]) -> None:
        """The ``plan`` table is the plan its hash and count describe, and rows belong to it."""
        import hashlib

        p = self.path
        h = hashlib.sha256()
        n = 0
        rows = []
        with self._guard("checking the plan"):
            for idx, key, params in self.con.execute(
                "SELECT idx, case_key, params FROM plan ORDER BY idx"
            ):
                if not isinstance(key, str):
                    raise StoreError(f"{p}: damaged store: a plan row has no case key")
                h.update(key.encode())
                rows.append((idx, key, params))
                n += 1
            stray = self.con.execute(
                "SELECT count(*) FROM cases WHERE case_key NOT IN (SELECT case_key FROM plan)"
            ).fetchone()[0]
        if n != int(meta["n_cases"]):
            raise StoreError(
                f"{p}: damaged store: the plan table has {n} cases, its meta says "
                f"{meta['n_cases']}; refusing to read or extend it"
            )
        if h.hexdigest() != meta["plan_hash"]:
            raise StoreError(
                f"{p}: damaged store: the plan table does not match its plan hash "
                "(edited?); refusing to read or extend it"
            )
        if stray:
            raise StoreError(f"{p}: damaged store: {stray} stored case(s) are not in its plan")
        # a store written before the digest was kept has only the plan hash (checked above)
        if "plan_digest" in meta and _plan_digest(meta, rows) != meta["plan_digest"]:
            raise StoreError(
                f"{p}: damaged store: the plan (its cases' parameters or the sweep's settings) "
                "does not match the digest it was stored with (edited?); refusing to read or "
                "extend it"
            )

    def lock_for_run(self) -> None:
        """Take the store's run lock: one sweep process writes a store at a time.

        An exclusive ``flock`` on the file itself (SQLite uses POSIX record
        locks, which are independent), held until :meth:`close` or the end of
        the process, also by SIGKILL.  A second ``cooplift sweep`` on the same
        file is refused with a one-line :class:`StoreError`; readers (``sweep
        status``/``report``) take no lock.  To share a sweep's work between
        machines, run it once on a Dask cluster (``--scheduler``).
        """
        import fcntl

        fd = os.open(self.path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(
                f"{self.path}: another `cooplift sweep` is running on this file; wait for it "
                "(or stop it) and run again to resume"
            ) from None
        except OSError:
            os.close(fd)  # a file system without flock: no lock, as before
            return
        self._lock_fd: int | None = fd

    def close(self) -> None:
        """Close the connection and release the run lock (idempotent)."""
        with contextlib.suppress(sqlite3.Error):
            self.con.close()
        fd = getattr(self, "_lock_fd", None)
        if fd is not None:
            self._lock_fd = None
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> SweepStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ reading
    def meta(self) -> dict[str, str]:
        """The ``meta`` table as a dict of strings."""
        with self._guard("reading meta"):
            return {r[0]: r[1] for r in self.con.execute("SELECT key, value FROM meta")}

    def n_planned(self) -> int:
        """Number of cases in the sweep."""
        with self._guard("reading the plan"):
            return int(self.con.execute("SELECT count(*) FROM plan").fetchone()[0])

    def plan_index(self) -> dict[str, int]:
        """Case key -> index of every planned case, as recorded when the store was created."""
        with self._guard("reading the plan"):
            return {r[0]: int(r[1]) for r in self.con.execute("SELECT case_key, idx FROM plan")}

    def done_keys(self) -> set[str]:
        """Case keys already stored."""
        with self._guard("reading cases"):
            return {r[0] for r in self.con.execute("SELECT case_key FROM cases")}

    def rows(self) -> list[dict[str, Any]]:
        """Every stored case (the ``results`` view), ordered by case index."""
        with self._guard("reading cases"):
            return [dict(r) for r in self.con.execute("SELECT * FROM results")]

    def failures(self) -> list[dict[str, Any]]:
        """Cases that failed and are not stored (``idx, case_key, kind, reason, attempts,
        last_at``), by case index; empty for a store written before failures were kept."""
        with self._guard("reading failures"):
            have = self.con.execute(
                "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'failures'"
            ).fetchone()[0]
            if not have:
                return []
            q = (
                "SELECT idx, case_key, kind, reason, attempts, last_at FROM failures "
                "WHERE case_key NOT IN (SELECT case_key FROM cases) ORDER BY idx"
            )
            return [dict(r) for r in self.con.execute(q)]

    def counts(self) -> dict[str, int]:
        """Stored cases per status."""
        with self._guard("reading cases"):
            q = "SELECT status, count(*) FROM cases GROUP BY status ORDER BY status"
            return {r[0]: int(r[1]) for r in self.con.execute(q)}

    # ------------------------------------------------------------ writing
    _COLS = ("case_key", "idx", "params", *METRIC_COLUMNS, *EXECUTION_COLUMNS)

    def insert(self, row: Mapping[str, Any]) -> bool:
        """Store one finished case in its own transaction; False if it was already there."""
        return self.insert_many([row]) == 1

    def insert_many(self, rows: Sequence[Mapping[str, Any]]) -> int:
        """Store finished cases in one transaction; returns how many were new.

        A case already stored (by an earlier run) is left as it is, so a case
        is never stored twice.  If the transaction fails (the disk is full),
        the rows are retried one transaction each, so every row that fits is
        kept before the :class:`StoreError` propagates.
        """
        if self.readonly:
            raise StoreError(f"{self.path}: opened read-only")
        if not rows:
            return 0
        try:
            return self._insert(rows)
        except StoreError:
            if len(rows) == 1:
                raise
        n = 0
        for row in rows:  # keep whatever fits, then report the failure
            n += self._insert([row])
        return n

    def record_failures(self, failures: Sequence[tuple[str, int, str, str]]) -> None:
        """Note ``(case_key, idx, kind, reason)`` of cases that failed (one transaction).

        ``kind`` is ``"raised"`` or ``"crashed"``; a case that failed before
        counts one more attempt.  Nothing goes into ``cases``: the next run
        retries these cases.
        """
        if self.readonly:
            raise StoreError(f"{self.path}: opened read-only")
        if not failures:
            return
        now = _now()
        sql = (
            "INSERT INTO failures (case_key, idx, kind, reason, attempts, last_at) "
            "VALUES (?, ?, ?, ?, 1, ?) ON CONFLICT(case_key) DO UPDATE SET "
            "kind = excluded.kind, reason = excluded.reason, attempts = attempts + 1, "
            "last_at = excluded.last_at"
        )
        with self._guard("recording failed cases"):
            self.con.execute("BEGIN IMMEDIATE")
            try:
                self.con.executemany(sql, [(k, i, kind, r, now) for k, i, kind, r in failures])
                self.con.execute("COMMIT")
            except BaseException:
                if self.con.in_transaction:
                    self.con.execute("ROLLBACK")
                raise

    def _insert(self, rows: Sequence[Mapping[str, Any]]) -> int:
        cols = [*self._COLS, "finished_at"]
        now = _now()
        values = [[row.get(c) for c in self._COLS] + [now] for row in rows]
        sql = (
            f"INSERT INTO cases ({', '.join(_quote(c) for c in cols)}) "
            f"VALUES ({', '.join('?' * len(cols))}) ON CONFLICT(case_key) DO NOTHING"
        )
        with self._guard("writing a case"):
            before = self.con.total_changes
            self.con.execute("BEGIN IMMEDIATE")
            try:
                self.con.executemany(sql, values)
                if self._clears_failures:
                    self.con.executemany(
                        "DELETE FROM failures WHERE case_key = ?", [(v[0],) for v in values]
                    )
                self.con.execute("COMMIT")
            except BaseException:
                # a Ctrl-C may land after COMMIT: roll back only an open transaction, so
                # the interrupt (not a "no transaction is active" error) is what propagates
                if self.con.in_transaction:
                    self.con.execute("ROLLBACK")
                raise
        return self.con.total_changes - before


_FAILURES_TABLE = """CREATE TABLE IF NOT EXISTS failures (
  case_key TEXT PRIMARY KEY REFERENCES plan(case_key),
  idx INTEGER NOT NULL,
  kind TEXT NOT NULL,
  reason TEXT NOT NULL,
  attempts INTEGER NOT NULL,
  last_at TEXT NOT NULL
)"""


#: The meta entries a sweep's plan is made of (with the plan rows, in its digest).
_PLAN_META = (
    "format",
    "schema_version",
    "name",
    "description",
    "scenario",
    "kind",
    "sampling",
    "plan_hash",
    "n_cases",
    "axes",
    "error_bound",
    "error_after",
    "spec",
)


def _plan_digest(meta: Mapping[str, Any], rows: Sequence[tuple[Any, Any, Any]]) -> str:
    """SHA-256 of the plan as stored: its settings (meta) and every ``(idx, key, params)`` row.

    Kept in meta ``plan_digest`` when the store is created; a store whose plan
    or settings were edited afterwards no longer matches it.
    """
    import hashlib

    h = hashlib.sha256()
    head = {k: meta.get(k) for k in _PLAN_META}
    h.update(json.dumps(head, sort_keys=True, separators=(",", ":")).encode())
    for row in rows:
        h.update(b"\n" + json.dumps(list(row), separators=(",", ":")).encode())
    return h.hexdigest()


@contextlib.contextmanager
def _side_files_kept(p: Path) -> Iterator[None]:
    """On a refusal inside the block, remove the ``-wal``/``-shm`` files the block created.

    SQLite creates them beside a WAL database when it opens it; a store that is
    refused is left as it was found: side files it had are kept, none are added.
    """
    sides = [Path(f"{p}{suffix}") for suffix in ("-wal", "-shm")]
    had = {side: os.path.lexists(side) for side in sides}
    try:
        yield
    except BaseException:
        for side, existed in had.items():
            if not existed:
                with contextlib.suppress(OSError):
                    side.unlink()
        raise


def _short(v: object, limit: int = 80) -> str:
    r = repr(v)
    return r if len(r) <= limit else r[: limit - 3] + "..."


def _sql_str(s: str) -> str:
    return "'" + s.replace("'", "''") + "'"
