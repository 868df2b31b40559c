"""The ``evopolctl`` command line: a thin layer that parses, calls the library, and prints.

Exit codes (:class:`~evopolctl.errors.ExitCode`): 0 ok, 1 runtime failure, 2 bad input
(config, arguments, database), 3 an unexpected error (a bug: one line, the traceback under
``--debug`` or ``EVOPOLCTL_DEBUG=1``), 130 interrupted (143 SIGTERM, 129 SIGHUP).
"""

from __future__ import annotations

import os
import sys
import traceback
from typing import Annotated

import typer

import evopolctl
from evopolctl.commands import admin, gait, inspect, learning, report, robot, sim, study
from evopolctl.commands.common import err, say
from evopolctl.errors import BadInput, EvopolError, ExitCode, interrupt_exit_code

app = typer.Typer(
    name="evopolctl",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # --install-completion / --show-completion for bash, zsh, fish and PowerShell (docs/cli.md).
    add_completion=True,
    # Help is plain text, never rich markup: "[default: ...]", "[sim]" and "evopolctl[cma]" stay.
    rich_markup_mode=None,
)


#: Set to 1 (or use --debug) for the full traceback of an unexpected error.
DEBUG_VAR = "EVOPOLCTL_DEBUG"
_debug = False


def _unexpected(exc: BaseException) -> None:
    """Report an exception evopolctl did not expect, as pip's ``base_command`` does: one line
    saying it is a bug and how to report it; the traceback under --debug or EVOPOLCTL_DEBUG=1."""
    if _debug or os.environ.get(DEBUG_VAR, "") not in ("", "0"):
        err.print("".join(traceback.format_exception(exc)), end="", markup=False, highlight=False)
    else:
        where = f" (at {traceback.extract_tb(exc.__traceback__)[-1].name})" if exc.__traceback__ else ""
        say("bug", "red", f"unexpected {type(exc).__name__}{where}: {str(exc).splitlines()[0] if str(exc) else ''}; "
            f"this is a bug in evopolctl {evopolctl.__version__}: please report it with the command and what "
            f"`--debug` (or {DEBUG_VAR}=1) prints")
    sys.exit(ExitCode.UNEXPECTED)


def _version(show: bool) -> None:
    if show:
        print(f"evopolctl {evopolctl.__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                                help="Print the version and exit.")] = False,
          debug: Annotated[bool, typer.Option("--debug", help="Print the full traceback of an unexpected error "
                                              f"(as {DEBUG_VAR}=1 does).")] = False) -> None:
    """Policy search with evolving spline parametrizations, ZMP walking and energy minimisation on COMAN."""
    global _debug
    _debug = debug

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
        sys.exit(ExitCode.BAD_INPUT)
    except EvopolError as exc:
        say("failed", "red", str(exc))
        sys.exit(ExitCode.FAILED)
    except KeyboardInterrupt as exc:
        err.print("interrupted")
        sys.exit(interrupt_exit_code(exc))
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        err.print("aborted")
        sys.exit(ExitCode.INTERRUPTED)
    except typer.TyperException as exc:  # usage errors: typer prints them and says the exit code (2)
        show = getattr(exc, "show", None)
        if show is None:
            _unexpected(exc)
        show()
        sys.exit(getattr(exc, "exit_code", ExitCode.BAD_INPUT))
    except Exception as exc:  # not one of ours: a bug
        _unexpected(exc)
    if isinstance(code, int) and code:
        sys.exit(code)


if __name__ == "__main__":
    main()
