"""Typer sub-apps, one module per command group; ``evopolctl.cli`` mounts them."""
