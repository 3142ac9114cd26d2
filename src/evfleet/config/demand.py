"""Demand source configuration: which trip file (or synthetic city), thinning, scaling, patience."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from evfleet.config.base import check_range
from evfleet.config.cleaning import CleaningConfig
from evfleet.errors import ConfigError
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR, SECONDS_PER_WEEK


@dataclass(frozen=True, kw_only=True)
class SyntheticCityConfig:
    """The embedded `demo` city: a grid of square zones with gravity OD demand (no files needed).

    Attributes:
        grid_size: zones per side (zones = grid_size**2, ids 1..N row-major).
        zone_km: side length of one zone, km.
        trips_per_day: mean trips per weekday.
        weekend_factor: weekend volume relative to a weekday.
        days: days of trips generated (the replay cycles them).
        speed_kmh_offpeak, speed_kmh_peak: mean travel speeds, km/h.
        gravity_decay_per_km: exponential distance decay of the gravity model, 1/km.
        base_fare, fare_per_km, fare_per_min: fare formula (currency units).
        start_date: ISO date of the first generated day (a Monday keeps weekday alignment obvious).
    """

    grid_size: int = 6
    zone_km: float = 2.0
    trips_per_day: float = 1500.0
    weekend_factor: float = 0.8
    days: int = 14
    speed_kmh_offpeak: float = 30.0
    speed_kmh_peak: float = 18.0
    gravity_decay_per_km: float = 0.25
    base_fare: float = 3.0
    fare_per_km: float = 1.75
    fare_per_min: float = 0.35
    start_date: str = "2024-01-01"

    def __post_init__(self) -> None:
        check_range("grid_size", self.grid_size, 1, 100)
        check_range("zone_km", self.zone_km, 0.0, 50.0, lo_open=True)
        check_range("trips_per_day", self.trips_per_day, 0.0, 1e7, lo_open=True)
        check_range("weekend_factor", self.weekend_factor, 0.0, 10.0)
        check_range("days", self.days, 1, 3660)
        check_range("speed_kmh_offpeak", self.speed_kmh_offpeak, 1.0, 200.0)
        check_range("speed_kmh_peak", self.speed_kmh_peak, 1.0, 200.0)
        check_range("gravity_decay_per_km", self.gravity_decay_per_km, 0.0, 10.0)


@dataclass(frozen=True, kw_only=True)
class DemandConfig:
    """Where jobs come from and how the recorded stream is replayed.

    Attributes:
        source: "synthetic" (the demo city) or "file" (a trip file, raw or canonical).
        city: "nyc", "chicago" or "synthetic"; decides the reader and the zone set.
        path: trip file, relative to the data directory unless absolute (raw TLC/Chicago or canonical).
        share: fraction (0, 1] of recorded trips kept (seeded thinning, for a fleet that sees a share).
        scale: replication factor >= 1 for denser demand (copies get jittered release times).
        jitter_s: max absolute jitter of replicated trips' release times, s.
        patience_s: a job not picked up this long after release is REJECTED, s (paper: 1 h).
        synthetic: parameters of the synthetic city when source = "synthetic".
        cleaning: trip-cleaning thresholds applied when a raw trip file is read.
    """

    source: Literal["synthetic", "file"] = "synthetic"
    city: Literal["nyc", "chicago", "synthetic"] = "synthetic"
    path: str | None = None
    share: float = 1.0
    scale: float = 1.0
    jitter_s: int = 600
    patience_s: int = SECONDS_PER_HOUR
    synthetic: SyntheticCityConfig = field(default_factory=SyntheticCityConfig)
    cleaning: CleaningConfig = field(default_factory=CleaningConfig)

    def __post_init__(self) -> None:
        check_range("share", self.share, 0.0, 1.0, lo_open=True)
        check_range("scale", self.scale, 1.0, 1000.0)
        check_range("jitter_s", self.jitter_s, 0, SECONDS_PER_DAY)
        check_range("patience_s", self.patience_s, 0, SECONDS_PER_WEEK)
        if self.source == "file" and not self.path:
            raise ConfigError("path is required when source = 'file'")
        if self.source == "file" and self.city == "synthetic":
            raise ConfigError("city = 'synthetic' needs source = 'synthetic'; for a file choose 'nyc' or 'chicago'")
