"""Canonical trip tables for the traffic tests, built directly from raw files or synthetic arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from evfleet.data.schema import TRIP_SCHEMA

KM_PER_MILE = 1.609344


def canonical(
    pickup_s: npt.ArrayLike,
    origin: npt.ArrayLike,
    dest: npt.ArrayLike,
    duration_s: npt.ArrayLike,
    distance_km: npt.ArrayLike,
) -> pa.Table:
    """A canonical trip table from plain arrays (pickup_s = seconds since 1970-01-01, naive local)."""
    t = np.asarray(pickup_s, dtype=np.int64)
    dur = np.asarray(duration_s, dtype=np.float64)
    n = t.shape[0]
    return pa.table(
        {
            "pickup_time": pa.array(t, pa.int64()).cast(pa.timestamp("s")),
            "dropoff_time": pa.array(t + np.round(np.nan_to_num(dur)).astype(np.int64), pa.int64()).cast(
                pa.timestamp("s")
            ),
            "pickup_zone": pa.array(np.asarray(origin), pa.int32()),
            "dropoff_zone": pa.array(np.asarray(dest), pa.int32()),
            "distance_km": pa.array(np.asarray(distance_km, dtype=np.float64)),
            "duration_s": pa.array(dur),
            "fare": pa.nulls(n, pa.float64()),
            "total_amount": pa.nulls(n, pa.float64()),
            "source": pa.array(["synthetic"] * n).dictionary_encode().cast(TRIP_SCHEMA.field("source").type),
        },
        schema=TRIP_SCHEMA,
    )


def _seconds(col: pa.ChunkedArray) -> npt.NDArray[np.int64]:
    return np.asarray(col.to_numpy()).astype("datetime64[s]").astype(np.int64)


def nyc_green(path: Path) -> pa.Table:
    """Canonical table from a TLC green parquet file (all rows with both timestamps and zones)."""
    t = pq.read_table(
        path, columns=["lpep_pickup_datetime", "lpep_dropoff_datetime", "PULocationID", "DOLocationID", "trip_distance"]
    )
    mask = pc.and_(pc.is_valid(t["PULocationID"]), pc.is_valid(t["DOLocationID"]))
    t = t.filter(mask)
    pu = _seconds(t["lpep_pickup_datetime"])
    do = _seconds(t["lpep_dropoff_datetime"])
    dist = np.asarray(t["trip_distance"].to_numpy(zero_copy_only=False), dtype=np.float64) * KM_PER_MILE
    return canonical(pu, t["PULocationID"].to_numpy(), t["DOLocationID"].to_numpy(), (do - pu).astype(float), dist)


def chicago_day(path: Path) -> pa.Table:
    """Canonical table from the Chicago portal parquet export (rows with both community areas)."""
    t = pq.read_table(
        path,
        columns=["trip_start_timestamp", "trip_seconds", "trip_miles", "pickup_community_area",
                 "dropoff_community_area"],
    )
    mask = pc.and_(
        pc.and_(pc.is_valid(t["pickup_community_area"]), pc.is_valid(t["dropoff_community_area"])),
        pc.and_(pc.is_valid(t["trip_seconds"]), pc.is_valid(t["trip_miles"])),
    )
    t = t.filter(mask)
    pu = _seconds(t["trip_start_timestamp"])
    o = np.asarray(t["pickup_community_area"].to_pylist(), dtype=np.int64)
    d = np.asarray(t["dropoff_community_area"].to_pylist(), dtype=np.int64)
    dur = np.asarray(t["trip_seconds"].to_numpy(), dtype=np.float64)
    dist = np.asarray(t["trip_miles"].to_numpy(), dtype=np.float64) * KM_PER_MILE
    return canonical(pu, o, d, dur, dist)
