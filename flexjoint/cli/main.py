"""The ``flexjoint`` command: one parser, one subcommand per library function.

Bad input (a missing file, an unknown key, an impossible value) is answered with a one-line
message naming the file and key, and exit status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import NoReturn

from flexjoint import __version__
from flexjoint.errors import UserError
from flexjoint.process_exit import run_then_exit

__all__ = ["build_parser", "main"]

Command = Callable[[argparse.Namespace], int]

SUBCOMMANDS = ("build", "run", "test", "tune", "sweep", "identify", "interop",
               "step_response", "plot_rules")
"""The modules of :mod:`flexjoint.cli`, each adding its subcommands with ``add_parser``."""


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``flexjoint`` command."""
    parser = argparse.ArgumentParser(
        prog="flexjoint",
        description="Flexible-joint robot plant and fuzzy PID as FMI 2.0 FMUs (pythonfmu), "
                    "with an fmpy master.",
    )
    parser.add_argument("--version", action="version", version=f"flexjoint {__version__}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    for module in SUBCOMMANDS:
        importlib.import_module(f"flexjoint.cli.{module}").add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (2 for bad input)."""
    args = build_parser().parse_args(argv)
    with _notes_on_stderr(args.command):
        return _dispatch(args)


@contextlib.contextmanager
def _notes_on_stderr(command: str) -> Iterator[None]:
    """Show the library's INFO notes (such as where FMUs are built) as ``flexjoint CMD: ...``."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"flexjoint {command}: %(message)s"))
    logger = logging.getLogger("flexjoint")
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


def _dispatch(args: argparse.Namespace) -> int:
    """Run the subcommand; bad input becomes a one-line message and exit status 2."""
    try:
        return args.func(args)
    except UserError as exc:
        print(f"flexjoint {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path the user gave that cannot be read or written
        if exc.filename is None:
            raise  # not about a path (a full disk ...): not the user's input
        name = exc.filename2 if exc.filename2 is not None else exc.filename
        print(f"flexjoint {args.command}: error: {name}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flexjoint {args.command}: interrupted", file=sys.stderr)
        return 130


def run() -> NoReturn:
    """The ``flexjoint`` command: :func:`main` on ``sys.argv``, then ``process_exit.exit_now``."""
    run_then_exit(main)

