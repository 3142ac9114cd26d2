"""`evfleet compile`: compile the simulation engine into numba's cache ahead of the first run."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def register(sub: Any) -> None:
    """Add the `compile` subcommand."""
    p = sub.add_parser(
        "compile",
        help="compile the simulation engine ahead of the first run (e.g. when building a cluster image)",
        description="Compile the simulation engine into numba's on-disk cache (beside the installed sources, or "
        "NUMBA_CACHE_DIR), so that the first run starts at once. Does nothing when it is compiled already.",
    )
    p.add_argument("--processes", type=int, choices=[1, 2], help="compile in 1 or 2 processes (default: 2 where "
                   "the machine has 2 cores or more)")
    p.set_defaults(func=_compile)


def _compile(args: argparse.Namespace) -> int:
    from evfleet.experiments.compile import compile_engine, engine_cached, first_run_notice

    if engine_cached():
        print("the simulation engine is compiled already (numba's cache holds it)")
        return 0
    print(first_run_notice(args.processes), file=sys.stderr, flush=True)
    seconds = compile_engine(args.processes)
    print(f"compiled the simulation engine in {seconds:.0f} s")
    return 0
