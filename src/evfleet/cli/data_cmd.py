"""`evfleet data import|download|zones`: build canonical trip tables, fetch official data, show zone tables."""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
from typing import Any

from evfleet.cli.options import add_group, at_least, positive
from evfleet.config.cities import CITY_NAMES


def register(sub: Any) -> None:
    """Add the `data` subcommand group."""
    dsub = add_group(sub, "data", "import trip files, download official data, show zone tables", "data_command")

    imp = dsub.add_parser(
        "import", help="read raw trip files into one canonical trip table (Parquet) with a quality report",
        description="Read NYC TLC or Chicago trip files (Parquet, CSV, .csv.gz; format auto-detected), clean "
        "them, and write the canonical table plus <out>.quality.json. Several files are concatenated and "
        "re-sorted.",
    )
    imp.add_argument("files", nargs="+", metavar="FILE")
    imp.add_argument("--city", required=True, choices=CITY_NAMES, help="city the files must be of")
    imp.add_argument("--out", required=True, metavar="PARQUET", help="canonical trip table to write")
    imp.add_argument("--json", action="store_true", help="print the quality report as JSON instead of text")
    imp.add_argument("--missing-fare", choices=["keep", "drop"], help="keep trips without a fare (null) or drop")
    imp.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override a cleaning threshold, e.g. --set max_speed_kmh=150 (see docs/data.md)",
    )
    imp.set_defaults(func=_import)

    dlsub = add_group(
        dsub, "download", "fetch official trip data into the cache (shared-data layout)", "download_city", "CITY"
    )
    nyc = dlsub.add_parser("nyc", help="a TLC monthly trip file and the taxi zone lookup")
    nyc.add_argument("--service", required=True, choices=["yellow", "green", "fhvhv"])
    nyc.add_argument("--month", required=True, metavar="YYYY-MM")
    nyc.add_argument("--base-url", help="TLC host (default $EVFLEET_TLC_BASE_URL or the official one)")
    _common_download(nyc)
    nyc.set_defaults(func=_download_nyc)
    chi = dlsub.add_parser("chicago", help="Chicago taxi trips starting in [--start, --end) via the Socrata API")
    chi.add_argument("--start", required=True, type=_date, metavar="YYYY-MM-DD")
    chi.add_argument("--end", required=True, type=_date, metavar="YYYY-MM-DD", help="exclusive")
    chi.add_argument("--page-rows", type=at_least(1), default=50_000, help="rows per API request ($limit)")
    chi.add_argument("--base-url", help="portal host (default $EVFLEET_CHICAGO_BASE_URL or the official one)")
    _common_download(chi)
    chi.set_defaults(func=_download_chicago)

    zones = dsub.add_parser("zones", help="show or export the zone table of a city")
    zones.add_argument("city", choices=CITY_NAMES)
    zones.add_argument("--data-dir", help="data root (default $EVFLEET_DATA, then the download cache)")
    zones.add_argument("--out", metavar="FILE", help="write the table (.parquet or .csv)")
    zones.add_argument("--json", action="store_true", help="print every zone as JSON")
    zones.set_defaults(func=_zones)


def _common_download(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache", metavar="DIR", help="cache root (default: the evfleet cache dir / data)")
    p.add_argument("--retries", type=at_least(0), default=3, help="resumes after a dropped connection (default 3)")
    p.add_argument("--timeout", type=positive, default=60.0, help="socket timeout per request, s")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _date(text: str) -> dt.date:
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a date (YYYY-MM-DD)") from None


def _cleaning(args: argparse.Namespace) -> Any:
    from evfleet.cli.options import parse_sets
    from evfleet.config import CleaningConfig, from_dict

    values = parse_sets(args.set, key="KEY")
    if args.missing_fare:
        values["missing_fare"] = args.missing_fare
    return from_dict(CleaningConfig, values, "cleaning")


def _import(args: argparse.Namespace) -> int:
    from evfleet.data import load_trips, quality_report_path, write_trips
    from evfleet.io import check_file_writable, refuse_overwrite_of

    for out in (args.out, quality_report_path(args.out)):
        refuse_overwrite_of(out, args.files)
    check_file_writable(args.out)
    cleaning = _cleaning(args)
    table, report = load_trips(args.files, args.city, cleaning=cleaning)
    side = write_trips(table, args.out, report)
    if args.json:
        print(report.to_json())
    else:
        for line in report.summary_lines():
            print(line)
        print(f"wrote {args.out} ({table.num_rows:,} trips) and {side}")
    return 0


def _print_results(results: list[Any]) -> None:
    for r in results:
        how = "cached" if r.cached else ("resumed" if r.resumed else "downloaded")
        print(f"{how:10s} {r.rel}  {r.size_bytes:,} bytes  sha256 {r.sha256}  -> {r.path}")


def _download_nyc(args: argparse.Namespace) -> int:
    from evfleet.data.download import download_nyc

    results = download_nyc(
        args.service, args.month, cache_dir=args.cache, base_url=args.base_url, progress=not args.no_progress,
        timeout_s=args.timeout, retries=args.retries,
    )
    _print_results(results)
    return 0


def _download_chicago(args: argparse.Namespace) -> int:
    from evfleet.data.download import download_chicago

    result = download_chicago(
        args.start, args.end, cache_dir=args.cache, base_url=args.base_url, page_rows=args.page_rows,
        progress=not args.no_progress, timeout_s=args.timeout, retries=args.retries,
    )
    _print_results([result])
    return 0


def _zones(args: argparse.Namespace) -> int:
    import math

    from evfleet.data import load_zones
    from evfleet.errors import DataError
    from evfleet.io import atomic_path

    table = load_zones(args.city, args.data_dir)
    if args.out:
        if args.out.endswith(".parquet"):
            import pyarrow.parquet as pq

            with atomic_path(args.out) as tmp:
                pq.write_table(table, tmp)
        elif args.out.endswith(".csv"):
            import pyarrow.csv as pacsv

            with atomic_path(args.out) as tmp:
                pacsv.write_csv(table, tmp)
        else:
            raise DataError(f"--out {args.out}: choose a .parquet or .csv file name")
    rows = table.to_pylist()
    if args.json:
        clean = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()} for r in rows]
        json.dump(clean, sys.stdout, indent=1)
        print()
        return 0
    with_geo = sum(1 for r in rows if not math.isnan(r["lon"]))
    print(f"{args.city}: {len(rows)} zones ({with_geo} with centroids)")
    for r in rows[:5] + ([] if len(rows) <= 10 else [None]) + rows[-5:]:
        if r is None:
            print("  ...")
            continue
        print(f"  {r['zone']:>4}  {r['name'] or '':32s} {r['borough'] or '':14s} {r['service_zone'] or '':12s} "
              f"{r['lon']:.5f} {r['lat']:.5f}")
    if args.out:
        print(f"wrote {args.out}")
    return 0
