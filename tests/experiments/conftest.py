"""Fixtures shared by the experiment and CLI tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from evfleet.config import load_builtin


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo city, 6 vehicles for half a day, as a TOML file a user would pass (travel model cached)."""
    d = tmp_path_factory.mktemp("scenario")
    sc = load_builtin("demo").with_overrides(
        {"clock.horizon_days": 0.5, "fleet.size": 6, "traffic.cache_dir": str(d / "cache")}
    )
    p = d / "tiny.toml"
    p.write_text(sc.to_toml(), encoding="utf-8")
    return p
