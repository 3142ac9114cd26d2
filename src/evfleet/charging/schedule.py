"""Time-varying station availability: demand-response caps and outages as one piecewise-constant schedule.

`grid_schedule` merges demand-response events (a cap on a station or on the fleet-wide limit) and
station outages (scheduled windows and seeded random failures) into change points `t_s` and the state
in force from each one until the next: a cap per station and for the fleet (inf: none), whether each
station is down and how many of its ports are down (port outages; overlapping ones add up). Overlapping
events take the lowest cap. The engine reads it at every tick boundary
(`schedule_index`); a down station delivers no power and takes no vehicle.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numba as nb
import numpy as np

from evfleet.arrays import F64, I64


class GridSchedule(NamedTuple):
    """Piecewise-constant caps and outages.

    Attributes:
        t_s: change points, sim s, increasing, shape (k,).
        station_cap_kw: cap of each station from each change point, kW (inf: none), shape (k, m).
        fleet_cap_kw: cap of the fleet-wide limit, kW (inf: none), shape (k,).
        down: station down (1) or up (0) from each change point, shape (k, m), int64.
        ports_down: ports down at each station from each change point (port outages), shape (k, m), int64.
    """

    t_s: I64
    station_cap_kw: F64
    fleet_cap_kw: F64
    down: I64
    ports_down: I64


class Interval(NamedTuple):
    """[start_s, end_s) of one station (-1: the fleet) with a cap (kW) or an outage (cap NaN)."""

    station: int
    start_s: int
    end_s: int
    cap_kw: float


class PortOutage(NamedTuple):
    """[start_s, end_s) during which `ports` ports of a station are down."""

    station: int
    start_s: int
    end_s: int
    ports: int


def grid_schedule(caps: Sequence[Interval], outages: Sequence[Interval], n_stations: int,
                  port_outages: Sequence[PortOutage] = ()) -> GridSchedule:
    """Merge caps, station outages and port outages into a schedule.

    >>> g = grid_schedule([Interval(0, 60, 180, 20.0)], [Interval(1, 120, 240, float("nan"))], 2,
    ...                   [PortOutage(0, 0, 120, 1), PortOutage(0, 60, 120, 2)])
    >>> g.t_s.tolist(), g.station_cap_kw[:, 0].tolist(), g.down[:, 1].tolist(), g.ports_down[:, 0].tolist()
    ([0, 60, 120, 180, 240], [inf, 20.0, 20.0, inf, inf], [0, 0, 1, 1, 0], [1, 3, 0, 0, 0])
    """
    spans = [(iv.start_s, iv.end_s) for iv in (*caps, *outages)] + [(po.start_s, po.end_s) for po in port_outages]
    pts = sorted({x for span in spans for x in span})
    k = len(pts)
    t = np.asarray(pts, dtype=np.int64)
    sc = np.full((k, n_stations), np.inf)
    fc = np.full(k, np.inf)
    down = np.zeros((k, n_stations), np.int64)
    for iv in caps:
        a, b = np.searchsorted(t, iv.start_s), np.searchsorted(t, iv.end_s)
        if iv.station < 0:
            fc[a:b] = np.minimum(fc[a:b], iv.cap_kw)
        else:
            sc[a:b, iv.station] = np.minimum(sc[a:b, iv.station], iv.cap_kw)
    for iv in outages:
        a, b = np.searchsorted(t, iv.start_s), np.searchsorted(t, iv.end_s)
        down[a:b, iv.station] = 1
    pd = np.zeros((k, n_stations), np.int64)
    for po in port_outages:
        a, b = np.searchsorted(t, po.start_s), np.searchsorted(t, po.end_s)
        pd[a:b, po.station] += po.ports
    return GridSchedule(t, sc, fc, down, pd)


def random_outages(gen: np.random.Generator, n_stations: int, mtbf_s: float, mttr_s: float, start_s: int,
                   end_s: int, tick_s: int) -> list[Interval]:
    """Random failures of each station: exponential up times (mean mtbf) and repairs (mean mttr), on ticks.

    Station by station, in order, from one seeded generator; a failure starts at the first tick boundary
    at or after its drawn time and lasts at least one tick.

    >>> iv = random_outages(np.random.default_rng(0), 2, 86_400.0, 3600.0, 0, 30 * 86_400, 60)
    >>> all(o.start_s % 60 == 0 and o.end_s > o.start_s for o in iv)
    True
    """
    out = []
    for s in range(n_stations):
        t = float(start_s)
        while True:
            t += gen.exponential(mtbf_s)
            a = int(np.ceil(t / tick_s)) * tick_s
            if a >= end_s:
                break
            b = a + max(tick_s, int(np.ceil(gen.exponential(mttr_s) / tick_s)) * tick_s)
            out.append(Interval(s, a, min(b, end_s), float("nan")))
            t = float(b)
    return out


def random_port_outages(gen: np.random.Generator, n_ports: Sequence[int], mtbf_s: float, mttr_s: float,
                        start_s: int, end_s: int, tick_s: int) -> list[PortOutage]:
    """Random failures of every port (one port each), drawn port by port as `random_outages` draws stations.

    >>> po = random_port_outages(np.random.default_rng(0), [2, 1], 86_400.0, 3600.0, 0, 10 * 86_400, 60)
    >>> sorted({o.station for o in po}), all(o.ports == 1 for o in po)
    ([0, 1], True)
    """
    out = []
    for s, k in enumerate(n_ports):
        for _ in range(int(k)):
            out += [PortOutage(s, iv.start_s, iv.end_s, 1)
                    for iv in random_outages(gen, 1, mtbf_s, mttr_s, start_s, end_s, tick_s)]
    return out


@nb.njit(cache=True)
def schedule_index(t_s: I64, t: float) -> int:
    """Index of the schedule row in force at time t (-1 before the first change point)."""
    return int(np.searchsorted(t_s, t, side="right")) - 1
