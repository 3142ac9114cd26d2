"""Fixtures of the traffic tests: canonical tables of the real NYC and Chicago files (via load_trips)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from evfleet.data import load_trips  # noqa: E402


@pytest.fixture(scope="session")
def nyc_green_2024_01(shared_file: Callable[[str], Path]) -> pa.Table:
    """Canonical table of NYC green 2024-01."""
    return load_trips(shared_file("nyc/green/green_tripdata_2024-01.parquet"), "nyc")[0]


@pytest.fixture(scope="session")
def nyc_green_2024_07(shared_file: Callable[[str], Path]) -> pa.Table:
    """Canonical table of NYC green 2024-07 (held out)."""
    return load_trips(shared_file("nyc/green/green_tripdata_2024-07.parquet"), "nyc")[0]


@pytest.fixture(scope="session")
def chicago_2022_03_01(shared_file: Callable[[str], Path]) -> pa.Table:
    """Canonical table of the Chicago 2022-03-01 day."""
    return load_trips(shared_file("chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet"), "chicago")[0]
