"""`evopolctl gait ...` commands."""

import typer

app = typer.Typer(help="gait commands.", no_args_is_help=True)
