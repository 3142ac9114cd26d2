"""Zone tables: NYC taxi zones and Chicago community areas, centroids from GeoJSON, and the no-file fallbacks."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pytest

from evfleet.data import load_zones, valid_zone_ids
from evfleet.data.schema import ZONE_SCHEMA
from evfleet.data.zones import CHICAGO_COMMUNITY_AREAS, ring_centroid, zone_centroids
from evfleet.errors import DataError


@pytest.fixture
def no_data_roots(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """An empty data root: no $EVFLEET_DATA and an empty cache."""
    monkeypatch.delenv("EVFLEET_DATA", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "empty"


def test_valid_zone_ids_need_no_files(no_data_roots: Path) -> None:
    """valid_zone_ids works with no files at all: NYC 1..263, Chicago 1..77."""
    nyc = valid_zone_ids("nyc")
    assert nyc.dtype == np.int32 and nyc[0] == 1 and nyc[-1] == 263 and len(nyc) == 263
    assert valid_zone_ids("chicago").tolist() == list(range(1, 78))
    with pytest.raises(DataError, match="unknown city"):
        valid_zone_ids("paris")


def test_nyc_zones_from_shared_data(shared_data: Path) -> None:
    """The NYC table has the lookup's 263 real zones (264/265 placeholders left out) and centroids for 260."""
    t = load_zones("nyc", shared_data)
    assert t.schema.equals(ZONE_SCHEMA)
    assert t["zone"].to_pylist() == list(range(1, 264))
    lookup = pacsv.read_csv(shared_data / "nyc/zones/taxi_zone_lookup.csv").to_pylist()
    by_id = {r["LocationID"]: r for r in lookup}
    for row in t.to_pylist():
        src = by_id[row["zone"]]
        assert (row["name"], row["borough"], row["service_zone"]) == (src["Zone"], src["Borough"], src["service_zone"])
    lon, lat = t["lon"].to_numpy(), t["lat"].to_numpy()
    geo = json.loads((shared_data / "nyc/zones/taxi_zones.geojson").read_text())
    with_geometry = {int(f["properties"]["LocationID"]) for f in geo["features"]}
    assert int(np.isfinite(lon).sum()) == len(with_geometry & set(range(1, 264))) == 260
    ok = np.isfinite(lon)
    assert np.all((lon[ok] > -74.3) & (lon[ok] < -73.6) & (lat[ok] > 40.45) & (lat[ok] < 40.95))
    # Newark Airport (zone 1) lies west of the Hudson, Central Park (43) in mid-Manhattan.
    assert lon[0] < -74.1 and abs(lat[0] - 40.69) < 0.02
    assert abs(lon[42] - (-73.966)) < 0.01 and abs(lat[42] - 40.782) < 0.01


def test_chicago_zones_from_shared_data(shared_data: Path) -> None:
    """Chicago's 77 community areas carry the CSV's names, borough 'Chicago' and a centroid each."""
    t = load_zones("chicago", shared_data)
    assert t["zone"].to_pylist() == list(range(1, 78))
    names = {r["area_number"]: r["community"]
             for r in pacsv.read_csv(shared_data / "chicago/community_areas/community_areas.csv").to_pylist()}
    assert t["name"].to_pylist() == [names[i] for i in range(1, 78)]
    assert set(t["borough"].to_pylist()) == {"Chicago"}
    lon, lat = t["lon"].to_numpy(), t["lat"].to_numpy()
    assert np.all(np.isfinite(lon)) and np.all((lat > 41.6) & (lat < 42.05))
    assert lon[75] < -87.85  # O'Hare (76) is the city's far north-west


def test_builtin_chicago_names_match_the_csv(shared_data: Path) -> None:
    """The built-in 77 names equal the shared CSV's (ignoring case and punctuation)."""
    rows = pacsv.read_csv(shared_data / "chicago/community_areas/community_areas.csv").to_pylist()

    def norm(s: str) -> str:
        return re.sub(r"[^a-z]", "", s.lower())

    assert [norm(n) for n in CHICAGO_COMMUNITY_AREAS] == [norm(r["community"]) for r in rows]


def test_no_files_fallbacks(no_data_roots: Path) -> None:
    """Without files Chicago still has names (NaN centroids); NYC raises an error that says how to download."""
    t = load_zones("chicago", no_data_roots)
    assert t.num_rows == 77 and t["name"][75].as_py() == "O'Hare"
    assert np.all(np.isnan(t["lon"].to_numpy()))
    with pytest.raises(DataError, match="evfleet data download nyc"):
        load_zones("nyc", no_data_roots)


def test_env_var_data_root(shared_data: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """$EVFLEET_DATA is searched when no data_dir is given."""
    monkeypatch.setenv("EVFLEET_DATA", str(shared_data))
    assert load_zones("nyc").num_rows == 263


def test_ring_centroid_with_hole(tmp_path: Path) -> None:
    """A square with a square hole has its area reduced and the centroid shifted away from the hole."""
    outer = [[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]]
    hole = [[0, 0], [0, 2], [2, 2], [2, 0], [0, 0]]  # clockwise, bottom-left quarter
    geo = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": 7}, "geometry": {"type": "Polygon", "coordinates": [outer, hole]}},
    ]}
    p = tmp_path / "z.geojson"
    p.write_text(json.dumps(geo))
    cx, cy = zone_centroids(p, "id")[7]
    # L-shape of area 12: centroid = (16*(2,2) - 4*(1,1)) / 12.
    assert (cx, cy) == pytest.approx((28 / 12, 28 / 12))
    assert ring_centroid(np.array(outer, dtype=float))[0] == 16.0
