"""The trip-cleaning rules as pure array functions: one drop-reason code per row, periods, duplicates.

Rules are checked in `DropReason` order and a row is counted under the first rule it breaks, so the
per-reason counts add up to the rows dropped. Duplicates are found last, among the rows every other rule
kept (a copy of a bad row is counted under the bad row's reason).
"""

from __future__ import annotations

import datetime as dt

import numpy as np
import numpy.typing as npt

from evfleet.arrays import B8, F64, I8, I64
from evfleet.config.cleaning import CleaningConfig
from evfleet.data.quality import DropReason
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR

#: Sentinel of a missing timestamp in int64-second arrays (numpy's NaT).
MISSING_TIME = np.iinfo(np.int64).min

_EPOCH = dt.date(1970, 1, 1)


def date_to_s(day: dt.date) -> int:
    """Seconds since 1970-01-01 00:00 (naive) of midnight starting `day`.

    >>> date_to_s(dt.date(1970, 1, 2))
    86400
    """
    return (day - _EPOCH).days * SECONDS_PER_DAY


def s_to_date(t_s: int) -> dt.date:
    """The calendar date holding second `t_s` (naive seconds since 1970-01-01).

    >>> s_to_date(86_399)
    datetime.date(1970, 1, 1)
    """
    return _EPOCH + dt.timedelta(days=int(t_s // SECONDS_PER_DAY))


def next_month(day: dt.date) -> dt.date:
    """First day of the month after `day`'s month.

    >>> next_month(dt.date(2024, 12, 5))
    datetime.date(2025, 1, 1)
    """
    return dt.date(day.year + day.month // 12, day.month % 12 + 1, 1)


def modal_month(pickup_s: I64) -> dt.date | None:
    """First day of the calendar month holding most pickups (ties: the earliest), None if no pickups.

    Args:
        pickup_s: shape (n,), naive seconds since 1970; MISSING_TIME entries are ignored.

    >>> t = np.array([date_to_s(dt.date(2019, 3, d)) for d in (1, 2, 3)] + [date_to_s(dt.date(2019, 2, 28))])
    >>> modal_month(t)
    datetime.date(2019, 3, 1)
    """
    valid = pickup_s[pickup_s != MISSING_TIME]
    if valid.size == 0:
        return None
    months = valid.astype("datetime64[s]").astype("datetime64[M]").astype(np.int64)
    uniq, counts = np.unique(months, return_counts=True)
    m = int(uniq[int(np.argmax(counts))])
    return dt.date(1970 + m // 12, m % 12 + 1, 1)


def drop_reasons(
    *,
    pickup_s: I64,
    dropoff_s: I64,
    pickup_zone: F64,
    dropoff_zone: F64,
    distance_km: F64,
    duration_s: F64,
    fare: F64,
    total: F64,
    period_start_s: I64 | int,
    period_end_s: I64 | int,
    zone_min: int,
    zone_max: int,
    config: CleaningConfig,
) -> I8:
    """Drop-reason code of every row (0 = keep; else a `DropReason` value), duplicates not included.

    Args:
        pickup_s: shape (n,), naive seconds since 1970; MISSING_TIME where missing.
        dropoff_s: shape (n,), like `pickup_s`.
        pickup_zone: shape (n,), zone ids as floats; NaN where blank.
        dropoff_zone: shape (n,), like `pickup_zone`.
        distance_km: shape (n,), recorded distance, km; NaN where missing.
        duration_s: shape (n,), recorded duration, s; NaN where missing.
        fare: shape (n,), currency of the source; NaN where missing.
        total: shape (n,), like `fare`.
        period_start_s: start of the row's period in naive seconds (inclusive), scalar or shape (n,).
        period_end_s: end of the row's period (exclusive), scalar or shape (n,).
        zone_min: smallest valid zone id.
        zone_max: largest valid zone id.
        config: thresholds.

    Returns:
        int8 codes, shape (n,).

    >>> one = lambda v: np.array([v], dtype=np.float64)
    >>> drop_reasons(pickup_s=np.array([0]), dropoff_s=np.array([600]), pickup_zone=one(1), dropoff_zone=one(2),
    ...     distance_km=one(3.0), duration_s=one(600.0), fare=one(9.0), total=one(11.0), period_start_s=0,
    ...     period_end_s=86_400, zone_min=1, zone_max=263, config=CleaningConfig()).tolist()
    [0]
    """
    n = pickup_s.shape[0]
    reason = np.zeros(n, dtype=np.int8)

    def mark(cond: B8, why: DropReason) -> None:
        reason[cond & (reason == 0)] = why.value

    missing_time = (pickup_s == MISSING_TIME) | (dropoff_s == MISSING_TIME)
    mark(missing_time | np.isnan(distance_km) | np.isnan(duration_s), DropReason.MISSING_VALUE)
    mark(np.isinf(fare) | np.isinf(total), DropReason.UNPARSEABLE_VALUE)  # no amount of money is infinite
    mark((pickup_s < period_start_s) | (pickup_s >= period_end_s), DropReason.OUTSIDE_PERIOD)
    mark(dropoff_s < pickup_s, DropReason.DROPOFF_BEFORE_PICKUP)
    mark(~_valid_zone(pickup_zone, zone_min, zone_max), DropReason.UNKNOWN_PICKUP_ZONE)
    mark(~_valid_zone(dropoff_zone, zone_min, zone_max), DropReason.UNKNOWN_DROPOFF_ZONE)
    mark(duration_s < config.min_duration_s, DropReason.DURATION_TOO_SHORT)
    mark(duration_s > config.max_duration_s, DropReason.DURATION_TOO_LONG)
    mark(distance_km < config.min_distance_km, DropReason.DISTANCE_TOO_SHORT)
    mark(distance_km > config.max_distance_km, DropReason.DISTANCE_TOO_LONG)
    with np.errstate(divide="ignore", invalid="ignore"):
        speed_kmh = distance_km / (duration_s / SECONDS_PER_HOUR)
    mark(speed_kmh < config.min_speed_kmh, DropReason.SPEED_TOO_LOW)
    mark(speed_kmh > config.max_speed_kmh, DropReason.SPEED_TOO_HIGH)
    if config.missing_fare == "drop":
        mark(np.isnan(fare), DropReason.MISSING_FARE)
    if config.drop_negative_fares:
        mark((fare < 0) | (total < 0), DropReason.NEGATIVE_FARE)
    return reason


def _valid_zone(zone: F64, lo: int, hi: int) -> B8:
    """True where `zone` is an integer id in [lo, hi] (NaN and fractional ids are invalid)."""
    with np.errstate(invalid="ignore"):
        return (zone >= lo) & (zone <= hi) & (np.floor(zone) == zone)


def adjacent_duplicates(columns: list[npt.NDArray[np.generic]]) -> B8:
    """True for every row equal to the row before it in all `columns` (NaN equals NaN).

    Sort the rows lexicographically first: then every second and later copy of a row is marked.

    Args:
        columns: equal-length 1-D arrays, rows already sorted by all of them.

    >>> adjacent_duplicates([np.array([1, 1, 2]), np.array([np.nan, np.nan, 0.0])]).tolist()
    [False, True, False]
    """
    n = columns[0].shape[0]
    dup = np.zeros(n, dtype=bool)
    if n < 2:
        return dup
    same = np.ones(n - 1, dtype=bool)
    for c in columns:
        a, b = c[1:], c[:-1]
        eq = a == b
        if np.issubdtype(c.dtype, np.floating):
            eq |= np.isnan(a) & np.isnan(b)
        same &= eq
    dup[1:] = same
    return dup
