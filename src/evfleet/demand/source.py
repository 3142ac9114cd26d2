"""Resolve a scenario's demand source into a canonical trip table, its zone set and a data hash."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa

from evfleet.arrays import I32
from evfleet.config.base import stable_hash
from evfleet.config.scenario import Scenario, resolve_data_path
from evfleet.errors import ConfigError


class DemandData(NamedTuple):
    """A scenario's loaded demand.

    Attributes:
        trips: canonical trip table.
        zone_ids: the zone set of the city (sorted int32), including zones with no trips.
        data_hash: sha256 identifying the input (file bytes + cleaning settings, or synthetic config + seed).
        quality: the cleaning report as a dict (None for the synthetic city).
        source: file path or "<synthetic>".
    """

    trips: pa.Table
    zone_ids: I32
    data_hash: str
    quality: dict[str, Any] | None
    source: str


def scenario_zone_ids(scenario: Scenario) -> I32:
    """The zone ids the scenario's city has (no files needed): the demo grid's 1..N, or the city's zone set."""
    d = scenario.demand
    if d.source == "synthetic":
        return np.arange(1, d.synthetic.grid_size**2 + 1, dtype=np.int32)
    from evfleet.data import valid_zone_ids

    return np.asarray(valid_zone_ids(d.city), dtype=np.int32)


def check_scenario_zones(scenario: Scenario) -> None:
    """Check that every station and depot stands in a zone of the scenario's city (before any data is read).

    Raises:
        ConfigError: naming each station (index and name) and depot zone that is not a zone of the city.
    """
    ids = scenario_zone_ids(scenario)
    known = set(ids.tolist())
    where = f"ids {int(ids[0])}..{int(ids[-1])}" if ids.size else "none"
    city = "the demo city" if scenario.demand.source == "synthetic" else scenario.demand.city
    bad = [f"stations[{i}] ({scenario.station_names[i]!r}) zone {st.zone}"
           for i, st in enumerate(scenario.stations) if st.zone not in known]
    bad += [f"fleet.depot_zones[{i}] = {z}" for i, z in enumerate(scenario.fleet.depot_zones) if z not in known]
    if bad:
        raise ConfigError(f"{'; '.join(bad[:5])}{' ...' if len(bad) > 5 else ''}: not a zone of {city} ({where})")


def load_demand(scenario: Scenario, data_dir: str | os.PathLike[str] | None = None) -> DemandData:
    """Load the scenario's demand: the synthetic demo city, or a trip file read and cleaned by `evfleet.data`."""
    d = scenario.demand
    if d.source == "synthetic":
        from evfleet.data.synthetic import make_demo_trips

        trips, zone_ids = make_demo_trips(d.synthetic, scenario.seed)
        h = hashlib.sha256(f"synthetic:{stable_hash(d.synthetic)}:{scenario.seed}".encode()).hexdigest()
        return DemandData(trips, zone_ids, h, None, "<synthetic>")
    from evfleet.data import load_trips, sha256_file, valid_zone_ids

    path = resolve_data_path(scenario, data_dir)
    cleaning = getattr(d, "cleaning", None)
    trips, report = load_trips(Path(path), d.city, cleaning=cleaning)
    settings = stable_hash(cleaning) if cleaning is not None else ""
    h = hashlib.sha256(f"{sha256_file(path)}:{settings}".encode()).hexdigest()
    return DemandData(trips, np.asarray(valid_zone_ids(d.city), dtype=np.int32), h, report.to_dict(), str(path))
