"""The city registry (evfleet.config.cities) is the one list of cities the config, data and CLI read."""

from __future__ import annotations

import typing

from evfleet.config.cities import CITIES, CITY_NAMES, SYNTHETIC, city_label, download_hint
from evfleet.config.demand import DemandConfig
from evfleet.data.readers import CITY_TIME_ZONE, FORMATS
from evfleet.data.schema import CITY_ZONE_SET, ZONE_SETS
from evfleet.data.zones import GEO_ID_FIELD, ZONE_FILES, ZONE_ID_RANGE, ZONE_NAME_READERS, valid_zone_ids


def test_demand_city_literal_lists_every_registered_city() -> None:
    """demand.city accepts exactly the registered cities plus synthetic demand."""
    hint = typing.get_type_hints(DemandConfig)["city"]
    assert set(typing.get_args(hint)) == {*CITY_NAMES, SYNTHETIC}


def test_data_tables_come_from_the_registry() -> None:
    """Zone sets, trip zone ids, zone files, GeoJSON id fields and time zones are the registry's."""
    for c in CITIES.values():
        assert ZONE_SETS[CITY_ZONE_SET[c.name]] == c.zone_set_ids
        assert ZONE_ID_RANGE[c.name] == c.trip_zone_ids
        assert ZONE_FILES[c.name] == c.zone_files
        assert GEO_ID_FIELD[c.name] == c.geo_id_field
        assert CITY_TIME_ZONE[c.name] == c.time_zone
        lo, hi = c.trip_zone_ids
        assert valid_zone_ids(c.name).tolist() == list(range(lo, hi + 1))
        assert c.zone_set_ids[0] <= lo <= hi <= c.zone_set_ids[1]
    assert set(ZONE_ID_RANGE) == set(ZONE_NAME_READERS) == set(CITY_NAMES)


def test_every_city_has_a_trip_format() -> None:
    """Each registered city has at least one trip-file layout, and every layout names a registered city."""
    cities = {f.city for f in FORMATS}
    assert cities == set(CITY_NAMES)


def test_labels_and_download_hints() -> None:
    """Labels and download hints name the city; unknown names pass through."""
    assert city_label("chicago") == "Chicago"
    assert city_label(SYNTHETIC) == "Synthetic city"
    assert download_hint("x/yellow_tripdata_2023-07.parquet", "nyc").endswith("--service yellow --month 2023-07")
    assert "YYYY-MM" in download_hint("trips.parquet", "nyc")
    assert "data download chicago" in download_hint("trips.csv", "chicago")
    assert download_hint("trips.csv", SYNTHETIC) == "check the path"
