"""Session-wide: the tests that press Ctrl-C (SIGINT) on a child process need SIGINT to be
delivered. A shell ignores SIGINT in the jobs it starts in the background, and children
inherit that; so the test session restores Python's own handler, which children then get as
the default."""

import signal


def pytest_configure(config):
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
