"""The ``evopolctl`` command line: a thin layer that parses, calls the library, and prints.

Exit codes (:class:`~evopolctl.errors.ExitCode`): 0 ok, 1 runtime failure, 2 bad input
(config, arguments, database), 3 an unexpected error (a bug: one line, the traceback under
``--debug`` or ``EVOPOLCTL_DEBUG=1``), 130 interrupted (143 SIGTERM, 129 SIGHUP).
"""

from __future__ import annotations

import importlib
import os
import sys
import traceback
from typing import Annotated

import click
import typer
from click.shell_completion import CompletionItem
from typer.core import TyperGroup

import evopolctl
from evopolctl.commands.console import err, say
from evopolctl.errors import BadInput, EvopolError, ExitCode, interrupt_exit_code

#: Every command: the module of evopolctl.commands that defines it (with ``register(app)``, or a
#: sub-app ``app`` of that name) and its help's first sentence, so that --help, --version and
#: completing a command's name import none of them (numpy, SciPy, SQLAlchemy and pydantic
#: take about two seconds); tests/cli/test_startup.py holds each sentence to the command's.
COMMANDS: dict[str, tuple[str, str]] = {
    "learn": ("learning", "Start a learning run from an experiment file and execute its rollouts."),
    "resume": ("learning", "Continue an interrupted run exactly where its last stored rollout left it."),
    "compare": ("learning", "Fixed (knots_to knots) vs the file's evolving schedule over many seeds (the paper's Fig."),
    "report": ("report", "Draw a run's report (the paper's figures from the store, summary.json, index.html headed "
                         "by the result), or with --all an index of the whole store."),
    "study": ("study", "A study's result per point: saving vs the initial gait and vs the same robot's best constant "
                       "height (three energy metrics), spring deflection and energy, the learned CoM's dominant "
                       "frequencies against the robot's modes (docs/study.md)."),
    "export": ("inspect", "Write a run's rollouts (one row each; knots and nested metrics as JSON, booleans "
                          "true/false) to CSV or Parquet."),
    "serve": ("serve", "Serve a live, read-only dashboard of the store in a browser: runs, rollouts as they are "
                       "learned, compare, studies (docs/dashboard.md)."),
    "schema": ("admin", "Write the JSON Schema of experiment files (schemas/experiment.schema.json)."),
    "runs": ("inspect", "List, inspect, rename, tag, note and delete runs."),
    "rollouts": ("inspect", "List and inspect the rollouts of a run, and write out their traces."),
    "db": ("admin", "Rollout store maintenance."),
    "gait": ("gait", "Plan walking patterns (variable-CoM-height ZMP gait)."),
    "sim": ("sim", "Simulate COMAN in MuJoCo (series elastic knees and ankles, DC motors)."),
    "robot": ("robot", "COMAN hardware: the bridge emulator and a connection check (docs/hardware.md)."),
}


def load_command(name: str) -> click.Command:
    """The click command ``name`` of :data:`COMMANDS`, its module imported now."""
    module = importlib.import_module(f"evopolctl.commands.{COMMANDS[name][0]}")
    holder = typer.Typer(rich_markup_mode=None)
    if hasattr(module, "register"):
        module.register(holder)
    else:
        holder.add_typer(module.app, name=name)
    group = typer.main.get_group(holder)
    return group.get_command(click.Context(group), name)


class LazyCommands(TyperGroup):
    """The top-level group: it imports a command's module only when that command runs, or its
    own help or options are asked for."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        if cmd_name not in self.commands:
            self.commands[cmd_name] = load_command(cmd_name)
        return self.commands[cmd_name]

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        limit = formatter.width - 6 - max(len(name) for name in COMMANDS)
        with formatter.section("Commands"):
            formatter.write_dl([(name, click.utils.make_default_short_help(text, limit))
                                for name, (_, text) in COMMANDS.items()])

    def shell_complete(self, ctx: click.Context, incomplete: str) -> list[CompletionItem]:
        names = [CompletionItem(name, help=text) for name, (_, text) in COMMANDS.items() if name.startswith(incomplete)]
        return names + click.Command.shell_complete(self, ctx, incomplete)


app = typer.Typer(
    name="evopolctl",
    cls=LazyCommands,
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


#: Set by the shell while it completes a word (``--install-completion``'s script).
COMPLETE_VAR = "_EVOPOLCTL_COMPLETE"


def _complete_with_raw_words() -> None:
    """While the shell completes a word, keep the values typed so far as the words they are.

    Completion parses the line only to find the command and the words before the cursor;
    typer's coercion of them would import pydantic (about a third of a Tab's time) for values
    no completion reads but as words (``--db``)."""
    from typer.core import _TyperParameter

    typed = _TyperParameter.process_value

    def process_value(self: _TyperParameter, ctx: click.Context, value: object) -> object:
        return value if ctx.resilient_parsing else typed(self, ctx, value)

    _TyperParameter.process_value = process_value


def main(argv: list[str] | None = None) -> None:
    """Console entry point: runs the app and maps the project's errors to exit codes."""
    if os.environ.get(COMPLETE_VAR):
        _complete_with_raw_words()
    try:
        # Without standalone mode, typer returns the code of a typer.Exit instead of exiting.
        code = app(args=argv, prog_name="evopolctl", standalone_mode=False)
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
