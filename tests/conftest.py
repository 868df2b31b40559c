"""Session-wide: the tests that press Ctrl-C (SIGINT) on a child process need SIGINT to be
delivered. A shell ignores SIGINT in the jobs it starts in the background, and children
inherit that; so the test session restores Python's own handler, which children then get as
the default."""

import os
import secrets
import signal

import pytest

from evopolctl.cli import main


def pytest_configure(config):
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def run_cli(capsys):
    """Call the CLI in this process; returns (exit code, stdout, stderr)."""

    def call(*args: str) -> tuple[int, str, str]:
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        captured = capsys.readouterr()
        return code, captured.out, captured.err

    return call


@pytest.fixture
def postgres_user_url():
    """A fresh PostgreSQL database owned by a fresh role with a random password (needs
    EVOPOL_TEST_POSTGRES, an admin URL); dropped afterwards."""
    import sqlalchemy as sa

    admin_url = os.environ.get("EVOPOL_TEST_POSTGRES")
    if not admin_url:
        pytest.skip("no PostgreSQL server (EVOPOL_TEST_POSTGRES is unset)")
    name, password = f"evopol_pw_{secrets.token_hex(6)}", f"pw{secrets.token_hex(12)}"
    admin = sa.create_engine(admin_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.execute(sa.text(f"CREATE ROLE {name} LOGIN PASSWORD '{password}'"))
        c.execute(sa.text(f'CREATE DATABASE "{name}" OWNER {name}'))
    yield sa.make_url(admin_url).set(username=name, password=password, database=name), password
    with admin.connect() as c:
        c.execute(sa.text(f'DROP DATABASE "{name}" WITH (FORCE)'))
        c.execute(sa.text(f"DROP ROLE {name}"))
    admin.dispose()
