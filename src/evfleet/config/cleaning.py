"""Trip-cleaning thresholds: which recorded trips the importer keeps, and what it does with missing fares."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Literal

from evfleet.config.base import bounded, check_bounds
from evfleet.errors import ConfigError
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR, SECONDS_PER_WEEK


@dataclass(frozen=True, kw_only=True)
class CleaningConfig:
    """Thresholds of the trip-cleaning rules (see docs/data.md for the rules and their order).

    A trip is dropped, and counted under the first rule it breaks, when its recorded duration, distance
    or mean speed falls outside these bounds. Bounds are inclusive: a trip exactly at a bound is kept.

    Attributes:
        min_duration_s: shortest plausible trip, s (shorter ones, zero included, are meter glitches).
        max_duration_s: longest plausible trip, s (longer ones are meters left running).
        min_distance_km: shortest plausible trip distance, km (zero-distance trips are dropped).
        max_distance_km: longest plausible trip distance, km (TLC files hold odometer typos of 10^4 mi).
        min_speed_kmh: slowest plausible mean speed, distance / duration, km/h.
        max_speed_kmh: fastest plausible mean speed, km/h.
        missing_fare: "keep" keeps trips with no fare (fare null, counted in the report) or "drop" drops
            them. A file with no fare column at all can only be read with "keep".
        drop_negative_fares: drop trips with a negative fare or total (TLC voids and refunds).
        drop_duplicates: drop the second and later copies of identical rows.
        period_start: ISO date; when set, replaces the start of every file's own period.
        period_end: ISO date, exclusive; when set, replaces the end of every file's own period.
    """

    min_duration_s: int = bounded(60, 0, SECONDS_PER_DAY)
    max_duration_s: int = bounded(4 * SECONDS_PER_HOUR, 1, SECONDS_PER_WEEK)
    min_distance_km: float = bounded(0.1, 0.0, 1000.0)
    max_distance_km: float = bounded(200.0, 0.0, 10_000.0, lo_open=True)
    min_speed_kmh: float = bounded(1.0, 0.0, 1000.0)
    max_speed_kmh: float = bounded(120.0, 0.0, 1000.0, lo_open=True)
    missing_fare: Literal["keep", "drop"] = "keep"
    drop_negative_fares: bool = True
    drop_duplicates: bool = True
    period_start: str | None = None
    period_end: str | None = None

    def __post_init__(self) -> None:
        check_bounds(self)
        if self.max_duration_s < self.min_duration_s:
            raise ConfigError(
                f"max_duration_s = {self.max_duration_s} must be >= min_duration_s = {self.min_duration_s}"
            )
        if self.max_distance_km < self.min_distance_km:
            raise ConfigError(
                f"max_distance_km = {self.max_distance_km} must be >= min_distance_km = {self.min_distance_km}"
            )
        if self.max_speed_kmh < self.min_speed_kmh:
            raise ConfigError(
                f"max_speed_kmh = {self.max_speed_kmh} must be >= min_speed_kmh = {self.min_speed_kmh}"
            )
        start = _iso_date("period_start", self.period_start)
        end = _iso_date("period_end", self.period_end)
        if start is not None and end is not None and end <= start:
            raise ConfigError(f"period_end = {self.period_end!r} must be after period_start = {self.period_start!r}")

    @property
    def period_start_date(self) -> dt.date | None:
        """`period_start` as a date (None when unset)."""
        return _iso_date("period_start", self.period_start)

    @property
    def period_end_date(self) -> dt.date | None:
        """`period_end` as a date, exclusive (None when unset)."""
        return _iso_date("period_end", self.period_end)


def _iso_date(name: str, value: str | None) -> dt.date | None:
    """Parse an ISO date (YYYY-MM-DD) field, naming it in the error."""
    if value is None:
        return None
    try:
        return dt.date.fromisoformat(value)
    except ValueError:
        raise ConfigError(f"{name} = {value!r} is not an ISO date (YYYY-MM-DD)") from None
