"""The `evfleet` command line: one script, argparse subcommands discovered from `*_cmd` modules.

Each `evfleet/cli/<name>_cmd.py` defines `register(subparsers)` which adds its subcommand(s) and sets
`func` on the parser; `func(args) -> int` is the exit code. Heavy imports happen inside `func`.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from evfleet import __version__
from evfleet.errors import EvfleetError


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="evfleet",
        description="Electric taxi fleet simulator: revenue, battery health and grid stress over years.",
    )
    parser.add_argument("--version", action="version", version=f"evfleet {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name.endswith("_cmd")):
        importlib.import_module(f"{__name__}.{mod}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `evfleet` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except EvfleetError as exc:
        print(f"evfleet: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        # The environment refused a file operation (full disk, read-only filesystem, permissions): one line.
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"evfleet: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("evfleet: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
