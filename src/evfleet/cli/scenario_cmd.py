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
    val = ssub.add_parser("validate", help="run every check `evfleet run` makes before it simulates; print the hash",
                          description="Load the scenario, read its demand, load or fit its travel model, place its "
                          "stations and build its policy and simulator, as `evfleet run` does before the first tick; "
                          "no run file is written (the travel-model cache may be filled).")
    val.add_argument("path")
    val.add_argument("--data-dir", metavar="DIR", help="root of the trip data (default: $EVFLEET_DATA or the cache)")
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
    from evfleet.experiments.runner import check_scenario

    s = load_scenario(args.path)
    check_scenario_zones(s)  # before any data is read: a station's zone needs no trip file
    sim = check_scenario(s, args.data_dir)
    print(f"{args.path}: ok ({s.name}, hash {s.hash()[:12]}; {sim.horizon_s / 86_400:g} days of "
          f"{sim.tick_s} s ticks, {s.fleet.size} vehicles, {sim.replay.trips_per_period:,} trips per "
          f"{sim.replay.period_days}-day demand period)")
    return 0


def _reference(args: argparse.Namespace) -> int:
    from evfleet.config.reference import reference_markdown

    sys.stdout.write(reference_markdown())
    return 0
