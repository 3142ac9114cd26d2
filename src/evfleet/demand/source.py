"""Resolve a scenario's demand source into a canonical trip table, its zone set and a data hash."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from evfleet.config.base import stable_hash
from evfleet.config.scenario import Scenario, resolve_data_path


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
    zone_ids: npt.NDArray[np.int32]
    data_hash: str
    quality: dict[str, Any] | None
    source: str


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
