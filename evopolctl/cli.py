"""The ``evopolctl`` command line: a thin layer that parses, calls the library, and prints.

Exit codes: 0 ok, 1 runtime failure, 2 bad input (config, arguments, database),
130 interrupted.
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

import evopolctl
from evopolctl.commands import admin, gait, inspect, learning, report, robot, sim, study
from evopolctl.commands.common import err, say
from evopolctl.errors import BadInput, EvopolError, interrupt_exit_code

app = typer.Typer(
    name="evopolctl",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # --install-completion / --show-completion for bash, zsh, fish and PowerShell (docs/cli.md).
    add_completion=True,
    # Help is plain text, never rich markup: "[default: ...]", "[sim]" and "evopolctl[cma]" stay.
    rich_markup_mode=None,
)


def _version(show: bool) -> None:
    if show:
        print(f"evopolctl {evopolctl.__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="Print the version and exit.")] = False) -> None:
    """Policy search with evolving spline parametrizations, ZMP walking and energy minimisation on COMAN."""

learning.register(app)
report.register(app)
study.register(app)
inspect.register(app)
admin.register(app)
app.add_typer(gait.app, name="gait")
app.add_typer(sim.app, name="sim")
app.add_typer(robot.app, name="robot")


def main(argv: list[str] | None = None) -> None:
    """Console entry point: runs the app and maps the project's errors to exit codes."""
    try:
        # Without standalone mode, typer returns the code of a typer.Exit instead of exiting.
        code = app(args=argv, standalone_mode=False)
    except BadInput as exc:
        say("error", "red", str(exc))
        sys.exit(2)
    except EvopolError as exc:
        say("failed", "red", str(exc))
        sys.exit(1)
    except KeyboardInterrupt as exc:
        err.print("interrupted")
        sys.exit(interrupt_exit_code(exc))
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        err.print("aborted")
        sys.exit(130)
    except typer.TyperException as exc:  # usage errors: typer prints them and says the exit code (2)
        show = getattr(exc, "show", None)
        if show is None:
            raise
        show()
        sys.exit(getattr(exc, "exit_code", 2))
    if isinstance(code, int) and code:
        sys.exit(code)


if __name__ == "__main__":
    main()
