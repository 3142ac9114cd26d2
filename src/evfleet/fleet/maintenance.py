"""Vehicle maintenance downtime: the schedule of periodic services and seeded random breakdowns.

Each row asks one vehicle to go out of service for a duration from a time on (a tick boundary); the
engine marks the vehicle due then, and the vehicle enters MAINTENANCE when it next becomes free (after
its leg and its job). The odometer rule is not scheduled: the engine checks it (`VF_MAINT_NEXT_KM`).
Rows are in (time, vehicle) order, periodic rows before random ones at equal keys.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from evfleet.arrays import F64, I64

#: Reason codes of a maintenance (the event log's `a` column of MAINTENANCE events).
REASON_PERIODIC, REASON_ODOMETER, REASON_RANDOM = 0, 1, 2
#: Reason code of an off-shift request ([shifts], `evfleet.fleet.shifts`): the row's end is absolute.
REASON_SHIFT = 3


class VehicleDowntime(NamedTuple):
    """Maintenance requests in time order, shape (k,) each.

    Attributes:
        t_s: time the vehicle becomes due, sim s (a tick boundary).
        vehicle: vehicle index.
        dur_s: time out of service, s.
        reason: REASON_PERIODIC or REASON_RANDOM.
    """

    t_s: I64
    vehicle: I64
    dur_s: F64
    reason: I64


def _ceil_tick(t: float, tick_s: int) -> int:
    return int(np.ceil(t / tick_s)) * tick_s


def vehicle_downtime_schedule(gen: np.random.Generator | None, n_vehicles: int, start_s: int, end_s: int,
                              tick_s: int, every_s: float | None, service_s: float, mtbf_s: float | None,
                              mttr_s: float) -> VehicleDowntime:
    """Periodic services and random breakdowns of every vehicle over [start_s, end_s).

    Periodic: vehicle v (of n) is first due at start + (v + 1) / n x every_s, then every `every_s`
    (rounded up to a tick), for `service_s`. Random (from `gen`, vehicle by vehicle in index order): up
    times are exponential with mean `mtbf_s` counted from the end of the previous repair, repairs
    exponential with mean `mttr_s` (whole seconds, at least one); the due time is rounded up to a tick.

    Args:
        gen: the run's "vehicle_downtime" stream (None when `mtbf_s` is None).
        n_vehicles: fleet size.
        start_s: start of the run, sim s.
        end_s: end of the run, sim s.
        tick_s: tick length, s.
        every_s: period of the periodic services, s (None: none).
        service_s: duration of a periodic service, s.
        mtbf_s: mean up time between random breakdowns, s (None: none).
        mttr_s: mean repair time, s.

    >>> d = vehicle_downtime_schedule(None, 2, 0, 10 * 86_400, 60, 4 * 86_400.0, 3600.0, None, 1.0)
    >>> d.t_s.tolist(), d.vehicle.tolist()
    ([172800, 345600, 518400, 691200], [0, 1, 0, 1])
    """
    rows: list[tuple[int, int, int, float, int]] = []
    if every_s is not None:
        for v in range(n_vehicles):
            k = 0
            while True:
                t = _ceil_tick(start_s + (v + 1) / n_vehicles * every_s + k * every_s, tick_s)
                if t >= end_s:
                    break
                rows.append((t, v, 0, float(service_s), REASON_PERIODIC))
                k += 1
    if mtbf_s is not None:
        assert gen is not None
        for v in range(n_vehicles):
            t_up = float(start_s)
            while True:
                t_up += gen.exponential(mtbf_s)
                a = _ceil_tick(t_up, tick_s)
                if a >= end_s:
                    break
                d = max(1.0, float(np.ceil(gen.exponential(mttr_s))))
                rows.append((a, v, 1, d, REASON_RANDOM))
                t_up = a + d
    rows.sort()
    return VehicleDowntime(
        t_s=np.array([r[0] for r in rows], dtype=np.int64), vehicle=np.array([r[1] for r in rows], dtype=np.int64),
        dur_s=np.array([r[3] for r in rows], dtype=np.float64), reason=np.array([r[4] for r in rows], dtype=np.int64),
    )
