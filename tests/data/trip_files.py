"""Small raw trip files built in the test, in the NYC TLC green and Chicago portal layouts.

For the tests that need a well-formed input file but nothing of the real data (bad-input, canonical
round trip, downloader), so they run without `../shared/data`. Every file is deterministic for its
arguments, and a few rows are built to be dropped (a zone outside the city's zone set) so the quality
report has a known non-zero count. Import with `sys.path.insert(0, str(Path(__file__).parent))` (pytest runs
in importlib mode).
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

#: Rows of each built file whose pickup zone is outside the zone set (counted as unknown_pickup_zone).
N_UNKNOWN_PICKUP = 3


def _times(
    rng: np.random.Generator, start: dt.datetime, span_s: int, n: int
) -> tuple[list[dt.datetime], list[dt.datetime], np.ndarray]:
    """Sorted pickups in [start, start + span_s - 1 h), 5-30 min trips at 8-25 mph: (pickup, dropoff, miles)."""
    t0 = np.sort(rng.integers(0, span_s - 3600, n))
    dur = rng.integers(300, 1800, n)
    pickup = [start + dt.timedelta(seconds=int(s)) for s in t0]
    dropoff = [p + dt.timedelta(seconds=int(d)) for p, d in zip(pickup, dur, strict=True)]
    return pickup, dropoff, np.round(dur / 3600.0 * rng.uniform(8.0, 25.0, n), 2)


def green_table(year: int = 2024, month: int = 1, n: int = 200, seed: int = 0) -> pa.Table:
    """A TLC green-taxi month: `n` trips of 5-30 min at 8-25 mph between zones 1-263, a few from zone 264."""
    rng = np.random.default_rng(seed)
    start = dt.datetime.combine(dt.date(year, month, 1), dt.time())  # naive wall clock, as TLC files record it
    end = dt.datetime.combine(dt.date(year + month // 12, month % 12 + 1, 1), dt.time())
    pickup, dropoff, miles = _times(rng, start, int((end - start).total_seconds()), n)
    pu = rng.integers(1, 264, n).astype(np.int32)
    pu[:N_UNKNOWN_PICKUP] = 264  # "Unknown" in the TLC lookup: not a zone of nyc_taxi_zones
    fare = np.round(rng.uniform(5.0, 40.0, n), 2)
    return pa.table({
        "VendorID": pa.array(rng.integers(1, 3, n).astype(np.int32)),
        "lpep_pickup_datetime": pa.array(pickup, pa.timestamp("us")),
        "lpep_dropoff_datetime": pa.array(dropoff, pa.timestamp("us")),
        "PULocationID": pa.array(pu),
        "DOLocationID": pa.array(rng.integers(1, 264, n).astype(np.int32)),
        "trip_distance": pa.array(miles),
        "fare_amount": pa.array(fare),
        "total_amount": pa.array(np.round(fare * 1.2, 2)),
    })


def write_green(folder: Path, year: int = 2024, month: int = 1, n: int = 200, seed: int = 0) -> Path:
    """Write `green_tripdata_YYYY-MM.parquet` (the TLC file name, which fixes the period) into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"green_tripdata_{year:04d}-{month:02d}.parquet"
    pq.write_table(green_table(year, month, n, seed), path)
    return path


def chicago_table(day: dt.date = dt.date(2022, 3, 1), n: int = 200, seed: int = 0) -> pa.Table:
    """One day of Chicago portal trips between community areas 1-77, a few picked up in area 0 (none)."""
    rng = np.random.default_rng(seed)
    start = dt.datetime.combine(day, dt.time())
    pickup, dropoff, miles = _times(rng, start, 86_400, n)
    pu = rng.integers(1, 78, n).astype(np.int64)
    pu[:N_UNKNOWN_PICKUP] = 0
    fare = np.round(rng.uniform(5.0, 40.0, n), 2)
    return pa.table({
        "trip_id": pa.array([f"t{i:05d}" for i in range(n)]),
        "taxi_id": pa.array([f"x{i % 17}" for i in range(n)]),
        "trip_start_timestamp": pa.array(pickup, pa.timestamp("us")),
        "trip_end_timestamp": pa.array(dropoff, pa.timestamp("us")),
        "trip_seconds": pa.array([float((b - a).total_seconds()) for a, b in zip(pickup, dropoff, strict=True)]),
        "trip_miles": pa.array(miles),
        "pickup_community_area": pa.array(pu),
        "dropoff_community_area": pa.array(rng.integers(1, 78, n).astype(np.int64)),
        "fare": pa.array(fare),
        "trip_total": pa.array(np.round(fare * 1.2, 2)),
    })


def write_chicago(folder: Path, day: dt.date = dt.date(2022, 3, 1), n: int = 200, seed: int = 0) -> Path:
    """Write `Taxi_Trips_<day>_full_day.parquet` (the shared-data name) into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"Taxi_Trips_{day.isoformat()}_full_day.parquet"
    pq.write_table(chicago_table(day, n, seed), path)
    return path
