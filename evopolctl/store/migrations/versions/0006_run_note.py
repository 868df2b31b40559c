"""Runs: a free-text note (``evopolctl runs note RUN TEXT``), NULL for none.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17
"""

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("runs") as batch:
        batch.add_column(sa.Column("note", sa.Text(), nullable=True))


def downgrade() -> None:
    # SQLite drops a column by copying the table: the copy keeps AUTOINCREMENT (0005)
    with op.batch_alter_table("runs", table_kwargs={"sqlite_autoincrement": True}) as batch:
        batch.drop_column("note")
