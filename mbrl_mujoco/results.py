"""The results store: one SQLite file holding a row per run (cell) and a row per (run, seed, episode).

Only the driver process writes (the `run` command, or the `bench` driver that receives its workers' events); every
episode is committed in one transaction as it finishes, so a killed process loses at most the episodes in flight.
The `table` and `plot` commands open the store read-only (SQLite URI `mode=ro`).

Nothing is unpickled: configurations, diagnostics and timings are stored as JSON text.

Schema (version `SCHEMA_VERSION`, kept in `PRAGMA user_version`; `PRAGMA application_id` marks the file as ours):

    runs(id, env, model, backend, profile, config_hash, config_json, seeds_json, n_seeds, versions_json, git_rev,
         device, host, pid, status ∈ {running, done, failed, interrupted}, error, started_at, finished_at,
         time_planning, time_training, time_simulation, time_wall, platform_json, checksum)
    episodes(run_id, seed, episode, return, wall_s, timing_json, diagnostics_json, checksum)
        PRIMARY KEY (run_id, seed, episode)
    checkpoints(name PRIMARY KEY, episodes, sha256, checksum)   (what each checkpoint beside the store holds)

Every row carries a checksum of its other columns (`row_checksum`), checked whenever it is read, and SQLite's
integrity check runs on every opening: a damaged file (a flipped bit, a torn page, a value changed by accident) is
refused with an error naming it, never read as a different result. The checksum has no key and a store of
version 1 has none: they guard against accidents and damage, not against a person who may write the file.
`platform_json` is the machine the run computed on (`machine.platform_info`: CPU, vector extensions, BLAS,
threads). Older versions (1: no checksums, no 'interrupted'; 2: no platform; 3: no table `checkpoints`) are read
as they are and upgraded in one transaction the first time they are opened for writing.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import math
import os
import socket
import sqlite3
import stat
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from mbrl_mujoco.config import IDENTITY_EXEMPT, canonical_json, config_from_dict, config_to_dict, hash_config
from mbrl_mujoco.events import BaseObserver, EpisodeEvent
from mbrl_mujoco.machine import platform_info

SCHEMA_VERSION = 4
READABLE_VERSIONS = (1, 2, 3, 4)
"""Schema versions this release reads; a writable opening upgrades an older one to SCHEMA_VERSION."""
APPLICATION_ID = 0x4D42524C  # "MBRL": tells our stores apart from any other SQLite file
STATUSES = ("running", "done", "failed", "interrupted")
DAMAGE = (sqlite3.DatabaseError, UnicodeDecodeError)
"""What SQLite (or the text decoding of what it returns) raises on a damaged file."""
CELL_KEYS = ("env", "model", "backend", "profile")
"""A cell of the grid: the run's identity besides its configuration hash."""

# Packages whose versions every run records (missing ones are recorded as absent, not an error).
RECORDED_PACKAGES = ("mbrl-mujoco", "torch", "mujoco", "numpy", "gymnasium", "dm-control", "rerun-sdk", "scipy", "pybullet", "ray")

_SCHEMA = """
CREATE TABLE runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    env TEXT NOT NULL,
    model TEXT NOT NULL,
    backend TEXT NOT NULL,
    profile TEXT NOT NULL,
    config_hash TEXT NOT NULL,
    config_json TEXT NOT NULL,
    seeds_json TEXT NOT NULL,
    n_seeds INTEGER NOT NULL,
    versions_json TEXT NOT NULL,
    git_rev TEXT,
    device TEXT,
    host TEXT,
    pid INTEGER,
    status TEXT NOT NULL CHECK (status IN ('running', 'done', 'failed', 'interrupted')),
    error TEXT,
    started_at REAL NOT NULL,
    finished_at REAL,
    time_planning REAL,
    time_training REAL,
    time_simulation REAL,
    time_wall REAL,
    platform_json TEXT,
    checksum TEXT
);
CREATE INDEX runs_cell ON runs (env, model, backend, profile, config_hash);
CREATE TABLE episodes (
    run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
    seed INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    return REAL NOT NULL,
    wall_s REAL,
    timing_json TEXT NOT NULL,
    diagnostics_json TEXT NOT NULL,
    checksum TEXT,
    PRIMARY KEY (run_id, seed, episode)
);
"""

_CHECKPOINTS_SCHEMA = """
CREATE TABLE checkpoints (
    name TEXT PRIMARY KEY,
    episodes INTEGER NOT NULL,
    sha256 TEXT NOT NULL,
    checksum TEXT
);
"""
"""Version 4: what each checkpoint beside the store holds, recorded with the episode it was saved after."""


@contextlib.contextmanager
def transaction(conn: sqlite3.Connection):
    """One explicit transaction: committed when the block ends, rolled back if it raises. The connection is in
    autocommit mode (isolation_level None), where `with conn:` opens no transaction and each statement of an
    `executemany` would commit on its own, so a kill could store some seeds of an episode and not others."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
        conn.execute("COMMIT")
    except BaseException:
        if conn.in_transaction:  # SQLite itself rolls back after some errors (a full disk)
            conn.execute("ROLLBACK")
        raise


COLUMNS = {
    "runs": ("id", "env", "model", "backend", "profile", "config_hash", "config_json", "seeds_json", "n_seeds",
             "versions_json", "git_rev", "device", "host", "pid", "status", "error", "started_at", "finished_at",
             "time_planning", "time_training", "time_simulation", "time_wall", "platform_json"),
    "episodes": ("run_id", "seed", "episode", "return", "wall_s", "timing_json", "diagnostics_json"),
    "checkpoints": ("name", "episodes", "sha256"),
}
"""The columns of each table of the schema, checked on opening."""
ADDED_IN = {"platform_json": 3}
"""Columns added after version 1, with the version that added them."""
TABLES = {1: ("runs", "episodes"), 2: ("runs", "episodes"), 3: ("runs", "episodes"),
          4: ("runs", "episodes", "checkpoints")}
"""The tables of each schema version."""


def columns(table: str, version: int) -> tuple[str, ...]:
    """The columns of `table` in a store of schema `version` (what its checksums cover), in `COLUMNS` order."""
    return tuple(c for c in COLUMNS[table] if ADDED_IN.get(c, 1) <= version)


class StoreError(Exception):
    """A results store that cannot be opened or used as asked (missing folder, foreign or corrupt file, version)."""


class StoreWriteError(StoreError):
    """A write the store's file refused (a full disk, a lock held too long, a number out of SQLite's range): none
    of it was stored, and everything stored before is intact."""


class CellTaken(StoreError):
    """A cell that another run holds: finished, or being written by a live process (`ResultsStore.start_run`)."""

    def __init__(self, label: str, run: RunRecord):
        self.run = run
        what = "finished it" if run.status == "done" else "is running it"
        super().__init__(f"{label}: pid {run.pid} on {run.host} {what} (run {run.id})")


def row_checksum(values: Iterable[Any]) -> str:
    """What a row stores in its `checksum` column: BLAKE2b (64 bits) of the `repr` of its other values, in
    `COLUMNS` order (exact for floats, and telling text from the bytes a damaged file may hold instead)."""
    return hashlib.blake2b(repr(tuple(values)).encode(), digest_size=8).hexdigest()


LOCK_TIMEOUT_S = 30.0
"""How long an opening or a write waits for another process's lock on the store."""


def _is_lock(err: Exception) -> bool:
    return getattr(err, "sqlite_errorname", "") in ("SQLITE_BUSY", "SQLITE_LOCKED")


def _locked(path: Path, err: Exception) -> str:
    return (f"results store {path} is locked: another process held its lock for more than {LOCK_TIMEOUT_S:g} s "
            f"({err}); run the same command again once it is done")


RESERVED_NAME_BYTES = len("-journal")
"""What a store's name must leave below its file system's limit for SQLite's files beside it (-journal, -wal)."""


def check_store_path(path: str | os.PathLike, *, reserve: int = 0) -> Path:
    """`path` as a Path once it can name a results store; else StoreError in one line: an empty path, an SQLite URI
    or ':memory:' (SQLite would open something else than the file, unchecked), a name too long for its file system
    (with RESERVED_NAME_BYTES and `reserve` more bytes for the names derived from it), or something there that is
    not a regular file or a folder (a FIFO, a device, a socket). A missing file is fine: it is created."""
    text = os.fspath(path)
    if not text:
        raise StoreError("the results store's path is empty; give a file path such as results/results.db")
    if text.startswith("file:") or text == ":memory:":
        raise StoreError(f"results store {text!r} would be read by SQLite as a URI or an in-memory database, not "
                         f"as a file; give a file path (./{text} for a file of that very name)")
    path = Path(text)
    try:
        limit = os.pathconf(path.parent if path.parent.is_dir() else ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    size = len(os.fsencode(path.name))
    if size + RESERVED_NAME_BYTES + reserve > limit:
        raise StoreError(f"results store {text[:60]}…: its name is {size} bytes, and its file system allows "
                         f"{limit - RESERVED_NAME_BYTES - reserve} (of {limit}, the rest for the files beside it); "
                         "give a shorter name")
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return path
    except OSError as err:
        raise StoreError(f"results store {text}: {err.strerror or err}") from None
    kinds = {stat.S_IFIFO: "a FIFO", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
             stat.S_IFSOCK: "a socket"}
    if stat.S_IFMT(mode) in kinds:
        raise StoreError(f"results store {text} is {kinds[stat.S_IFMT(mode)]}, not a file; give a file path")
    return path


def _write_failure(err: Exception) -> str:
    """Why a write failed, and what to do, in a user's words."""
    name = getattr(err, "sqlite_errorname", "")
    if name == "SQLITE_FULL":
        return f"the disk is full ({err}); free some space and run the same command again"
    if name in ("SQLITE_BUSY", "SQLITE_LOCKED"):
        return (f"another process held the store's lock too long ({err}); run the same command again once it is "
                "done (or, for concurrent benches, put the store on a local disk)")
    if isinstance(err, OverflowError):
        return f"a number is outside SQLite's 64-bit integer range ({err})"
    return str(err)


@functools.lru_cache(maxsize=1)
def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages a result depends on (None where a package is absent)."""
    versions: dict[str, str | None] = {}
    for name in RECORDED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


@functools.lru_cache(maxsize=1)
def git_revision() -> str | None:
    """The source tree's git commit (with '+dirty' when it has uncommitted changes): for a non-editable install the
    one its build recorded (`REVISION`, written by setup.py), else the checkout's own; None when neither says."""
    recorded = Path(__file__).with_name("REVISION")
    if recorded.is_file():
        return recorded.read_text().strip() or None
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


@dataclass(frozen=True)
class RunRecord:
    """One row of `runs`, decoded."""

    id: int
    env: str
    model: str
    backend: str
    profile: str
    config_hash: str
    config: dict[str, Any]
    seeds: list[int]
    versions: dict[str, str | None]
    git_rev: str | None
    device: str | None
    host: str | None
    pid: int | None
    status: str
    error: str | None
    started_at: float
    finished_at: float | None
    time_planning: float | None
    time_training: float | None
    time_simulation: float | None
    time_wall: float | None
    platform: dict[str, Any] | None = None
    """The machine the run computed on (`machine.platform_info`); None for runs stored before it was recorded."""

    @property
    def cell(self) -> tuple[str, str, str, str]:
        return (self.env, self.model, self.backend, self.profile)

    @functools.cached_property
    def read_config(self) -> dict[str, Any]:
        """The stored configuration as this version reads it: a setting added since the run was written gets its
        default, which is what the run ran. A configuration that is not a RunConfig's is kept as stored."""
        try:
            return config_to_dict(config_from_dict(self.config))
        except (KeyError, TypeError, ValueError):
            return self.config

    @property
    def identity(self) -> str:
        """`read_config` without seeds and device, as canonical JSON: runs equal in it are one cell variant's runs
        (of other seeds, or of the same seeds again)."""
        return canonical_json({key: value for key, value in self.read_config.items() if key not in IDENTITY_EXEMPT})

    @property
    def identity_hash(self) -> str:
        """`hash_config` of `read_config`: what `bench` compares to skip finished work."""
        return hash_config(self.read_config)


@dataclass(frozen=True)
class RunEpisodes:
    """All episodes of one run as arrays over (seed, episode).

    `returns (S × E)` (NaN where an episode is missing, e.g. in an interrupted run), `wall (E,)` seconds per
    episode (shared by the lockstep seeds), `timing` name → `(E,)`, `diagnostics` name → `(S × E)`.
    """

    seeds: list[int]
    returns: np.ndarray
    wall: np.ndarray
    timing: dict[str, np.ndarray]
    diagnostics: dict[str, np.ndarray]


def write_error(folder: str | os.PathLike) -> str | None:
    """Why a new file cannot be created in `folder`, or None. A real write, since permission bits say nothing for
    root or on read-only file systems."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        return err.strerror or str(err)
    return None


class ResultsStore:
    """A results store file: created when missing (unless read-only), else checked to be ours and of our version.

    Opening never modifies a file that is not a valid store of this version: a foreign SQLite file, a corrupt file
    and a store of another schema version each raise `StoreError` naming the file and what was wrong.
    """

    def __init__(self, path: str | os.PathLike, *, readonly: bool = False):
        self.path = check_store_path(path)
        self.readonly = readonly
        self._replaced_later: dict[int, set[int]] = {}
        """Run id → the finished runs it replaces, deleted with its first episode (`start_run`)."""
        self._conn = self._open()

    # -- opening ------------------------------------------------------------------------------------------------

    def _open(self) -> sqlite3.Connection:
        path = self.path
        if path.is_dir():
            raise StoreError(f"results store {path} is a folder; give a file path such as {path / 'results.db'}")
        exists = path.exists()
        if self.readonly:
            if not exists:
                raise StoreError(f"results store {path} does not exist (run `mbrl-mujoco bench` or `run` first)")
            if path.stat().st_size == 0:
                raise StoreError(f"results store {path} is an empty file, not a results store")
            _check_header(path)  # SQLite reads a file shorter than its header as an empty database
            conn = self._connect(f"{path.resolve().as_uri()}?mode=ro")
            self._check(conn)
            return conn

        folder = path.parent
        if not folder.is_dir():
            raise StoreError(f"cannot create results store {path}: folder {folder} does not exist")
        if exists:
            if not os.access(path, os.R_OK | os.W_OK):
                raise StoreError(f"results store {path} cannot be read and written by this user")
            if path.stat().st_size == 0:
                raise StoreError(f"results store {path} is an empty file, not a results store; remove it or pick another path")
            # Check the header before connecting writably, so that a foreign file is never touched.
            _check_header(path)
            conn = self._connect(path.resolve().as_uri())
            self._check(conn)
        else:
            if (why := write_error(folder)) is not None:
                raise StoreError(f"cannot create results store {path}: folder {folder} is not writable ({why})")
            conn = self._connect(path.resolve().as_uri())
            try:
                # One script in one transaction (executescript commits whatever is open before it runs).
                conn.executescript(f"BEGIN; {_SCHEMA} {_CHECKPOINTS_SCHEMA} PRAGMA application_id = {APPLICATION_ID};"
                                   f" PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;")
            except sqlite3.Error as err:
                conn.close()
                raise StoreError(f"cannot create results store {path}: {err}") from err
            self.version = SCHEMA_VERSION
        try:
            conn.execute("PRAGMA journal_mode = WAL")
        except sqlite3.Error as err:
            conn.close()
            raise StoreError(f"cannot open results store {path} for writing: {err}") from err
        return conn

    def _connect(self, target: str) -> sqlite3.Connection:
        try:
            # Always a URI of our making (`as_uri` escapes '?' and '#'), so that no name is read as SQLite's options
            # or as ':memory:'.
            conn = sqlite3.connect(target, uri=True, timeout=LOCK_TIMEOUT_S, isolation_level=None)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA foreign_keys = ON")
        except sqlite3.Error as err:
            raise StoreError(f"cannot open results store {self.path}: {err}") from err
        return conn

    def _check(self, conn: sqlite3.Connection) -> None:
        try:
            app_id = conn.execute("PRAGMA application_id").fetchone()[0]
            version = conn.execute("PRAGMA user_version").fetchone()[0]
            tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        except DAMAGE as err:
            conn.close()
            if _is_lock(err):
                raise StoreError(_locked(self.path, err)) from err
            raise StoreError(f"{self.path} is not a results store (corrupt or not SQLite: {err})") from err
        if app_id != APPLICATION_ID or not {"runs", "episodes"} <= tables:
            conn.close()
            raise StoreError(f"{self.path} is an SQLite file but not an mbrl-mujoco results store; pick another path")
        if version not in READABLE_VERSIONS:
            conn.close()
            raise StoreError(
                f"results store {self.path} has schema version {version}; this mbrl-mujoco reads versions "
                f"{', '.join(map(str, READABLE_VERSIONS))}. Use the mbrl-mujoco release that wrote it, or write to "
                "a new store"
            )
        try:
            for table in TABLES[version]:
                have = {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}
                expected = columns(table, version) + (("checksum",) if version >= 2 else ())
                if missing := [c for c in expected if c not in have]:
                    raise StoreError(f"results store {self.path} is damaged: its table {table} lacks the columns "
                                     f"{', '.join(missing)}; restore the file from a copy")
            verdict = [row[0] for row in conn.execute("PRAGMA integrity_check")]
        except DAMAGE as err:
            if _is_lock(err):
                conn.close()
                raise StoreError(_locked(self.path, err)) from err
            verdict = [str(err)]
        except StoreError:
            conn.close()
            raise
        if verdict != ["ok"]:
            conn.close()
            raise StoreError(f"results store {self.path} is damaged (SQLite's integrity check: {verdict[0]}); "
                             "restore it from a copy (a committed store: git checkout)")
        self.version = version
        if version < SCHEMA_VERSION and not self.readonly:
            try:
                self._upgrade(conn)
            except StoreError:
                conn.close()
                raise

    def _upgrade(self, conn: sqlite3.Connection) -> None:
        """An older version to SCHEMA_VERSION in one transaction. Before 3: both tables rebuilt (SQLite cannot
        change a CHECK constraint in place: version 1 lacks 'interrupted') with the columns added since empty, and
        every row's checksum made anew; run ids and their sequence are kept. Before 4: the table of checkpoints
        added (empty: an older release's checkpoints are never read)."""
        old = self.version
        conn.execute("PRAGMA foreign_keys = OFF")  # it cannot change inside a transaction
        try:
            with self._transaction(f"the upgrade to schema version {SCHEMA_VERSION}", conn):
                if old < 3:
                    seq = conn.execute("SELECT seq FROM sqlite_sequence WHERE name = 'runs'").fetchone()
                    conn.execute("DROP INDEX runs_cell")
                    for table in TABLES[3]:
                        conn.execute(f"ALTER TABLE {table} RENAME TO old_{table}")
                    for statement in filter(str.strip, _SCHEMA.split(";")):
                        conn.execute(statement)
                    for table in TABLES[3]:
                        names = ", ".join(columns(table, old))
                        conn.execute(f"INSERT INTO {table} ({names}) SELECT {names} FROM old_{table}")
                        conn.execute(f"DROP TABLE old_{table}")
                        _seal(conn, table)
                    if seq is not None:
                        conn.execute("UPDATE sqlite_sequence SET seq = ? WHERE name = 'runs'", (seq[0],))
                conn.execute(_CHECKPOINTS_SCHEMA)
                conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        finally:
            conn.execute("PRAGMA foreign_keys = ON")
        self.version = SCHEMA_VERSION

    def close(self) -> None:
        if not self.readonly:
            # Back to a rollback journal: the closed file is then self-contained, and readers that cannot create
            # WAL's shared-memory file (a read-only folder) can still open it. While another process holds the
            # store that is refused, so copy the log into the file instead: what this process wrote is then in
            # the file itself (for a copy or a commit of it), not only in the log the others keep open.
            self._conn.execute("PRAGMA busy_timeout = 1000")  # do not wait long on a reader at exit
            failure = None
            try:
                self._conn.execute("PRAGMA journal_mode = DELETE")
            except sqlite3.Error as err:
                failure = err
                try:
                    self._conn.execute("PRAGMA wal_checkpoint(PASSIVE)")
                except sqlite3.Error:
                    pass
            self._conn.close()
            wal = Path(f"{self.path}-wal")
            if failure is not None and not _is_lock(failure) and wal.exists() and wal.stat().st_size > 0:
                # (a full disk: the log cannot be copied into the file, which would have to grow)
                print(f"results store {self.path}: its last writes are still in {wal.name} beside it, which could "
                      f"not be merged into it ({failure}); keep the two files together (copy or move both), or "
                      "run any mbrl-mujoco command that writes to it once there is room, which merges them",
                      file=sys.stderr)
            return
        self._conn.close()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- writing ------------------------------------------------------------------------------------------------

    def _writable(self) -> sqlite3.Connection:
        if self.readonly:
            raise StoreError(f"results store {self.path} was opened read-only")
        return self._conn

    @contextlib.contextmanager
    def _transaction(self, what: str, conn: sqlite3.Connection | None = None):
        """One write transaction (`transaction`): all of `what` is stored or none of it. A write the file refuses
        is a StoreWriteError saying what was not stored, why and what to do."""
        conn = conn or self._writable()
        try:
            with transaction(conn):
                yield conn
        except (sqlite3.OperationalError, OverflowError) as err:
            raise StoreWriteError(f"results store {self.path}: {what} was not stored: {_write_failure(err)}; "
                                  "everything stored before it is intact") from err

    def start_run(
        self,
        *,
        cell: dict[str, str],
        config: dict[str, Any],
        seeds: Iterable[int],
        config_hash: str | None = None,
        device: str | None = None,
        platform: dict[str, Any] | None = None,
        replaces: Iterable[int] = (),
        claim: bool = False,
    ) -> int:
        """Insert a run row with status 'running'; returns its id. `cell` has the keys CELL_KEYS; `platform` is
        where it computes (`machine.platform_info`), which a worker elsewhere can correct (`set_platform`).

        `replaces`: ids of runs (a failed attempt of the same cell, or the finished runs that `--force` redoes)
        deleted, with their episodes, in the same transaction; a finished one only in the transaction of the new
        run's first episode (`add_episode`), so that a bench stopped before it keeps the result it had. With `claim`, the insertion claims the cell variant
        (cell and `config_hash`) for this process in that same transaction: a run of it that is done (and not
        replaced) or being written by a live process (`writer_is_alive`) raises CellTaken, and the stale ones
        (failed, interrupted, left running by a dead process) are replaced too. Two benches on one store thus
        split its cells between them, never running one twice."""
        missing = [key for key in CELL_KEYS if not cell.get(key)]
        if missing:
            raise ValueError(f"a run needs its cell keys {', '.join(CELL_KEYS)}; missing: {', '.join(missing)}")
        seeds = [int(s) for s in seeds]
        config_hash = config_hash or hash_config(config)
        replaced = {int(i) for i in replaces}
        label = "/".join(cell[key] for key in CELL_KEYS)
        with self._transaction(f"the start of a run of {label}") as conn:
            finished = set()
            for run in self.runs(**{key: cell[key] for key in CELL_KEYS}):
                if run.id in replaced:
                    if run.status == "done":
                        finished.add(run.id)
                    continue
                if not claim or run.identity_hash != config_hash:
                    continue
                if run.status == "done" or (run.status == "running" and writer_is_alive(run)):
                    raise CellTaken(label, run)
                replaced.add(run.id)
            self._delete(conn, replaced - finished)
            cur = conn.execute(
                "INSERT INTO runs (env, model, backend, profile, config_hash, config_json, seeds_json, n_seeds,"
                " versions_json, git_rev, device, host, pid, status, started_at, platform_json)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, 'running', ?, ?)",
                (
                    cell["env"], cell["model"], cell["backend"], cell["profile"],
                    config_hash, canonical_json(config), json.dumps(seeds), len(seeds),
                    json.dumps(package_versions()), git_revision(), device, socket.gethostname(), os.getpid(),
                    time.time(), None if platform is None else canonical_json(platform),
                ),
            )
            _seal(conn, "runs", "id = ?", (cur.lastrowid,))
        if finished:
            self._replaced_later[int(cur.lastrowid)] = finished
        return int(cur.lastrowid)

    def set_platform(self, run_id: int, platform: dict[str, Any]) -> None:
        """Record where run `run_id` computes: the worker's own `machine.platform_info`, which differs from the
        driver's in its threads, or its machine under Ray."""
        with self._transaction(f"the platform of run {run_id}") as conn:
            conn.execute("UPDATE runs SET platform_json = ? WHERE id = ?", (canonical_json(platform), run_id))
            _seal(conn, "runs", "id = ?", (run_id,))

    def add_episode(
        self,
        run_id: int,
        seeds: list[int],
        event: EpisodeEvent,
        *,
        wall_s: float | None = None,
    ) -> None:
        """Commit one episode of all seeds (a row per seed) in one transaction, with the record of the checkpoint
        saved after it (`event.checkpoint`: name, episodes, SHA-256), which a resumed run is checked against."""
        returns = np.asarray(event.returns, dtype=float).reshape(-1)
        if returns.shape[0] != len(seeds):
            raise ValueError(f"episode {event.episode}: {returns.shape[0]} returns for {len(seeds)} seeds")
        diagnostics = {name: np.asarray(v, dtype=float).reshape(-1) for name, v in event.diagnostics.items()}
        for name, values in diagnostics.items():
            if values.shape[0] != len(seeds):
                raise ValueError(f"episode {event.episode}: diagnostic {name!r} has {values.shape[0]} values for {len(seeds)} seeds")
        timing = {name: float(v) for name, v in event.timing.items()}
        timing_json = json.dumps(timing)
        rows = [
            (
                run_id, seed, int(event.episode), float(returns[i]), wall_s, timing_json,
                json.dumps({name: _json_float(values[i]) for name, values in diagnostics.items()}),
            )
            for i, seed in enumerate(seeds)
        ]
        later = self._replaced_later.get(run_id, set())
        with self._transaction(f"episode {event.episode} of run {run_id}") as conn:
            self._delete(conn, later)
            conn.executemany(
                "INSERT INTO episodes (run_id, seed, episode, return, wall_s, timing_json, diagnostics_json)"
                " VALUES (?, ?, ?, ?, ?, ?, ?)",
                rows,
            )
            _seal(conn, "episodes", "run_id = ? AND episode = ?", (run_id, int(event.episode)))
            if event.checkpoint is not None:
                name, episodes, sha256 = event.checkpoint
                conn.execute("INSERT OR REPLACE INTO checkpoints (name, episodes, sha256) VALUES (?, ?, ?)",
                             (str(name), int(episodes), str(sha256)))
                _seal(conn, "checkpoints", "name = ?", (str(name),))
        self._replaced_later.pop(run_id, None)

    def finish_run(self, run_id: int, *, error: str | None = None, interrupted: bool = False) -> None:
        """Set a run's status to 'done' (no error), 'failed' (with the error text) or, with `interrupted` (Ctrl-C,
        a stop signal), 'interrupted', with its summed timings."""
        conn = self._writable()
        status = "interrupted" if interrupted else "failed" if error is not None else "done"
        totals = {"planning": 0.0, "training": 0.0, "simulation": 0.0}
        wall = 0.0
        for row in conn.execute(
            "SELECT timing_json, wall_s FROM episodes WHERE run_id = ? AND seed = (SELECT MIN(seed) FROM episodes WHERE run_id = ?)",
            (run_id, run_id),
        ):
            timing = json.loads(row["timing_json"])
            for name in totals:
                totals[name] += float(timing.get(name, 0.0))
            wall += float(row["wall_s"] or 0.0)
        with self._transaction(f"the end ({status}) of run {run_id}") as conn:
            conn.execute(
                "UPDATE runs SET status = ?, error = ?, finished_at = ?, time_planning = ?, time_training = ?,"
                " time_simulation = ?, time_wall = ? WHERE id = ?",
                (
                    status, error, time.time(),
                    totals["planning"], totals["training"], totals["simulation"], wall, run_id,
                ),
            )
            _seal(conn, "runs", "id = ?", (run_id,))

    def delete_runs(self, run_ids: Iterable[int]) -> None:
        """Delete runs and their episodes (an interrupted or failed run before it is redone) in one transaction."""
        ids = {int(i) for i in run_ids}
        if not ids:
            return  # no write at all: a lock another process holds is then nothing to report here
        with self._transaction(f"the deletion of runs {sorted(ids)}") as conn:
            self._delete(conn, ids)

    @staticmethod
    def _delete(conn: sqlite3.Connection, run_ids: Iterable[int]) -> None:
        ids = [(i,) for i in sorted(run_ids)]
        conn.executemany("DELETE FROM episodes WHERE run_id = ?", ids)
        conn.executemany("DELETE FROM runs WHERE id = ?", ids)

    # -- reading ------------------------------------------------------------------------------------------------

    def runs(
        self,
        *,
        status: str | None = None,
        env: str | None = None,
        model: str | None = None,
        backend: str | None = None,
        profile: str | None = None,
        config_hash: str | None = None,
    ) -> list[RunRecord]:
        """Runs matching every given filter, oldest first. Every row is read and checked, and filtered after: a
        damaged row must be an error, not a run that silently fails a filter."""
        if status is not None and status not in STATUSES:
            raise ValueError(f"unknown run status {status!r}; valid: {', '.join(STATUSES)}")
        filters = {"status": status, "env": env, "model": model, "backend": backend, "profile": profile,
                   "config_hash": config_hash}
        wanted = {key: value for key, value in filters.items() if value is not None}
        runs = [_decode_run(self._verified(row, "runs", f"run {row['id']}"), self.path)
                for row in self._query("SELECT * FROM runs ORDER BY id")]
        return [run for run in runs if all(getattr(run, key) == value for key, value in wanted.items())]

    def _query(self, sql: str, params: Sequence[Any] = ()) -> list[sqlite3.Row]:
        """The rows of a query; StoreError naming the file when SQLite cannot read it (text that is not UTF-8, a
        damaged page that the integrity check did not reach). Inside a write the error is the write's
        (`_transaction` says what was not stored)."""
        try:
            return self._conn.execute(sql, params).fetchall()
        except DAMAGE as err:
            if self._conn.in_transaction and isinstance(err, sqlite3.OperationalError):
                raise
            raise StoreError(f"results store {self.path} cannot be read: {err} (a damaged file: restore it from "
                             "a copy, a committed store with git checkout)") from None

    def _verified(self, row: sqlite3.Row, table: str, what: str) -> sqlite3.Row:
        """`row` once its checksum matches (stores of version 2 on); StoreError naming the file and the row if not."""
        if self.version >= 2 and row["checksum"] != row_checksum(row[c] for c in columns(table, self.version)):
            raise StoreError(f"results store {self.path} is damaged: {what} does not match its checksum; restore "
                             "the file from a copy (a committed store: git checkout)")
        return row

    def checkpoint_records(self) -> dict[str, tuple[int, str]]:
        """What the store records of each checkpoint beside it: name → (episodes, SHA-256); none before version 4."""
        if self.version < 4:
            return {}
        return {row["name"]: (int(row["episodes"]), row["sha256"])
                for row in (self._verified(row, "checkpoints", f"the record of checkpoint {row['name']}")
                            for row in self._query("SELECT * FROM checkpoints ORDER BY name"))}

    def episode_count(self, run_id: int) -> int:
        """Number of episode rows (seed × episode) of a run."""
        return int(self._query("SELECT COUNT(*) FROM episodes WHERE run_id = ?", (run_id,))[0][0])

    def episodes(self, run_id: int) -> RunEpisodes:
        """A run's episodes as (seed × episode) arrays; see RunEpisodes."""
        run = self._query("SELECT * FROM runs WHERE id = ?", (run_id,))
        if not run:
            raise ValueError(f"no run with id {run_id} in {self.path}")
        seeds = _decode_run(self._verified(run[0], "runs", f"run {run_id}"), self.path).seeds
        rows = [self._verified(row, "episodes", f"run {run_id}, seed {row['seed']}, episode {row['episode']}")
                for row in self._query("SELECT * FROM episodes WHERE run_id = ? ORDER BY episode, seed", (run_id,))]
        n_episodes = 1 + max((row["episode"] for row in rows), default=-1)
        seed_index = {seed: i for i, seed in enumerate(seeds)}
        returns = np.full((len(seeds), n_episodes), np.nan)
        wall = np.full(n_episodes, np.nan)
        timing: dict[str, np.ndarray] = {}
        diagnostics: dict[str, np.ndarray] = {}
        for row in rows:
            if row["seed"] not in seed_index or not 0 <= row["episode"] < n_episodes:
                raise StoreError(f"results store {self.path} is damaged: run {run_id} has a row of seed {row['seed']}, "
                                 f"episode {row['episode']}, which it did not run; restore the file from a copy")
            i, e = seed_index[row["seed"]], row["episode"]
            returns[i, e] = row["return"]
            if row["wall_s"] is not None:
                wall[e] = row["wall_s"]
            what = f"run {run_id}, seed {row['seed']}, episode {e}"
            for name, value in _json_column(row, "timing_json", self.path, what).items():
                timing.setdefault(name, np.full(n_episodes, np.nan))[e] = value
            for name, value in _json_column(row, "diagnostics_json", self.path, what).items():
                diagnostics.setdefault(name, np.full((len(seeds), n_episodes), np.nan))[i, e] = np.nan if value is None else value
        return RunEpisodes(seeds=seeds, returns=returns, wall=wall, timing=timing, diagnostics=diagnostics)


def _json_float(value: float) -> float | None:
    value = float(value)
    return None if math.isnan(value) else value  # NaN is not JSON; None reads back as NaN


def _json_column(row: sqlite3.Row, column: str, path: Path, what: str) -> Any:
    """The JSON text of `row[column]` decoded; StoreError naming the file, the row and the column if it is not."""
    try:
        return json.loads(row[column])
    except (TypeError, ValueError) as err:
        raise StoreError(f"results store {path} is damaged: {what} has a malformed {column} ({err}); "
                         "restore the file from a copy") from None


def _seal(conn: sqlite3.Connection, table: str, where: str = "1", params: Sequence[Any] = ()) -> None:
    """Set the checksum of the rows of `table` matching `where`, from their values as stored (so that a value
    SQLite converted, an integer in a REAL column, is checksummed as it will be read)."""
    rows = conn.execute(f"SELECT rowid, {', '.join(COLUMNS[table])} FROM {table} WHERE {where}", params).fetchall()
    conn.executemany(f"UPDATE {table} SET checksum = ? WHERE rowid = ?",
                     [(row_checksum(tuple(row)[1:]), row[0]) for row in rows])


def _decode_run(row: sqlite3.Row, path: Path) -> RunRecord:
    what = f"run {row['id']}"
    return RunRecord(
        id=row["id"], env=row["env"], model=row["model"], backend=row["backend"], profile=row["profile"],
        config_hash=row["config_hash"], config=_json_column(row, "config_json", path, what),
        seeds=_json_column(row, "seeds_json", path, what),
        versions=_json_column(row, "versions_json", path, what), git_rev=row["git_rev"], device=row["device"],
        host=row["host"],
        pid=row["pid"], status=row["status"], error=row["error"], started_at=row["started_at"],
        finished_at=row["finished_at"], time_planning=row["time_planning"], time_training=row["time_training"],
        time_simulation=row["time_simulation"], time_wall=row["time_wall"],
        platform=None if "platform_json" not in row.keys() or row["platform_json"] is None
        else _json_column(row, "platform_json", path, what),
    )


def writer_is_alive(run: RunRecord) -> bool:
    """Whether a 'running' run's writer is a live mbrl-mujoco process on this host other than us (a run left
    'running' by a killed process is stale; one of another host cannot be checked and counts as stale)."""
    if run.host != socket.gethostname() or run.pid is None or run.pid == os.getpid():
        return False
    try:
        os.kill(run.pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return _is_our_command(run.pid)


def _is_our_command(pid: int) -> bool:
    """Whether `pid` runs mbrl-mujoco: the console script (`.../mbrl-mujoco ...`, its own argv[0] or the script
    its interpreter runs) or `python -m mbrl_mujoco ...`. A pid reused by an unrelated program, even one whose
    arguments mention the project, does not block a resume."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            args = f.read().split(b"\0")
    except OSError:
        return True  # no /proc: assume the worst
    return (any(os.path.basename(arg) == b"mbrl-mujoco" for arg in args[:2])
            or any(a == b"-m" and b == b"mbrl_mujoco" for a, b in zip(args, args[1:])))


def is_sqlite_file(path: Path) -> bool:
    """Whether `path` starts with SQLite's magic header (read without opening it as a database)."""
    with open(path, "rb") as f:
        return f.read(16) == b"SQLite format 3\x00"


def _check_header(path: Path) -> None:
    """Raise StoreError unless the file is an SQLite file (checked without opening it writably)."""
    try:
        sqlite = is_sqlite_file(path)
    except OSError as err:
        raise StoreError(f"cannot read results store {path}: {err}") from err
    if not sqlite:
        raise StoreError(f"{path} is not a results store (not an SQLite file); pick another path")


def cell_of(config: dict[str, Any]) -> dict[str, str]:
    """The cell keys (env, model, backend, profile) of a resolved configuration dictionary (`config_to_dict`)."""
    try:
        return {"env": config["env"], "model": config["model"]["name"], "backend": config["backend"],
                "profile": config["profile"]}
    except (KeyError, TypeError) as err:
        raise ValueError(f"configuration lacks the cell keys env, model.name, backend and profile ({err!r})") from None


class StoreWriter(BaseObserver):
    """The loop observer that writes one run into a ResultsStore.

    `on_run_start` creates the run row (status running), `on_episode` commits one episode of all seeds in one
    transaction, `on_run_end` sets done, or failed with the error text. An episode's wall-clock is the event's
    `timing["wall"]` when the loop (or a worker) measured it, else the time since the previous event here.
    `cell` overrides the cell keys read from the configuration; `config_hash` overrides `hash_config(config)`;
    `replaces` are run ids deleted when this run starts and `claim` claims the cell (see `ResultsStore.start_run`).
    A run ended by Ctrl-C is marked interrupted; a store that cannot record a failure (a full disk) leaves the
    run 'running', which the next bench replaces. The run's platform is this process's (`on_platform` records a
    worker's instead).
    """

    def __init__(
        self,
        store: ResultsStore,
        config: dict[str, Any],
        seeds: Iterable[int],
        *,
        cell: dict[str, str] | None = None,
        config_hash: str | None = None,
        device: str | None = None,
        replaces: Iterable[int] = (),
        claim: bool = False,
    ):
        self.store = store
        self.replaces = list(replaces)
        self.claim = claim
        self.config = config
        self.seeds = [int(s) for s in seeds]
        self.cell = cell or cell_of(config)
        self.config_hash = config_hash or hash_config(config)
        self.device = device if device is not None else _device_of(config)
        self.run_id: int | None = None
        self._last = 0.0

    def on_run_start(self, config: dict[str, Any] | None = None, seeds: list[int] | None = None) -> None:
        # The loop passes its own view of config and seeds; the ones given at construction are authoritative,
        # since they are what the grid hashed to decide what is done.
        self.run_id = self.store.start_run(
            cell=self.cell, config=self.config, seeds=self.seeds, config_hash=self.config_hash, device=self.device,
            platform=platform_info(), replaces=self.replaces, claim=self.claim,
        )
        self._last = time.perf_counter()

    def on_platform(self, platform: dict[str, Any]) -> None:
        """The platform of the process that runs the loop, where that is another one (a bench's worker)."""
        if self.run_id is None:
            raise RuntimeError("StoreWriter.on_platform before on_run_start")
        self.store.set_platform(self.run_id, platform)

    def on_episode(self, event: EpisodeEvent) -> None:
        if self.run_id is None:
            raise RuntimeError("StoreWriter.on_episode before on_run_start")
        now = time.perf_counter()
        wall = float(event.timing["wall"]) if "wall" in event.timing else now - self._last
        self._last = now
        self.store.add_episode(self.run_id, self.seeds, event, wall_s=wall)

    def on_run_end(self, error: BaseException | str | None, *, interrupted: bool = False) -> None:
        if self.run_id is None:
            return
        interrupted = interrupted or isinstance(error, KeyboardInterrupt)
        try:
            self.store.finish_run(self.run_id, interrupted=interrupted,
                                  error="interrupted (Ctrl-C or SIGTERM)" if interrupted else error_text(error))
        except StoreWriteError:
            if error is None and not interrupted:
                raise  # a run that ended well must say so; a failure it could not record stays 'running'
        self.run_id = None


def error_text(error: BaseException | str | None) -> str | None:
    """A failure as stored: the exception's type, message and traceback (a string passes through unchanged)."""
    if error is None or isinstance(error, str):
        return error
    text = "".join(traceback.format_exception(type(error), error, error.__traceback__)).strip()
    return text or f"{type(error).__name__}: {error}"


def _device_of(config: dict[str, Any]) -> str | None:
    device = config.get("device")
    return None if device is None else str(device)
