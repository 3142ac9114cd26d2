"""Demand-response events and station downtime: typed config and their event-file readers (CSV).

Demand-response file (one event per row; times in sim seconds, multiples of `clock.tick_s`)::

    start_s,end_s,station,cap_kw,reduction,notice_s
    61200,75600,newark_airport,200,,86400      # station capped at 200 kW, announced a day ahead
    234000,241200,fleet,,0.5,3600              # the fleet-wide limit cut by half of its nominal value

`station` is a station name or `fleet` (the fleet-wide grid connection); give exactly one of `cap_kw`
(an absolute cap, kW) and `reduction` (a fraction of the nominal limit removed, 0-1).

Station outage file (scheduled maintenance windows; `ports`, optional: that many of the station's ports
are down, the others keep working; empty = the whole station)::

    station,start_s,end_s,ports
    bronx_208,90000,97200,
    bronx_208,180000,183600,3
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from evfleet.config.base import bounded, check_bounds, check_range
from evfleet.errors import ConfigError

FLEET = "fleet"


@dataclass(frozen=True, kw_only=True)
class DemandResponseEvent:
    """One demand-response event.

    Attributes:
        start_s, end_s: the event is in force over [start_s, end_s), sim s.
        station: station name, or "fleet" for the fleet-wide grid limit.
        cap_kw: power cap in force, kW (None: use `reduction`).
        reduction: fraction of the nominal limit removed (None: use `cap_kw`).
        notice_s: how long before `start_s` the event is announced (shown to policies), s.
    """

    start_s: int = bounded(lo=0)
    end_s: int = bounded(lo=0)
    station: str
    cap_kw: float | None = bounded(None, 0.0, None)
    reduction: float | None = bounded(None, 0.0, 1.0)
    notice_s: int = bounded(0, 0, None)

    def __post_init__(self) -> None:
        check_bounds(self)
        check_range("start_s", self.start_s, 0, None)
        if self.end_s <= self.start_s:
            raise ConfigError(f"end_s = {self.end_s} must be after start_s = {self.start_s}")
        if (self.cap_kw is None) == (self.reduction is None):
            raise ConfigError("give exactly one of cap_kw and reduction")

    def cap_of(self, nominal_kw: float) -> float:
        """The cap in force for a limit of `nominal_kw` (kW).

        >>> DemandResponseEvent(start_s=0, end_s=60, station="a", reduction=0.25).cap_of(400.0)
        300.0
        """
        return float(self.cap_kw) if self.cap_kw is not None else nominal_kw * (1.0 - float(self.reduction or 0.0))


@dataclass(frozen=True, kw_only=True)
class DemandResponseConfig:
    """Demand-response events ([demand_response]; absent = none). The engine enforces them like the other limits.

    Attributes:
        path: CSV file of events (module docstring), read when the simulator is built; None = only `events`.
        events: events given inline (`[[demand_response.events]]`), added to those of the file.
    """

    path: str | None = None
    events: tuple[DemandResponseEvent, ...] = ()

    def resolved(self) -> tuple[DemandResponseEvent, ...]:
        """The inline events plus those of the file, in start order."""
        rows = list(self.events) + (read_demand_response(self.path) if self.path else [])
        return tuple(sorted(rows, key=lambda e: (e.start_s, e.end_s, e.station)))


@dataclass(frozen=True, kw_only=True)
class OutageWindow:
    """A scheduled outage over [start_s, end_s), sim s: the whole station, or `ports` of its ports."""

    station: str
    start_s: int = bounded(lo=0)
    end_s: int = bounded(lo=0)
    ports: int | None = bounded(None, 1, None)

    def __post_init__(self) -> None:
        check_bounds(self)
        check_range("start_s", self.start_s, 0, None)
        if self.end_s <= self.start_s:
            raise ConfigError(f"end_s = {self.end_s} must be after start_s = {self.start_s}")


@dataclass(frozen=True, kw_only=True)
class DowntimeConfig:
    """Station, port and vehicle downtime ([downtime]; absent = none): scheduled and seeded random outages.

    While a station is down it delivers no power and takes no vehicle: vehicles plugged in or queued
    there and vehicles arriving are sent to the nearest station that is up. A port outage takes that many
    of a station's ports out (the highest-numbered ones); a vehicle plugged into a failed port is unplugged
    and queues first at the same station (all its ports down: the station is down). A vehicle due for
    maintenance finishes its leg and job, goes out of service (MAINTENANCE) for the duration where it
    is, then is IDLE there again.

    Attributes:
        path: CSV file of scheduled outages (module docstring); None = only `outages`.
        outages: scheduled outages given inline (`ports` set: a port outage).
        station_mtbf_days: mean time between random failures of each station, days (exponential,
            seeded stream "downtime"); None = no random failures.
        station_mttr_h: mean time to repair a failure, hours (exponential).
        port_mtbf_days: mean time between random failures of each port, days (exponential, seeded
            stream "port_downtime"); None = no random port failures.
        port_mttr_h: mean time to repair a port, hours (exponential).
        vehicle_every_days: periodic maintenance of each vehicle every this many days (vehicle v of n
            first due at (v + 1) / n of the period, so the fleet is staggered); None = none.
        vehicle_every_km: maintenance each time a vehicle's odometer passes another multiple of this
            many km; None = none.
        vehicle_service_h: duration of a periodic or odometer maintenance, hours.
        vehicle_mtbf_days: mean time between random breakdowns of each vehicle, days (exponential,
            seeded stream "vehicle_downtime"); None = no random breakdowns.
        vehicle_mttr_h: mean time to repair a breakdown, hours (exponential).
    """

    path: str | None = None
    outages: tuple[OutageWindow, ...] = ()
    station_mtbf_days: float | None = bounded(None, 0.0, None, lo_open=True)
    station_mttr_h: float = bounded(24.0, 0.0, None, lo_open=True)
    port_mtbf_days: float | None = bounded(None, 0.0, None, lo_open=True)
    port_mttr_h: float = bounded(24.0, 0.0, None, lo_open=True)
    vehicle_every_days: float | None = bounded(None, 0.0, None, lo_open=True)
    vehicle_every_km: float | None = bounded(None, 0.0, None, lo_open=True)
    vehicle_service_h: float = bounded(8.0, 0.0, None, lo_open=True)
    vehicle_mtbf_days: float | None = bounded(None, 0.0, None, lo_open=True)
    vehicle_mttr_h: float = bounded(24.0, 0.0, None, lo_open=True)

    def __post_init__(self) -> None:
        check_bounds(self)

    @property
    def vehicle_rules(self) -> bool:
        """Whether any vehicle maintenance rule is on."""
        return (self.vehicle_every_days is not None or self.vehicle_every_km is not None
                or self.vehicle_mtbf_days is not None)

    def resolved(self) -> tuple[OutageWindow, ...]:
        """The inline outages plus those of the file, in start order."""
        rows = list(self.outages) + (read_outages(self.path) if self.path else [])
        return tuple(sorted(rows, key=lambda o: (o.start_s, o.end_s, o.station)))


def _rows(path: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> list[tuple[int, dict[str, str]]]:
    p = Path(path).expanduser()
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the event file ({exc.strerror or exc})") from None
    reader = csv.DictReader(line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#"))
    cols = reader.fieldnames or []
    missing = [c for c in required if c not in cols]
    if missing:
        raise ConfigError(f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    unknown = [c for c in cols if c not in required + optional]
    if unknown:
        raise ConfigError(f"{path}: unknown column {', '.join(unknown)}; allowed: {', '.join(required + optional)}")
    return [(i + 2, {k: (v or "").strip() for k, v in row.items()}) for i, row in enumerate(reader)]


def _num(path: str, line: int, row: dict[str, str], key: str, kind: type) -> int | float | None:
    v = row.get(key, "")
    if v == "":
        return None
    try:
        x = float(v)
    except ValueError:
        raise ConfigError(f"{path}: row {line}: {key} = {v!r} is not a number") from None
    if kind is int:
        if not x.is_integer():
            what = "a whole number of seconds" if key.endswith("_s") else "a whole number"
            raise ConfigError(f"{path}: row {line}: {key} = {v!r} must be {what}")
        return int(x)
    return x


def read_demand_response(path: str) -> list[DemandResponseEvent]:
    """Demand-response events of a CSV file; a bad row is named by its line and field.

    Raises:
        ConfigError: unreadable file, missing column, or an invalid row.
    """
    out = []
    for line, row in _rows(path, ("start_s", "end_s", "station"), ("cap_kw", "reduction", "notice_s")):
        try:
            out.append(DemandResponseEvent(
                start_s=_num(path, line, row, "start_s", int), end_s=_num(path, line, row, "end_s", int),  # type: ignore[arg-type]
                station=row["station"], cap_kw=_num(path, line, row, "cap_kw", float),
                reduction=_num(path, line, row, "reduction", float),
                notice_s=_num(path, line, row, "notice_s", int) or 0,  # type: ignore[arg-type]
            ))
        except (ConfigError, TypeError) as exc:
            if isinstance(exc, ConfigError) and str(exc).startswith(path):
                raise
            raise ConfigError(f"{path}: row {line}: {exc}") from None
    return out


def read_outages(path: str) -> list[OutageWindow]:
    """Scheduled outages of a CSV file; a bad row is named by its line and field.

    Raises:
        ConfigError: unreadable file, missing column, or an invalid row.
    """
    out = []
    for line, row in _rows(path, ("station", "start_s", "end_s"), ("ports",)):
        try:
            out.append(OutageWindow(station=row["station"], start_s=_num(path, line, row, "start_s", int),  # type: ignore[arg-type]
                                    end_s=_num(path, line, row, "end_s", int),  # type: ignore[arg-type]
                                    ports=_num(path, line, row, "ports", int)))  # type: ignore[arg-type]
        except (ConfigError, TypeError) as exc:
            if isinstance(exc, ConfigError) and str(exc).startswith(path):
                raise
            raise ConfigError(f"{path}: row {line}: {exc}") from None
    return out


def check_grid_events(events: tuple[DemandResponseEvent, ...], outages: tuple[OutageWindow, ...],
                      station_names: tuple[str, ...], tick_s: int, station_ports: tuple[int, ...] = ()) -> None:
    """Events name existing stations (or "fleet") and start and end on tick boundaries; port outages fit.

    `station_ports`: ports of each station (empty: not checked).

    Raises:
        ConfigError: naming the event or outage (by index) and the problem.
    """
    groups: tuple[tuple[str, tuple[DemandResponseEvent | OutageWindow, ...]], ...] = (
        ("demand_response event", events), ("downtime outage", outages))
    for what, items in groups:
        for i, e in enumerate(items):
            ok = e.station in station_names or (what.startswith("demand") and e.station == FLEET)
            if not ok:
                extra = " or 'fleet'" if what.startswith("demand") else ""
                raise ConfigError(
                    f"{what} {i}: station {e.station!r} is unknown; choose one of {', '.join(station_names)}{extra}"
                )
            if e.start_s % tick_s or e.end_s % tick_s:
                raise ConfigError(
                    f"{what} {i}: start_s = {e.start_s} and end_s = {e.end_s} must be multiples of clock.tick_s "
                    f"= {tick_s} (limits change at tick boundaries)"
                )
            if isinstance(e, OutageWindow) and e.ports is not None and station_ports:
                have = station_ports[station_names.index(e.station)]
                if e.ports > have:
                    raise ConfigError(f"{what} {i}: ports = {e.ports} is more than station {e.station!r} has ({have})")
