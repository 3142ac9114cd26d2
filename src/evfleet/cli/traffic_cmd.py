"""`evfleet traffic fit|evaluate|info`: fit a zone-to-zone travel model, check it on held-out trips."""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path
from typing import Any

from evfleet.cli.options import add_group, at_least
from evfleet.config.cities import CITY_NAMES


def register(sub: Any) -> None:
    """Add the `traffic` subcommand group."""
    tsub = add_group(sub, "traffic", "fit, evaluate or inspect zone-to-zone travel models", "traffic_command")

    fit = tsub.add_parser("fit", help="fit a travel model from trip files (raw or canonical)")
    fit.add_argument("trips", nargs="+", help="trip file(s), read with evfleet.data.load_trips")
    fit.add_argument("--city", choices=CITY_NAMES, required=True, help="city of the trips (sets the zone set)")
    fit.add_argument("--out", required=True, help="model file to write (.npz)")
    fit.add_argument("--config", help="TOML file with TrafficConfig keys (top level or under [traffic])")
    fit.add_argument("--data-dir", help="data root holding the zone files (centroids for disconnected zones)")
    fit.add_argument("--report", help="also write the fit report as JSON to this file")
    fit.set_defaults(func=_fit)

    ev = tsub.add_parser("evaluate", help="compare a model with held-out trips (KS, expected-duration error)")
    ev.add_argument("model", help="model file written by `evfleet traffic fit`")
    ev.add_argument("trips", nargs="+", help="held-out trip file(s)")
    ev.add_argument("--json", action="store_true", help="print the full report as JSON")
    ev.add_argument("--plot", metavar="DIR", help="write observed-vs-sampled plots of the busiest pairs here")
    ev.add_argument("--min-trips", type=at_least(1), default=30, help="trips a pair needs for a per-pair KS (30)")
    ev.add_argument("--min-cell-trips", type=at_least(1), default=10,
                    help="trips a (pair, bucket) cell needs for the expected-duration error (10)")
    ev.add_argument("--samples-per-trip", type=at_least(1), default=10, help="model draws per held-out trip (10)")
    ev.add_argument("--plot-pairs", type=at_least(1), default=12, help="busiest pairs to plot (12)")
    ev.add_argument("--seed", type=at_least(0), default=0, help="seed of the draws (0)")
    ev.set_defaults(func=_evaluate)

    info = tsub.add_parser("info", help="print a model file's fit report and settings")
    info.add_argument("model")
    info.add_argument("--json", action="store_true", help="print the metadata as JSON")
    info.set_defaults(func=_info)


def _traffic_config(path: str | None) -> Any:
    from evfleet.config import TrafficConfig, from_dict
    from evfleet.errors import ConfigError

    if path is None:
        return TrafficConfig()
    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read traffic config ({exc})") from None
    table = data.get("traffic", data)
    return from_dict(TrafficConfig, table, "traffic")


def city_zones(city: str, search: list[Path | None]) -> tuple[Any, Any]:
    """Zone ids of the city's full zone set (NYC 1..265, Chicago 1..77) and centroids (NaN if unknown)."""
    import numpy as np

    from evfleet.data import load_zones
    from evfleet.data.schema import CITY_ZONE_SET, ZONE_SETS
    from evfleet.errors import DataError

    lo, hi = ZONE_SETS[CITY_ZONE_SET[city]]
    ids = np.arange(lo, hi + 1, dtype=np.int32)
    lonlat = np.full((ids.size, 2), np.nan)
    for root in search:
        try:
            zt = load_zones(city, root)
        except DataError:
            continue
        z = np.asarray(zt.column("zone").to_numpy(), dtype=np.int64)
        pts = np.stack([zt.column("lon").to_numpy(), zt.column("lat").to_numpy()], axis=1).astype(np.float64)
        inside = (z >= lo) & (z <= hi)
        lonlat[z[inside] - lo] = pts[inside]
        if np.isfinite(lonlat).any():
            break
    return ids, lonlat


def _fit(args: argparse.Namespace) -> int:
    import warnings

    import numpy as np

    from evfleet.data import load_trips
    from evfleet.io import sha256_file, write_text
    from evfleet.traffic import fit_travel_model

    cfg = _traffic_config(args.config)
    paths = [Path(p) for p in args.trips]
    trips, _ = load_trips(paths if len(paths) > 1 else paths[0], args.city)
    # Zone files sit in a data root; trips of the shared layout live two folders below it.
    search: list[Path | None] = [Path(args.data_dir)] if args.data_dir else []
    search += [None] + [p.resolve().parents[i] for p in paths[:1] for i in (2, 3) if len(p.resolve().parents) > i]
    ids, lonlat = city_zones(args.city, search)
    data_hash = "+".join(sha256_file(p) for p in paths)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model, report = fit_travel_model(
            trips, ids, cfg, data_hash=data_hash, zone_lonlat=lonlat if np.isfinite(lonlat).any() else None
        )
    out = model.save(args.out)
    print(report.summary().split("\nwarning: ")[0])
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    if args.report:
        write_text(args.report, json.dumps(report.to_dict(), indent=2) + "\n")
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, {model.n_zones} zones, {model.n_buckets} buckets)")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from evfleet.data import load_trips
    from evfleet.data.schema import get_metadata
    from evfleet.errors import DataError
    from evfleet.traffic import load_travel_model
    from evfleet.traffic.evaluate import envelope_check, evaluate_model

    model = load_travel_model(args.model)
    paths = [Path(p) for p in args.trips]
    trips, _ = load_trips(paths if len(paths) > 1 else paths[0])
    fitted_on, given = model.meta.get("zone_set"), get_metadata(trips).get("zone_set")
    if fitted_on and given != fitted_on:  # zone ids alone do not tell: Chicago's 1..77 are NYC ids too
        raise DataError(f"{paths[0]}: trips of the zone set {given!r}, but {args.model} was fitted on "
                        f"{fitted_on!r}; evaluate a model on held-out trips of its own city")
    report, pairs = evaluate_model(
        model,
        trips,
        min_trips=args.min_trips,
        min_cell_trips=args.min_cell_trips,
        samples_per_trip=args.samples_per_trip,
        seed=args.seed,
        n_plot_pairs=args.plot_pairs if args.plot else 0,
    )
    envelope = envelope_check(model)
    if args.json:
        print(json.dumps({**report.to_dict(), "envelope": asdict(envelope)}, indent=2))
    else:
        print(report.summary())
        print(envelope.summary())
    if args.plot:
        from evfleet.experiments.traffic_plots import plot_traffic_evaluation

        title = f"{Path(args.model).name} on {paths[0].name}:"
        for f in plot_traffic_evaluation(pairs, report.mape_by_bucket, args.plot, title=title):
            print(f"wrote {f}", file=sys.stderr)
    return 0


def _info(args: argparse.Namespace) -> int:
    from evfleet.traffic import load_travel_model
    from evfleet.traffic.fit import FitReport

    model = load_travel_model(args.model)
    if args.json:
        print(json.dumps(model.meta, indent=2))
        return 0
    rep = FitReport(**model.meta.get("report", {}))
    print(f"{args.model}: {model.n_zones} zones ({int(model.zone_ids[0])}..{int(model.zone_ids[-1])}), "
          f"{model.n_buckets} buckets, data {str(model.meta.get('data_hash', '?'))[:16]}")
    print(rep.summary())
    return 0
