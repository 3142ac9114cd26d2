"""The cities whose trip records evfleet reads: one `City` each (names, zone set, time zone, default files).

This is the one list of cities: `demand.city`, the CLI's `--city` choices, the trip-table metadata, the
zone tables, the readers' local time and the figures' labels all come from `CITIES`. A city's code that
is not data (its trip-file layouts and its zone-lookup reader) is in `evfleet.data` (see
docs/extending.md, "A city").
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

#: The `demand.city` of generated demand (no city, no zone files).
SYNTHETIC = "synthetic"


@dataclass(frozen=True)
class City:
    """One city evfleet reads trip records of.

    Attributes:
        name: the `demand.city` / `--city` value.
        label: display name (figures, reports).
        zone_set: name of its zone set (trip-table metadata `evfleet.zone_set`).
        zone_set_ids: (first, last) id of the whole zone set, inclusive (placeholders included).
        trip_zone_ids: (first, last) id a trip may carry, inclusive.
        time_zone: IANA time zone of its local timestamps.
        zone_files: zone lookup table and zone geometry (GeoJSON), relative to a data root.
        geo_id_field: the zone-id property of its GeoJSON features.
        download_hint: file name of a missing trip file -> how to get it (one line).
    """

    name: str
    label: str
    zone_set: str
    zone_set_ids: tuple[int, int]
    trip_zone_ids: tuple[int, int]
    time_zone: str
    zone_files: tuple[str, str]
    geo_id_field: str
    download_hint: Callable[[str], str]


def _nyc_hint(name: str) -> str:
    m = re.search(r"(yellow|green)_tripdata_(\d{4}-\d{2})", name)
    if m:
        return f"download it with: evfleet data download nyc --service {m.group(1)} --month {m.group(2)}"
    return "download a TLC month with: evfleet data download nyc --service green --month YYYY-MM"


def _chicago_hint(name: str) -> str:
    return "download Chicago trips with: evfleet data download chicago --start YYYY-MM-DD --end YYYY-MM-DD"


#: Every city, by name.
CITIES: dict[str, City] = {
    c.name: c
    for c in (
        # TLC zones 264/265 are "Unknown" placeholders (no place): in the zone set, never a trip's zone.
        City(name="nyc", label="New York City", zone_set="nyc_taxi_zones", zone_set_ids=(1, 265),
             trip_zone_ids=(1, 263), time_zone="America/New_York",
             zone_files=("nyc/zones/taxi_zone_lookup.csv", "nyc/zones/taxi_zones.geojson"),
             geo_id_field="LocationID", download_hint=_nyc_hint),
        City(name="chicago", label="Chicago", zone_set="chicago_community_areas", zone_set_ids=(1, 77),
             trip_zone_ids=(1, 77), time_zone="America/Chicago",
             zone_files=("chicago/community_areas/community_areas.csv",
                         "chicago/community_areas/community_areas.geojson"),
             geo_id_field="area_numbe", download_hint=_chicago_hint),
    )
}

#: City names, in registry order (the `--city` choices).
CITY_NAMES: tuple[str, ...] = tuple(CITIES)


def city_label(name: str) -> str:
    """Display name of a `demand.city` value (the name itself when unknown).

    >>> city_label("nyc"), city_label("synthetic"), city_label("atlantis")
    ('New York City', 'Synthetic city', 'atlantis')
    """
    if name == SYNTHETIC:
        return "Synthetic city"
    return CITIES[name].label if name in CITIES else name


def download_hint(rel: str, city: str) -> str:
    """How to get a missing trip file `rel` of `city` (one line).

    >>> download_hint("nyc/green/green_tripdata_2024-01.parquet", "nyc")
    'download it with: evfleet data download nyc --service green --month 2024-01'
    """
    return CITIES[city].download_hint(Path(rel).name) if city in CITIES else "check the path"


__all__ = ["CITIES", "CITY_NAMES", "SYNTHETIC", "City", "city_label", "download_hint"]
