"""Resolve a scenario's demand-response events and downtime into the engine's intervals and schedules."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from evfleet.arrays import F64
from evfleet.charging.schedule import (
    GridSchedule,
    Interval,
    PortOutage,
    grid_schedule,
    random_outages,
    random_port_outages,
)
from evfleet.config.grid_events import FLEET, check_grid_events
from evfleet.config.scenario import Scenario
from evfleet.fleet.maintenance import VehicleDowntime, vehicle_downtime_schedule
from evfleet.fleet.shifts import merge_downtime, shift_downtime_schedule
from evfleet.rng import stream
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR


class GridEvents(NamedTuple):
    """What the engine enforces.

    Attributes:
        caps: demand-response caps (station index, -1 = fleet; absolute kW), in file order.
        notices: announcement time of each cap, sim s.
        outages: station outages (cap NaN), scheduled then random.
        port_outages: port outages, scheduled then random (one port each).
        schedule: the merged piecewise-constant schedule.
        vehicle_downtime: periodic and random vehicle maintenance requests, and off-shift requests ([shifts]).
    """

    caps: list[Interval]
    notices: list[int]
    outages: list[Interval]
    port_outages: list[PortOutage]
    schedule: GridSchedule
    vehicle_downtime: VehicleDowntime


def daily_profile_caps(profile_kw: Sequence[float], start_s: int, end_s: int) -> list[Interval]:
    """Fleet caps (station -1) of an hour-of-day profile over [start_s, end_s), one per run of equal hours a day.

    >>> [tuple(iv) for iv in daily_profile_caps([10.0] * 15 + [20.0] * 4 + [10.0] * 5, 0, 86_400)]
    [(-1, 0, 54000, 10.0), (-1, 54000, 68400, 20.0), (-1, 68400, 86400, 10.0)]
    """
    runs: list[tuple[int, int, float]] = []  # (first hour, end hour, kW) of each run of equal values
    for h, kw in enumerate(profile_kw):
        if runs and runs[-1][2] == kw:
            runs[-1] = (runs[-1][0], h + 1, float(kw))
        else:
            runs.append((h, h + 1, float(kw)))
    out = []
    for day in range(start_s // SECONDS_PER_DAY, -(-end_s // SECONDS_PER_DAY)):
        t0 = day * SECONDS_PER_DAY
        for h0, h1, kw in runs:
            a, b = max(start_s, t0 + h0 * SECONDS_PER_HOUR), min(end_s, t0 + h1 * SECONDS_PER_HOUR)
            if a < b:
                out.append(Interval(-1, a, b, kw))
    return out


def resolve_grid_events(scenario: Scenario, station_max_kw: F64, grid_limit_kw: float,
                        seed: int, start_s: int, end_s: int) -> GridEvents:
    """Demand-response caps, outages and vehicle maintenance of a scenario.

    Random failures are drawn from the streams "downtime" (stations), "port_downtime" (ports) and
    "vehicle_downtime" (vehicles), each only when its rule is on.

    Raises:
        ConfigError: an event names an unknown station or does not start and end on tick boundaries.
    """
    names = scenario.station_names
    tick = scenario.clock.tick_s
    events = scenario.demand_response.resolved() if scenario.demand_response else ()
    windows = scenario.downtime.resolved() if scenario.downtime else ()
    check_grid_events(events, windows, names, tick, tuple(st.ports for st in scenario.stations))
    caps, notices = [], []
    for e in events:
        s = -1 if e.station == FLEET else names.index(e.station)
        nominal = grid_limit_kw if s < 0 else float(station_max_kw[s])
        caps.append(Interval(s, e.start_s, e.end_s, e.cap_of(nominal)))
        notices.append(e.start_s - e.notice_s)
    outages = [Interval(names.index(o.station), o.start_s, o.end_s, float("nan")) for o in windows if o.ports is None]
    ports = [PortOutage(names.index(o.station), o.start_s, o.end_s, int(o.ports)) for o in windows
             if o.ports is not None]
    dt = scenario.downtime
    if dt is not None and dt.station_mtbf_days is not None:
        outages += random_outages(stream(seed, "downtime"), len(names), dt.station_mtbf_days * SECONDS_PER_DAY,
                                  dt.station_mttr_h * SECONDS_PER_HOUR, start_s, end_s, tick)
    if dt is not None and dt.port_mtbf_days is not None:
        ports += random_port_outages(stream(seed, "port_downtime"), [st.ports for st in scenario.stations],
                                     dt.port_mtbf_days * SECONDS_PER_DAY, dt.port_mttr_h * SECONDS_PER_HOUR,
                                     start_s, end_s, tick)
    vd = vehicle_downtime_schedule(
        stream(seed, "vehicle_downtime") if dt is not None and dt.vehicle_mtbf_days is not None else None,
        scenario.fleet.size, start_s, end_s, tick,
        None if dt is None or dt.vehicle_every_days is None else dt.vehicle_every_days * SECONDS_PER_DAY,
        0.0 if dt is None else dt.vehicle_service_h * SECONDS_PER_HOUR,
        None if dt is None or dt.vehicle_mtbf_days is None else dt.vehicle_mtbf_days * SECONDS_PER_DAY,
        SECONDS_PER_HOUR if dt is None else dt.vehicle_mttr_h * SECONDS_PER_HOUR,
    )
    if scenario.shifts is not None:  # off-shift stays use the maintenance mechanism (evfleet.fleet.shifts)
        vd = merge_downtime(vd, shift_downtime_schedule(scenario.shifts, scenario.fleet.size, start_s, end_s, tick))
    # the fleet's daily cap profile (policy.fleet_cap_profile_kw) is enforced, but is no demand-response event
    profile = daily_profile_caps(scenario.policy.fleet_cap_profile_kw, start_s, end_s)
    return GridEvents(caps, notices, outages, ports, grid_schedule(caps + profile, outages, len(names), ports), vd)
