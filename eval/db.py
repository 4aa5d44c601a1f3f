"""The leaderboard's store: one SQLite file, one row per scored run.

Default file: ``./ahc-eval.db`` in the working directory (``$AHC_EVAL_DB`` overrides it, ``--db``
overrides both). The file is opened in WAL mode with a busy timeout, and every run is written in
its own ``BEGIN IMMEDIATE`` transaction, so several ``ahc-eval`` processes can write one file
without losing a row, and a process killed midway leaves whole rows only (SQLite's journal rolls
an unfinished transaction back). The 1 ms histories are never stored; each row keeps a
decimated PSD of its compensated motion (float32 blobs, 0-100 rad/s).

A file that is not an SQLite database, is corrupt, belongs to another application or was
written by a newer schema raises :class:`DatabaseError` (a ``ValueError``) with a plain message.

Read-only use (``open_db(..., readonly=True)``, and automatically for ``create=False`` when the
file or its directory is not writable) opens the file with SQLite's ``mode=ro``, so nothing is
ever written; where the directory is not writable either, WAL's ``-shm`` index cannot be made,
so the file is opened ``immutable=1`` (no locking: right for a read-only mount or a shipped copy,
where nobody writes the file meanwhile).
"""

from __future__ import annotations

import json
import os
import random
import sqlite3
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ahc_env.policy import KNOWLEDGE

#: Default database file, relative to the working directory.
DEFAULT_DB = "ahc-eval.db"
#: Environment variable naming another default file.
DB_ENV_VAR = "AHC_EVAL_DB"
#: ``PRAGMA application_id`` of our files (ASCII "AHCE").
APPLICATION_ID = 0x41484345
#: Bumped whenever the table layout changes.
SCHEMA_VERSION = 1
BUSY_TIMEOUT_S = 60.0
_SQLITE_HEADER = b"SQLite format 3\x00"

#: Metric columns of a run, in display order (``None`` where a metric does not apply).
METRIC_COLUMNS = (
    "rms_uncompensated_m", "rms_compensated_m", "heave_compensation_pct", "rms_command",
    "saturation_fraction", "peak_payload_m", "overshoot_m", "settling_time_s",
)
#: Every column of ``runs`` except the id and the PSD blobs, with its SQL type.
RUN_COLUMNS: dict[str, str] = {
    "created_utc": "TEXT NOT NULL",
    "suite_id": "TEXT NOT NULL",
    "policy": "TEXT NOT NULL",
    "policy_spec": "TEXT NOT NULL",
    "knowledge": "TEXT NOT NULL CHECK (knowledge IN (" + ", ".join(f"'{k}'" for k in KNOWLEDGE) + "))",
    "preview_s": "REAL NOT NULL",
    "control_dt": "REAL NOT NULL",
    "agent_sha256": "TEXT",
    "scenario": "TEXT NOT NULL",
    "scenario_version": "INTEGER NOT NULL",
    "scenario_overrides": "TEXT NOT NULL",
    "seed": "INTEGER NOT NULL",
    "duration_s": "REAL NOT NULL",
    "package_version": "TEXT NOT NULL",
    "rms_uncompensated_m": "REAL NOT NULL",
    "rms_compensated_m": "REAL NOT NULL",
    "heave_compensation_pct": "REAL NOT NULL",
    "rms_command": "REAL NOT NULL",
    "saturation_fraction": "REAL NOT NULL",
    "peak_payload_m": "REAL NOT NULL",
    "overshoot_m": "REAL",
    "settling_time_s": "REAL",
    "sim_wall_s": "REAL NOT NULL",
}
_SCHEMA = [
    "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
    "CREATE TABLE runs (id INTEGER PRIMARY KEY AUTOINCREMENT, "
    + ", ".join(f"{k} {v}" for k, v in RUN_COLUMNS.items())
    + ", psd_omega BLOB, psd_density BLOB)",
    "CREATE INDEX runs_by_key ON runs (policy, scenario, seed, duration_s)",
]
#: Rows that count as the same result: the latest of them is the one the leaderboard shows. A
#: policy is its name and its content (``agent_sha256``): a retrained agent under an old name
#: does not hide the old one's rows, nor take them over (:func:`eval.report.with_identities`).
RESULT_KEY = ("policy", "agent_sha256", "scenario", "scenario_version", "scenario_overrides", "seed", "duration_s")


class DatabaseError(ValueError):
    """The database file cannot be used (not SQLite, corrupt, foreign, newer schema, locked)."""


def default_db_path() -> Path:
    """``$AHC_EVAL_DB`` if set, else ``./ahc-eval.db``."""
    return Path(os.environ.get(DB_ENV_VAR) or DEFAULT_DB)


def _utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


class ResultsDB:
    """An open leaderboard database; use :func:`open_db` (or as a context manager)."""

    def __init__(self, path: Path, con: sqlite3.Connection) -> None:
        self.path = path
        self._con = con

    def __enter__(self) -> "ResultsDB":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self._con.close()

    @contextmanager
    def _errors(self) -> Iterator[None]:
        try:
            yield
        except sqlite3.DatabaseError as exc:
            raise DatabaseError(f"database {os.fspath(self.path)!r}: {exc}") from None

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT``; any exception rolls everything back."""
        with self._errors():
            self._con.execute("BEGIN IMMEDIATE")
            try:
                yield self._con
            except BaseException:
                self._con.execute("ROLLBACK")
                raise
            self._con.execute("COMMIT")

    def insert_run(self, row: Mapping[str, Any], psd: tuple[np.ndarray, np.ndarray] | None = None) -> int:
        """Write one run (a mapping with every :data:`RUN_COLUMNS` key but ``created_utc``,
        which defaults to now) in one transaction; return its id."""
        values = dict(row)
        values.setdefault("created_utc", _utc_now())
        if isinstance(values.get("scenario_overrides"), Mapping):
            values["scenario_overrides"] = json.dumps(values["scenario_overrides"], sort_keys=True)
        missing = [c for c in RUN_COLUMNS if c not in values]
        if missing:
            raise ValueError(f"run row lacks columns {missing}")
        cols = list(RUN_COLUMNS)
        params = [_sql_value(values[c]) for c in cols]
        omega = density = None
        if psd is not None:
            omega = np.asarray(psd[0], dtype="<f4").tobytes()
            density = np.asarray(psd[1], dtype="<f4").tobytes()
        sql = (f"INSERT INTO runs ({', '.join(cols)}, psd_omega, psd_density) "
               f"VALUES ({', '.join('?' * (len(cols) + 2))})")
        with self.transaction() as con:
            cur = con.execute(sql, params + [omega, density])
            return int(cur.lastrowid)

    def count(self) -> int:
        with self._errors():
            return int(self._con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def rows(self, latest: bool = True, policy: Sequence[str] | None = None,
             scenario: Sequence[str] | None = None, knowledge: Sequence[str] | None = None,
             seed: int | None = None, duration_s: float | None = None) -> list[dict[str, Any]]:
        """Stored runs as plain dicts (no PSD), oldest first.

        ``latest`` keeps, of rows with the same :data:`RESULT_KEY`, only the newest: rerunning
        a policy (same name and content, a new package version) replaces its earlier result.
        """
        where, params = [], []
        for column, values in (("policy", policy), ("scenario", scenario), ("knowledge", knowledge)):
            if values:
                where.append(f"{column} IN ({', '.join('?' * len(values))})")
                params += list(values)
        if seed is not None:
            where.append("seed = ?")
            params.append(int(seed))
        if duration_s is not None:
            where.append("abs(duration_s - ?) < 1e-9")
            params.append(float(duration_s))
        if latest:
            where.append(f"id IN (SELECT MAX(id) FROM runs GROUP BY {', '.join(RESULT_KEY)})")
        sql = f"SELECT id, {', '.join(RUN_COLUMNS)} FROM runs"
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY id"
        with self._errors():
            cur = self._con.execute(sql, params)
            names = [d[0] for d in cur.description]
            out = [dict(zip(names, r)) for r in cur.fetchall()]
        for r in out:
            r["scenario_overrides"] = json.loads(r["scenario_overrides"] or "{}")
        return out

    def psd(self, run_id: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored PSD ``(omega rad/s, density m^2 s/rad)`` of run ``run_id``."""
        with self._errors():
            r = self._con.execute("SELECT psd_omega, psd_density FROM runs WHERE id = ?", (int(run_id),)).fetchone()
        if r is None or r[0] is None:
            return None
        return np.frombuffer(r[0], dtype="<f4").astype(float), np.frombuffer(r[1], dtype="<f4").astype(float)


def _sql_value(value: Any) -> Any:
    if isinstance(value, (np.floating, np.integer)):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def open_db(path: str | os.PathLike[str] | None = None, create: bool = True,
            readonly: bool | None = None) -> ResultsDB:
    """Open (and with ``create`` make) the leaderboard database at ``path``.

    ``readonly=True`` opens an existing file read-only (never created or written, see the module
    docstring); ``None`` (default) does so when ``create`` is False and the file or its
    directory is not writable (``os.access``), else opens it read-write.

    Raises
    ------
    DatabaseError
        The file is missing (``create=False``), not an SQLite file, corrupt, another
        application's database, or written by a newer ahc-eval.
    """
    p = Path(path) if path is not None else default_db_path()
    where = os.fspath(p)
    if p.is_dir():
        raise DatabaseError(f"database path {where!r} is a directory; give a file name")
    exists = p.exists() and p.stat().st_size > 0
    if not exists and not create:
        raise DatabaseError(f"no database at {where!r}; run `ahc-eval` (or `ahc-eval run ... --db {where}`) first")
    if not exists and not p.parent.exists():
        raise DatabaseError(f"cannot create database {where!r}: directory {os.fspath(p.parent)!r} does not exist")
    if readonly is None:
        readonly = not create and exists and not (os.access(p, os.W_OK) and os.access(p.parent or Path("."), os.W_OK))
    if readonly and not exists:
        raise DatabaseError(f"no database at {where!r} to read")
    if exists:
        try:
            with open(p, "rb") as fh:
                header = fh.read(len(_SQLITE_HEADER))
        except OSError as exc:
            raise DatabaseError(f"cannot read database {where!r}: {exc.strerror}") from None
        if header != _SQLITE_HEADER:
            raise DatabaseError(f"{where!r} is not an ahc-eval database (not an SQLite file); "
                                "choose another file with --db")
    try:
        if readonly:
            con = sqlite3.connect(_readonly_uri(p), timeout=BUSY_TIMEOUT_S, isolation_level=None, uri=True)
        else:
            con = sqlite3.connect(p, timeout=BUSY_TIMEOUT_S, isolation_level=None)
    except sqlite3.Error as exc:
        raise DatabaseError(f"cannot open database {where!r}: {exc}") from None
    try:
        con.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
        deadline = time.monotonic() + BUSY_TIMEOUT_S
        while True:
            try:
                _check_or_create(con, where, readonly)
                break
            except sqlite3.OperationalError as exc:
                # Two processes creating one file at once: SQLite refuses a lock upgrade that
                # could deadlock without waiting, so wait here and look again.
                if not _is_busy(exc) or time.monotonic() > deadline:
                    raise
                if con.in_transaction:
                    con.execute("ROLLBACK")
                time.sleep(0.02 + 0.05 * random.random())
    except sqlite3.OperationalError as exc:
        con.close()
        if readonly and "unable to open" in str(exc).lower():
            raise DatabaseError(f"cannot read database {where!r} read-only ({exc}); its WAL files "
                                f"{where}-wal / {where}-shm may be unreadable") from None
        if _is_busy(exc):
            raise DatabaseError(f"database {where!r} stayed locked by another process for "
                                f"{BUSY_TIMEOUT_S:g} s") from None
        raise DatabaseError(f"{where!r} is corrupt or not an ahc-eval database ({exc})") from None
    except sqlite3.DatabaseError as exc:
        con.close()
        raise DatabaseError(f"{where!r} is corrupt or not an ahc-eval database ({exc})") from None
    except BaseException:
        con.close()
        raise
    return ResultsDB(p, con)


def _ours(con: sqlite3.Connection, tables: list[str]) -> bool:
    """Our file: a ``meta`` table naming ahc-eval, and a ``runs`` table."""
    if "meta" not in tables or "runs" not in tables:
        return False
    row = con.execute("SELECT value FROM meta WHERE key = 'application'").fetchone()
    return row is not None and row[0] == "ahc-eval"


def _is_busy(exc: sqlite3.Error) -> bool:
    text = str(exc).lower()
    return "locked" in text or "busy" in text


def _tables(con: sqlite3.Connection) -> list[str]:
    return sorted(r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table' "
                                            "AND name NOT LIKE 'sqlite_%'"))


def _readonly_uri(p: Path) -> str:
    """SQLite URI opening ``p`` read-only; ``immutable`` where no ``-shm`` can be made or read."""
    uri = p.absolute().as_uri() + "?mode=ro"
    shm_ready = all(os.access(f"{p}-{suffix}", os.R_OK) for suffix in ("wal", "shm"))
    if not os.access(p.absolute().parent, os.W_OK) and not shm_ready:
        wal = Path(f"{p}-wal")
        if wal.exists() and wal.stat().st_size > 0:
            # immutable would ignore the rows still in the WAL: refuse rather than show stale ones
            raise DatabaseError(f"{os.fspath(p)!r} has rows in {os.fspath(wal)!r} that a read-only folder without its "
                                "-shm file cannot read; copy the .db and its -wal file to a writable folder")
        uri += "&immutable=1"
    return uri


def _check_or_create(con: sqlite3.Connection, where: str, readonly: bool = False) -> None:
    app_id = con.execute("PRAGMA application_id").fetchone()[0]
    tables = _tables(con)
    if not tables and app_id in (0, APPLICATION_ID) and not readonly:
        con.execute("PRAGMA journal_mode = WAL")
        con.execute("BEGIN IMMEDIATE")
        try:
            if not _tables(con):  # another process may have created it while we waited
                for statement in _SCHEMA:
                    con.execute(statement)
                con.executemany("INSERT INTO meta (key, value) VALUES (?, ?)", [
                    ("application", "ahc-eval"), ("schema_version", str(SCHEMA_VERSION)),
                    ("created_utc", _utc_now())])
                con.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise
        tables = _tables(con)
    if not _ours(con, tables):
        shown = ", ".join(tables) or "none"
        raise DatabaseError(f"{where!r} is an SQLite database but not an ahc-eval one (tables: {shown}); "
                            "choose another file with --db")
    row = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
    version = max(int(con.execute("PRAGMA user_version").fetchone()[0]), int(row[0]) if row and row[0].isdigit() else 0)
    if version > SCHEMA_VERSION:
        raise DatabaseError(f"{where!r} has schema version {version}, newer than this ahc-eval's "
                            f"({SCHEMA_VERSION}); upgrade ahc-gym to read it")
    columns = {r[1] for r in con.execute("PRAGMA table_info(runs)")}
    lacking = [c for c in RUN_COLUMNS if c not in columns]
    if lacking:
        raise DatabaseError(f"{where!r}: table runs lacks columns {lacking}; the file is damaged")
    if not readonly:
        con.execute("PRAGMA journal_mode = WAL")
