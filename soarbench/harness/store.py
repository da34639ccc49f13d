"""The results store: one SQLite file (WAL mode) holding every flown episode, resumable by key.

Where the file lives
    ``ResultStore(PATH)`` (the CLI's ``--results PATH``) opens ``PATH`` itself when it names a file
    with a suffix (``runs/paper.sqlite``); when ``PATH`` is an existing directory or has no suffix
    (``runs/paper``) the store is ``PATH/results.sqlite``. Missing parent directories are created.
    See :func:`resolve_store_path`. Only a path that does not exist is made a new store, and only when
    asked (``create=True``, ``soarbench run``); an existing empty (0-byte) file, or an SQLite file
    without soarbench's tables, is refused: it is somebody's file, not a new store.

Schema (version 2)
    ``meta(key TEXT PRIMARY KEY, value TEXT)``
        ``format = 'soarbench-results'`` and ``schema_version = '2'``. A file without them, or with
        another version, is refused with a one-line ``ValueError`` and left untouched. Any schema
        object that is not one of the store's own (a trigger, a view, an extra table or index) is
        refused the same way: a trigger planted in a store would run inside every later write.
    ``episodes``
        one row per :class:`EpisodeKey`, ``UNIQUE(scenario_digest, controller, controller_version,
        seed, fidelity, suite)``, plus ``scenario_name``, ``scenario_json``, ``privileged``
        (0/1), ``status``, ``end_reason``, ``message``, ``metrics_json`` (JSON object of floats in
        the units of ``soarbench.harness.metrics``, and under the key ``metrics_version`` an object
        metric name -> version of each metric computed from the trajectory; absent in rows written
        before metrics had versions), ``soarbench_version``, ``git_commit`` and
        ``created_at`` (UTC ISO 8601 of the write; provenance only, never compared or exported by
        default), and ``checksum``: the sha256 of the row's canonical content (every column above
        and the row's trajectory, blob included: :func:`row_checksum`), verified on every read
        (``records``, ``statuses``, ``keys``, ``trajectory``, ``verify``); a row that does not match,
        or whose status is not one of :class:`Status`, is refused in one line naming the row. It
        detects damage and edits made outside soarbench (bit flips, a changed metric); it is not a
        signature: whoever can write the file can also compute a checksum.
    ``trajectories``
        one row per episode (``episode_id`` references ``episodes.id``): ``columns_json`` (the
        column names in order), ``n_rows`` (samples per column, 1 s apart), ``encoding`` and
        ``data``. Encoding ``f8-shuffle-zlib``: the columns as little-endian float64, concatenated
        column after column, byte-shuffled (all first bytes, then all second bytes, ...) and
        zlib-compressed. Decoding gives the stored floats back bit for bit; no pickle anywhere.
    ``leases(key TEXT PRIMARY KEY, pid, host, claimed_at)``
        an episode being flown: :meth:`ResultStore.claim` takes a key before its episode is flown,
        :meth:`ResultStore.release` gives it back, so several runs on one store fly each episode
        once. A lease whose process is gone (same host, pid not alive) is stale and taken over; a
        lease of another host is honoured for ``LEASE_STALE_AFTER_S``.

Upgrading a version 1 store [C]
    A store of schema version 1 (before row checksums and leases) is upgraded in place the first time
    it is opened for writing (``soarbench results PATH`` or ``soarbench run``): one transaction adds
    the columns and computes each existing row's checksum from its content as it is then (trusted
    once). Opened read-only (``soarbench report``) it is refused with one line naming that command.

Concurrency and crashes
    Several processes may write to one file: WAL lets readers run beside the one writer, each
    ``write`` is one short ``BEGIN IMMEDIATE`` transaction (records are validated and encoded before
    the lock is taken) and a busy timeout (30 s by default) queues writers instead of failing them.
    A process killed mid-write loses only its open transaction: SQLite rolls it back on the next
    open, every committed row stays complete. WAL needs a local filesystem (not NFS/SMB).
    Open one ``ResultStore`` per process; a pickled store reopens itself in the receiving process.

Export to CSV or Parquet lives apart, in :mod:`soarbench.harness.export`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import operator
import os
import socket
import sqlite3
import stat
import tempfile
import time
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any
from urllib.parse import quote

import numpy as np

from soarbench.harness.records import EpisodeKey, EpisodeRecord, Status

__all__ = [
    "DEFAULT_FILENAME",
    "LEASE_STALE_AFTER_S",
    "SCHEMA_VERSION",
    "ResultStore",
    "resolve_store_path",
    "row_checksum",
]

DEFAULT_FILENAME = "results.sqlite"
SCHEMA_VERSION = 2
# A lease of another host cannot be checked for a live process: it is honoured this long (s) [C], longer
# than any one episode or reference solve (the longest, a turbulent interface solve, takes ~50 min).
LEASE_STALE_AFTER_S = 6 * 3600.0
_FORMAT = "soarbench-results"
# 'Soar' in the header's application_id, so that `file(1)` and other tools can tell a store apart.
_APPLICATION_ID = 0x536F6172
_ENCODING = "f8-shuffle-zlib"
_FLOAT64_LE = np.dtype("<f8")
_INT64_RANGE = (-(2**63), 2**63 - 1)  # SQLite INTEGER is a signed 64-bit integer
_KNOWN_STATUSES = frozenset(value for name, value in vars(Status).items() if name.isupper())

_METRICS_VERSION = "metrics_version"  # soarbench.harness.metrics.METRICS_VERSION_KEY (the store imports no metric)
_KEY_COLUMNS = ("scenario_digest", "controller", "controller_version", "seed", "fidelity", "suite")
# The one deterministic order of records() and of every export; the trailing key columns break ties
# between two digests or versions that share a scenario name.
_ORDER_BY = "suite, scenario_name, controller, seed, fidelity, controller_version, scenario_digest"

_LEASES_TABLE = """CREATE TABLE leases (
        key        TEXT    PRIMARY KEY,
        pid        INTEGER NOT NULL,
        host       TEXT    NOT NULL,
        claimed_at REAL    NOT NULL
    )"""
_SCHEMA = (
    """CREATE TABLE meta (
        key   TEXT PRIMARY KEY,
        value TEXT NOT NULL
    )""",
    """CREATE TABLE episodes (
        id                 INTEGER PRIMARY KEY,
        scenario_digest    TEXT    NOT NULL,
        controller         TEXT    NOT NULL,
        controller_version TEXT    NOT NULL,
        seed               INTEGER NOT NULL,
        fidelity           TEXT    NOT NULL,
        suite              TEXT    NOT NULL,
        scenario_name      TEXT    NOT NULL,
        scenario_json      TEXT    NOT NULL,
        privileged         INTEGER NOT NULL CHECK (privileged IN (0, 1)),
        status             TEXT    NOT NULL,
        end_reason         TEXT,
        message            TEXT,
        metrics_json       TEXT    NOT NULL,
        soarbench_version  TEXT    NOT NULL,
        git_commit         TEXT    NOT NULL,
        created_at         TEXT    NOT NULL,
        checksum           TEXT    NOT NULL DEFAULT '',
        UNIQUE (scenario_digest, controller, controller_version, seed, fidelity, suite)
    )""",
    "CREATE INDEX episodes_report_order ON episodes (suite, scenario_name, controller, seed, fidelity)",
    """CREATE TABLE trajectories (
        episode_id   INTEGER PRIMARY KEY REFERENCES episodes (id) ON DELETE CASCADE,
        columns_json TEXT    NOT NULL,
        n_rows       INTEGER NOT NULL CHECK (n_rows >= 0),
        encoding     TEXT    NOT NULL,
        data         BLOB    NOT NULL
    )""",
    _LEASES_TABLE,
)
# The schema objects a store holds (type, name) besides SQLite's own statistics tables; anything else is refused.
_OWN_OBJECTS = frozenset({
    ("table", "meta"), ("table", "episodes"), ("table", "trajectories"), ("table", "leases"),
    ("index", "episodes_report_order"), ("index", "sqlite_autoindex_meta_1"),
    ("index", "sqlite_autoindex_episodes_1"), ("index", "sqlite_autoindex_leases_1"),
})
_COLUMNS = {
    "meta": ("key", "value"),
    "episodes": ("id", "scenario_digest", "controller", "controller_version", "seed", "fidelity", "suite",
                 "scenario_name", "scenario_json", "privileged", "status", "end_reason", "message", "metrics_json",
                 "soarbench_version", "git_commit", "created_at", "checksum"),
    "trajectories": ("episode_id", "columns_json", "n_rows", "encoding", "data"),
    "leases": ("key", "pid", "host", "claimed_at"),
}

_EPISODE_INSERT = (
    "INSERT INTO episodes (scenario_digest, controller, controller_version, seed, fidelity, suite,"
    " scenario_name, scenario_json, privileged, status, end_reason, message, metrics_json,"
    " soarbench_version, git_commit, created_at, checksum)"
    " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
    # Only a clash on the episode key is skipped (resume = rerun); any other violation still raises.
    " ON CONFLICT (scenario_digest, controller, controller_version, seed, fidelity, suite) DO NOTHING"
)
_TRAJECTORY_INSERT = (
    "INSERT INTO trajectories (episode_id, columns_json, n_rows, encoding, data) VALUES (?, ?, ?, ?, ?)"
)
_RECORD_SELECT = (
    "SELECT e.scenario_digest, e.controller, e.controller_version, e.seed, e.fidelity, e.suite,"
    " e.scenario_name, e.scenario_json, e.privileged, e.status, e.end_reason, e.message, e.metrics_json,"
    " e.soarbench_version, e.git_commit, e.created_at, e.id, e.checksum, t.columns_json, t.n_rows, t.encoding,"
    " t.data FROM episodes e LEFT JOIN trajectories t ON t.episode_id = e.id"
    " WHERE (:suite IS NULL OR e.suite = :suite) AND (:controller IS NULL OR e.controller = :controller)"
    f" ORDER BY {', '.join('e.' + name.strip() for name in _ORDER_BY.split(','))}"
)
_EPISODE_FIELDS = 16  # the episode columns of a row before its id (_EPISODE_INSERT's order)


def row_checksum(episode_row: Sequence[Any], trajectory_row: Sequence[Any] | None) -> str:
    """sha256 (hex) of one episode's canonical content: its 16 episode columns and its trajectory row.

    Canonical: the values as a JSON array in ``_EPISODE_INSERT``'s column order, the trajectory's
    ``columns_json``, ``n_rows``, ``encoding`` and the sha256 of its blob (null where no trajectory row
    exists), so any changed byte of a row, its blob included, changes the checksum.
    """
    values = list(episode_row[:_EPISODE_FIELDS])
    if trajectory_row is None or trajectory_row[-1] is None:
        values.append(None)
    else:
        columns_json, n_rows, encoding, data = trajectory_row[-4:]
        values.append([columns_json, n_rows, encoding, hashlib.sha256(bytes(data)).hexdigest()])
    text = json.dumps(values, ensure_ascii=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def resolve_store_path(path: str | os.PathLike[str]) -> Path:
    """The store file that ``--results PATH`` names.

    ``PATH`` itself when it has a suffix (and is not a directory); ``PATH/results.sqlite`` when
    ``PATH`` is an existing directory or has no suffix. Nothing is created here.

    Raises ``ValueError`` (one line naming the path) when a suffix-less ``PATH`` is an existing file,
    where a directory is expected.
    """
    given = Path(path).expanduser()
    if given.is_dir():
        return given / DEFAULT_FILENAME
    if given.suffix == "":
        if given.exists():
            raise ValueError(
                f"results path {given}: is a file, but a path without a suffix names a results directory"
                f" (give the store file with its suffix, e.g. {given}.sqlite)"
            )
        return given / DEFAULT_FILENAME
    return given


@contextlib.contextmanager
def _transaction(conn: sqlite3.Connection, begin: str) -> Iterator[None]:
    """``begin`` ... COMMIT around the block; ROLLBACK if it raises (an interrupt included).

    ROLLBACK only while the transaction is still open: an interrupt (SIGTERM, Ctrl-C) can land just
    after COMMIT returned, and a ROLLBACK then would replace the interrupt with an sqlite error.
    """
    conn.execute(begin)
    try:
        yield
        conn.execute("COMMIT")
    except BaseException:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
        raise


class ResultStore:
    """The SQLite results store of one ``--results PATH``; see the module docstring for the schema.

    ``ResultStore(path)`` creates the store (and missing directories) if no file is at its path, checks
    an existing one and refuses anything else with a one-line ``ValueError`` naming the path: a file
    that is not a soarbench store (an empty file included), an unknown schema version or schema
    object, a read-only file, a directory that cannot be created, a path the system cannot name (too
    long). A refused file is never modified. ``create=False`` refuses a path where no store exists
    instead of creating one (what a command that only reads asks: ``soarbench results /`` must not
    make ``/results.sqlite``). ``readonly=True`` opens an existing store for reading only (a read-only
    file, a committed reference store); ``write`` then refuses. ``busy_timeout_s`` (s) is how long a
    call waits for another process's write lock.

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike[str], *, readonly: bool = False,
                 busy_timeout_s: float = 30.0, create: bool = True) -> None:
        if sqlite3.sqlite_version_info < (3, 24, 0):  # ON CONFLICT ... DO NOTHING needs 3.24
            raise RuntimeError(
                f"the results store needs SQLite >= 3.24, this Python has {sqlite3.sqlite_version}")
        self.path = Path(path)
        try:
            self.path = resolve_store_path(path)
        except OSError as err:  # ENAMETOOLONG, ELOOP, ...: the system cannot even look at the path
            raise self._fail(f"unusable path ({err.strerror or err})") from None
        self.readonly = readonly
        self.create = create and not readonly
        self.busy_timeout_s = float(busy_timeout_s)
        self._pid = os.getpid()
        self._host = socket.gethostname()
        self._conn: sqlite3.Connection | None = None
        try:
            self._conn = self._open()
        except OSError as err:
            raise self._fail(f"unusable path ({err.strerror or err})") from None

    # ----------------------------------------------------------------------------------- opening

    def _fail(self, what: str) -> ValueError:
        where = str(self.path)
        if len(where) > 200:  # a 5000-character path would bury the reason
            where = f"{where[:80]}...{where[-80:]} ({len(where)} characters)"
        return ValueError(f"results store {where}: {what}")

    def _open(self) -> sqlite3.Connection:
        path = self.path
        if path.exists() and not path.is_file():
            raise self._fail("is not a regular file (a directory or a special file)")
        if path.exists() and path.stat().st_size == 0:
            raise self._fail("is an empty (0-byte) file, not a results store; remove it to start a new store there")
        if not path.exists() and not self.create:
            raise self._fail("does not exist (nothing to read)")
        if self.readonly:
            # mode=ro: SQLite itself refuses every write, so reading can never change the file.
            uri = f"file:{quote(str(path.absolute()))}?mode=ro"
            wal = path.with_name(path.name + "-wal")
            if not _has_write_bits(path) and not (wal.exists() and wal.stat().st_size > 0):
                # A read-only store with nothing pending in its WAL (a reference result) cannot change
                # under us: immutable reads it without creating -shm/-wal files beside it.
                uri += "&immutable=1"
            conn = self._connect(uri, uri=True)
        else:
            self._check_writable_location()
            if not path.exists():
                self._create_new()
            # An existing file is checked before anything is written to it: a foreign database is refused
            # without a single byte of it changed.
            conn = self._connect(str(path))
        try:
            self._check_schema(conn)
            self._check_integrity(conn)
            if not self.readonly:
                self._enable_wal(conn)
                # FULL: a committed batch is on disk, not only in the OS cache, before write() returns.
                conn.execute("PRAGMA synchronous = FULL")
                self._upgrade(conn)
            # every row's checksum and status, once per open: whoever opens a store (results, report, run,
            # optimal) refuses a damaged one before reading or writing anything of it
            try:
                rows = conn.execute(_RECORD_SELECT, {"suite": None, "controller": None}).fetchall()
            except sqlite3.DatabaseError as err:
                raise self._fail(f"damaged results store ({err}); nothing was read or written") from None
            for row in rows:
                self._check_row(row)
        except BaseException:
            conn.close()
            raise
        return conn

    def _create_new(self) -> None:
        """Make the store at ``self.path``, which does not exist: built whole in a file of its own beside
        it, then linked into place, which fails if another process made the store meanwhile (its store
        is then opened). So only a path with no file becomes a new store, never an existing empty one."""
        path = self.path
        fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".new")
        os.close(fd)
        try:
            os.unlink(temporary)  # SQLite makes the file; mkstemp only reserved a unique name
            conn = self._connect(temporary)
            try:
                with _transaction(conn, "BEGIN IMMEDIATE"):
                    for statement in _SCHEMA:
                        conn.execute(statement)
                    conn.executemany("INSERT INTO meta (key, value) VALUES (?, ?)",
                                     [("format", _FORMAT), ("schema_version", str(SCHEMA_VERSION))])
                    conn.execute(f"PRAGMA application_id = {_APPLICATION_ID}")
            finally:
                conn.close()
            with contextlib.suppress(FileExistsError):  # another process linked its own first: use that
                os.link(temporary, path)
        except sqlite3.Error as err:
            raise self._fail(f"cannot create: {err}") from None
        finally:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            for leftover in (temporary + "-journal",):
                with contextlib.suppress(OSError):
                    os.unlink(leftover)

    def _check_writable_location(self) -> None:
        path = self.path
        directory = path.parent
        try:
            if self.create:
                directory.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            blocker = _first_non_directory(directory)
            raise self._fail(f"{blocker} is a file where a directory is expected") from None
        except OSError as err:
            raise self._fail(f"cannot create directory {directory}: {err.strerror}") from None
        if not directory.is_dir():
            raise self._fail(f"{directory} is a file where a directory is expected")
        if path.exists():
            # Also the permission bits, not only access(): root may write anything, but a store
            # chmod'ed read-only (a reference result) is meant to stay as it is.
            if not os.access(path, os.W_OK) or not _has_write_bits(path):
                raise self._fail("the file is read-only (open it with readonly=True to read it)")
        # WAL keeps PATH-wal and PATH-shm beside the store, so the directory itself must be writable.
        if not os.access(directory, os.W_OK):
            raise self._fail(f"directory {directory} is not writable")

    def _connect(self, target: str, *, uri: bool = False) -> sqlite3.Connection:
        try:
            # isolation_level=None: no implicit transactions; write() opens and commits its own.
            conn = sqlite3.connect(target, uri=uri, timeout=self.busy_timeout_s, isolation_level=None)
            conn.execute(f"PRAGMA busy_timeout = {int(self.busy_timeout_s * 1000)}")
            conn.execute("PRAGMA foreign_keys = ON")
        except sqlite3.Error as err:
            raise self._fail(f"cannot open: {err}") from None
        return conn

    def _enable_wal(self, conn: sqlite3.Connection) -> None:
        deadline = time.monotonic() + self.busy_timeout_s
        while True:
            try:
                mode = conn.execute("PRAGMA journal_mode").fetchone()[0]
                if str(mode).lower() != "wal":
                    mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                break
            except sqlite3.OperationalError as err:
                # Switching needs the file to itself for a moment, and SQLite reports a clash here at
                # once instead of through the busy handler (two processes opening one new store).
                if time.monotonic() > deadline or not _is_busy(err):
                    raise self._fail(f"cannot switch to WAL mode: {err}") from None
                time.sleep(0.02)
            except sqlite3.DatabaseError as err:
                raise self._fail(f"cannot switch to WAL mode: {err}") from None
        if str(mode).lower() != "wal":
            raise self._fail(f"cannot switch to WAL mode (SQLite kept journal_mode={mode})")

    def _check_schema(self, conn: sqlite3.Connection) -> None:
        """Refuse (one line) a file that is not a soarbench store of a known version with only its own objects."""
        try:
            with _transaction(conn, "BEGIN"):
                objects = {(kind, name) for kind, name in
                           conn.execute("SELECT type, name FROM sqlite_master")}
                tables = {name for kind, name in objects if kind == "table"}
                self._check_meta(conn, tables)
                version = self._version(conn)
                own = _OWN_OBJECTS if version == SCHEMA_VERSION else _OWN_OBJECTS - {
                    ("table", "leases"), ("index", "sqlite_autoindex_leases_1")}
                # SQLite's own statistics tables (ANALYZE) hold no code; everything else must be ours
                foreign = sorted(o for o in objects - own if not o[1].startswith("sqlite_stat"))
                if foreign:
                    kind, name = foreign[0]
                    more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
                    raise self._fail(f"unknown schema object {kind} {name!r}{more}: a results store holds only"
                                     " its own tables; nothing was read or written (remove it with sqlite3 if it"
                                     " is yours)")
                for table, expected in _COLUMNS.items():
                    if table == "leases" and version != SCHEMA_VERSION:
                        continue
                    found = tuple(row[1] for row in conn.execute(f"PRAGMA table_info({table})"))
                    if version != SCHEMA_VERSION and table == "episodes":
                        expected = expected[:-1]  # version 1: no checksum yet
                    if found != expected:
                        raise self._fail(f"damaged results store (table {table} has columns {', '.join(found)},"
                                         f" expected {', '.join(expected)}); nothing was read or written")
        except sqlite3.DatabaseError as err:
            # "file is not a database", "database disk image is malformed", ...
            raise self._fail(f"not a soarbench results store ({err})") from None

    @staticmethod
    def _version(conn: sqlite3.Connection) -> int:
        return int(dict(conn.execute("SELECT key, value FROM meta").fetchall())["schema_version"])

    def _upgrade(self, conn: sqlite3.Connection) -> None:
        """A version 1 store made version 2 in one transaction: the checksum column, each row's checksum, leases."""
        with _transaction(conn, "BEGIN IMMEDIATE"):
            if self._version(conn) == SCHEMA_VERSION:  # another process upgraded it while this one waited
                return
            conn.execute("ALTER TABLE episodes ADD COLUMN checksum TEXT NOT NULL DEFAULT ''")
            conn.execute(_LEASES_TABLE)
            sql = _RECORD_SELECT.replace("e.checksum", "e.id")
            rows = conn.execute(sql, {"suite": None, "controller": None}).fetchall()
            conn.executemany("UPDATE episodes SET checksum = ? WHERE id = ?",
                             [(row_checksum(row[:_EPISODE_FIELDS], row[-4:]), row[_EPISODE_FIELDS]) for row in rows])
            conn.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))

    def _check_integrity(self, conn: sqlite3.Connection) -> None:
        """PRAGMA quick_check on open: a damaged file is refused (one line) before anything reads or writes it."""
        try:
            problems = [row[0] for row in conn.execute("PRAGMA quick_check(3)")]
        except sqlite3.DatabaseError as err:
            raise self._fail(f"damaged results store ({err}); nothing was read or written") from None
        if problems != ["ok"]:
            raise self._fail(f"damaged results store (SQLite quick_check: {problems[0]}); nothing was read or"
                             " written (recover it with sqlite3 .recover, or use a backup)")

    def _check_meta(self, conn: sqlite3.Connection, tables: set[str]) -> None:
        if "meta" not in tables:
            raise self._fail("not a soarbench results store (an SQLite database without its meta table)")
        meta = dict(conn.execute("SELECT key, value FROM meta").fetchall())
        if meta.get("format") != _FORMAT:
            raise self._fail(f"not a soarbench results store (meta format is {meta.get('format')!r})")
        version = meta.get("schema_version")
        if version == "1" and self.readonly:
            raise self._fail("schema version 1 (before row checksums); upgrade it once with"
                             f" `soarbench results {self.path}` (computes each row's checksum), then read it")
        if version not in ("1", str(SCHEMA_VERSION)):
            raise self._fail(f"schema version {version!r} is not known to this soarbench (it reads"
                             f" {SCHEMA_VERSION} and upgrades 1); use the soarbench version that wrote it")
        missing = {"episodes", "trajectories"} - tables
        if missing:
            raise self._fail(f"damaged results store (missing tables: {', '.join(sorted(missing))})")

    def _connection(self) -> sqlite3.Connection:
        if self._conn is None:
            raise RuntimeError(f"results store {self.path} is closed")
        if os.getpid() != self._pid:
            # An SQLite connection must not cross fork(): its locks belong to the parent.
            raise RuntimeError(
                f"results store {self.path} was opened in process {self._pid} and used in process"
                f" {os.getpid()}; open a ResultStore in each worker (a pickled ResultStore reopens itself)"
            )
        return self._conn

    # ----------------------------------------------------------------------------- lifecycle

    def close(self) -> None:
        """Close the connection (idempotent). Committed rows are already on disk."""
        if self._conn is not None and os.getpid() == self._pid:
            self._conn.close()
        self._conn = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __reduce__(self) -> tuple[Any, ...]:
        # Workers receive the path, not the connection, and open their own.
        return (_reopen, (str(self.path), self.readonly, self.busy_timeout_s))

    def __repr__(self) -> str:
        return f"ResultStore({str(self.path)!r}{', readonly=True' if self.readonly else ''})"

    # --------------------------------------------------------------------------------- writing

    def write(self, records: Iterable[EpisodeRecord], *, replace: bool = False) -> int:
        """Store ``records`` in one transaction; return how many were new (or replaced).

        A record whose key is already stored (by this or another process, or twice in ``records``)
        is skipped, so rerunning a run writes only what is missing. Every record is validated first:
        a bad one raises ``ValueError`` naming its key and field, and nothing of the batch is written.
        ``replace=True`` instead overwrites a stored record of the same key (used only to store a
        better optimal-control reference of the same version: see ``soarbench.optimal.references``).
        """
        if self.readonly:
            raise self._fail("opened readonly=True; cannot write")
        created_at = datetime.now(UTC).isoformat(timespec="microseconds")
        # Encode before taking the lock: JSON and compression of a batch stay outside the transaction,
        # which then holds the file only for the inserts themselves.
        rows = [_encode_record(record, created_at) for record in records]
        if not rows:
            return 0
        conn = self._connection()
        written = 0
        try:
            with _transaction(conn, "BEGIN IMMEDIATE"):
                for episode_row, trajectory_row in rows:
                    if replace:
                        self._delete_row(conn, episode_row[: len(_KEY_COLUMNS)])
                    written += self._insert_row(conn, episode_row, trajectory_row)
        except sqlite3.Error as err:
            err.add_note(f"results store {self.path}")
            raise
        return written

    @staticmethod
    def _delete_row(conn: sqlite3.Connection, key_values: tuple[Any, ...]) -> None:
        where = " AND ".join(f"{column} = ?" for column in _KEY_COLUMNS)
        ids = [row[0] for row in conn.execute(f"SELECT id FROM episodes WHERE {where}", key_values)]
        for episode_id in ids:
            conn.execute("DELETE FROM trajectories WHERE episode_id = ?", (episode_id,))
            conn.execute("DELETE FROM episodes WHERE id = ?", (episode_id,))

    @staticmethod
    def _insert_row(conn: sqlite3.Connection, episode_row: tuple[Any, ...],
                    trajectory_row: tuple[Any, ...]) -> int:
        cursor = conn.execute(_EPISODE_INSERT, episode_row)
        if cursor.rowcount != 1:  # key already stored
            return 0
        conn.execute(_TRAJECTORY_INSERT, (cursor.lastrowid, *trajectory_row))
        return 1

    def update_metrics(self, records: Iterable[EpisodeRecord]) -> int:
        """Store the metrics (and metric versions) of ``records`` over those of their stored rows; nothing else.

        One transaction; a record whose key is not stored is not written. Returns how many rows were
        updated. What ``soarbench results --recompute`` writes: the episode key, the trajectory and
        everything else of a row stay as they are.
        """
        if self.readonly:
            raise self._fail("opened readonly=True; cannot write")
        updates = []
        for record in records:
            where = f"record {record.scenario_name!r} / {record.controller!r} seed {record.seed!r}"
            updates.append((_encode_metrics(record, where), *_key_values(record.key)))
        if not updates:
            return 0
        conn = self._connection()
        select = (_RECORD_SELECT.split(" WHERE ")[0] + " WHERE "
                  + " AND ".join(f"e.{name} = ?" for name in _KEY_COLUMNS))
        updated = 0
        try:
            with _transaction(conn, "BEGIN IMMEDIATE"):
                for metrics_json, *key in updates:
                    row = conn.execute(select, key).fetchone()
                    if row is None:
                        continue
                    self._check_row(row)  # a damaged row is refused, never given a fresh checksum
                    episode_row = (*row[:12], metrics_json, *row[13:_EPISODE_FIELDS])
                    updated += conn.execute("UPDATE episodes SET metrics_json = ?, checksum = ? WHERE id = ?",
                                            (metrics_json, row_checksum(episode_row, row[-4:]),
                                             row[_EPISODE_FIELDS])).rowcount
        except sqlite3.Error as err:
            err.add_note(f"results store {self.path}")
            raise
        return updated

    # --------------------------------------------------------------------------------- reading

    def keys(self) -> set[EpisodeKey]:
        """Every stored episode key (each row's checksum verified)."""
        return set(self.statuses())

    def statuses(self) -> dict[EpisodeKey, str]:
        """Every stored episode key -> its status (what a rerun decides to fly again from).

        Each row is checked (checksum, status) first: a run never reuses a row it would refuse to show.
        """
        statuses = {}
        for row in self._select_rows(None, None):
            self._check_row(row)
            statuses[EpisodeKey(*row[:len(_KEY_COLUMNS)])] = row[9]
        return statuses

    # ---------------------------------------------------------------------------- leases

    def claim(self, keys: Iterable[EpisodeKey], retry: Iterable[str] = ()) -> list[EpisodeKey]:
        """Take a lease on each of ``keys`` that no other live process holds; return those taken, in order.

        A key already stored is not taken (another run flew it meanwhile) unless its stored status is in
        ``retry``. A lease is stale, and taken over, when its process is gone (this host, pid not alive)
        or, of another host, after ``LEASE_STALE_AFTER_S``. One transaction: two processes claiming
        the same keys at once get disjoint sets. Give each back with :meth:`release` once its record is
        written (or the episode is abandoned); a process that dies leaves stale leases, taken over later.
        """
        if self.readonly:
            raise self._fail("opened readonly=True; cannot claim episodes")
        wanted = list(dict.fromkeys(keys))
        if not wanted:
            return []
        again = set(retry)
        where = " AND ".join(f"{name} = ?" for name in _KEY_COLUMNS)
        conn = self._connection()
        now = time.time()
        taken = []
        with _transaction(conn, "BEGIN IMMEDIATE"):
            for key in wanted:
                stored = conn.execute(f"SELECT status FROM episodes WHERE {where}", _key_values(key)).fetchone()
                if stored is not None and stored[0] not in again:
                    continue
                name = _lease_name(key)
                lease = conn.execute("SELECT pid, host, claimed_at FROM leases WHERE key = ?", (name,)).fetchone()
                if lease is not None and not self._stale(lease[0], lease[1], lease[2], now):
                    continue
                conn.execute("INSERT OR REPLACE INTO leases (key, pid, host, claimed_at) VALUES (?, ?, ?, ?)",
                             (name, os.getpid(), self._host, now))
                taken.append(key)
        return taken

    def release(self, key: EpisodeKey) -> None:
        """Give back this process's lease on ``key`` (nothing if it holds none)."""
        if self.readonly:
            return
        conn = self._connection()
        with _transaction(conn, "BEGIN IMMEDIATE"):
            conn.execute("DELETE FROM leases WHERE key = ? AND pid = ? AND host = ?",
                         (_lease_name(key), os.getpid(), self._host))

    def leases(self) -> dict[EpisodeKey, tuple[int, str, float]]:
        """Every lease: key -> (pid, host, claimed_at in s since the epoch)."""
        rows = self._connection().execute("SELECT key, pid, host, claimed_at FROM leases").fetchall()
        return {EpisodeKey(*json.loads(name)): (int(pid), host, float(at)) for name, pid, host, at in rows}

    def _stale(self, pid: int, host: str, claimed_at: float, now: float) -> bool:
        if host != self._host:
            return now - float(claimed_at) > LEASE_STALE_AFTER_S
        return int(pid) != os.getpid() and not _pid_alive(int(pid))

    def has(self, key: EpisodeKey) -> bool:
        """Whether an episode with ``key`` is stored."""
        return self._episode_id(key) is not None

    def __contains__(self, key: object) -> bool:
        return isinstance(key, EpisodeKey) and self.has(key)

    def __len__(self) -> int:
        return int(self._connection().execute("SELECT COUNT(*) FROM episodes").fetchone()[0])

    def records(self, suite: str | None = None, controller: str | None = None,
                with_trajectories: bool = False) -> list[EpisodeRecord]:
        """The stored records, optionally of one suite and/or controller.

        Ordered by (suite, scenario_name, controller, seed, fidelity), ties broken by controller
        version and scenario digest. Without ``with_trajectories`` each record's ``trajectory`` is
        ``{}`` (the trajectories are most of the file; the tables need only the metrics).
        """
        return [record for record, _ in self._iter_rows(suite, controller, with_trajectories)]

    def stamped_records(self, suite: str | None = None, controller: str | None = None,
                        with_trajectories: bool = False) -> list[tuple[EpisodeRecord, str]]:
        """:meth:`records` with each row's ``created_at`` (UTC ISO 8601 of its write), read as one snapshot."""
        return list(self._iter_rows(suite, controller, with_trajectories))

    def trajectory(self, key: EpisodeKey) -> dict[str, list[float]]:
        """The trajectory of the episode ``key``: column name -> floats at 1 s. ``KeyError`` if absent."""
        row = self._connection().execute(
            _RECORD_SELECT.split(" WHERE ")[0] + " WHERE " + " AND ".join(f"e.{name} = ?" for name in _KEY_COLUMNS),
            _key_values(key),
        ).fetchone()
        if row is None:
            raise KeyError(key)
        self._check_row(row)
        return self._decode_trajectory(row[_EPISODE_FIELDS], *row[-4:])

    def verify(self) -> list[str]:
        """Check the whole file; return the problems found (empty: every row is complete).

        SQLite's integrity and foreign-key checks, then every row decoded on its own: scenario and
        metrics JSON parse (metrics to numbers), the trajectory exists and decodes to its shape.
        """
        conn = self._connection()
        try:
            integrity = [row[0] for row in conn.execute("PRAGMA integrity_check")]
            problems = [f"integrity: {line}" for line in integrity if line != "ok"]
            problems += [f"foreign key: {tuple(row)}" for row in conn.execute("PRAGMA foreign_key_check")]
            rows = self._select_rows(None, None, with_trajectories=True)
        except (sqlite3.DatabaseError, ValueError) as err:
            return [f"integrity: {err}"]
        for row in rows:
            try:
                self._decode_row(row, with_trajectories=True)
            except ValueError as err:
                problems.append(str(err))
        return problems

    def _episode_id(self, key: EpisodeKey) -> int | None:
        row = self._connection().execute(
            f"SELECT id FROM episodes WHERE {' AND '.join(f'{name} = ?' for name in _KEY_COLUMNS)}",
            _key_values(key),
        ).fetchone()
        return None if row is None else int(row[0])

    def _select_rows(self, suite: str | None, controller: str | None,
                     with_trajectories: bool = True) -> list[tuple[Any, ...]]:
        """The raw rows in the report order, read by one SELECT: one consistent snapshot.

        Always with the trajectory columns: a row's checksum covers its blob, so even a read without
        trajectories hashes them (sha256, ~1 GB/s: a 100 MB store in a fraction of a second)."""
        # fetchall: the snapshot is read at once, so a slow consumer never holds a read transaction open.
        try:
            return self._connection().execute(_RECORD_SELECT, {"suite": suite, "controller": controller}).fetchall()
        except sqlite3.DatabaseError as err:  # a page damaged after the open check
            raise self._fail(f"damaged results store ({err})") from None

    def _iter_rows(self, suite: str | None, controller: str | None,
                   with_trajectories: bool) -> Iterator[tuple[EpisodeRecord, str]]:
        """(record, created_at) in the report order."""
        for row in self._select_rows(suite, controller, with_trajectories):
            yield self._decode_row(row, with_trajectories)

    def _check_row(self, row: tuple[Any, ...]) -> None:
        """Refuse (one line naming the row) a row whose checksum does not match or whose status is unknown."""
        episode_id, checksum = row[_EPISODE_FIELDS], row[_EPISODE_FIELDS + 1]
        try:
            expected = row_checksum(row[:_EPISODE_FIELDS], row[-4:])
        except (TypeError, ValueError):  # a value of a type soarbench never writes (a float key, a blob text)
            expected = None
        if checksum != expected:
            raise self._fail(f"episode row {episode_id}: its checksum does not match its content (changed or"
                             " damaged outside soarbench); nothing was read (restore a backup, or delete the row"
                             " and fly it again)")
        if row[9] not in _KNOWN_STATUSES:
            raise self._fail(f"episode row {episode_id}: status {row[9]!r} is not one of"
                             f" {', '.join(sorted(_KNOWN_STATUSES))}")

    def _decode_row(self, row: tuple[Any, ...], with_trajectories: bool) -> tuple[EpisodeRecord, str]:
        self._check_row(row)
        (digest, controller_id, version, seed, fidelity, suite_name, scenario_name, scenario_json,
         privileged, status, end_reason, message, metrics_json, soarbench_version, git_commit,
         created_at, episode_id) = row[:17]
        try:
            scenario = json.loads(scenario_json)
            metrics, versions = _decode_metrics(json.loads(metrics_json))
        except (ValueError, TypeError, AttributeError) as err:
            raise self._fail(f"episode row {episode_id}: undecodable JSON ({err})") from None
        trajectory = self._decode_trajectory(episode_id, *row[-4:]) if with_trajectories else {}
        record = EpisodeRecord(
            suite=suite_name, scenario_name=scenario_name, scenario_digest=digest, scenario=scenario,
            controller=controller_id, controller_version=version, privileged=bool(privileged),
            seed=int(seed), fidelity=fidelity, status=status, end_reason=end_reason, message=message,
            metrics=metrics, trajectory=trajectory, soarbench_version=soarbench_version,
            git_commit=git_commit, metrics_version=versions,
        )
        return record, created_at

    def _decode_trajectory(self, episode_id: int, columns_json: str | None, n_rows: int | None,
                           encoding: str | None, data: bytes | None) -> dict[str, list[float]]:
        if columns_json is None or n_rows is None or data is None:
            raise self._fail(f"episode row {episode_id}: no trajectory stored")
        if encoding != _ENCODING:
            raise self._fail(f"episode row {episode_id}: unknown trajectory encoding {encoding!r}")
        try:
            columns = json.loads(columns_json)
            matrix = _unshuffle(zlib.decompress(data), len(columns), int(n_rows))
        except (ValueError, zlib.error) as err:
            raise self._fail(f"episode row {episode_id}: undecodable trajectory ({err})") from None
        return {name: matrix[index].tolist() for index, name in enumerate(columns)}

def _reopen(path: str, readonly: bool, busy_timeout_s: float) -> ResultStore:
    return ResultStore(path, readonly=readonly, busy_timeout_s=busy_timeout_s)


def _is_busy(err: sqlite3.OperationalError) -> bool:
    text = str(err).lower()
    return "locked" in text or "busy" in text


def _lease_name(key: EpisodeKey) -> str:
    return json.dumps(list(_key_values(key)), separators=(",", ":"))


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host (a zombie counts as gone: it flies nothing)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process holds the pid
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True  # no /proc (macOS): kill(0) said it exists


def _has_write_bits(path: Path) -> bool:
    return bool(path.stat().st_mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _first_non_directory(directory: Path) -> Path:
    """The first component of ``directory`` that exists and is not a directory (for the error line)."""
    for candidate in [*reversed(directory.parents), directory]:
        if candidate.exists() and not candidate.is_dir():
            return candidate
    return directory


# --------------------------------------------------------------------------------- encoding


def _key_values(key: EpisodeKey) -> tuple[Any, ...]:
    return tuple(getattr(key, name) for name in _KEY_COLUMNS)


def _json_default(value: Any) -> Any:
    # numpy scalars and arrays reach scenarios and metrics easily; anything else is a caller's bug.
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _dumps(value: Any, field_name: str) -> str:
    try:
        # allow_nan: a metric may be NaN (undefined, e.g. no climb in a thermal); Python reads it back.
        return json.dumps(value, default=_json_default, allow_nan=True, separators=(",", ":"))
    except (TypeError, ValueError) as err:
        raise ValueError(f"{field_name}: {err}") from None


def _encode_record(record: EpisodeRecord, created_at: str) -> tuple[tuple[Any, ...], tuple[Any, ...]]:
    """Validate one record and turn it into its (episodes row, trajectories row) values."""
    if not isinstance(record, EpisodeRecord):
        raise ValueError(f"write: expected EpisodeRecord, got {type(record).__name__}")
    where = f"record {record.scenario_name!r} / {record.controller!r} seed {record.seed!r}"

    def text(name: str, optional: bool = False) -> str | None:
        value = getattr(record, name)
        if value is None and optional:
            return None
        if not isinstance(value, str):
            raise ValueError(f"{where}: {name} must be a string, got {type(value).__name__}")
        return value

    for name in ("scenario_digest", "controller", "controller_version", "fidelity"):
        if not text(name):
            raise ValueError(f"{where}: {name} must be a non-empty string (it is part of the episode key)")
    try:
        seed = operator.index(record.seed)
    except TypeError:
        raise ValueError(f"{where}: seed must be an integer, got {type(record.seed).__name__}") from None
    if isinstance(record.seed, bool) or not _INT64_RANGE[0] <= seed <= _INT64_RANGE[1]:
        raise ValueError(f"{where}: seed must be an integer in [-2**63, 2**63 - 1], got {record.seed!r}")
    if record.status not in _KNOWN_STATUSES:
        raise ValueError(f"{where}: status {record.status!r} is not one of {sorted(_KNOWN_STATUSES)}")
    if not isinstance(record.privileged, bool | np.bool_):
        raise ValueError(f"{where}: privileged must be a bool, got {type(record.privileged).__name__}")
    if not isinstance(record.scenario, dict):
        raise ValueError(f"{where}: scenario must be a dict (Scenario.to_dict()),"
                         f" got {type(record.scenario).__name__}")
    metrics_json = _encode_metrics(record, where)
    episode_row = (
        record.scenario_digest, record.controller, record.controller_version, seed, record.fidelity,
        text("suite"), text("scenario_name"), _dumps(record.scenario, f"{where}: scenario"),
        int(bool(record.privileged)), record.status, text("end_reason", optional=True),
        text("message", optional=True), metrics_json,
        text("soarbench_version"), text("git_commit"), created_at,
    )
    trajectory_row = _encode_trajectory(record.trajectory, where)
    return (*episode_row, row_checksum(episode_row, trajectory_row)), trajectory_row


def _encode_metrics(record: EpisodeRecord, where: str) -> str:
    """``metrics_json``: the metrics as floats, with the metric versions under ``metrics_version``."""
    if not isinstance(record.metrics, dict):
        raise ValueError(f"{where}: metrics must be a dict of floats, got {type(record.metrics).__name__}")
    metrics: dict[str, Any] = {}
    for name, value in record.metrics.items():
        if not isinstance(name, str):
            raise ValueError(f"{where}: metric names must be strings, got {name!r}")
        if name == _METRICS_VERSION:
            raise ValueError(f"{where}: {_METRICS_VERSION!r} is not a metric name (it holds the metric versions)")
        try:
            metrics[name] = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: metric {name!r} must be a real number, got {value!r}") from None
    versions = record.metrics_version
    if not isinstance(versions, dict) or not all(
            isinstance(name, str) and isinstance(version, int) and not isinstance(version, bool)
            for name, version in versions.items()):
        raise ValueError(f"{where}: metrics_version must map metric names to integer versions, got {versions!r:.80}")
    if versions:
        metrics[_METRICS_VERSION] = dict(versions)
    return _dumps(metrics, f"{where}: metrics")


def _decode_metrics(data: Any) -> tuple[dict[str, float], dict[str, int]]:
    """(metrics, metric versions) of a row's parsed ``metrics_json``; ``ValueError`` if it is not that."""
    if not isinstance(data, dict):
        raise ValueError("metrics_json is not an object")
    versions = data.pop(_METRICS_VERSION, {})
    if not isinstance(versions, dict):
        raise ValueError(f"{_METRICS_VERSION} is not an object")
    return ({name: float(value) for name, value in data.items()},
            {str(name): int(version) for name, version in versions.items()})


def _encode_trajectory(trajectory: Mapping[str, Sequence[float]], where: str) -> tuple[str, int, str, bytes]:
    if not isinstance(trajectory, dict):
        raise ValueError(f"{where}: trajectory must be a dict of columns, got {type(trajectory).__name__}")
    columns = list(trajectory)
    if not all(isinstance(name, str) for name in columns):
        raise ValueError(f"{where}: trajectory column names must be strings")
    arrays = []
    for name in columns:
        try:
            array = np.asarray(trajectory[name], dtype=_FLOAT64_LE)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: trajectory column {name!r} must hold real numbers") from None
        if array.ndim != 1:
            raise ValueError(f"{where}: trajectory column {name!r} must be one-dimensional,"
                             f" got shape {array.shape}")
        arrays.append(array)
    lengths = {len(array) for array in arrays}
    if len(lengths) > 1:
        sizes = ", ".join(f"{name}={len(array)}" for name, array in zip(columns, arrays, strict=True))
        raise ValueError(f"{where}: trajectory columns must have equal lengths, got {sizes}")
    n_rows = lengths.pop() if lengths else 0
    matrix = np.stack(arrays) if arrays else np.empty((0, 0), dtype=_FLOAT64_LE)
    return json.dumps(columns), n_rows, _ENCODING, zlib.compress(_shuffle(matrix), 6)


def _shuffle(matrix: np.ndarray) -> bytes:
    """float64 values -> their bytes grouped by significance (byte-plane shuffle).

    Neighbouring samples share sign, exponent and leading mantissa bytes; grouped together those
    planes compress several times better under zlib than the interleaved values.
    """
    as_bytes = np.ascontiguousarray(matrix, dtype=_FLOAT64_LE).reshape(-1).view(np.uint8)
    return as_bytes.reshape(-1, _FLOAT64_LE.itemsize).T.tobytes()


def _unshuffle(buffer: bytes, n_columns: int, n_rows: int) -> np.ndarray:
    expected = n_columns * n_rows * _FLOAT64_LE.itemsize
    if len(buffer) != expected:
        raise ValueError(f"{len(buffer)} bytes, expected {expected} for {n_columns} x {n_rows} float64")
    planes = np.frombuffer(buffer, dtype=np.uint8).reshape(_FLOAT64_LE.itemsize, -1)
    return np.ascontiguousarray(planes.T).view(_FLOAT64_LE).reshape(n_columns, n_rows)
