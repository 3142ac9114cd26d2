"""Argument parsing shared by several subcommands (not a subcommand: the name does not end in `_cmd`)."""

from __future__ import annotations

import argparse
import math
import tomllib
from collections.abc import Callable, Iterable
from typing import Any

from evfleet.errors import ConfigError


def add_group(sub: Any, name: str, help_text: str, dest: str, metavar: str = "ACTION") -> Any:
    """Add subcommand `name` that takes a required subcommand of its own (stored as `args.<dest>`).

    Returns:
        The group's subparsers, to add its subcommands to.
    """
    group = sub.add_parser(name, help=help_text)
    return group.add_subparsers(dest=dest, metavar=metavar, required=True)


def at_least(lo: int) -> Callable[[str], int]:
    """An argparse `type` for a whole number >= `lo`; argparse's error names the option.

    >>> at_least(1)("3")
    3
    >>> at_least(1)("0")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: must be a whole number of at least 1, got '0'
    """
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = lo - 1
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be a whole number of at least {lo}, got {text!r}")
        return value

    parse.__name__ = f"whole number >= {lo}"
    return parse


def positive(text: str) -> float:
    """An argparse `type` for a finite number > 0 (a timeout, a horizon); argparse's error names the option.

    >>> positive("2.5")
    2.5
    """
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number above 0, got {text!r}")
    return value


def parse_value(text: str) -> Any:
    """A --set value as TOML (numbers, booleans, quoted strings, arrays); bare words are strings.

    >>> parse_value("300"), parse_value("true"), parse_value("[1, 2]"), parse_value("nyc")
    (300, True, [1, 2], 'nyc')
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items: Iterable[str], key: str = "PATH", example: str = "") -> dict[str, Any]:
    """The `--set KEY=VALUE` options as {key: value}, in order (a later one wins).

    Args:
        items: the option values as given.
        key: what the key is called in the error message ("PATH" for dotted scenario paths).
        example: an example appended to the error message, e.g. "grid.limit_kw=300".

    Raises:
        ConfigError: an item has no `=` or an empty key.

    >>> parse_sets(["grid.limit_kw=300", "policy.name = eighty-twenty"])
    {'grid.limit_kw': 300, 'policy.name': 'eighty-twenty'}
    """
    out: dict[str, Any] = {}
    for item in items:
        k, sep, v = item.partition("=")
        if not sep or not k.strip():
            raise ConfigError(f"--set {item!r}: expected {key}=VALUE" + (f", e.g. {example}" if example else ""))
        out[k.strip()] = parse_value(v.strip())
    return out


def compile_engine_first() -> None:
    """Before a command simulates: compile the engine if numba's cache does not hold it, saying so on stderr."""
    import sys

    from evfleet.experiments.compile import ensure_compiled

    ensure_compiled(lambda line: print(line, file=sys.stderr, flush=True))
