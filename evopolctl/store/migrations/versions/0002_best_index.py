"""Index for best-N listings: a run's ok rollouts by reward.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""

from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_index("ix_rollouts_best", "rollouts", ["run_id", "status", "reward"])


def downgrade() -> None:
    op.drop_index("ix_rollouts_best", table_name="rollouts")
