"""The data-quality report of a trip import: rows read and kept, drops by reason, period and sources."""

from __future__ import annotations

import enum
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from evfleet.errors import DataError

REPORT_VERSION = 1


class DropReason(enum.IntEnum):
    """Why a recorded trip was dropped; rules are checked in this order and a row counts under the first.

    The two parsing reasons come first in practice (a row that cannot be read is never checked further):
    MALFORMED_ROW (a CSV line with the wrong number of fields) and UNPARSEABLE_VALUE (a value that is not
    a number or a time in a column that needs one); their codes are last only to keep the older codes.

    The integer value is the row code used while cleaning (0 = kept); `key` is the stable name used in
    the JSON report.
    """

    MISSING_VALUE = 1
    OUTSIDE_PERIOD = 2
    DROPOFF_BEFORE_PICKUP = 3
    UNKNOWN_PICKUP_ZONE = 4
    UNKNOWN_DROPOFF_ZONE = 5
    DURATION_TOO_SHORT = 6
    DURATION_TOO_LONG = 7
    DISTANCE_TOO_SHORT = 8
    DISTANCE_TOO_LONG = 9
    SPEED_TOO_LOW = 10
    SPEED_TOO_HIGH = 11
    MISSING_FARE = 12
    NEGATIVE_FARE = 13
    DUPLICATE = 14
    MALFORMED_ROW = 15
    UNPARSEABLE_VALUE = 16

    @property
    def key(self) -> str:
        """Stable snake_case name of the reason (the key in `DataQualityReport.dropped`).

        >>> DropReason.OUTSIDE_PERIOD.key
        'outside_period'
        """
        return self.name.lower()

    @property
    def description(self) -> str:
        """One-line explanation of the rule."""
        return _DESCRIPTIONS[self]


_DESCRIPTIONS = {
    DropReason.MISSING_VALUE: "pickup/dropoff time, distance or duration missing",
    DropReason.OUTSIDE_PERIOD: "pickup outside the file's own period",
    DropReason.DROPOFF_BEFORE_PICKUP: "dropoff time before pickup time",
    DropReason.UNKNOWN_PICKUP_ZONE: "pickup zone blank, unknown or out of range (NYC 264/265 are unknown)",
    DropReason.UNKNOWN_DROPOFF_ZONE: "dropoff zone blank, unknown or out of range (NYC 264/265 are unknown)",
    DropReason.DURATION_TOO_SHORT: "duration below cleaning.min_duration_s (zero included)",
    DropReason.DURATION_TOO_LONG: "duration above cleaning.max_duration_s",
    DropReason.DISTANCE_TOO_SHORT: "distance below cleaning.min_distance_km (zero included)",
    DropReason.DISTANCE_TOO_LONG: "distance above cleaning.max_distance_km",
    DropReason.SPEED_TOO_LOW: "mean speed below cleaning.min_speed_kmh",
    DropReason.SPEED_TOO_HIGH: "mean speed above cleaning.max_speed_kmh",
    DropReason.MISSING_FARE: "fare missing (cleaning.missing_fare = 'drop')",
    DropReason.NEGATIVE_FARE: "negative fare or total (void/refund; cleaning.drop_negative_fares)",
    DropReason.DUPLICATE: "exact copy of an earlier row",
    DropReason.MALFORMED_ROW: "CSV line with the wrong number of fields (e.g. a stray 'garbage,row')",
    DropReason.UNPARSEABLE_VALUE: "a time, zone, distance or fare that cannot be parsed (e.g. 'notadate', 'banana')",
}

REASON_KEYS: tuple[str, ...] = tuple(r.key for r in DropReason)


@dataclass(frozen=True, kw_only=True)
class SourceReport:
    """One input file of an import.

    Attributes:
        path: the file as given (resolved to an absolute path).
        sha256: hex digest of the file's bytes.
        format: detected reader, e.g. "nyc_tlc_green" or "chicago_portal".
        rows_read: data rows in the file.
        rows_kept: rows of this file in the canonical table.
        period_start, period_end: the file's own period (ISO dates, end exclusive).
        period_basis: how the period was found: "file name", "modal month", "data range" or "config".
    """

    path: str
    sha256: str
    format: str
    rows_read: int
    rows_kept: int
    period_start: str
    period_end: str
    period_basis: str

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {
            "path": self.path, "sha256": self.sha256, "format": self.format, "rows_read": self.rows_read,
            "rows_kept": self.rows_kept, "period_start": self.period_start, "period_end": self.period_end,
            "period_basis": self.period_basis,
        }


@dataclass(frozen=True, kw_only=True)
class DataQualityReport:
    """What an import read, kept and dropped, and why.

    Attributes:
        city: "nyc", "chicago" or "synthetic".
        rows_read: data rows in all input files.
        rows_kept: rows of the canonical table.
        dropped: rows dropped per reason, every `DropReason` key present (zeros included), rule order.
        null_fare_kept: kept rows whose fare is null (cleaning.missing_fare = "keep").
        period_start, period_end: period of the canonical table (ISO dates, end exclusive): the files'
            own periods narrowed to the whole days that hold kept trips.
        sources: one entry per input file.
        cleaning: the cleaning thresholds used (CleaningConfig as a dict).
    """

    city: str
    rows_read: int
    rows_kept: int
    dropped: Mapping[str, int]
    null_fare_kept: int
    period_start: str | None
    period_end: str | None
    sources: tuple[SourceReport, ...] = ()
    cleaning: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        total = sum(self.dropped.values())
        if self.rows_read - self.rows_kept != total:
            raise DataError(
                f"inconsistent quality report: rows_read {self.rows_read} - rows_kept {self.rows_kept} != "
                f"dropped total {total}"
            )

    @property
    def rows_dropped(self) -> int:
        """Rows dropped for any reason."""
        return self.rows_read - self.rows_kept

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (the layout of the `.quality.json` file)."""
        return {
            "report_version": REPORT_VERSION,
            "city": self.city,
            "rows_read": self.rows_read,
            "rows_kept": self.rows_kept,
            "rows_dropped": self.rows_dropped,
            "dropped": {k: int(self.dropped.get(k, 0)) for k in REASON_KEYS},
            "null_fare_kept": self.null_fare_kept,
            "period_start": self.period_start,
            "period_end": self.period_end,
            "sources": [s.to_dict() for s in self.sources],
            "cleaning": dict(self.cleaning),
        }

    def to_json(self, indent: int | None = 2) -> str:
        """JSON text of `to_dict()`."""
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], origin: str = "<report>") -> DataQualityReport:
        """Rebuild a report from `to_dict()` output; a malformed mapping raises DataError naming `origin`."""
        try:
            dropped_in = data["dropped"]
            dropped = {k: int(dropped_in.get(k, 0)) for k in REASON_KEYS}
            unknown = sorted(set(dropped_in) - set(REASON_KEYS))
            if unknown:
                raise DataError(f"{origin}: unknown drop reasons {unknown} in quality report")
            sources = tuple(
                SourceReport(
                    path=str(s["path"]), sha256=str(s["sha256"]), format=str(s["format"]),
                    rows_read=int(s["rows_read"]), rows_kept=int(s["rows_kept"]),
                    period_start=str(s["period_start"]), period_end=str(s["period_end"]),
                    period_basis=str(s["period_basis"]),
                )
                for s in data.get("sources", [])
            )
            return cls(
                city=str(data["city"]),
                rows_read=int(data["rows_read"]),
                rows_kept=int(data["rows_kept"]),
                dropped=dropped,
                null_fare_kept=int(data.get("null_fare_kept", 0)),
                period_start=data.get("period_start"),
                period_end=data.get("period_end"),
                sources=sources,
                cleaning=dict(data.get("cleaning", {})),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            if isinstance(exc, DataError):
                raise
            raise DataError(f"{origin}: malformed quality report ({type(exc).__name__}: {exc})") from None

    @classmethod
    def from_json(cls, text: str, origin: str = "<report>") -> DataQualityReport:
        """Parse JSON text written by `to_json()`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise DataError(f"{origin}: quality report is not valid JSON: {exc}") from None
        if not isinstance(data, dict):
            raise DataError(f"{origin}: quality report must be a JSON object")
        return cls.from_dict(data, origin)

    def summary_lines(self) -> list[str]:
        """Human-readable lines: totals, every non-zero drop reason, period and sources."""
        pct = 100.0 * self.rows_kept / self.rows_read if self.rows_read else 0.0
        n_files = len(self.sources)
        lines = [
            f"{self.city}: {self.rows_read:,} rows read from {n_files} file{'s' if n_files != 1 else ''}, "
            f"{self.rows_kept:,} kept ({pct:.2f} %), {self.rows_dropped:,} dropped",
            f"  period: {self.period_start} .. {self.period_end} (end exclusive)",
        ]
        width = max(len(k) for k in REASON_KEYS)
        for reason in DropReason:
            n = int(self.dropped.get(reason.key, 0))
            if n:
                lines.append(f"  dropped {reason.key:<{width}} {n:>10,}  {reason.description}")
        if not self.rows_dropped:
            lines.append("  dropped nothing")
        if self.null_fare_kept:
            lines.append(f"  kept with no fare: {self.null_fare_kept:,}")
        for s in self.sources:
            lines.append(
                f"  source {s.path} [{s.format}] sha256 {s.sha256[:12]}: {s.rows_read:,} read, "
                f"{s.rows_kept:,} kept, period {s.period_start} .. {s.period_end} from {s.period_basis}"
            )
        return lines


def merge_dropped(counts: Sequence[Mapping[str, int]]) -> dict[str, int]:
    """Sum per-reason drop counts (every reason key present, rule order).

    >>> merge_dropped([{"duplicate": 1}, {"duplicate": 2, "outside_period": 1}])["duplicate"]
    3
    """
    return {k: sum(int(c.get(k, 0)) for c in counts) for k in REASON_KEYS}
