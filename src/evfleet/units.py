"""Canonical units of the simulator and the only place where unit conversions live.

Internal units: seconds (int64 sim clock), kWh, kW, km. SoC and SoH are fractions in [0, 1].
"""

SECONDS_PER_MINUTE = 60
SECONDS_PER_HOUR = 3600
HOURS_PER_DAY = 24
SECONDS_PER_DAY = HOURS_PER_DAY * SECONDS_PER_HOUR
SECONDS_PER_WEEK = 7 * SECONDS_PER_DAY
#: One simulated year is 365 days everywhere (no leap days; horizons, SoH-per-year and discounting agree).
DAYS_PER_YEAR = 365
HOURS_PER_YEAR = DAYS_PER_YEAR * HOURS_PER_DAY
SECONDS_PER_YEAR = DAYS_PER_YEAR * SECONDS_PER_DAY
KM_PER_MILE = 1.609344


def miles_to_km(miles: float) -> float:
    """Convert statute miles to kilometres.

    >>> round(miles_to_km(1.0), 6)
    1.609344
    """
    return miles * KM_PER_MILE


def hours_to_s(hours: float) -> int:
    """Convert hours to integer seconds (rounded to the nearest second).

    >>> hours_to_s(1.5)
    5400
    """
    return int(round(hours * SECONDS_PER_HOUR))
