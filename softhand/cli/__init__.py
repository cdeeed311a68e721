"""The ``softhand`` command line: one typer app, one module per command family.

Exit codes: 0 success, 2 bad input (one line naming the file and field), 1 runtime failure.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

import click
import typer

from softhand.errors import InputError, RuntimeFailure

# Rerun's usage analytics stay off: nothing leaves the machine at run time.
os.environ.setdefault("RERUN_ANALYTICS", "false")

app = typer.Typer(
    name="softhand",
    help="Plan and execute grasps with the Pisa/IIT SoftHand.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _register_commands() -> None:
    from softhand.cli import (
        arm_emulator,
        campaign,
        hand,
        motion,
        objects,
        sim,
        trial,
    )

    for module in (sim, objects, trial, campaign, hand, arm_emulator, motion):
        module.register(app)


_register_commands()


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print a one-line error and return the exit to raise."""
    typer.echo(f"softhand: error: {message}", err=True)
    return typer.Exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    command = typer.main.get_command(app)
    try:
        command.main(args=list(argv) if argv is not None else None, prog_name="softhand",
                     standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except (click.exceptions.Abort, KeyboardInterrupt):
        typer.echo("softhand: interrupted", err=True)
        return 130
    except InputError as exc:
        typer.echo(f"softhand: error: {exc}", err=True)
        return 2
    except RuntimeFailure as exc:
        typer.echo(f"softhand: failed: {exc}", err=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
