"""Shared test fixtures: the real data folder `../shared/data` (skipped cleanly when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_DATA = Path(os.environ.get("EVFLEET_TEST_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of the real trip data; tests that need it skip with a reason when it is absent."""
    if not (SHARED_DATA / "PROVENANCE.md").is_file():
        pytest.skip(f"real data folder not found at {SHARED_DATA} (set EVFLEET_TEST_DATA)")
    return SHARED_DATA


def shared_file(rel: str) -> Path:
    """Path of one real data file, skipping the test when it is absent."""
    p = SHARED_DATA / rel
    if not p.is_file():
        pytest.skip(f"real data file not found: {p}")
    return p
