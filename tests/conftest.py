"""Shared test fixtures: the real data folder `../shared/data` (skipped cleanly when absent).

A session that collects tests compiles the engine first when numba's cache does not hold it (a fresh clone,
an edited kernel), in two processes (`evfleet.experiments.compile`), instead of serially inside the first
test that runs a simulation.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

SHARED_DATA = Path(os.environ.get("EVFLEET_TEST_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def pytest_collection_finish(session: pytest.Session) -> None:
    """Compile the engine ahead when tests were collected and the cache is cold (the first run says so)."""
    if not session.items or session.config.option.collectonly:
        return
    from evfleet.experiments.compile import compile_engine, engine_cached, first_run_notice

    if not engine_cached():
        print(f"\n{first_run_notice()}", flush=True)
        print(f"compiled in {compile_engine():.0f} s", flush=True)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of the real trip data; tests that need it skip with a reason when it is absent."""
    if not (SHARED_DATA / "PROVENANCE.md").is_file():
        pytest.skip(f"real data folder not found at {SHARED_DATA} (set EVFLEET_TEST_DATA)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def shared_file() -> Callable[[str], Path]:
    """Return a function mapping a path relative to shared/data to a Path, skipping when absent."""

    def get(rel: str) -> Path:
        p = SHARED_DATA / rel
        if not p.is_file():
            pytest.skip(f"real data file not found: {p} (set EVFLEET_TEST_DATA)")
        return p

    return get


@pytest.fixture(scope="session")
def traffic_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A traffic-model cache folder shared by the session (a city's fit is made once; keys include the data)."""
    return tmp_path_factory.mktemp("traffic-cache")
