"""The embedded demo city: a seeded, plausible canonical trip table."""

from __future__ import annotations

import numpy as np
import pyarrow.compute as pc

from evfleet.config import SyntheticCityConfig
from evfleet.data.schema import TRIP_SCHEMA, get_metadata
from evfleet.data.synthetic import HOURLY_PROFILE, make_demo_trips


def test_schema_and_determinism() -> None:
    """The demo city is a canonical table, sorted by pickup time, identical for one seed."""
    a, ids = make_demo_trips(SyntheticCityConfig(days=3), seed=7)
    b, _ = make_demo_trips(SyntheticCityConfig(days=3), seed=7)
    c, _ = make_demo_trips(SyntheticCityConfig(days=3), seed=8)
    assert a.schema.remove_metadata() == TRIP_SCHEMA
    assert a.equals(b) and not a.equals(c)
    t = a.column("pickup_time").cast("int64").to_numpy()
    assert np.all(np.diff(t) >= 0)
    assert ids.tolist() == list(range(1, 37))
    assert get_metadata(a)["city"] == "synthetic"


def test_plausible_taxi_trips() -> None:
    """Speeds, distances and fares are taxi-like, and the daily profile has a night trough."""
    cfg = SyntheticCityConfig(days=7)
    trips, _ = make_demo_trips(cfg, seed=1)
    speed = pc.divide(trips["distance_km"], pc.divide(trips["duration_s"], 3600.0)).to_numpy()
    assert 10 < np.median(speed) < 35
    assert pc.min(trips["distance_km"]).as_py() >= 0.3
    assert pc.max(trips["distance_km"]).as_py() < 2 * 2 * cfg.grid_size * cfg.zone_km
    assert 8 < pc.mean(trips["fare"]).as_py() < 40
    hours = (trips.column("pickup_time").cast("int64").to_numpy() % 86400) // 3600
    counts = np.bincount(hours, minlength=24)
    assert counts[3] < counts[18] / 4
    assert abs(trips.num_rows / 7 - cfg.trips_per_day * (5 + 2 * cfg.weekend_factor) / 7) < 0.05 * cfg.trips_per_day
    assert HOURLY_PROFILE.argmin() in (3, 4)
