"""The migrations build exactly the schema of the ORM models, and ship with the package."""

from __future__ import annotations

from importlib.resources import files

import pytest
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


def _changes(diffs) -> set[tuple[str, str]]:
    """(kind, name) of each difference alembic finds; type changes come as nested lists."""
    flat = [d for diff in diffs for d in (diff if isinstance(diff, list) else [diff])]
    # add_column and modify_type name the column at [3]; add_index and add_table their object at [1]
    return {(d[0], d[3] if d[0] == "modify_type" else d[3].name if d[0] == "add_column" else d[1].name) for d in flat}


def test_each_revision_lacks_only_what_the_later_ones_add(db_path, tmp_path):
    lease = {("add_column", c) for c in ("lease_token", "lease_host", "lease_pid", "heartbeat_at")}
    lease |= {("modify_type", "executor")}
    groups_and_tags = {("add_column", "group_name"), ("add_index", "ix_runs_group_name"), ("add_table", "run_tags")}
    note = {("add_column", "note")}
    assert _changes(_diffs(_migrated(tmp_path / "5.db", "0005"))) == note
    assert _changes(_diffs(_migrated(tmp_path / "3.db", "0003"))) == lease | note
    assert _changes(_diffs(_migrated(tmp_path / "2.db", "0002"))) == lease | groups_and_tags | note
    assert _changes(_diffs(_migrated(db_path, "0001"))) == lease | groups_and_tags | {("add_index", "ix_rollouts_best")} | note


def test_upgrading_a_store_with_rollouts_keeps_every_rollout(tmp_path):
    """0004 copies the runs table (SQLite alters by copying): with foreign keys on, dropping the
    old copy would cascade to every rollout; the migration runs with them off and checks them."""
    from sqlalchemy import text

    from evopolctl.store import RolloutStore, upgrade

    db = tmp_path / "old.db"
    engine = _migrated(db, "0002")
    with engine.begin() as c:
        c.execute(text("INSERT INTO runs VALUES (1, 'r', 'function', 'running', '{}', 'h', 0, '0', 'x', "
                       "'2026-01-01 00:00:00', '2026-01-01 00:00:00', 1, 0.5, 0, 4)"))
        c.execute(text("INSERT INTO rollouts VALUES (1, 1, 0, 0, 4, '[0.5]', 0.5, 'ok', NULL, NULL, 'none', 0.1, "
                       "'{}', 1, '2026-01-01 00:00:00')"))
    engine.dispose()
    assert upgrade(str(db)) == ("0002", head_revision())
    with RolloutStore(str(db), create=False) as store:
        assert [r.reward for r in store.rollouts(1)] == [0.5]


def test_migration_0003_copies_each_runs_group_out_of_its_config(db_path):
    from sqlalchemy import text

    engine = _migrated(db_path, "0002")
    with engine.begin() as c:
        for i, group in ((1, '"g1"'), (2, "null")):
            c.execute(text(
                "INSERT INTO runs (id, name, task, status, config, config_hash, seed, code_version, host, "
                "created_at, updated_at, n_rollouts) VALUES (:i, :n, 'function', 'finished', :config, 'h', 0, "
                "'0', 'h', '2026-01-01', '2026-01-01', 0)"), {"i": i, "n": f"r{i}", "config": f'{{"group": {group}}}'})
        command.upgrade(alembic_config(c), "head")
    with engine.connect() as c:
        assert c.execute(text("SELECT id, group_name FROM runs ORDER BY id")).all() == [(1, "g1"), (2, None)]


def test_migrations_ship_in_the_package():
    migrations = files("evopolctl.store") / "migrations"
    assert (migrations / "env.py").is_file() and (migrations / "script.py.mako").is_file()
    names = sorted(p.name for p in (migrations / "versions").iterdir() if p.name.endswith(".py"))
    assert names == ["0001_initial.py", "0002_best_index.py", "0003_groups_and_tags.py", "0004_run_lease.py",
                     "0005_run_ids_never_reused.py", "0006_run_note.py"]
    assert head_revision() == "0006"


def test_the_head_revision_constant_is_alembics_head():
    from evopolctl.store.database import HEAD_REVISION, head_revision

    assert HEAD_REVISION == head_revision()


def _lease_0003_store(db_path):
    """A store as the nine first-parent commits of main that shipped the lease migration as
    revision 0003 (df247bf among them) wrote it: 0001, 0002, then the lease (today's 0004, the
    same upgrade), stamped 0003; one run of a group with a rollout."""
    from alembic.operations import Operations
    from alembic.script import ScriptDirectory
    from sqlalchemy import text

    engine = _migrated(db_path, "0002")
    lease = ScriptDirectory.from_config(alembic_config()).get_revision("0004").module
    with engine.begin() as c:
        with Operations.context(MigrationContext.configure(c, opts={"target_metadata": Base.metadata})):
            lease.upgrade()
        c.execute(text(f"UPDATE {VERSION_TABLE} SET version_num = '0003'"))
        c.execute(text(
            "INSERT INTO runs (id, name, task, status, config, config_hash, seed, code_version, host, created_at, "
            "updated_at, n_rollouts, best_reward, best_rollout, resolution) VALUES (1, 'r', 'function', 'pending', "
            "'{\"group\": \"g1\"}', 'h', 0, '0', 'x', '2026-12-15 00:00:00', '2026-12-15 00:00:00', 1, 0.5, 0, 4)"))
        c.execute(text("INSERT INTO rollouts VALUES (1, 1, 0, 0, 4, '[0.5]', 0.5, 'ok', NULL, NULL, "
                       "'robot tcp://127.0.0.1:7311', 0.1, '{}', 1, '2026-12-15 00:00:00')"))
    engine.dispose()


def test_a_store_whose_0003_is_the_lease_migration_upgrades_with_its_data(tmp_path):
    from evopolctl.store import RolloutStore, upgrade

    db = tmp_path / "df247bf.db"
    _lease_0003_store(db)
    assert upgrade(str(db)) == ("0003", head_revision())
    assert _diffs(make_engine(_url(str(db)), create=False)) == []
    with RolloutStore(str(db), create=False) as store:
        run = store.get_run(1)
        assert (run.status.value, run.group) == ("pending", "g1")
        assert [(r.reward, r.executor) for r in store.rollouts(1)] == [(0.5, "robot tcp://127.0.0.1:7311")]


def test_a_store_upgraded_to_0005_never_gives_a_deleted_runs_id_again(tmp_path):
    from sqlalchemy import text

    from evopolctl.store import RolloutStore, upgrade

    db = tmp_path / "0004.db"
    engine = _migrated(db, "0004")
    with engine.begin() as c:
        for i in (1, 2):
            c.execute(text(
                "INSERT INTO runs (id, name, task, status, config, config_hash, seed, code_version, host, "
                "created_at, updated_at, n_rollouts) VALUES (:i, :n, 'function', 'finished', '{}', 'h', 0, "
                "'0', 'h', '2026-01-01', '2026-01-01', 0)"), {"i": i, "n": f"r{i}"})
        c.execute(text("INSERT INTO rollouts VALUES (1, 1, 0, 0, 4, '[0.5]', 0.5, 'ok', NULL, NULL, 'none', 0.1, "
                       "'{}', 1, '2026-01-01 00:00:00')"))
    engine.dispose()
    upgrade(str(db))
    with RolloutStore(str(db), create=False) as store:
        assert [r.reward for r in store.rollouts(1)] == [0.5]  # the copy of runs kept its rollouts
        store.delete_run(2)
        assert store.create_run(name=None, task="function", config={}, config_hash="h", seed=3).run_id == 3


def test_a_store_at_0005_upgrades_to_runs_with_notes_keeping_its_runs_and_rollouts(tmp_path):
    from sqlalchemy import text

    from evopolctl.store import RolloutStore, upgrade
    from evopolctl.store.errors import StoreError

    db = tmp_path / "0005.db"
    engine = _migrated(db, "0005")
    with engine.begin() as c:
        c.execute(text(
            "INSERT INTO runs (id, name, task, status, config, config_hash, seed, code_version, host, "
            "created_at, updated_at, n_rollouts) VALUES (1, 'r1', 'function', 'finished', '{}', 'h', 0, "
            "'0', 'h', '2026-01-01', '2026-01-01', 1)"))
        c.execute(text("INSERT INTO rollouts VALUES (1, 1, 0, 0, 4, '[0.5]', 0.5, 'ok', NULL, NULL, 'none', 0.1, "
                       "'{}', 1, '2026-01-01 00:00:00')"))
    engine.dispose()
    with pytest.raises(StoreError, match="evopolctl db upgrade"):
        RolloutStore(str(db), create=False)  # an older schema is never migrated silently
    assert upgrade(str(db)) == ("0005", "0006")
    with RolloutStore(str(db), create=False) as store:
        assert store.get_run(1).note is None and [r.reward for r in store.rollouts(1)] == [0.5]
        assert store.note_run(1, "new springs,\nfirst day").note == "new springs,\nfirst day"
        assert store.get_run("r1").note == "new springs,\nfirst day"
        store.delete_run(1)
        assert store.create_run(name=None, task="function", config={}, config_hash="h", seed=3).run_id == 2
