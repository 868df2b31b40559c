"""alembic environment of the rollout store.

Run programmatically only (see :mod:`evopolctl.store.database`): the caller opens the
connection and its transaction, and passes the connection in ``config.attributes``.
"""

from alembic import context

from evopolctl.store.database import VERSION_TABLE
from evopolctl.store.models import Base

connection = context.config.attributes.get("connection")
if connection is None:
    raise RuntimeError(
        "the evopolctl store's migrations run through evopolctl.store (`evopolctl db upgrade`), "
        "which passes a connection"
    )
context.configure(
    connection=connection,
    target_metadata=Base.metadata,
    version_table=VERSION_TABLE,
    render_as_batch=True,  # SQLite alters tables by copying them; batch mode does that
    compare_type=True,
)
with context.begin_transaction():
    context.run_migrations()
