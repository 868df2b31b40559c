"""Opening a store: URLs, missing files, files that are not databases, schema versions."""

from __future__ import annotations

import os
import sqlite3

import pytest
from alembic import command

from evopolctl.errors import BadInput, SchemaVersionError, StoreInputError
from evopolctl.store import RolloutStore, head_revision, resolve_url, schema_revision, upgrade
from evopolctl.store.database import VERSION_TABLE, alembic_config, make_engine, _url


def test_resolve_url_rules(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("EVOPOL_DB", raising=False)
    assert resolve_url(None) == f"sqlite:///{tmp_path}/runs/evopol.db"
    monkeypatch.setenv("EVOPOL_DB", "other.db")
    assert resolve_url(None) == f"sqlite:///{tmp_path}/other.db"
    assert resolve_url("a/b.db") == f"sqlite:///{tmp_path}/a/b.db"
    assert resolve_url("~/x.db") == f"sqlite:///{os.path.expanduser('~')}/x.db"
    assert resolve_url("sqlite:///rel.db") == "sqlite:///rel.db"
    url = "postgresql+psycopg://me:secret@host:5432/evopol"
    assert resolve_url(url) == url
    with pytest.raises(BadInput):
        resolve_url("  ")


def test_new_database_is_created_with_its_folder_in_wal_mode(db_path):
    assert not db_path.parent.exists()
    RolloutStore(str(db_path)).close()
    assert schema_revision(str(db_path)) == head_revision()
    with sqlite3.connect(db_path) as c:
        assert c.execute("PRAGMA journal_mode").fetchone() == ("wal",)
        assert c.execute(f"SELECT version_num FROM {VERSION_TABLE}").fetchall() == [(head_revision(),)]


def test_reading_a_missing_file_creates_nothing(db_path):
    with pytest.raises(StoreInputError, match=f"no database at {db_path}"):
        RolloutStore(str(db_path), create=False)
    assert schema_revision(str(db_path)) is None
    assert not db_path.parent.exists()


@pytest.mark.parametrize("create", [True, False])
def test_not_a_database_is_bad_input_naming_the_path(tmp_path, create):
    path = tmp_path / "notes.txt"
    content = b"these are my notes, not a database" * 100
    path.write_bytes(content)
    with pytest.raises(StoreInputError, match=f"{path} cannot be used as a database.*not a database") as info:
        RolloutStore(str(path), create=create)
    assert isinstance(info.value, BadInput)
    assert path.read_bytes() == content and sorted(os.listdir(tmp_path)) == ["notes.txt"]


def test_folder_is_not_a_database(tmp_path):
    with pytest.raises(StoreInputError, match="is a folder"):
        RolloutStore(str(tmp_path))


def test_unknown_dialect_is_bad_input():
    with pytest.raises(StoreInputError, match="cannot use database"):
        RolloutStore("nosuchdb://host/x")


def test_database_of_other_tables_is_refused(tmp_path):
    path = tmp_path / "app.db"
    with sqlite3.connect(path) as c:
        c.execute("CREATE TABLE users (id INTEGER)")
    for call in (lambda: RolloutStore(str(path)), lambda: upgrade(str(path))):
        with pytest.raises(StoreInputError, match=r"not an evopolctl store: it has tables \(users\)"):
            call()


def test_empty_database_is_refused_for_reading(tmp_path):
    path = tmp_path / "empty.db"
    sqlite3.connect(path).close()
    with pytest.raises(StoreInputError, match="holds no evopolctl store"):
        RolloutStore(str(path), create=False)


def test_newer_schema_is_refused(db_path):
    RolloutStore(str(db_path)).close()
    with sqlite3.connect(db_path) as c:
        c.execute(f"UPDATE {VERSION_TABLE} SET version_num = '9999'")
    for call in (lambda: RolloutStore(str(db_path)), lambda: RolloutStore(str(db_path), create=False),
                 lambda: upgrade(str(db_path))):
        with pytest.raises(SchemaVersionError, match="9999 was written by a newer evopolctl") as info:
            call()
        assert isinstance(info.value, BadInput)


def _database_at(db_path, revision: str) -> None:
    engine = make_engine(_url(str(db_path)), create=True)
    with engine.begin() as connection:
        command.upgrade(alembic_config(connection), revision)
    engine.dispose()


def test_older_schema_is_refused_until_upgraded(db_path):
    _database_at(db_path, "0001")
    with sqlite3.connect(db_path) as c:  # data written by the older evopolctl
        c.execute("INSERT INTO runs (name, task, status, config, config_hash, seed, code_version, "
                  "host, created_at, updated_at, n_rollouts) VALUES ('old', 'function', 'finished', "
                  "'{}', 'h', 1, '0.0.1', 'lab', '2024-01-01 00:00:00', '2024-01-01 00:00:00', 0)")
    with pytest.raises(SchemaVersionError, match="schema 0001 is older.*`evopolctl db upgrade`"):
        RolloutStore(str(db_path))
    assert schema_revision(str(db_path)) == "0001"  # opening migrated nothing
    assert upgrade(str(db_path)) == ("0001", head_revision())
    assert upgrade(str(db_path)) == (head_revision(), head_revision())
    with RolloutStore(str(db_path), create=False) as store:
        assert store.get_run("old").task == "function"


def test_upgrade_creates_a_new_database_only_when_asked(db_path):
    with pytest.raises(StoreInputError, match="no database at .*--create"):
        upgrade(str(db_path))
    assert not db_path.parent.exists()  # a mistyped path makes neither the file nor its folder
    assert upgrade(str(db_path), create=True) == (None, head_revision())
    RolloutStore(str(db_path), create=False).close()
