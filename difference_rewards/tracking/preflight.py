"""Fail fast, before any compute, when the tracking store cannot be used."""
from __future__ import annotations

import os
import sqlite3
from pathlib import Path
from contextlib import closing
from urllib.parse import urlparse

from sqlalchemy import create_engine
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError, NoSuchModuleError, SQLAlchemyError

from ..base.errors import BadInput
from ..config.tracking import without_password

SQLITE_MAGIC = b"SQLite format 3\x00"


class TrackingStoreError(BadInput, RuntimeError):
    """The tracking store named by ``tracking.uri`` cannot be reached or used."""

    def __init__(self, uri: str, problem: str):
        self.uri, self.problem = uri, problem
        super().__init__(f"tracking store {without_password(uri)!r} cannot be used: {without_password(problem)}", uri, problem)


# database URI schemes of MLflow's database stores (SQLAlchemy's dialects); which module each
# needs is SQLAlchemy's to say (its default PostgreSQL driver is psycopg 3 since 2.1)
DATABASES = ("postgresql", "mysql", "mssql")
PIP = {"psycopg": "'psycopg[binary]'", "psycopg2": "psycopg2-binary", "MySQLdb": "mysqlclient"}
OTHER_SCHEMES = ("sqlite", "http", "https", "databricks")


def check_store(uri: str, timeout: float = 5.0, thorough: bool = True) -> None:
    """Raise TrackingStoreError unless ``uri`` looks usable; no schema created.
    ``thorough``: also run sqlite's quick_check over an existing file (once per
    command: a sweep's jobs skip it, their parent did it)."""
    scheme = urlparse(uri).scheme
    if scheme == "file":
        raise TrackingStoreError(uri, "MLflow's file store is in maintenance mode and not used here; give "
                                 "sqlite:///path/to/mlflow.db (or a tracking server's http(s):// address)")
    if scheme == "sqlite" and not uri.startswith("sqlite:///"):
        raise TrackingStoreError(uri, "a sqlite URI has three slashes before a relative path, four before an "
                                 "absolute one: sqlite:///mlflow.db, sqlite:////abs/path/mlflow.db")
    database = scheme.split("+")[0] in DATABASES
    if not database and scheme not in OTHER_SCHEMES:
        raise TrackingStoreError(uri, "not a tracking URI MLflow can use; give sqlite:///path/to/mlflow.db, "
                                 "http(s)://host:port (a tracking server) or postgresql://user@host/db")
    if database:
        _check_driver(uri, scheme)
    if scheme == "sqlite":
        _check_sqlite(uri, thorough)
    elif scheme in ("http", "https"):
        _check_server(uri, timeout)


def _check_driver(uri: str, scheme: str) -> None:
    """The database driver SQLAlchemy will load for ``uri`` is installed."""
    try:
        dialect = make_url(uri).get_dialect()
    except (ArgumentError, NoSuchModuleError, ValueError) as e:
        raise TrackingStoreError(uri, f"not a database URI SQLAlchemy can use ({e})") from None
    try:
        dialect.import_dbapi()
    except ImportError as e:
        module = e.name or str(e)
        raise TrackingStoreError(uri, f"a {scheme} store needs the Python module {module!r} (SQLAlchemy's "
                                 f"{dialect.driver} driver), which is not installed: pip install "
                                 f"{PIP.get(module, module)}, or name an installed driver in the URI "
                                 f"(e.g. postgresql+psycopg2://...)") from None
    if dialect.name == "postgresql":  # a server that is down is said now, not after MLflow's minutes of retries
        engine = create_engine(uri, connect_args={"connect_timeout": 5})
        try:
            with engine.connect():
                pass
        except SQLAlchemyError as e:
            reason = str(getattr(e, "orig", None) or e).strip().splitlines()[0]
            raise TrackingStoreError(uri, f"cannot connect to the database ({reason})") from None
        finally:
            engine.dispose()


def _check_sqlite(uri: str, thorough: bool) -> None:
    path = uri[len("sqlite:///"):] if uri.startswith("sqlite:///") else ""
    if not path or path == ":memory:":
        return
    db = Path(path)
    folder = db.parent if str(db.parent) else Path(".")
    if not folder.is_dir():
        raise TrackingStoreError(uri, f"folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise TrackingStoreError(uri, f"folder {str(folder)!r} is not writable")
    if db.is_dir():
        raise TrackingStoreError(uri, f"{str(db)!r} is a folder, not a sqlite database file")
    if db.exists():
        if not os.access(db, os.R_OK | os.W_OK):
            raise TrackingStoreError(uri, f"{str(db)!r} is not readable and writable by this user")
        with open(db, "rb") as f:
            head = f.read(len(SQLITE_MAGIC))
        if head and head != SQLITE_MAGIC:
            raise TrackingStoreError(uri, f"{str(db)!r} exists and is not a sqlite database")
        if head and thorough:
            _check_sqlite_file(uri, db)


def _check_sqlite_file(uri: str, db: Path) -> None:
    """A sqlite file that opens and passes sqlite's own quick check (a truncated copy,
    say, has the right header and fails here). A process killed inside a write leaves
    a hot journal, which a read-only connection cannot roll back ("attempt to write a
    readonly database"): then the check opens it read-write, and sqlite restores the
    last committed state, as MLflow's own connection would."""

    def quick_check(mode: str) -> str:  # closed at once: a read-write handle must not linger
        with closing(sqlite3.connect(f"file:{db}?mode={mode}", uri=True, timeout=30)) as con:
            return con.execute("PRAGMA quick_check").fetchone()[0]

    try:
        try:
            ok = quick_check("ro")
        except sqlite3.OperationalError as e:
            if "readonly" not in str(e):
                raise
            ok = quick_check("rw")
    except sqlite3.DatabaseError as e:
        raise TrackingStoreError(uri, f"{str(db)!r} is a damaged sqlite database ({e})") from None
    if ok != "ok":
        raise TrackingStoreError(uri, f"{str(db)!r} is a damaged sqlite database (quick_check: {ok})")


def _check_server(uri: str, timeout: float) -> None:
    import urllib.error  # urllib.request: 50 ms (ssl, http.client), for server stores only
    import urllib.request

    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=timeout) as resp:
            if resp.status != 200:
                raise TrackingStoreError(uri, f"{url} answered HTTP {resp.status}")
    except (urllib.error.URLError, OSError) as e:
        raise TrackingStoreError(uri, f"no answer from {url} within {timeout:g} s ({e})") from None


def require_store(uri: str, thorough: bool = False) -> None:
    """For commands that read runs: the store must exist already (a misspelt sqlite
    path is refused, not created empty); ``thorough``: as in :func:`check_store`."""
    check_store(uri, thorough=thorough)
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).is_file():
        raise TrackingStoreError(uri, f"no sqlite database at {uri[len('sqlite:///'):]!r} (nothing has been recorded "
                                 "there; run from the folder of your runs, or give --tracking-uri or $MLFLOW_TRACKING_URI)")


def sqlite_has_run(uri: str, run_id: str) -> bool | None:
    """Whether a sqlite store holds run ``run_id``, read with sqlite itself (milliseconds,
    where MLflow's store takes seconds to start); None for another kind of store, or
    one sqlite cannot read this way (MLflow then answers)."""
    if not uri.startswith("sqlite:///"):
        return None
    db = Path(uri[len("sqlite:///"):])
    try:
        with closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)) as con:
            return con.execute("SELECT 1 FROM runs WHERE run_uuid = ?", (run_id,)).fetchone() is not None
    except sqlite3.Error:
        return None


def sqlite_file(uri: str) -> Path | None:
    """The file of a sqlite store URI (None for another kind of store)."""
    return Path(uri[len("sqlite:///"):]) if uri.startswith("sqlite:///") else None


def file_identity(uri: str) -> tuple[int, int] | None:
    """(device, inode) of a sqlite store's file: another file (or none) after a delete
    or a replace. None for another kind of store; (0, 0) if the file is gone."""
    db = sqlite_file(uri)
    if db is None:
        return None
    try:
        st = os.stat(db)
    except OSError:
        return (0, 0)
    return (st.st_dev, st.st_ino)
