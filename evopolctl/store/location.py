"""Which store a ``--db`` value names, read without SQLAlchemy: Tab completion finds a SQLite
store's file here and reads its runs with the standard library (SQLAlchemy's import alone is
most of a Tab's time). :mod:`evopolctl.store.database` builds its URLs from the same rules.
"""

from __future__ import annotations

import os
import re

from evopolctl.errors import StoreInputError

#: The default database, relative to the current directory.
DEFAULT_DB = "runs/evopol.db"
#: The environment variable that names the database when ``--db`` is not given.
ENV_VAR = "EVOPOL_DB"
URL_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")


def given_db(db: str | None) -> str:
    """The ``--db`` value in force: ``db``, else ``EVOPOL_DB``, else :data:`DEFAULT_DB`.

    Raises
    ------
    StoreInputError
        It is empty.
    """
    if db is None:
        db = os.environ.get(ENV_VAR) or DEFAULT_DB
    if not db.strip():
        raise StoreInputError("the database path or URL is empty")
    return db


def sqlite_file(db: str) -> str | None:
    """The absolute path of a ``--db`` that is a plain path (a SQLite file); None for a URL
    (``scheme://...``)."""
    return None if URL_SCHEME.match(db) else os.path.abspath(os.path.expanduser(db))
