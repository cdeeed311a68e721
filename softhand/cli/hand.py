"""Commands of this family are added by the issue that builds them."""

import typer


def register(app: typer.Typer) -> None:
    """Add this family's commands to the ``softhand`` app."""
