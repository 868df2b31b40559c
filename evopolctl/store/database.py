"""Where the store lives and which schema it has: URLs, engines, alembic migrations.

Everything that opens a database goes through :func:`open_engine` (checks the schema) or
:func:`upgrade` (migrates it), so SQLite's settings and the version checks live here only.
"""

from __future__ import annotations

import errno
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from sqlalchemy import Connection, Engine, create_engine, event, inspect, text
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError, NoSuchModuleError, SQLAlchemyError

from evopolctl.errors import SchemaVersionError, StoreInputError
from evopolctl.store.location import DEFAULT_DB, ENV_VAR, URL_SCHEME, given_db, sqlite_file  # noqa: F401 (DEFAULT_DB: re-exported)

if TYPE_CHECKING:
    from alembic.config import Config

# alembic is imported where it is used: opening a store at the current schema, what every
# command does, needs only HEAD_REVISION and one SELECT (alembic's import alone takes 0.5 s).

#: alembic's version table, named so it cannot collide with another tool's in a shared database.
VERSION_TABLE = "evopolctl_alembic_version"
#: How long a SQLite connection waits for another writer's lock before giving up.
BUSY_TIMEOUT_S = 30.0
#: Execution option that makes a SQLite transaction take the write lock at BEGIN.
WRITE = "evopolctl_write"
#: WAL pages (of 4 KiB) after which a commit copies the WAL into the database: 64 MiB, about
#: 80 rollouts with 768 KB of traces. Each checkpoint costs two fsyncs; SQLite's default of
#: 1000 pages paid them every 5 such rollouts, the larger part of record()'s mean time.
WAL_CHECKPOINT_PAGES = 16384
#: The newest migration's revision (tests/store check it is alembic's head).
HEAD_REVISION = "0006"

MIGRATIONS = Path(__file__).with_name("migrations")
_PASSWORD = re.compile(r"^([A-Za-z][A-Za-z0-9+.\-]*://[^/:@]*:)[^/]*@")


def resolve_url(db: str | None) -> str:
    """The SQLAlchemy URL of a ``--db`` value.

    Parameters
    ----------
    db
        None for the environment variable ``EVOPOL_DB``, or else :data:`DEFAULT_DB`; a plain
        path (to a SQLite file, made absolute against the current directory); or a URL
        (``scheme://...``), which passes through.
    """
    return _url(db).render_as_string(hide_password=False)


def _url(db: str | None) -> URL:
    db = given_db(db)
    path = sqlite_file(db)
    if path is None:
        try:
            url = make_url(db)
        except (ArgumentError, ValueError) as exc:  # ValueError: a port that is not a number
            raise StoreInputError(f"not a database URL: {mask_password(db)!r} ({exc})") from exc
        if url.get_backend_name() == "sqlite" and (url.database or ":memory:") == ":memory:":
            # Each connection of an in-memory database is a new, empty one: nothing would be kept.
            raise StoreInputError(f"--db {mask_password(db)}: an in-memory SQLite database keeps nothing after the command; "
                                  "give a file (a path or sqlite:///PATH)")
        return url
    try:
        os.stat(path)
    except OSError as exc:
        # A missing file is judged by the command; a name the system cannot even look up is
        # bad input here (shortened: the message stays one readable line).
        if exc.errno == errno.ENAMETOOLONG:
            shown = path if len(path) <= 80 else f"{path[:60]}... ({len(path)} characters)"
            raise StoreInputError(f"--db {shown}: {exc.strerror}") from None
    return URL.create("sqlite", database=path)


def mask_password(db: str) -> str:
    """A ``--db`` value fit to print: a URL's password replaced by ``***`` (a path unchanged)."""
    if not URL_SCHEME.match(db):
        return db
    try:
        url = make_url(db)
    except (ArgumentError, ValueError):  # not a URL SQLAlchemy reads: mask what is between ':' and '@'
        return _PASSWORD.sub(r"\1***@", db)
    return db if url.password is None else url.render_as_string(hide_password=True)


def scrub(text: str, url: URL) -> str:
    """``text`` (a driver's message, say) with ``url``'s password masked wherever it appears."""
    return text.replace(url.password, "***") if url.password else text


def sqlite_path(url: URL) -> Path | None:
    """The file of a SQLite URL; None for other databases and in-memory SQLite."""
    database = url.database
    if url.get_backend_name() != "sqlite" or not database or database == ":memory:":
        return None
    return None if database.startswith("file:") else Path(database)



def check_folder(db: str | None) -> None:
    """Refuse a ``--db`` (or ``EVOPOL_DB``) SQLite path whose folder does not exist: a typo is
    not a place to make folders in. Only the default store's folder (runs/) is made.

    Raises
    ------
    StoreInputError
        Naming the path and the missing folder.
    """
    given = db or os.environ.get(ENV_VAR)
    path = sqlite_path(make_url(resolve_url(given))) if given else None
    if path is not None and not path.parent.is_dir():
        raise StoreInputError(f"--db {path}: there is no folder {path.parent}; check the path, or make the folder first")

def describe(url: URL) -> str:
    """How messages name a database: a SQLite file's path, else the URL without password."""
    path = sqlite_path(url)
    return str(path) if path else url.render_as_string(hide_password=True)


def make_engine(url: URL, *, create: bool) -> Engine:
    """An engine for ``url``; a SQLite one is set up for one writer and concurrent readers.

    Parameters
    ----------
    create
        Whether a missing SQLite file (and its folder) may be created.

    Raises
    ------
    StoreInputError
        When the SQLite file is missing (and ``create`` is false) or is a folder, or the URL
        names an unknown dialect or a driver that is not installed.
    """
    path = sqlite_path(url)
    if path is not None:
        if path.is_dir():
            raise StoreInputError(f"{path} is a folder, not a database")
        if not path.exists():
            if not create:
                raise StoreInputError(f"no database at {path}")
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StoreInputError(f"cannot create the folder of {path}: {exc}") from exc
    read_only = path is not None and path.exists() and not _writable(path)
    try:
        engine = create_engine(_read_only_url(path) if read_only else url)
    except (ArgumentError, NoSuchModuleError, ImportError) as exc:
        raise StoreInputError(f"cannot use database {describe(url)}: {scrub(str(exc), url)}") from exc
    if url.get_backend_name() == "sqlite":
        event.listen(engine, "connect", _sqlite_read_only if read_only else _sqlite_connect)
        event.listen(engine, "begin", _sqlite_begin)
    return engine


def _writable(path: Path) -> bool:
    # SQLite writes beside the file too (the -wal and -shm files of WAL mode).
    return os.access(path, os.W_OK) and os.access(path.parent, os.W_OK)


def _read_only_url(path: Path) -> URL:
    """A URL that opens a SQLite file for reading only (a read-only file, folder or file system).

    Without write access to the folder SQLite cannot create the WAL index (``-shm``), so the
    file is then opened as immutable: nobody can be writing it.
    """
    shm = path.with_name(path.name + "-shm")
    mode = "mode=ro" if shm.exists() or os.access(path.parent, os.W_OK) else "mode=ro&immutable=1"
    return URL.create("sqlite", database=f"file:{quote(str(path))}?{mode}", query={"uri": "true"})


def _sqlite_connect(dbapi_connection, _record) -> None:
    # pysqlite's legacy mode would not BEGIN before SELECTs; SQLAlchemy emits BEGIN instead.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    cursor.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
    cursor.execute("PRAGMA foreign_keys = ON")
    # WAL: readers never block the writer, nor it them. NORMAL: a commit does not wait for
    # fsync; a power cut may undo the commits since the last checkpoint, a crash or kill of
    # the process none, and neither breaks a transaction apart.
    cursor.execute("PRAGMA journal_mode = WAL")
    cursor.execute("PRAGMA synchronous = NORMAL")
    cursor.execute(f"PRAGMA wal_autocheckpoint = {WAL_CHECKPOINT_PAGES}")
    cursor.close()


def _sqlite_read_only(dbapi_connection, _record) -> None:
    # Only what reading needs: the journal settings would write.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    cursor.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
    cursor.close()


def _sqlite_begin(connection: Connection) -> None:
    # A writer takes the lock at BEGIN, where the busy timeout applies; a deferred transaction
    # that reads first fails at once if another writer committed meanwhile.
    immediate = connection.get_execution_options().get(WRITE, False)
    connection.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


def alembic_config(connection: Connection | None = None) -> Config:
    """alembic's configuration of the store's migrations (no alembic.ini involved)."""
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.attributes["connection"] = connection
    return config


def head_revision() -> str:
    """The schema revision this evopolctl writes, from the migration scripts."""
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, "the store has no migrations"
    return head


def _current_revision(connection: Connection) -> str | None:
    """The database's revision; None when it has no version table (a new database)."""
    if not inspect(connection).has_table(VERSION_TABLE):
        tables = inspect(connection).get_table_names()
        if tables:
            raise StoreInputError(
                f"not an evopolctl store: it has tables ({', '.join(sorted(tables))}) "
                f"but no {VERSION_TABLE} table"
            )
        return None
    return connection.execute(text(f"SELECT version_num FROM {VERSION_TABLE}")).scalar_one_or_none()


def _is_known(revision: str) -> bool:
    from alembic.script import ScriptDirectory
    from alembic.util import CommandError

    try:
        return ScriptDirectory.from_config(alembic_config()).get_revision(revision) is not None
    except CommandError:
        return False


def _newer_error(where: str, revision: str) -> SchemaVersionError:
    return SchemaVersionError(
        f"{where}: database schema {revision} was written by a newer evopolctl "
        f"(this one knows schemas up to {head_revision()}); upgrade evopolctl to use it"
    )


@contextmanager
def _connection(url: URL, *, create: bool, write: bool, migrating: bool = False) -> Iterator[Connection]:
    """One transaction on a fresh engine; database errors become :class:`StoreInputError`.

    ``migrating``: on SQLite, foreign keys are off during the transaction (checked before it
    commits), because altering a table copies it, and dropping the old copy with foreign keys
    on would cascade to every rollout.
    """
    engine = make_engine(url, create=create)
    try:
        with engine.connect().execution_options(**{WRITE: write}) as connection:
            sqlite = url.get_backend_name() == "sqlite"
            if migrating and sqlite:
                connection.connection.driver_connection.execute("PRAGMA foreign_keys = OFF")  # outside a transaction
            with connection.begin():
                yield connection
                if migrating and sqlite and connection.exec_driver_sql("PRAGMA foreign_key_check").first():
                    raise StoreInputError(f"{describe(url)}: the migration broke a foreign key; nothing was changed")
    except SQLAlchemyError as exc:
        raise StoreInputError(
            f"{describe(url)} cannot be used as a database: {scrub(str(getattr(exc, 'orig', None) or exc), url)}"
        ) from exc
    finally:
        engine.dispose()


def open_engine(db: str | None, *, create: bool) -> tuple[Engine, URL]:
    """An engine on a database at this evopolctl's schema, created there if new and allowed.

    Raises
    ------
    StoreInputError
        The database does not exist (and ``create`` is false), is not a database, or holds
        other tables but no evopolctl schema.
    SchemaVersionError
        Its schema is older (``evopolctl db upgrade`` migrates it) or newer than this
        evopolctl's.
    """
    url = _url(db)
    where, head = describe(url), HEAD_REVISION
    with _connection(url, create=create, write=False) as connection:
        current = _current_revision(connection)
    if current is None:
        if not create:
            raise StoreInputError(f"{where} holds no evopolctl store yet")
        upgrade(db, create=True)
    elif current != head:
        if not _is_known(current):
            raise _newer_error(where, current)
        raise SchemaVersionError(
            f"{where}: database schema {current} is older than this evopolctl's {head}; "
            "run `evopolctl db upgrade` (with the same --db) to migrate it"
        )
    return make_engine(url, create=False), url


def upgrade(db: str | None, *, create: bool = False) -> tuple[str | None, str]:
    """Migrate a database to this evopolctl's schema; a missing SQLite file (and its folder)
    is created only if ``create``, so a mistyped path is refused instead of becoming a store.

    Returns
    -------
    tuple
        (the revision before, None for a new database; the revision now).

    Raises
    ------
    StoreInputError
        Not a database, or one with other tables but no evopolctl schema, or a missing SQLite
        file without ``create``.
    SchemaVersionError
        Its schema is newer than this evopolctl's.
    """
    url = _url(db)
    head = head_revision()
    path = sqlite_path(url)
    if not create and path is not None and not path.exists():
        raise StoreInputError(f"no database at {path}: nothing to upgrade (--create makes a new store there)")
    with _connection(url, create=create, write=True, migrating=True) as connection:
        current = _current_revision(connection)
        if current is not None and not _is_known(current):
            raise _newer_error(describe(url), current)
        if current == "0003" and _is_lease_0003(connection):
            _apply_revision(connection, "0003")  # the groups and tags it lacks
            connection.execute(text(f"UPDATE {VERSION_TABLE} SET version_num = '0004'"))
        if current != head:
            from alembic import command

            command.upgrade(alembic_config(connection), "head")
    return current, head


def _is_lease_0003(connection: Connection) -> bool:
    """Whether a store of revision 0003 has the lease's schema instead of groups and tags.

    Nine first-parent commits of main (df247bf among them) shipped the lease migration as
    revision 0003; the merge that brought groups and tags took 0003 for them and made the lease
    0004. A store written then says 0003 but holds 0004's schema, and alembic would apply the
    lease again on top of it.
    """
    columns = {c["name"] for c in inspect(connection).get_columns("runs")}
    return "lease_token" in columns and "group_name" not in columns


def _apply_revision(connection: Connection, revision: str) -> None:
    """Apply one migration's upgrade on ``connection`` without touching the version table."""
    from alembic.runtime.migration import MigrationContext
    from alembic.operations import Operations
    from alembic.script import ScriptDirectory

    script = ScriptDirectory.from_config(alembic_config()).get_revision(revision)
    context = MigrationContext.configure(connection, opts={"render_as_batch": True, "version_table": VERSION_TABLE})
    with Operations.context(context):
        script.module.upgrade()


def schema_revision(db: str | None) -> str | None:
    """The database's schema revision; None for a new database or a missing SQLite file.

    Reads only: creates no file.
    """
    url = _url(db)
    path = sqlite_path(url)
    if path is not None and not path.exists():
        return None
    with _connection(url, create=False, write=False) as connection:
        return _current_revision(connection)
