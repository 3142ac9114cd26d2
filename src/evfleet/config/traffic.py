"""Traffic model configuration: where the fitted model comes from and how it is fitted."""

from __future__ import annotations

from dataclasses import dataclass

from evfleet.config.base import check_range
from evfleet.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class TrafficConfig:
    """How the zone-to-zone travel model is obtained.

    Attributes:
        model_path: a fitted model file; None = fit from the scenario's demand table (cached by its hash).
        cache_dir: where on-the-fly fits are cached; None = the user cache (~/.cache/evfleet/traffic).
        tod_bucket_hours: start hours of the time-of-day buckets (first must be 0).
        split_weekend: condition on weekday vs weekend.
        split_season: condition on season (only used when the data spans several seasons).
        min_trips_per_bucket: below this a bucket falls back to the pair's pooled distribution.
        min_trips_per_pair: pairs with fewer observed trips are composed from paths.
        max_support_per_pair: cap of stored KDE support points per pair and bucket.
        min_speed_kmh, max_speed_kmh: trips outside are dropped at fit time (counted).
        min_duration_s, max_duration_s: trips outside are dropped at fit time (counted).
    """

    model_path: str | None = None
    cache_dir: str | None = None
    tod_bucket_hours: tuple[int, ...] = (0, 6, 10, 16, 20)
    split_weekend: bool = True
    split_season: bool = False
    min_trips_per_bucket: int = 10
    min_trips_per_pair: int = 3
    max_support_per_pair: int = 256
    min_speed_kmh: float = 1.0
    max_speed_kmh: float = 120.0
    min_duration_s: float = 30.0
    max_duration_s: float = 4 * 3600.0

    def __post_init__(self) -> None:
        h = self.tod_bucket_hours
        if not h or h[0] != 0 or any(b <= a for a, b in zip(h, h[1:], strict=False)) or h[-1] >= 24:
            raise ConfigError(f"tod_bucket_hours = {list(h)} must start at 0, increase and stay below 24")
        check_range("min_trips_per_bucket", self.min_trips_per_bucket, 1, None)
        check_range("min_trips_per_pair", self.min_trips_per_pair, 1, None)
        check_range("max_support_per_pair", self.max_support_per_pair, 1, 100_000)
        check_range("min_speed_kmh", self.min_speed_kmh, 0.0, None)
        check_range("max_speed_kmh", self.max_speed_kmh, self.min_speed_kmh, None, lo_open=True)
        check_range("min_duration_s", self.min_duration_s, 0.0, None)
        check_range("max_duration_s", self.max_duration_s, self.min_duration_s, None, lo_open=True)
