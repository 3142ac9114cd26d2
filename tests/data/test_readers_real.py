"""Every reader on the real files of shared/data, counts checked against an independent pyarrow.compute reference."""

from __future__ import annotations

import datetime as dt
import gzip
import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from evfleet.config.cleaning import CleaningConfig
from evfleet.data import load_trips
from evfleet.data.quality import REASON_KEYS
from evfleet.data.schema import TRIP_SCHEMA, get_metadata

MILE_KM = 1.609344  # written out here on purpose: the reference does not use evfleet.units

ORDER = [
    "missing_value", "outside_period", "dropoff_before_pickup", "unknown_pickup_zone", "unknown_dropoff_zone",
    "duration_too_short", "duration_too_long", "distance_too_short", "distance_too_long", "speed_too_low",
    "speed_too_high", "missing_fare", "negative_fare",
]


def _true(mask: pa.ChunkedArray | pa.Array) -> pa.ChunkedArray | pa.Array:
    return pc.fill_null(mask, False)


def reference_counts(
    raw: pa.Table,
    *,
    pickup: str,
    dropoff: str | None,
    pu: str,
    do: str,
    miles: str,
    seconds: str | None,
    fare: str | None,
    total: str | None,
    key: str | None,
    period: tuple[dt.date, dt.date],
    zone_hi: int,
    epoch: bool = False,
    cfg: CleaningConfig | None = None,
) -> dict[str, Any]:
    """Apply the documented rules with pyarrow.compute only: drops per reason (first rule wins) and kept rows."""
    cfg = cfg or CleaningConfig()
    p = raw[pickup].cast(pa.int64()).cast(pa.timestamp("s")) if epoch else raw[pickup].cast(pa.timestamp("s"))
    if seconds is not None:
        dur = raw[seconds].cast(pa.float64())
    if dropoff is None:
        d = pc.add(p.cast(pa.int64()), pc.round(dur).cast(pa.int64())).cast(pa.timestamp("s"))
    else:
        d = raw[dropoff].cast(pa.timestamp("s"))
    if seconds is None:
        dur = pc.seconds_between(p, d).cast(pa.float64())
    dist = pc.multiply(raw[miles].cast(pa.float64()), MILE_KM)

    def zone(col: str) -> pa.ChunkedArray:
        z = raw[col]
        if pa.types.is_string(z.type):
            z = pc.if_else(pc.equal(z, ""), pa.scalar(None, pa.string()), z)
        return z.cast(pa.float64())

    zpu, zdo = zone(pu), zone(do)
    fa = raw[fare].cast(pa.float64()) if fare else pa.chunked_array([pa.nulls(raw.num_rows, pa.float64())])
    to = raw[total].cast(pa.float64()) if total else pa.chunked_array([pa.nulls(raw.num_rows, pa.float64())])
    start = pa.scalar(dt.datetime.combine(period[0], dt.time()), pa.timestamp("s"))
    end = pa.scalar(dt.datetime.combine(period[1], dt.time()), pa.timestamp("s"))
    speed = pc.divide(dist, pc.divide(dur, 3600.0))

    def bad_zone(z: pa.ChunkedArray) -> pa.ChunkedArray:
        ok = pc.and_(pc.and_(pc.greater_equal(z, 1), pc.less_equal(z, zone_hi)), pc.equal(pc.floor(z), z))
        return pc.invert(_true(ok))

    masks = {
        "missing_value": pc.or_(pc.or_(pc.is_null(p), pc.is_null(d)), pc.or_(pc.is_null(dist), pc.is_null(dur))),
        "outside_period": pc.or_(pc.less(p, start), pc.greater_equal(p, end)),
        "dropoff_before_pickup": pc.less(d, p),
        "unknown_pickup_zone": bad_zone(zpu),
        "unknown_dropoff_zone": bad_zone(zdo),
        "duration_too_short": pc.less(dur, cfg.min_duration_s),
        "duration_too_long": pc.greater(dur, cfg.max_duration_s),
        "distance_too_short": pc.less(dist, cfg.min_distance_km),
        "distance_too_long": pc.greater(dist, cfg.max_distance_km),
        "speed_too_low": pc.less(speed, cfg.min_speed_kmh),
        "speed_too_high": pc.greater(speed, cfg.max_speed_kmh),
        "missing_fare": pc.is_null(fa) if cfg.missing_fare == "drop" else pa.array(np.zeros(raw.num_rows, bool)),
        "negative_fare": pc.or_(_true(pc.less(fa, 0)), _true(pc.less(to, 0))),
    }
    remaining = pa.chunked_array([pa.array(np.ones(raw.num_rows, dtype=bool))])
    counts: dict[str, int] = {}
    for name in ORDER:
        hit = pc.and_(remaining, _true(masks[name]))
        counts[name] = int(pc.sum(hit.cast(pa.int64())).as_py() or 0)
        remaining = pc.and_(remaining, pc.invert(hit))
    cols = {"p": p, "d": d, "pu": zpu, "do": zdo, "dist": dist, "dur": dur, "fare": fa, "total": to}
    if key:
        cols["key"] = raw[key]
    kept = pa.table(cols).filter(remaining)
    unique = kept.group_by(list(cols)).aggregate([])
    counts["duplicate"] = kept.num_rows - unique.num_rows
    return {"dropped": counts, "rows_kept": unique.num_rows, "kept_table": unique}


TLC_COLS = dict(pu="PULocationID", do="DOLocationID", miles="trip_distance", seconds=None, fare="fare_amount",
                total="total_amount", zone_hi=263)


def _month(y: int, m: int) -> tuple[dt.date, dt.date]:
    return dt.date(y, m, 1), dt.date(y + m // 12, m % 12 + 1, 1)


def _assert_matches(report: Any, ref: dict[str, Any]) -> None:
    got = {k: report.dropped[k] for k in REASON_KEYS}
    assert got == {k: ref["dropped"].get(k, 0) for k in REASON_KEYS}
    assert report.rows_kept == ref["rows_kept"]


GREEN = [
    ("nyc/green/green_tripdata_2022-03.parquet", 78_537, 78_513, (2022, 3)),
    ("nyc/green/green_tripdata_2023-06.parquet", 65_550, 65_538, (2023, 6)),
    ("nyc/green/green_tripdata_2024-01.parquet", 56_551, 56_549, (2024, 1)),
    ("nyc/green/green_tripdata_2024-07.parquet", 51_837, 51_811, (2024, 7)),
]


@pytest.mark.parametrize(("rel", "rows", "in_month", "ym"), GREEN)
def test_green_parquet_matches_reference(
    shared_file: Callable[[str], Path], rel: str, rows: int, in_month: int, ym: tuple[int, int]
) -> None:
    """A TLC green month reads every row, drops the out-of-month rows PROVENANCE lists, matches the reference."""
    path = shared_file(rel)
    table, report = load_trips(path, "nyc")
    raw = pq.read_table(path)
    assert report.rows_read == rows == raw.num_rows
    assert report.dropped["outside_period"] == rows - in_month
    ref = reference_counts(raw, pickup="lpep_pickup_datetime", dropoff="lpep_dropoff_datetime", key="VendorID",
                           period=_month(*ym), **TLC_COLS)
    _assert_matches(report, ref)
    assert table.num_rows == report.rows_kept
    assert table.schema.equals(TRIP_SCHEMA)
    assert set(table["source"].to_pylist()) == {"nyc_green"}
    assert report.sources[0].format == "nyc_tlc_green" and report.sources[0].period_basis == "file name"
    # Totals carry over exactly: the kept fares are the reference's kept fares.
    assert pc.sum(table["fare"]).as_py() == pytest.approx(pc.sum(ref["kept_table"]["fare"]).as_py())


def test_green_canonical_values(shared_file: Callable[[str], Path]) -> None:
    """Canonical columns are in the documented units: km from miles, s from timestamps, sorted by pickup."""
    path = shared_file("nyc/green/green_tripdata_2024-01.parquet")
    table, report = load_trips(path, "nyc")
    raw = pq.read_table(path)
    ref = reference_counts(raw, pickup="lpep_pickup_datetime", dropoff="lpep_dropoff_datetime", key="VendorID",
                           period=_month(2024, 1), **TLC_COLS)["kept_table"]
    assert pc.sum(table["distance_km"]).as_py() == pytest.approx(pc.sum(ref["dist"]).as_py(), rel=1e-12)
    assert pc.sum(table["duration_s"]).as_py() == pytest.approx(pc.sum(ref["dur"]).as_py(), rel=1e-12)
    secs = pc.seconds_between(table["pickup_time"], table["dropoff_time"]).cast(pa.float64())
    assert pc.all(pc.equal(secs, table["duration_s"])).as_py()
    t = table["pickup_time"].cast(pa.int64()).to_numpy()
    assert np.all(np.diff(t) >= 0)
    meta = get_metadata(table)
    assert meta["city"] == "nyc" and meta["zone_set"] == "nyc_taxi_zones"
    assert (meta["period_start"], meta["period_end"]) == ("2024-01-01", "2024-02-01")
    assert report.period_start == "2024-01-01"
    zones = np.concatenate([table["pickup_zone"].to_numpy(), table["dropoff_zone"].to_numpy()])
    assert zones.min() >= 1 and zones.max() <= 263


def test_green_csv_gz_matches_reference(shared_file: Callable[[str], Path]) -> None:
    """The gzipped TLC CSV (2020 schema, ehail_fee all blank) reads and matches the reference."""
    path = shared_file("nyc/green/green_tripdata_2020-04.csv.gz")
    table, report = load_trips(path, "nyc")
    raw = pacsv.read_csv(path)
    assert report.rows_read == 35_612
    assert report.dropped["outside_period"] == 35_612 - 35_606
    ref = reference_counts(raw, pickup="lpep_pickup_datetime", dropoff="lpep_dropoff_datetime", key="VendorID",
                           period=_month(2020, 4), **TLC_COLS)
    _assert_matches(report, ref)
    assert set(table["source"].to_pylist()) == {"nyc_green"}


def test_green_five_column_file_has_null_fares(shared_file: Callable[[str], Path]) -> None:
    """The 5-column green file has no fares: fare and total are null, counted as kept-without-fare."""
    path = shared_file("nyc/green/green_tripdata_2022-01_5cols.parquet")
    table, report = load_trips(path, "nyc")
    raw = pq.read_table(path)
    ref = reference_counts(raw, pickup="lpep_pickup_datetime", dropoff="lpep_dropoff_datetime", key=None,
                           period=_month(2022, 1), **{**TLC_COLS, "fare": None, "total": None})
    _assert_matches(report, ref)
    assert report.dropped["outside_period"] == 62_495 - 62_491
    assert table["fare"].null_count == table.num_rows == report.null_fare_kept
    assert table["total_amount"].null_count == table.num_rows


def test_yellow_parquet_matches_reference(shared_file: Callable[[str], Path]) -> None:
    """The yellow 2022-01 extract (airport_fee schema) drops the 24 Dec-31 rows and the 2008 row, period narrowed."""
    path = shared_file("nyc/yellow/yellow_tripdata_2022-01_first100k_rows.parquet")
    table, report = load_trips(path, "nyc")
    raw = pq.read_table(path)
    ref = reference_counts(raw, pickup="tpep_pickup_datetime", dropoff="tpep_dropoff_datetime", key="VendorID",
                           period=_month(2022, 1), **TLC_COLS)
    _assert_matches(report, ref)
    assert report.dropped["outside_period"] == 25
    assert set(table["source"].to_pylist()) == {"nyc_yellow"}
    # The file covers 2022-01-01 .. 01-03 only: the table's period is narrowed to the days it holds.
    assert (report.period_start, report.period_end) == ("2022-01-01", "2022-01-04")
    assert report.sources[0].period_end == "2022-02-01"


def test_float_location_ids_read_like_ints(shared_file: Callable[[str], Path], tmp_path: Path) -> None:
    """A file whose LocationIDs are floats gives the same canonical table as with ints."""
    path = shared_file("nyc/green/green_tripdata_2024-01.parquet")
    raw = pq.read_table(path)
    for c in ("PULocationID", "DOLocationID"):
        raw = raw.set_column(raw.column_names.index(c), c, raw[c].cast(pa.float64()))
    alt = tmp_path / "green_tripdata_2024-01.parquet"
    pq.write_table(raw, alt)
    assert load_trips(alt, "nyc")[0].equals(load_trips(path, "nyc")[0])


@pytest.mark.parametrize("suffix", [".csv", ".csv.gz"])
def test_csv_of_a_parquet_month_reads_identically(
    shared_file: Callable[[str], Path], tmp_path: Path, suffix: str
) -> None:
    """The same TLC month written as CSV (or .csv.gz) gives the identical canonical table as the Parquet."""
    path = shared_file("nyc/green/green_tripdata_2023-06.parquet")
    raw = pq.read_table(path)
    for c in ("lpep_pickup_datetime", "lpep_dropoff_datetime"):
        raw = raw.set_column(raw.column_names.index(c), c, raw[c].cast(pa.timestamp("s")))
    alt = tmp_path / f"green_tripdata_2023-06{suffix}"
    buf = io.BytesIO()
    pacsv.write_csv(raw, buf)
    alt.write_bytes(gzip.compress(buf.getvalue(), compresslevel=1) if suffix.endswith(".gz") else buf.getvalue())
    from_csv, rep_csv = load_trips(alt, "nyc")
    from_pq, rep_pq = load_trips(path, "nyc")
    assert from_csv.equals(from_pq)
    assert rep_csv.dropped == rep_pq.dropped


def test_seaborn_mixed_colours(shared_file: Callable[[str], Path]) -> None:
    """Seaborn taxis_raw.csv: tpep_* columns for both colours; the color column sets each row's source."""
    path = shared_file("nyc/samples/seaborn/taxis_raw.csv")
    table, report = load_trips(path, "nyc")
    raw = pacsv.read_csv(path)
    assert report.rows_read == 6_500
    assert report.sources[0].period_basis == "modal month"
    assert (report.sources[0].period_start, report.sources[0].period_end) == ("2019-03-01", "2019-04-01")
    ref = reference_counts(raw, pickup="tpep_pickup_datetime", dropoff="tpep_dropoff_datetime", key="VendorID",
                           period=_month(2019, 3), **TLC_COLS)
    _assert_matches(report, ref)
    # Per-colour kept counts: recompute with the colour as part of the key.
    raw_kept = {}
    for colour in ("yellow", "green"):
        sub = raw.filter(pc.equal(raw["color"], colour))
        raw_kept[colour] = reference_counts(
            sub, pickup="tpep_pickup_datetime", dropoff="tpep_dropoff_datetime", key="VendorID",
            period=_month(2019, 3), **TLC_COLS)["rows_kept"]
    got = pc.value_counts(table["source"].cast(pa.string())).to_pylist()
    assert {d["values"]: d["counts"] for d in got} == {"nyc_yellow": raw_kept["yellow"], "nyc_green": raw_kept["green"]}


def test_great_expectations_samples_all_months(shared_data: Path) -> None:
    """All 36 snake_case 10k samples import together: 360,000 rows, one period per file, reference counts per file."""
    files = sorted((shared_data / "nyc/samples/ge_yellow_monthly_10k").glob("yellow_tripdata_sample_*.csv"))
    assert len(files) == 36
    table, report = load_trips(files, "nyc")
    assert report.rows_read == 360_000
    assert [s.rows_read for s in report.sources] == [10_000] * 36
    assert (report.period_start, report.period_end) == ("2018-01-01", "2021-01-01")
    assert sum(s.rows_kept for s in report.sources) == report.rows_kept == table.num_rows
    total_ref = {k: 0 for k in REASON_KEYS}
    for f in files:
        y, m = int(f.stem[-7:-3]), int(f.stem[-2:])
        ref = reference_counts(pacsv.read_csv(f), pickup="pickup_datetime", dropoff="dropoff_datetime",
                               pu="pickup_location_id", do="dropoff_location_id", miles="trip_distance",
                               seconds=None, fare="fare_amount", total="total_amount", key="vendor_id",
                               period=_month(y, m), zone_hi=263)
        for k, v in ref["dropped"].items():
            total_ref[k] += v
    # Duplicates are found across files too; none exist between these random samples.
    assert dict(report.dropped) == total_ref


def test_chicago_portal_day_matches_reference(shared_file: Callable[[str], Path]) -> None:
    """The Chicago portal export: text community areas, 15-min times, duration = recorded trip_seconds."""
    path = shared_file("chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet")
    table, report = load_trips(path, "chicago")
    raw = pq.read_table(path)
    assert report.rows_read == 14_636
    ref = reference_counts(raw, pickup="trip_start_timestamp", dropoff="trip_end_timestamp",
                           pu="pickup_community_area", do="dropoff_community_area", miles="trip_miles",
                           seconds="trip_seconds", fare="fare", total="trip_total", key="taxi_id",
                           period=(dt.date(2022, 3, 1), dt.date(2022, 3, 2)), zone_hi=77)
    _assert_matches(report, ref)
    kept = ref["kept_table"]
    assert pc.sum(table["duration_s"]).as_py() == pytest.approx(pc.sum(kept["dur"]).as_py())
    assert pc.sum(table["total_amount"]).as_py() == pytest.approx(pc.sum(kept["total"]).as_py())
    # Timestamps stay on the City's 15-minute grid; duration is the recorded seconds, not their difference.
    assert np.all(pc.minute(table["pickup_time"]).to_numpy() % 15 == 0)
    assert np.all(pc.second(table["pickup_time"]).to_numpy() == 0)
    assert (report.period_start, report.period_end) == ("2022-03-01", "2022-03-02")
    assert set(table["source"].to_pylist()) == {"chicago"}
    assert get_metadata(table)["zone_set"] == "chicago_community_areas"


def test_chicago_portal_csv_with_display_names(shared_file: Callable[[str], Path], tmp_path: Path) -> None:
    """The portal CSV ('Trip Start Timestamp', 12-hour '%m/%d/%Y %I:%M:%S %p' times) equals the Parquet export."""
    path = shared_file("chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet")
    raw = pq.read_table(path)
    cols = {}
    for name in raw.column_names:
        col = raw[name]
        if pa.types.is_timestamp(col.type):
            col = pc.strftime(col.cast(pa.timestamp("s")), format="%m/%d/%Y %I:%M:%S %p")
        cols[name.replace("_", " ").title().replace("Id", "ID")] = col
    alt = tmp_path / "Taxi_Trips_2022-03-01_full_day.csv"
    pacsv.write_csv(pa.table(cols), alt)
    assert "Trip Start Timestamp" in alt.read_text().splitlines()[0]
    from_csv, rep_csv = load_trips(alt, "chicago")
    from_pq, rep_pq = load_trips(path, "chicago")
    assert rep_csv.sources[0].format == "chicago_portal"
    assert from_csv.equals(from_pq)
    assert rep_csv.dropped == rep_pq.dropped


def test_chicago_tfx_sample_epoch_local_times(shared_file: Callable[[str], Path]) -> None:
    """TFX sample: epoch seconds read as local wall time (hours and months match the file's own columns)."""
    path = shared_file("chicago/samples/tfx_chicago_taxi_sample_15k.csv")
    table, report = load_trips(path, "chicago")
    raw = pacsv.read_csv(path)
    assert report.rows_read == 15_002
    assert report.sources[0].format == "chicago_tfx_sample"
    first = pc.min(raw["trip_start_timestamp"]).as_py()
    last = pc.max(raw["trip_start_timestamp"]).as_py()
    period = (dt.date(1970, 1, 1) + dt.timedelta(days=first // 86_400),
              dt.date(1970, 1, 1) + dt.timedelta(days=last // 86_400 + 1))
    assert period == (dt.date(2013, 1, 1), dt.date(2016, 12, 31))
    ref = reference_counts(raw, pickup="trip_start_timestamp", dropoff=None, pu="pickup_community_area",
                           do="dropoff_community_area", miles="trip_miles", seconds="trip_seconds", fare="fare",
                           total=None, key=None, period=period, zone_hi=77, epoch=True)
    _assert_matches(report, ref)
    # Independent check of the time decoding: the kept rows' pickup hours and months are the file's
    # trip_start_hour / trip_start_month of the rows the reference keeps.
    hours = np.bincount(pc.hour(table["pickup_time"]).to_numpy(), minlength=24)
    months = np.bincount(pc.month(table["pickup_time"]).to_numpy(), minlength=13)
    kept_hours = pc.hour(ref["kept_table"]["p"]).to_numpy()
    assert np.array_equal(hours, np.bincount(kept_hours, minlength=24))
    decoded = raw["trip_start_timestamp"].cast(pa.timestamp("s"))
    assert pc.all(pc.equal(pc.hour(decoded), raw["trip_start_hour"])).as_py()
    assert pc.all(pc.equal(pc.month(decoded), raw["trip_start_month"])).as_py()
    assert months.sum() == table.num_rows
    # No end timestamp in the file: dropoff = pickup + trip_seconds.
    secs = pc.seconds_between(table["pickup_time"], table["dropoff_time"]).cast(pa.float64())
    assert pc.all(pc.equal(secs, table["duration_s"])).as_py()
    assert table["total_amount"].null_count == table.num_rows
