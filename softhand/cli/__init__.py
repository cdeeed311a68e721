"""The ``softhand`` command line: one typer app, one module per command family.

Exit codes: 0 success, 2 bad input (one line naming the file and field), 1 runtime failure,
130 interrupted (Ctrl-C), 143 terminated (SIGTERM). docs/errors.md lists every kind.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

import typer

from softhand.cli.interrupts import Terminated, sigterm_raises
from softhand_common.errors import InputError, RuntimeFailureError


@dataclass(frozen=True)
class RunContext:
    """What a caller of ``main`` hands to the commands besides the arguments.

    ``trial_factory``: the campaign's trial runner factory (``None``: the PyBullet trial). Tests
    pass a cheap stand-in here; its name enters the campaign's identity.
    """

    trial_factory: Any = None


app = typer.Typer(
    name="softhand",
    help="Plan and execute grasps with the Pisa/IIT SoftHand.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Plan and execute grasps with the Pisa/IIT SoftHand."""


@app.command("version")
def version() -> None:
    """Print the stack's version and the versions of the engines it runs on."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    from softhand import __version__

    typer.echo(f"softhand {__version__}")
    for dist in ("pybullet", "pin", "ruckig", "python-can", "pyserial", "trimesh", "numpy"):
        try:
            typer.echo(f"{dist} {dist_version(dist)}")
        except PackageNotFoundError:
            typer.echo(f"{dist} (not installed)")


def _register_commands() -> None:
    from softhand.cli import (
        arm_emulator,
        calibrate,
        campaign,
        compare,
        execute,
        hand,
        motion,
        objects,
        sim,
        trial,
        twin_cell,
        view,
    )

    for module in (
        sim,
        objects,
        trial,
        campaign,
        hand,
        arm_emulator,
        motion,
        twin_cell,
        view,
        execute,
        calibrate,
        compare,
    ):
        module.register(app)


_register_commands()

_command: Any = None


def one_line(text: object) -> str:
    """``text`` with every unprintable character escaped, so an error stays on one line.

    Why: a file name or value can hold a newline, a control character or (from a non-UTF-8
    path) a lone surrogate; printed raw it would split the line or fail to encode.
    """
    return "".join(
        c if c.isprintable() else c.encode("unicode_escape", "backslashreplace").decode("ascii")
        for c in str(text)
    )


def command() -> Any:
    """The click command tree of the app, every float option refusing NaN and infinity."""
    global _command
    if _command is None:
        from softhand.cli.parsing import harden

        _command = harden(typer.main.get_command(app))
    return _command


def main(argv: Sequence[str] | None = None, *, trial_factory: Any = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    from softhand.cli.parsing import UsageException, is_help_request, usage_line

    try:
        with sigterm_raises():
            code = command().main(
                args=list(argv) if argv is not None else sys.argv[1:],
                prog_name="softhand",
                standalone_mode=False,
                obj=RunContext(trial_factory=trial_factory),
            )
    except UsageException as exc:
        if is_help_request(exc):
            exc.show()  # type: ignore[attr-defined]
            return exc.exit_code  # type: ignore[attr-defined]
        typer.echo(f"softhand: error: {one_line(usage_line(exc))}", err=True)
        return 2
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except (KeyboardInterrupt, typer.Abort):
        typer.echo("softhand: interrupted", err=True)
        return 130
    except Terminated:
        typer.echo("softhand: terminated (SIGTERM)", err=True)
        return 143
    except InputError as exc:
        typer.echo(f"softhand: error: {one_line(exc)}", err=True)
        return 2
    except RuntimeFailureError as exc:
        typer.echo(f"softhand: failed: {one_line(exc)}", err=True)
        return 1
    return code if isinstance(code, int) else 0


def run() -> NoReturn:
    """Console-script entry: ``main`` in a process whose stdout holds only what it prints.

    Why: C libraries (Bullet above all) print their warnings with printf onto file descriptor 1,
    in the middle of ``--json`` output or a twin cell's JSON lines. Python's ``sys.stdout`` keeps
    the original stdout; descriptor 1, where everything else writes, becomes stderr.
    """
    sys.stdout.flush()
    python_stdout = open(  # noqa: SIM115 (the process's stdout: open until it exits)
        os.dup(1), "w", encoding=sys.stdout.encoding, errors=sys.stdout.errors, closefd=True
    )
    python_stdout.reconfigure(
        line_buffering=sys.stdout.line_buffering, write_through=sys.stdout.write_through
    )
    os.dup2(2, 1)
    sys.stdout = python_stdout
    sys.exit(main())


if __name__ == "__main__":
    run()
