"""Power allocation of charging ports under station (site) and fleet-wide grid limits (pure functions).

The constraint structure is a two-level tree, the acnportal-style `A @ x <= b` with A = [site
membership; ones]: each plugged vehicle i belongs to one station s(i), and

    0 <= x_i <= r_i,     sum_{i in s} x_i <= L_s (each station),     sum_i x_i <= G (the grid).

`r_i` is what port i could deliver on its own: min(requested rate, port maximum, vehicle taper limit),
all grid side. Two sharing rules (`SharingRule`):

- PROPORTIONAL (default): at a station whose requests exceed its limit, every request is scaled by
  L_s / sum r; then, if the fleet total exceeds G, every allocation is scaled by G / total. Scaling by a
  factor <= 1 keeps the station limits, so the result is feasible; a binding limit is met exactly.
- FIFO: requests are served greedily in `priority` order (earliest plugged first), each getting
  min(r_i, station headroom, grid headroom).

Tolerance: allocations never exceed a limit by more than floating-point rounding (a few ulp); the
engine checks `GridConfig.tolerance_kw`.
"""

from __future__ import annotations

from enum import IntEnum

import numba as nb
import numpy as np

from evfleet.arrays import F64, I64
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR


class SharingRule(IntEnum):
    """How power is shared when a station or the grid limit binds."""

    PROPORTIONAL = 0
    FIFO = 1


SHARING_NAMES = {"proportional": SharingRule.PROPORTIONAL, "fifo": SharingRule.FIFO}


@nb.njit(cache=True)
def allocate_kw(request_kw: F64, station_of: I64, station_limit_kw: F64, grid_limit_kw: float, rule: int,
                priority: I64) -> F64:
    """Grid-side power of each plugged vehicle under station and grid limits.

    Args:
        request_kw: what each port could deliver alone (>= 0), kW, shape (k,).
        station_of: station index of each request, shape (k,).
        station_limit_kw: station limits, kW, shape (n_stations,).
        grid_limit_kw: fleet-wide limit, kW (inf for none).
        rule: SharingRule value.
        priority: FIFO order key of each request (smaller first; ties by position), shape (k,).

    Returns:
        Allocated power, kW, shape (k,).

    >>> import numpy as np
    >>> x = allocate_kw(np.array([50.0, 50.0, 50.0]), np.array([0, 0, 1]),
    ...                 np.array([60.0, 500.0]), np.inf, 0, np.arange(3))
    >>> x.tolist()
    [30.0, 30.0, 50.0]
    """
    k = request_kw.shape[0]
    out = np.zeros(k)
    allocate_into(request_kw, station_of, station_limit_kw, grid_limit_kw, rule, priority, k, out,
                  np.zeros(station_limit_kw.shape[0]), np.zeros(k, np.int64))
    return out


@nb.njit(cache=True)
def allocate_into(request_kw: F64, station_of: I64, station_limit_kw: F64, grid_limit_kw: float, rule: int,
                  priority: I64, k: int, out: F64, per_station: F64, order: I64) -> None:
    """`allocate_kw` over the first k entries of the arrays, written into `out[:k]`; allocates nothing.

    `per_station` (n_stations,) and `order` (>= k,) are scratch: the compiled engine calls this every tick.
    """
    m = station_limit_kw.shape[0]
    if rule == 0:
        for s in range(m):
            per_station[s] = 0.0
        for i in range(k):
            per_station[station_of[i]] += request_kw[i]
        total = 0.0
        for i in range(k):
            s = station_of[i]
            out[i] = request_kw[i] * (station_limit_kw[s] / per_station[s] if per_station[s] > station_limit_kw[s]
                                      else 1.0)
            total += out[i]
        if total > grid_limit_kw:
            g = grid_limit_kw / total
            for i in range(k):
                out[i] *= g
        return
    for j in range(k):  # stable insertion sort by priority (k is a few ports): ties keep their position
        order[j] = j
        p = j
        while p > 0 and priority[order[p - 1]] > priority[j]:
            order[p] = order[p - 1]
            p -= 1
        order[p] = j
    for s in range(m):
        per_station[s] = station_limit_kw[s]  # headroom
    grid = grid_limit_kw
    for j in range(k):
        i = order[j]
        s = station_of[i]
        x = min(request_kw[i], per_station[s], grid)
        if x < 0.0:
            x = 0.0
        out[i] = x
        per_station[s] -= x
        grid -= x


@nb.njit(cache=True)
def headroom_factor(hours: F64, factors: F64, t_s: float) -> float:
    """Station-limit multiplier of the daily grid-headroom profile at sim time `t_s` (1 if no profile).

    Args:
        hours: start hour of each profile interval (first 0, increasing, < 24), shape (p,).
        factors: multiplier of each interval, in (0, 1], shape (p,).
        t_s: sim time, s (midnight = multiple of 86 400).

    >>> import numpy as np
    >>> headroom_factor(np.array([0.0, 17.0, 21.0]), np.array([1.0, 0.5, 1.0]), 18 * 3600.0)
    0.5
    """
    p = hours.shape[0]
    if p == 0:
        return 1.0
    h = (t_s % SECONDS_PER_DAY) / SECONDS_PER_HOUR
    f = factors[0]
    for i in range(p):
        if h >= hours[i]:
            f = factors[i]
    return f
