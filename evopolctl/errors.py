"""The project's exceptions: every failure a user can cause or meet has one of these types.

The CLI maps them to exit codes (:class:`ExitCode`): ``BadInput`` (and its subclasses) to 2,
any other ``EvopolError`` to 1, any other exception (a bug) to 3.
"""

import unicodedata
from enum import IntEnum


class ExitCode(IntEnum):
    """The exit codes of ``evopolctl`` (docs/cli.md); a signal that stops a command exits
    ``128 +`` its number (:func:`interrupt_exit_code`: 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP)."""

    OK = 0
    FAILED = 1       #: a documented failure (EvopolError): an aborted rollout, a lost worker
    BAD_INPUT = 2    #: input a user can fix (BadInput), usage errors
    UNEXPECTED = 3   #: an exception evopolctl did not expect: a bug, to be reported
    INTERRUPTED = 130


def control_character(text: str) -> str | None:
    """The first control character of ``text`` (a newline, an escape, NUL), or None. Names
    with one are refused: printed in a listing they would rewrite the reader's terminal."""
    return next((c for c in text if unicodedata.category(c) == "Cc"), None)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP while learning: handled as Ctrl-C is (the run stays resumable, the
    command prints how to resume), and the command exits 128 + the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def interrupt_exit_code(exc: KeyboardInterrupt) -> int:
    """The exit code of a command stopped by ``exc``: 130 for Ctrl-C, 143 SIGTERM, 129 SIGHUP."""
    return 128 + (exc.signum if isinstance(exc, Terminated) else 2)  # SIGINT is 2


class EvopolError(Exception):
    """Base of every error evopolctl raises on purpose."""


class BadInput(EvopolError):
    """Input a user can fix: a config field, an argument, a database path (exit code 2)."""


class ConfigError(BadInput):
    """An experiment file that does not validate; the message names the field."""


class StoreError(EvopolError):
    """The rollout store failed (I/O, integrity)."""


class StoreInputError(StoreError, BadInput):
    """The store cannot be used as given: not a database, another schema version, unknown run."""


class RunNotFound(StoreInputError):
    """No run with the given id or name."""


class SchemaVersionError(StoreInputError):
    """The database was written by another schema version; ``evopolctl db upgrade`` migrates it."""


class StudyNotFound(BadInput):
    """No study (``compare --sweep-param ... --group NAME``) of the given name in the store."""


class StoredRunUnreadable(BadInput):
    """A stored run's experiment that no migration of :mod:`evopolctl.runs` makes valid today."""


class ResumeRefused(BadInput):
    """A run cannot be resumed as asked (finished, or its experiment file changed)."""


class GaitError(BadInput):
    """A gait cannot be planned from the given parameters (ZMP system, IK reach, joint limits)."""


class RolloutAborted(EvopolError):
    """A rollout stopped by a fault that is not the policy's doing (a dropped link, lost
    telemetry, an e-stop, the operator): stored ``aborted`` with the reason and what was
    measured before the fault (``traces``, ``metrics``), never told to the learner."""

    def __init__(self, reason: str, *, traces: dict | None = None, metrics: dict | None = None):
        super().__init__(reason)
        self.reason = reason
        self.traces = traces or {}
        self.metrics = metrics or {}
