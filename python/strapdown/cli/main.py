"""Entry point of the `strapdown` command.

Each subcommand lives in its own module `strapdown.cli.<name>` exposing
`add_parser(subparsers)` and `run(args) -> int`. Modules are imported only
when their command runs, so a missing optional dependency of one command
never breaks the others.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from ..errors import InputError

# command name -> module (pipeline order: sensors, calibration, attitude, analysis, I/O)
COMMANDS = {
    "simulate": "simulate",
    "field": "field",
    "magcal": "magcal",
    "estimate": "estimate",
    "evaluate": "evaluate",
    "allan": "allan",
    "demo": "demo",
    "hil": "hil",
    "record": "record",
}


def _load(name: str):
    return importlib.import_module(f"strapdown.cli.{COMMANDS[name]}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="strapdown", description="Attitude estimation and noise "
                                     "characterisation for low-cost IMUs.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        if only is not None and name != only:
            sub.add_parser(name, add_help=False)
            continue
        try:
            mod = _load(name)
        except ImportError:
            continue  # command not available in this build
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # only import the module of the command being run (fast start-up)
    only = argv[0] if argv and argv[0] in COMMANDS else None
    parser = build_parser(only)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except InputError as e:
        print(f"strapdown {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"strapdown {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
