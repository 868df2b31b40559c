"""Run ids are never reused: SQLite's ``runs`` table gets AUTOINCREMENT.

Without it SQLite gives a new row the highest id + 1, so deleting the newest run and learning
again gave the new run the deleted one's id, and old hints, exports and scripts named another
run. PostgreSQL's serial id draws from a sequence, which never gives an id twice: nothing to do.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-17
"""

from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def _recreate_runs(autoincrement: bool) -> None:
    if op.get_bind().dialect.name != "sqlite":
        return
    # Copies the table (SQLite cannot add AUTOINCREMENT in place): evopolctl migrates with
    # foreign keys off, so dropping the old copy does not cascade to the rollouts.
    with op.batch_alter_table("runs", recreate="always", table_kwargs={"sqlite_autoincrement": autoincrement}):
        pass


def upgrade() -> None:
    _recreate_runs(True)


def downgrade() -> None:
    _recreate_runs(False)
