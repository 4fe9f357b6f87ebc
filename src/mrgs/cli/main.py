"""The ``mrgs`` command line: one subcommand per module of :mod:`mrgs.cli`.

Each command module defines ``register(subparsers)``, which adds its parser and
sets ``func`` (a callable taking the parsed namespace and returning an exit code).
Building the parser imports the command modules only: each imports what its command
runs inside its handler, and ``mrgs bench`` imports only the benchmark it runs, so
``mrgs --help`` loads neither OpenCV, numba, Zenoh nor the fusion stack.
Known errors (:class:`~mrgs.errors.MrgsError`) and operating-system errors on files
(:class:`OSError`, naming the file) become one clear line and exit 1; usage errors are
argparse's (exit 2).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from mrgs import __version__
from mrgs.errors import MrgsError

__all__ = ["COMMANDS", "build_parser", "main"]

#: Command modules under ``mrgs.cli``, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "bench_cmd",
    "show_cmd",
    "convert_cmd",
    "map_cmd",
    "align_cmd",
    "fuse_cmd",
    "dashboard_cmd",
    "merge_cmd",
    "robot_cmd",
    "router_cmd",
    "mission_cmd",
)

log = logging.getLogger("mrgs")


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand.

    Args:
        argv: The arguments about to be parsed; a benchmark they name gets its full
            parser (the others are listed by name and help only).
    """
    parser = argparse.ArgumentParser(
        prog="mrgs",
        description="Share and fuse occupancy-grid maps across a team of robots.",
    )
    parser.add_argument("--version", action="version", version=f"mrgs {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (repeat for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"mrgs.cli.{name}")
        if name == "bench_cmd":
            module.register(sub, argv)
        else:
            module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mrgs`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(int(args.verbose), 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        code = int(args.func(args))
    except MrgsError as exc:
        print(f"mrgs {args.command}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 1
    except OSError as exc:
        from mrgs.cli.args import describe_os_error

        print(f"mrgs {args.command}: error: {_one_line(describe_os_error(exc))}",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"mrgs {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


def _one_line(text: str) -> str:
    """``text`` with its line breaks folded, so an error is always one line."""
    return " ".join(text.split())
