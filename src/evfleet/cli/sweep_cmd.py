"""`evfleet sweep SWEEP.toml` and `evfleet search SEARCH.toml`: many runs on a local pool or a Ray cluster."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from evfleet.cli.options import at_least

if TYPE_CHECKING:
    from evfleet.config.sweep import SweepConfig


def _parser(sub: Any, what: str, file_metavar: str, help_text: str, description: str) -> argparse.ArgumentParser:
    """The `sweep` or `search` subcommand: its file, then the options the two share."""
    p: argparse.ArgumentParser = sub.add_parser(what, help=help_text, description=description)
    p.add_argument("config", metavar=file_metavar)
    p.add_argument("--out", required=True, metavar="DIR", help=f"the {what} directory (new or empty)")
    p.add_argument("--resume", action="store_true",
                   help=f"continue the {what} in --out: keep runs complete on disk, rerun missing or failed ones")
    p.add_argument("--workers", type=at_least(0), default=None, metavar="N",
                   help="local worker processes (default: all cores; 0 = run in this process)")
    p.add_argument("--ray-address", default=None, metavar="ADDR|auto",
                   help="run on the Ray cluster at ADDR ('auto' = the local cluster); needs evfleet[distributed]")
    p.add_argument("--data-dir", default=None, metavar="DIR", help="data root for every run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def register(sub: Any) -> None:
    """Add the `sweep` and `search` subcommands."""
    p = _parser(sub, "sweep", "SWEEP.toml", "run a what-if sweep: a base scenario with a grid or list of overrides",
                "Expand SWEEP.toml into runs (grid = cartesian product, zip = element-wise, runs = explicit), "
                "validate them all, run them, and collect the sweep table (sweep.parquet, sweep.csv).")
    p.add_argument("--dry-run", action="store_true", help="print the expanded runs and exit")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="add or change a common override of every run (TOML value syntax), e.g. --set "
                        "clock.horizon_days=14 for a short trial; not a path the sweep varies")
    p.set_defaults(func=_sweep)
    q = _parser(sub, "search", "SEARCH.toml",
                "tune policy parameters on revenue, median SoH and peak grid power (Optuna)",
                "Multi-objective policy search (NSGA-II or TPE) executed like a sweep; writes the trials "
                "table, the Pareto front (table and plot) with the reference policies marked.")
    q.set_defaults(func=_search)


def _executor(args: argparse.Namespace) -> Any:
    from evfleet.errors import ConfigError
    from evfleet.experiments.executor import make_executor

    if args.ray_address and args.workers is not None:
        raise ConfigError("--workers and --ray-address cannot be combined: Ray decides how many runs go at once")
    return make_executor(args.workers, args.ray_address)


def with_sets(cfg: SweepConfig, sets: dict[str, Any]) -> SweepConfig:
    """The sweep with `--set` values as common overrides (replacing the file's value of the same path).

    Raises:
        ConfigError: a path the sweep varies ([grid], [zip] or [[runs]]).
    """
    from evfleet.errors import ConfigError

    if not sets:
        return cfg
    varied = {p for p, _ in cfg.grid} | {p for p, _ in cfg.zip} | {p for r in cfg.runs for p, _ in r}
    clash = [p for p in sets if p in varied]
    if clash:
        raise ConfigError(f"--set {clash[0]}: {cfg.source} varies this path ([grid], [zip] or [[runs]]); --set "
                          "changes only what every run shares: edit the sweep file to change the varied values")
    return dataclasses.replace(cfg, overrides=tuple({**dict(cfg.overrides), **sets}.items()))


def _sweep(args: argparse.Namespace) -> int:
    from evfleet.cli.options import compile_engine_first, parse_sets
    from evfleet.config.sweep import load_sweep
    from evfleet.experiments.sweep import run_sweep

    cfg = with_sets(load_sweep(args.config), parse_sets(args.set, example="clock.horizon_days=14"))
    runs = cfg.expand()
    if args.dry_run:
        for r in runs:
            ov = ", ".join(f"{k}={v!r}" for k, v in r.overrides.items())
            print(f"{r.run_id}  {ov}")
        print(f"{len(runs)} runs", file=sys.stderr)
        return 0
    compile_engine_first()  # once here, not in every worker at the same time
    with _executor(args) as ex:
        res = run_sweep(cfg, args.out, executor=ex, resume=args.resume, data_dir=args.data_dir,
                        progress=not args.quiet, source_text=Path(args.config).read_text(encoding="utf-8"))
    reused = sum(o.reused for o in res.outcomes.values())
    print(f"sweep {res.out_dir}: {len(res.runs)} runs, {res.n_complete} complete"
          f"{f' ({reused} reused)' if reused else ''}, {res.n_failed} failed; "
          f"table {res.table_path} ({res.wall_time_s:.1f} s)")
    if res.n_failed:
        failed = sorted((o for o in res.outcomes.values() if o.status == "failed"), key=lambda o: o.index)
        for o in failed[:10]:
            print(f"  failed {o.run_id}: {o.error}", file=sys.stderr)
        if len(failed) > 10:
            print(f"  ... and {len(failed) - 10} more (see the table)", file=sys.stderr)
        print(f"rerun the failed runs with: evfleet sweep {args.config} --out {args.out} --resume", file=sys.stderr)
        return 1
    return 0


def _search(args: argparse.Namespace) -> int:
    from evfleet.cli.options import compile_engine_first
    from evfleet.config.sweep import load_search
    from evfleet.experiments.search import run_search

    cfg = load_search(args.config)
    cfg.validate()
    compile_engine_first()
    with _executor(args) as ex:
        res = run_search(cfg, args.out, executor=ex, resume=args.resume, data_dir=args.data_dir,
                         progress=not args.quiet, source_text=Path(args.config).read_text(encoding="utf-8"))
    print(f"search {res.out_dir}: {res.n_complete} trials complete, {res.n_failed} failed, "
          f"{res.n_infeasible} rejected by the scenario; {len(res.front)} on the Pareto front "
          f"({res.wall_time_s:.1f} s)")
    names = [o.key for o in cfg.objectives]
    for r in res.references:
        if r["status"] == "complete":
            vals = ", ".join(f"{n}={r[n]:.4g}" for n in names)
            print(f"  reference {r['label']}: {vals}; dominated by {r.get('dominated_by_trials', 0)} trial(s)")
        else:
            print(f"  reference {r['label']}: failed: {r['error']}", file=sys.stderr)
    print(f"  front: {res.out_dir / 'pareto.csv'}, plot: {res.out_dir / 'pareto.png'}")
    return 0
