"""`evfleet scenario list|show|validate`: inspect built-in and user scenarios."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from evfleet.cli.options import add_group


def register(sub: Any) -> None:
    """Add the `scenario` subcommand group."""
    ssub = add_group(sub, "scenario", "list, show or validate scenarios", "scenario_command")
    ls = ssub.add_parser("list", help="list built-in scenarios")
    ls.set_defaults(func=_list)
    show = ssub.add_parser("show", help="print the resolved TOML of a scenario (built-in name or file)")
    show.add_argument("name")
    show.set_defaults(func=_show)
    val = ssub.add_parser("validate", help="validate a scenario file and print its hash")
    val.add_argument("path")
    val.set_defaults(func=_validate)
    ref = ssub.add_parser("reference", help="print every scenario field with type, default and meaning (Markdown)")
    ref.set_defaults(func=_reference)


def _list(args: argparse.Namespace) -> int:
    from evfleet.config import builtin_names, load_builtin

    for name in builtin_names():
        print(f"{name:16s} {load_builtin(name).description}")
    return 0


def _show(args: argparse.Namespace) -> int:
    from evfleet.config import load_scenario

    sys.stdout.write(load_scenario(args.name).to_toml())
    return 0


def _validate(args: argparse.Namespace) -> int:
    from evfleet.config import load_scenario
    from evfleet.demand import check_scenario_zones

    s = load_scenario(args.path)
    check_scenario_zones(s)
    print(f"{args.path}: ok ({s.name}, hash {s.hash()[:12]})")
    return 0


def _reference(args: argparse.Namespace) -> int:
    from evfleet.config.reference import reference_markdown

    sys.stdout.write(reference_markdown())
    return 0
