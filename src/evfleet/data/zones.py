"""Zone tables: NYC taxi zones and Chicago community areas, with centroids from GeoJSON when present."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from evfleet.arrays import F64, I32
from evfleet.config.cities import CITIES
from evfleet.data.files import StrPath, data_roots, find_in_roots
from evfleet.data.schema import ZONE_SCHEMA
from evfleet.errors import DataError

#: Zone ids a trip may carry, inclusive (`evfleet.config.cities`). NYC 264/265 are the TLC's "Unknown"
#: placeholders (no place), so they are not valid trip zones; Chicago has 77 community areas.
ZONE_ID_RANGE: dict[str, tuple[int, int]] = {c.name: c.trip_zone_ids for c in CITIES.values()}

#: Zone lookup and geometry files, relative to a data root (the shared-data / download-cache layout).
ZONE_FILES: dict[str, tuple[str, str]] = {c.name: c.zone_files for c in CITIES.values()}

#: Zone-id property of each city's GeoJSON features.
GEO_ID_FIELD: dict[str, str] = {c.name: c.geo_id_field for c in CITIES.values()}

#: The 77 official Chicago community area names by number (City of Chicago), used when no file is present.
CHICAGO_COMMUNITY_AREAS: tuple[str, ...] = (
    "Rogers Park", "West Ridge", "Uptown", "Lincoln Square", "North Center", "Lake View", "Lincoln Park",
    "Near North Side", "Edison Park", "Norwood Park", "Jefferson Park", "Forest Glen", "North Park",
    "Albany Park", "Portage Park", "Irving Park", "Dunning", "Montclare", "Belmont Cragin", "Hermosa",
    "Avondale", "Logan Square", "Humboldt Park", "West Town", "Austin", "West Garfield Park",
    "East Garfield Park", "Near West Side", "North Lawndale", "South Lawndale", "Lower West Side", "Loop",
    "Near South Side", "Armour Square", "Douglas", "Oakland", "Fuller Park", "Grand Boulevard", "Kenwood",
    "Washington Park", "Hyde Park", "Woodlawn", "South Shore", "Chatham", "Avalon Park", "South Chicago",
    "Burnside", "Calumet Heights", "Roseland", "Pullman", "South Deering", "East Side", "West Pullman",
    "Riverdale", "Hegewisch", "Garfield Ridge", "Archer Heights", "Brighton Park", "McKinley Park",
    "Bridgeport", "New City", "West Elsdon", "Gage Park", "Clearing", "West Lawn", "Chicago Lawn",
    "West Englewood", "Englewood", "Greater Grand Crossing", "Ashburn", "Auburn Gresham", "Beverly",
    "Washington Heights", "Mount Greenwood", "Morgan Park", "O'Hare", "Edgewater",
)


def _check_city(city: str) -> str:
    if city not in ZONE_ID_RANGE:
        raise DataError(f"unknown city {city!r}; choose one of {', '.join(map(repr, ZONE_ID_RANGE))}")
    return city


def valid_zone_ids(city: str) -> I32:
    """Sorted zone ids a trip of `city` may carry (no files needed): NYC 1..263, Chicago 1..77.

    >>> valid_zone_ids("chicago")[[0, -1]].tolist()
    [1, 77]
    """
    lo, hi = ZONE_ID_RANGE[_check_city(city)]
    return np.arange(lo, hi + 1, dtype=np.int32)


def load_zones(city: str, data_dir: StrPath | None = None) -> pa.Table:
    """The zone table of `city` (schema ZONE_SCHEMA), one row per valid zone id, sorted by id.

    Looks for the files of ZONE_FILES under `data_dir`, $EVFLEET_DATA, then the download cache. Centroids
    (`lon`, `lat`, WGS84 degrees) come from the GeoJSON when present (area-weighted over a zone's
    polygons; NaN for a zone without geometry or when the GeoJSON is absent). NYC needs the TLC zone
    lookup CSV; Chicago falls back to the built-in community area names when its CSV is absent.

    Raises:
        DataError: unknown city, NYC lookup not found, or a malformed file.
    """
    _check_city(city)
    lookup_rel, geo_rel = ZONE_FILES[city]
    lookup = find_in_roots(lookup_rel, data_dir)
    ids = valid_zone_ids(city)
    names, boroughs, service = ZONE_NAME_READERS[city](
        lookup, ids, ", ".join(str(r / lookup_rel) for r in data_roots(data_dir))
    )
    lon = np.full(len(ids), np.nan)
    lat = np.full(len(ids), np.nan)
    geo = find_in_roots(geo_rel, data_dir)
    if geo is not None:
        for zone, (x, y) in zone_centroids(geo, GEO_ID_FIELD[city]).items():
            if ids[0] <= zone <= ids[-1]:
                lon[zone - ids[0]], lat[zone - ids[0]] = x, y
    return pa.table(
        {"zone": pa.array(ids, pa.int32()), "name": names, "borough": boroughs, "service_zone": service,
         "lon": lon, "lat": lat},
        schema=ZONE_SCHEMA,
    )


#: Names, boroughs and service zones of a city's valid zone ids.
ZoneNames = tuple[list[str | None], list[str | None], list[str | None]]


def _nyc_zone_names(lookup: Path | None, ids: I32, looked: str) -> ZoneNames:
    """From the TLC taxi zone lookup, which NYC needs (`looked`: where it was looked for)."""
    if lookup is None:
        raise DataError(
            f"NYC taxi zone lookup not found; looked in: {looked}. Download it with "
            f"`evfleet data download nyc --service green --month 2024-01` (fetches the zone lookup too) "
            f"or point --data-dir / $EVFLEET_DATA at the shared data folder"
        )
    return _read_nyc_lookup(lookup, ids)


def _chicago_zone_names(lookup: Path | None, ids: I32, looked: str) -> ZoneNames:
    """From the community area table, else the built-in names; the borough is "Chicago", no service zone."""
    names: list[str | None] = (
        _read_chicago_names(lookup, ids) if lookup is not None else list(CHICAGO_COMMUNITY_AREAS)
    )
    return names, ["Chicago"] * len(ids), [None] * len(ids)


def _read_nyc_lookup(path: Path, ids: I32) -> ZoneNames:
    import pyarrow.csv as pacsv

    try:
        t = pacsv.read_csv(path)
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"{path}: cannot read the taxi zone lookup: {exc}") from None
    need = ["LocationID", "Borough", "Zone", "service_zone"]
    missing = [c for c in need if c not in t.column_names]
    if missing:
        raise DataError(f"{path}: taxi zone lookup lacks column(s) {', '.join(missing)}")
    rows = {int(r["LocationID"]): r for r in t.select(need).to_pylist() if r["LocationID"] is not None}
    absent = [int(i) for i in ids if int(i) not in rows]
    if absent:
        raise DataError(f"{path}: taxi zone lookup has no row for LocationID {absent[:10]}")
    return (
        [rows[int(i)]["Zone"] for i in ids],
        [rows[int(i)]["Borough"] for i in ids],
        [rows[int(i)]["service_zone"] for i in ids],
    )


def _read_chicago_names(path: Path, ids: I32) -> list[str | None]:
    import pyarrow.csv as pacsv

    try:
        t = pacsv.read_csv(path)
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"{path}: cannot read the community area table: {exc}") from None
    if not {"area_number", "community"} <= set(t.column_names):
        raise DataError(f"{path}: community area table needs columns area_number and community")
    names = {int(r["area_number"]): r["community"] for r in t.select(["area_number", "community"]).to_pylist()}
    return [names.get(int(i)) for i in ids]


#: How each city's zone lookup gives the zone names: (lookup file or None, valid ids, where it was looked
#: for) -> names, boroughs, service zones (`load_zones`).
ZONE_NAME_READERS: dict[str, Callable[[Path | None, I32, str], ZoneNames]] = {
    "nyc": _nyc_zone_names,
    "chicago": _chicago_zone_names,
}


def read_polygons(path: Path, id_field: str) -> dict[int, list[list[F64]]]:
    """Polygons per zone id of a GeoJSON FeatureCollection of (Multi)Polygons: zone -> [[ring, hole, ...], ...].

    Each ring is an array (k, 2) of (lon, lat); a zone with several features (NYC 56, 103) gets all of them.

    Raises:
        DataError: the file is not a GeoJSON FeatureCollection or a feature lacks `id_field`.
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        features = doc["features"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DataError(f"{path}: not a GeoJSON FeatureCollection: {exc}") from None
    out: dict[int, list[list[F64]]] = {}
    for i, feat in enumerate(features):
        try:
            zone = int(feat["properties"][id_field])
            geom = feat["geometry"]
            polys = [geom["coordinates"]] if geom["type"] == "Polygon" else geom["coordinates"]
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{path}: feature {i}: cannot read {id_field!r} and polygon geometry: {exc}") from None
        out.setdefault(zone, []).extend([np.asarray(r, dtype=np.float64) for r in poly] for poly in polys)
    return out


def zone_centroids(path: Path, id_field: str) -> dict[int, tuple[float, float]]:
    """Area-weighted centroid (lon, lat) per zone id of a GeoJSON FeatureCollection of (Multi)Polygons.

    Planar shoelace formula in degrees (zones span a few km, so the error against a geodesic centroid is
    negligible); holes subtract; a zone with several features (NYC 56, 103) combines them by area.

    Raises:
        DataError: the file is not a GeoJSON FeatureCollection or a feature lacks `id_field`.
    """
    acc: dict[int, list[float]] = {}
    for zone, polys in read_polygons(path, id_field).items():
        a = acc.setdefault(zone, [0.0, 0.0, 0.0])
        for poly in polys:
            for k, ring in enumerate(poly):
                area, cx, cy = ring_centroid(ring)
                w = abs(area) if k == 0 else -abs(area)
                a[0] += w
                a[1] += w * cx
                a[2] += w * cy
    return {z: (a[1] / a[0], a[2] / a[0]) for z, a in acc.items() if a[0] > 0}


def zone_polygons(
    city: str, data_dir: StrPath | None = None
) -> dict[int, list[list[F64]]] | None:
    """The zone polygons of `city` from its GeoJSON (ZONE_FILES), or None when the file is not found."""
    _check_city(city)
    geo = find_in_roots(ZONE_FILES[city][1], data_dir)
    return None if geo is None else read_polygons(geo, GEO_ID_FIELD[city])


def ring_centroid(xy: F64) -> tuple[float, float, float]:
    """Signed area and centroid (area, cx, cy) of a closed ring, shape (k, 2), by the shoelace formula.

    >>> ring_centroid(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]]))
    (4.0, 1.0, 1.0)
    """
    if xy.shape[0] < 3:
        return 0.0, float("nan"), float("nan")
    if not np.array_equal(xy[0], xy[-1]):
        xy = np.vstack([xy, xy[:1]])
    x, y = xy[:, 0], xy[:, 1]
    # Shift to the first vertex to keep the cross products well conditioned.
    x0, y0 = x[0], y[0]
    x, y = x - x0, y - y0
    cross = x[:-1] * y[1:] - x[1:] * y[:-1]
    area = float(cross.sum() / 2.0)
    if area == 0.0:
        return 0.0, float("nan"), float("nan")
    cx = float(((x[:-1] + x[1:]) * cross).sum() / (6.0 * area)) + float(x0)
    cy = float(((y[:-1] + y[1:]) * cross).sum() / (6.0 * area)) + float(y0)
    return area, cx, cy


def zone_lonlat_array(
    city: str, zone_ids: npt.ArrayLike, data_dir: str | os.PathLike[str] | None = None
) -> F64 | None:
    """Centroids (lon, lat), shape (len(zone_ids), 2), aligned with `zone_ids`; None without zone files.

    NaN rows mark zones without geometry. Used as the traffic fit's stand-in geography (and so as part of
    its cache key) by both `evfleet run` and the RL environment, so both simulate with the same model.
    """
    try:
        zt = load_zones(city, data_dir)
    except (DataError, OSError):
        return None
    z = np.asarray(zt.column("zone").to_numpy(), dtype=np.int64)
    lon = np.asarray(zt.column("lon").to_numpy(zero_copy_only=False), dtype=np.float64)
    lat = np.asarray(zt.column("lat").to_numpy(zero_copy_only=False), dtype=np.float64)
    ids = np.asarray(zone_ids).tolist()
    out = np.full((len(ids), 2), np.nan)
    pos = {int(v): i for i, v in enumerate(z)}
    for i, zid in enumerate(ids):
        if zid in pos:
            out[i] = (lon[pos[zid]], lat[pos[zid]])
    return out if np.isfinite(out).any() else None
