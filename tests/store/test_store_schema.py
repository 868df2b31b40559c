"""The migrations build exactly the schema of the ORM models, and ship with the package."""

from __future__ import annotations

from importlib.resources import files

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from evopolctl.store import head_revision
from evopolctl.store.database import VERSION_TABLE, alembic_config, make_engine, _url
from evopolctl.store.models import Base


def _migrated(db_path, revision="head"):
    engine = make_engine(_url(str(db_path)), create=True)
    with engine.begin() as connection:
        command.upgrade(alembic_config(connection), revision)
    return engine


def _diffs(engine):
    with engine.connect() as connection:
        context = MigrationContext.configure(
            connection, opts={"version_table": VERSION_TABLE, "compare_type": True})
        return compare_metadata(context, Base.metadata)


def test_migrated_schema_matches_models(db_path):
    assert _diffs(_migrated(db_path)) == []


def test_downgrade_and_upgrade_again(db_path):
    engine = _migrated(db_path)
    with engine.begin() as connection:
        command.downgrade(alembic_config(connection), "base")
    with engine.begin() as connection:
        command.upgrade(alembic_config(connection), "head")
    assert _diffs(engine) == []


def test_first_revision_lacks_only_the_best_index(db_path):
    diffs = _diffs(_migrated(db_path, "0001"))
    assert [(d[0], d[1].name) for d in diffs] == [("add_index", "ix_rollouts_best")]


def test_migrations_ship_in_the_package():
    migrations = files("evopolctl.store") / "migrations"
    assert (migrations / "env.py").is_file() and (migrations / "script.py.mako").is_file()
    names = sorted(p.name for p in (migrations / "versions").iterdir() if p.name.endswith(".py"))
    assert names == ["0001_initial.py", "0002_best_index.py"] and head_revision() == "0002"


def test_the_head_revision_constant_is_alembics_head():
    from evopolctl.store.database import HEAD_REVISION, head_revision

    assert HEAD_REVISION == head_revision()
