"""The `evfleet` command line: one script, argparse subcommands discovered from `*_cmd` modules.

Each `evfleet/cli/<name>_cmd.py` defines `register(subparsers)` which adds its subcommand(s) and sets
`func` on the parser; `func(args) -> int` is the exit code. Heavy imports happen inside `func`.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import pkgutil
import signal
import sys
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

from evfleet import __version__
from evfleet.errors import EvfleetError, show_warnings_as_lines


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


@contextlib.contextmanager
def interrupts_counted() -> Iterator[list[int]]:
    """Count every Ctrl-C (SIGINT) in the block, also one that code in the block catches and drops.

    The list yielded gets one entry per SIGINT; each still raises KeyboardInterrupt where it lands. Python
    only prints a KeyboardInterrupt raised in a finalizer ("Exception ignored in ...") and goes on: those are
    left unprinted here, and the caller, seeing the count, ends with "interrupted" instead of exit 0.
    """
    seen: list[int] = []

    def on_sigint(signum: int, frame: object) -> None:
        seen.append(signum)
        raise KeyboardInterrupt

    def unraisable(info: Any) -> None:
        if not isinstance(info.exc_value, KeyboardInterrupt):
            hook(info)

    old, hook = signal.signal(signal.SIGINT, on_sigint), sys.unraisablehook
    sys.unraisablehook = unraisable
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, old)
        sys.unraisablehook = hook


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `evfleet` console script."""
    as_command = argv is None  # called from code (tests), warnings are left to the caller's hooks
    argv = sys.argv[1:] if argv is None else list(argv)
    for arg in argv:
        try:
            arg.encode("utf-8")
        except UnicodeEncodeError:  # a file name that is not UTF-8 reaches Python as lone surrogates
            shown = arg.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
            print(f"evfleet: error: '{shown}' is not valid UTF-8; evfleet writes names into JSON, TOML and reports, "
                  "which need UTF-8: rename the file or folder", file=sys.stderr)
            return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    before = warnings.showwarning
    if as_command:
        show_warnings_as_lines()
    try:
        if not as_command:
            return int(args.func(args) or 0)
        with interrupts_counted() as interrupted:
            rc = int(args.func(args) or 0)
        if interrupted:  # a Ctrl-C that library code swallowed (in a __del__, an `except BaseException`)
            raise KeyboardInterrupt
        return rc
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
    finally:
        warnings.showwarning = before


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
