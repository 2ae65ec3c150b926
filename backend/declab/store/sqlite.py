"""SQLite connections for the catalog, the job queue and the API keys.

All three live in one database file (``declab.sqlite`` in the data root), so a
finished job and its catalog row are committed in one transaction. The file runs
in WAL mode: readers never block the writer, and several processes (server,
workers, the admin command) may use it at once. Each caller opens its own
connection; connections are cheap and not shared between threads.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["Database"]


class Database:
    """A SQLite database file, opened in WAL mode with a generous busy timeout."""

    def __init__(self, path: str | Path, *, busy_timeout_s: float = 30.0) -> None:
        self.path = Path(path)
        self.busy_timeout_s = busy_timeout_s

    def connect(self) -> sqlite3.Connection:
        """Open a new autocommit connection (use :meth:`transaction` to group writes)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(
            self.path, timeout=self.busy_timeout_s, isolation_level=None, check_same_thread=False
        )
        conn.row_factory = sqlite3.Row
        conn.execute("PRAGMA journal_mode=WAL")
        # NORMAL is durable against a killed process (WAL is fsynced at checkpoints);
        # only a power cut may lose the last commits, never consistency.
        conn.execute("PRAGMA synchronous=NORMAL")
        conn.execute("PRAGMA foreign_keys=ON")
        return conn

    @contextmanager
    def session(self) -> Iterator[sqlite3.Connection]:
        """A connection that is closed on exit."""
        conn = self.connect()
        try:
            yield conn
        finally:
            conn.close()

    @contextmanager
    def transaction(self, conn: sqlite3.Connection | None = None) -> Iterator[sqlite3.Connection]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT`` (rolled back on error).

        With ``conn`` the transaction runs on that connection, else on a new one.
        """
        if conn is not None:
            yield from _in_transaction(conn)
            return
        with self.session() as own:
            yield from _in_transaction(own)

    def execute_script(self, sql: str) -> None:
        """Run a schema script (``CREATE ... IF NOT EXISTS``)."""
        with self.session() as conn:
            conn.executescript(sql)


def _in_transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")
