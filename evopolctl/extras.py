"""The optional extras, and the checks that refuse a command before it creates any run.

A run that cannot be learned (its learner's package is missing, Ray is not installed, the
robot does not answer) must fail before ``learn`` or ``compare`` writes a run to the store:
otherwise it stays ``running`` with no rollouts and blocks its comparison group.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Iterable

from evopolctl.errors import BadInput

#: Extra of ``pip install 'evopolctl[EXTRA]'`` -> the module it installs.
EXTRAS = {"cma": "cma", "ray": "ray", "parquet": "pyarrow", "postgres": "psycopg", "serve": "starlette"}


class MissingExtra(BadInput):
    """An optional extra a command needs is not installed (exit code 2)."""


def require(extra: str, needed_by: str) -> None:
    """Raise :class:`MissingExtra` with the install command unless ``extra`` is installed.

    Looks the module up without importing it (Ray's import alone takes seconds).
    """
    module = EXTRAS[extra]
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a broken or blocked installation
        found = False
    if not found:
        raise MissingExtra(f"{needed_by} needs the `{module}` package: pip install 'evopolctl[{extra}]'")


def import_extra(extra: str, needed_by: str, module: str | None = None):
    """Import and return ``module`` (default: the one ``extra`` installs), or raise
    :class:`MissingExtra` with the install command, as :func:`require` does."""
    try:
        return importlib.import_module(module or EXTRAS[extra])
    except ImportError:
        raise MissingExtra(f"{needed_by} needs the `{module or EXTRAS[extra]}` package: pip install 'evopolctl[{extra}]'") from None


def check_before_runs(*, variants: Iterable[str] = (), backend: str = "local", robot: str | None = None) -> None:
    """Everything about a ``learn`` or ``compare`` that can be refused before a run exists.

    Parameters
    ----------
    variants
        Comparison variants; ``cma`` needs the ``cma`` extra.
    backend
        ``local`` or ``ray`` (which needs the ``ray`` extra).
    robot
        ``tcp://HOST:PORT`` of a bridge: it must answer and accept this machine's secret.

    Raises
    ------
    MissingExtra, BadInput
    """
    if "cma" in variants:
        require("cma", "--variants cma")
    if str(getattr(backend, "value", backend)) == "ray":
        require("ray", "--backend ray")
    if robot is not None:
        _check_robot(robot)


def _check_robot(address: str) -> None:
    from evopolctl.robot.auth import load_secret
    from evopolctl.robot.client.errors import RobotAborted
    from evopolctl.robot.client.session import BridgeClient

    try:
        with BridgeClient(address, load_secret()) as client:
            client.connect()
    except RobotAborted as exc:
        raise BadInput(f"--robot {address}: {exc}; no run was created") from None
