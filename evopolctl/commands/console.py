"""The two consoles every command prints through, and ``say``: rich only, so that the CLI's
entry point (evopolctl.cli) can report errors without importing any command module."""

from __future__ import annotations

from rich.console import Console
from rich.text import Text

err = Console(stderr=True, soft_wrap=True, markup=False, highlight=False)
out = Console(markup=False, highlight=False)


def say(label: str, style: str, message: str) -> None:
    """``label: message`` on stderr with the label in ``style``; the message is printed as is."""
    err.print(Text.assemble((f"{label}:", style), " ", message))
