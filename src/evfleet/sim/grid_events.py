"""Resolve a scenario's demand-response events and station downtime into the engine's intervals and schedule."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evfleet.charging.schedule import GridSchedule, Interval, grid_schedule, random_outages
from evfleet.config.grid_events import FLEET, check_grid_events
from evfleet.config.scenario import Scenario
from evfleet.rng import stream
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR


class GridEvents(NamedTuple):
    """What the engine enforces.

    Attributes:
        caps: demand-response caps (station index, -1 = fleet; absolute kW), in file order.
        notices: announcement time of each cap, sim s.
        outages: station outages (cap NaN), scheduled then random.
        schedule: the merged piecewise-constant schedule.
    """

    caps: list[Interval]
    notices: list[int]
    outages: list[Interval]
    schedule: GridSchedule


def resolve_grid_events(scenario: Scenario, station_max_kw: npt.NDArray[np.float64], grid_limit_kw: float,
                        seed: int, start_s: int, end_s: int) -> GridEvents:
    """Demand-response caps and outages of a scenario (random failures drawn from stream "downtime").

    Raises:
        ConfigError: an event names an unknown station or does not start and end on tick boundaries.
    """
    names = scenario.station_names
    tick = scenario.clock.tick_s
    events = scenario.demand_response.resolved() if scenario.demand_response else ()
    windows = scenario.downtime.resolved() if scenario.downtime else ()
    check_grid_events(events, windows, names, tick)
    caps, notices = [], []
    for e in events:
        s = -1 if e.station == FLEET else names.index(e.station)
        nominal = grid_limit_kw if s < 0 else float(station_max_kw[s])
        caps.append(Interval(s, e.start_s, e.end_s, e.cap_of(nominal)))
        notices.append(e.start_s - e.notice_s)
    outages = [Interval(names.index(o.station), o.start_s, o.end_s, float("nan")) for o in windows]
    dt = scenario.downtime
    if dt is not None and dt.station_mtbf_days is not None:
        outages += random_outages(stream(seed, "downtime"), len(names), dt.station_mtbf_days * SECONDS_PER_DAY,
                                  dt.station_mttr_h * SECONDS_PER_HOUR, start_s, end_s, tick)
    return GridEvents(caps, notices, outages, grid_schedule(caps, outages, len(names)))
