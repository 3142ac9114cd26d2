"""`evfleet demo`: the main job, two charging policies over a year of the embedded city, with one report."""

from __future__ import annotations

import argparse
from typing import Any


def register(sub: Any) -> None:
    """Add the `demo` subcommand."""
    p = sub.add_parser(
        "demo",
        help="a year of the embedded city under 80-20 and a gentler rule, compared (no download needed)",
        description="Simulate the built-in demo city (30 taxis on shifts, realistic operations) for a year "
        "under the paper's 80-20 rule and under a 25-65 %% rule at 30 kW, then write one run folder per "
        "policy and a report comparing revenue, battery health and grid power. "
        "Example: evfleet demo --out runs/demo",
    )
    p.add_argument("--out", metavar="DIR", default="runs/demo", help="folder to write (default runs/demo)")
    p.add_argument("--years", type=float, default=1.0, help="simulated years (default 1)")
    p.add_argument("--overwrite", action="store_true", help="replace the runs already in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_demo)


def _demo(args: argparse.Namespace) -> int:
    from evfleet.cli.options import compile_engine_first
    from evfleet.errors import ConfigError
    from evfleet.experiments.demo import format_comparison, run_demo
    from evfleet.io import check_out_dir_writable

    if not 0.0 < args.years <= 100.0:
        raise ConfigError(f"--years {args.years:g}: give a number of years in (0, 100]")
    check_out_dir_writable(args.out)
    compile_engine_first()
    res = run_demo(args.out, years=args.years, overwrite=args.overwrite, progress=not args.no_progress)
    print(format_comparison(res))
    print(f"report: {res.report}")
    return 0
