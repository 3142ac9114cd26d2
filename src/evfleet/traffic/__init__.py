"""Zone-to-zone travel-time and distance model learned from real trips (paper "Traffic Model")."""

from evfleet.traffic.cache import cache_key, cache_path, load_or_fit
from evfleet.traffic.fit import DisconnectedZonesWarning, FitReport, fit_travel_model, trip_table_hash
from evfleet.traffic.kernel import TravelKernel, sample_travel, time_bucket
from evfleet.traffic.model import KdeTravelModel, load_travel_model
from evfleet.traffic.protocol import TravelModel

__all__ = [
    "DisconnectedZonesWarning", "FitReport", "KdeTravelModel", "TravelKernel", "TravelModel", "cache_key",
    "cache_path", "fit_travel_model", "load_or_fit", "load_travel_model", "sample_travel", "time_bucket",
    "trip_table_hash",
]
