"""Entry point of the `strapdown` command.

Each subcommand lives in its own module `strapdown.cli.<name>` exposing
`add_parser(subparsers)` and `run(args) -> int`. Modules are imported only
when their command runs, so a missing optional dependency of one command
never breaks the others.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..errors import InputError, one_line

# command name -> module (pipeline order: sensors, calibration, attitude, analysis, I/O)
COMMANDS = {
    "simulate": "simulate",
    "field": "field",
    "magcal": "magcal",
    "calibrate": "calibrate",
    "estimate": "estimate",
    "evaluate": "evaluate",
    "allan": "allan",
    "demo": "demo",
    "hil": "hil",
    "record": "record",
    "view": "view",
}


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (like InputError), not the usage dump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} -h)\n")


# options naming a file the command writes (demo's -o is a directory it creates)
_OUTPUTS = ("output", "plot", "json", "kalibr", "header", "uart_dump")


def _check_outputs(args) -> None:
    """Refuses an output path that cannot be written before any work is done."""
    for key in _OUTPUTS:
        path = getattr(args, key, None)
        if not isinstance(path, str) or path == "-" or (key == "output" and args.command == "demo"):
            continue
        if os.path.isdir(path):
            raise InputError(f"cannot write {path}: is a directory")
        parent = os.path.dirname(path) or "."
        if not os.path.isdir(parent):
            raise InputError(f"cannot write {path}: no directory {parent}")
        if not os.access(parent, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
            raise InputError(f"cannot write {path}: permission denied")


def _interrupted(e: BaseException) -> bool:
    """An ImportError that is a Ctrl-C in disguise (numpy re-raises whatever stopped
    its import as ImportError)."""
    seen = 0
    while e is not None and seen < 10:
        if isinstance(e, KeyboardInterrupt):
            return True
        e = e.__cause__ or e.__context__
        seen += 1
    return False


def _load(name: str):
    return importlib.import_module(f"strapdown.cli.{COMMANDS[name]}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = _Parser(prog="strapdown", description="Attitude estimation and noise "
                                     "characterisation for low-cost IMUs.")
    from .. import __version__
    parser.add_argument("--version", action="version", version=f"strapdown {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        if only is not None and name != only:
            sub.add_parser(name, add_help=False)
            continue
        try:
            mod = _load(name)
        except ImportError as e:
            if _interrupted(e):
                raise KeyboardInterrupt from None
            continue  # command not available in this build
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt:
        # Ctrl-C at any moment, start-up imports included: one line, exit 130
        name = next((a for a in (sys.argv[1:] if argv is None else argv) if a in COMMANDS), "")
        print(f"strapdown{' ' + name if name else ''}: interrupted", file=sys.stderr)
        return 130


def _main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # only import the module of the command being run (fast start-up)
    only = argv[0] if argv and argv[0] in COMMANDS else None
    parser = build_parser(only)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        print("strapdown: error: no command given (see the list above)", file=sys.stderr)
        return 2
    try:
        _check_outputs(args)
        return int(args.func(args) or 0)
    except InputError as e:
        from .messages import render
        msg = render(e, units_in_header=args.command in ("hil", "view"))
        print(f"strapdown {args.command}: error: {one_line(msg)}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # `strapdown ... | head`: the reader left; stop quietly, as a shell tool does
        sys.stdout = open(os.devnull, "w")
        return 0
    except OSError as e:
        # a file the checks above could not foresee (disk full, vanished directory...)
        where = f"{e.filename}: " if e.filename else ""
        print(f"strapdown {args.command}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
