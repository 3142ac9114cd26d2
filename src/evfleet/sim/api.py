"""The scheduler API (paper section "Scheduler"): the read-only SimView, vectorised Orders, Policy protocol.

At every decision time (every `clock.decision_interval_s`, paper: 1 h) a policy receives a `SimView` and
returns `Orders`: one instruction per vehicle, as parallel arrays (no per-vehicle Python objects):

| `kind`      | meaning                                                                                    |
|-------------|--------------------------------------------------------------------------------------------|
| `KEEP`      | no change to the vehicle's current plan                                                    |
| `SERVE`     | serve demand: stop charging / leave the queue and be available to the dispatcher; with     |
|             | `job >= 0`, take that waiting job now (the dispatcher then leaves the job alone)           |
| `CHARGE`    | charge at `station` (-1: the station already assigned, else the nearest by expected travel |
|             | time) at `rate_kw` (grid side; `inf` = the maximum) until `target_soc` (NaN = until told)  |
| `HOLD`      | the paper's "left to idle": stop charging / leave the queue, stay put, and do not take    |
|             | jobs until a later SERVE or CHARGE order                                                   |
| `DISCHARGE` | vehicle-to-grid: like CHARGE, but at a bidirectional station (`station_discharge_max_kw`  |
|             | > 0) power flows to the grid at `rate_kw` (grid side) until the SoC falls to `target_soc` |
|             | (the floor; required)                                                                      |

Rules the simulator enforces (a broken rule raises `SimulationError` naming the vehicle and the rule):

- Legs are never interrupted. A CHARGE order for a vehicle on a job (TO_PICKUP or WITH_PASSENGER) or
  repositioning (REPOSITIONING) is *deferred*: it is kept and executed at drop-off or arrival, never as a
  detour (`SimView.charge_pending`). SERVE or
  HOLD for a vehicle driving to a charger takes effect on arrival (it becomes IDLE at the station zone).
- A vehicle already charging that gets CHARGE at its own station keeps its port and only changes rate and
  target; another station means unplug and drive there.
- `job >= 0` must name a waiting (ARRIVED) job, the vehicle must be IDLE, WAITING or CHARGING, and no
  two vehicles may be ordered to the same job ("no two vehicles chase one job").
- Orders to vehicles in RECOVERY or RETIRED are ignored (they are out of service); this is not an error,
  so learned policies may emit a full action every step.
- `rate_kw >= 0` (0 = plugged in but drawing nothing), `target_soc` in [0, 1] or NaN, `station` in
  [-1, n_stations).

Later decisions override earlier ones, as in the paper. Between decisions the dispatcher
(`policy.dispatch`: "nearest-vehicle" or "batch") assigns waiting jobs to available IDLE vehicles every
tick, and charging ends by itself when a target is reached.

The driving loop (shared by `evfleet run` and the RL env; `evfleet.sim.engine.Simulator`)::

    sim = Simulator(scenario, context)          # no I/O; the recorder collects metrics in arrays
    policy.reset(sim.view, seed)
    while not sim.done:
        sim.apply_orders(policy.decide(sim.view))   # validated; raises SimulationError
        stats = sim.advance_until(sim.next_decision_s)   # numba kernel over many ticks -> StepStats

Zones in the view are *indices* into `SimView.zone_ids` (the traffic model's sorted zone ids), because
every array of the travel model is indexed that way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Generic, NamedTuple, Protocol, TypeVar, overload, runtime_checkable

import numba as nb
import numpy as np
import numpy.typing as npt

from evfleet.arrays import B8, F64, I8, I32, I64
from evfleet.errors import SimulationError

T = TypeVar("T")


class OrderKind(IntEnum):
    """Instruction kind of one vehicle's order (see the module docstring)."""

    KEEP = 0
    SERVE = 1
    CHARGE = 2
    HOLD = 3
    DISCHARGE = 4


class DispatchRule(IntEnum):
    """How waiting jobs are matched to available IDLE vehicles each tick."""

    #: Each waiting job, in release order, goes to the closest available vehicle by expected travel time
    #: (the paper's rule); ties go to the lower vehicle index.
    NEAREST_VEHICLE = 0
    #: Min-cost matching of all waiting jobs to all available vehicles (expected pickup time), pairs
    #: beyond `policy.max_pickup_s` excluded (rectangular linear sum assignment).
    BATCH = 1


DISPATCH_NAMES = {"nearest-vehicle": DispatchRule.NEAREST_VEHICLE, "batch": DispatchRule.BATCH}


@dataclass
class Orders:
    """Per-vehicle orders as parallel arrays, all of shape (n_vehicles,).

    Attributes:
        kind: OrderKind values, int8.
        job: job id to serve for SERVE (-1: leave it to the dispatcher), int64.
        station: station index for CHARGE (-1: already assigned station, else nearest), int64.
        rate_kw: requested grid-side charging power for CHARGE, kW (`inf`: the maximum possible).
        target_soc: stop charging at this SoC for CHARGE (NaN: until told), fraction.
        fleet_cap_kw: the fleet's own cap on its total charging power from now until an order sets another,
            kW (NaN: unchanged; inf: none). The lowest of it, `policy.fleet_cap_kw` and the site limit holds,
            shared out by `grid.sharing` like them (a policy that manages the fleet's peak).
    """

    kind: I8
    job: I64
    station: I64
    rate_kw: F64
    target_soc: F64
    fleet_cap_kw: float = np.nan

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles the orders cover."""
        return int(self.kind.shape[0])

    @classmethod
    def keep(cls, n_vehicles: int) -> Orders:
        """Orders that change nothing.

        >>> Orders.keep(3).kind.tolist()
        [0, 0, 0]
        """
        return cls(
            kind=np.zeros(n_vehicles, np.int8),
            job=np.full(n_vehicles, -1, np.int64),
            station=np.full(n_vehicles, -1, np.int64),
            rate_kw=np.full(n_vehicles, np.inf),
            target_soc=np.full(n_vehicles, np.nan),
        )

    @classmethod
    def from_charge_flags(
        cls,
        charge: npt.ArrayLike,
        rate_kw: npt.ArrayLike = np.inf,
        target_soc: npt.ArrayLike = np.nan,
        station: npt.ArrayLike = -1,
        otherwise: OrderKind = OrderKind.SERVE,
    ) -> Orders:
        """The RL-friendly form: CHARGE where `charge` is true, `otherwise` elsewhere.

        Args:
            charge: bool, shape (n_vehicles,).
            rate_kw: grid-side kW, scalar or (n_vehicles,).
            target_soc: fraction or NaN (until told), scalar or (n_vehicles,).
            station: station index or -1, scalar or (n_vehicles,).
            otherwise: kind for vehicles not told to charge (SERVE: stop charging and serve; KEEP).

        >>> o = Orders.from_charge_flags([True, False], rate_kw=[20.0, 0.0])
        >>> o.kind.tolist(), o.rate_kw.tolist()
        ([2, 1], [20.0, 0.0])
        """
        c = np.asarray(charge, dtype=np.bool_)
        n = c.shape[0]
        kind = np.where(c, np.int8(OrderKind.CHARGE), np.int8(otherwise)).astype(np.int8)
        return cls(
            kind=kind,
            job=np.full(n, -1, np.int64),
            station=np.broadcast_to(np.asarray(station, dtype=np.int64), (n,)).copy(),
            rate_kw=np.broadcast_to(np.asarray(rate_kw, dtype=np.float64), (n,)).copy(),
            target_soc=np.broadcast_to(np.asarray(target_soc, dtype=np.float64), (n,)).copy(),
        )

    def validate(self, n_vehicles: int, n_stations: int) -> None:
        """Check shapes and value ranges (the engine checks the rules that need the state).

        Raises:
            SimulationError: naming the first offending vehicle and the rule.
        """
        for name in ("kind", "job", "station", "rate_kw", "target_soc"):
            a = getattr(self, name)
            if not isinstance(a, np.ndarray) or a.shape != (n_vehicles,):
                shape = getattr(a, "shape", None)
                raise SimulationError(f"orders.{name} must be an array of shape ({n_vehicles},), got {shape}")
        if not (self.fleet_cap_kw >= 0.0 or np.isnan(self.fleet_cap_kw)):
            raise SimulationError(f"orders.fleet_cap_kw = {self.fleet_cap_kw!r} must be >= 0 kW (NaN: unchanged)")
        if _all_valid(
            np.asarray(self.kind, np.int64), np.asarray(self.job, np.int64), np.asarray(self.station, np.int64),
            np.asarray(self.rate_kw, np.float64), np.asarray(self.target_soc, np.float64), n_stations,
        ):
            return  # the common case, checked in compiled code; the messages below find the culprit
        bad = (self.kind < 0) | (self.kind > 4)
        if bad.any():
            v = int(np.flatnonzero(bad)[0])
            raise SimulationError(f"vehicle {v}: order kind {int(self.kind[v])} is not an OrderKind (0-4)")
        bad = (self.kind == OrderKind.DISCHARGE) & ~((self.target_soc >= 0.0) & (self.target_soc <= 1.0))
        if bad.any():
            v = int(np.flatnonzero(bad)[0])
            raise SimulationError(
                f"vehicle {v}: discharge target_soc = {float(self.target_soc[v])!r} must be a floor SoC in [0, 1]"
            )
        charge = (self.kind == OrderKind.CHARGE) | (self.kind == OrderKind.DISCHARGE)
        bad = charge & ((self.station < -1) | (self.station >= n_stations))
        if bad.any():
            v = int(np.flatnonzero(bad)[0])
            raise SimulationError(
                f"vehicle {v}: charge order names station {int(self.station[v])}, but stations are 0..{n_stations - 1}"
                " (or -1 for the nearest)"
            )
        bad = charge & ~(self.rate_kw >= 0.0)  # also catches NaN
        if bad.any():
            v = int(np.flatnonzero(bad)[0])
            raise SimulationError(
                f"vehicle {v}: charge rate_kw = {float(self.rate_kw[v])!r} must be >= 0 (inf for the maximum)"
            )
        t = self.target_soc
        bad = charge & ~np.isnan(t) & ((t < 0.0) | (t > 1.0))
        if bad.any():
            v = int(np.flatnonzero(bad)[0])
            raise SimulationError(
                f"vehicle {v}: charge target_soc = {float(t[v])!r} must be in [0, 1] (NaN: until told)"
            )
        serve = (self.kind == OrderKind.SERVE) & (self.job >= 0)
        if serve.any():
            jobs = self.job[serve]
            uniq, counts = np.unique(jobs, return_counts=True)
            if (counts > 1).any():
                j = int(uniq[np.flatnonzero(counts > 1)[0]])
                vs = np.flatnonzero(serve & (self.job == j)).tolist()
                raise SimulationError(f"vehicles {vs}: ordered to the same job {j}; no two vehicles chase one job")
        bad = (self.kind == OrderKind.SERVE) & (self.job < -1)
        if bad.any():
            v = int(np.flatnonzero(bad)[0])
            raise SimulationError(f"vehicle {v}: serve job = {int(self.job[v])} must be a job id or -1")


@nb.njit(cache=True)
def _all_valid(kind: I64, job: I64, station: I64,
               rate_kw: F64, target_soc: F64, n_stations: int) -> bool:
    """Whether orders pass every range rule of `Orders.validate` (no two serve orders share a job)."""
    n = kind.shape[0]
    k_jobs = 0
    for v in range(n):
        k = kind[v]
        if k < 0 or k > 4:
            return False
        if k == 4 and not (target_soc[v] >= 0.0 and target_soc[v] <= 1.0):
            return False
        if k == 2 or k == 4:
            if station[v] < -1 or station[v] >= n_stations or not rate_kw[v] >= 0.0:
                return False
            t = target_soc[v]
            if not np.isnan(t) and (t < 0.0 or t > 1.0):
                return False
        if k == 1:
            if job[v] < -1:
                return False
            if job[v] >= 0:
                k_jobs += 1
    if k_jobs > 1:
        jobs = np.empty(k_jobs, np.int64)
        i = 0
        for v in range(n):
            if kind[v] == 1 and job[v] >= 0:
                jobs[i] = job[v]
                i += 1
        jobs.sort()
        for i in range(1, k_jobs):
            if jobs[i] == jobs[i - 1]:
                return False
    return True


class NativePolicySpec(NamedTuple):
    """A threshold-type policy the engine can evaluate in compiled code (a fast path, identical orders).

    A policy whose `native_spec()` returns one lets `evfleet run` advance whole days per kernel call
    instead of returning to Python at every decision. The rules are those of
    `evfleet.policies.ThresholdPolicy` (kind 0), `UncontrolledPolicy` (kind 1),
    `evfleet.policies.v2g.EveningPeakV2GPolicy` (kind 2: the threshold rule, then its discharge rule) and
    `evfleet.policies.pricing.PriceAwarePolicy` (kind 3). For kinds 2 and 3 the engine computes the price
    ranks of every decision time (`price_rank`, from the stations' tariffs) and the kernel applies the rule.
    Kind 4 is a learned per-vehicle network (`evfleet.rl.policy.PPOPolicy`; `evfleet.sim.learned`): only
    `kind` and `network` matter then.

    Attributes:
        kind: 0 threshold, 1 uncontrolled, 2 vehicle-to-grid example, 3 price-aware, 4 learned network.
        low_soc: vehicles below this (in service, not already charging or deferred) get CHARGE (kind 3:
            unless the hour is dear).
        high_soc: target SoC of those orders (1.0 for uncontrolled).
        rate_kw: requested grid-side power, kW (inf: maximum).
        level_soc: uncontrolled only: IDLE vehicles below this also charge.
        window_start_h, window_end_h: daily window for new orders, hours (NaN: always).
        at_events: also apply the rule at vehicle events (`policy.event_decisions`): at a drop-off and at
            the end of a repositioning move, a vehicle the rule would send to charge departs to the nearest
            station at once instead of waiting for the next decision time.
        critical_soc: kind 3: charge regardless of price below this; charging vehicles at or above it
            are sent back to serve while their station's hour is dear.
        cheap_rank: kind 3: price rank at or below which an hour is cheap (IDLE vehicles fill up).
        dear_rank: kind 3: rank at or above which an hour is dear; kind 2: the peak.
        discharge_above: kind 2: IDLE vehicles above this SoC discharge in the peak.
        floor_soc: kind 2: the discharge stops at this SoC.
        discharge_kw: kind 2: requested export power, kW (grid side).
        network: kind 4: the actor's weights (`evfleet.sim.learned.pack_network`).
    """

    kind: int
    low_soc: float
    high_soc: float
    rate_kw: float
    level_soc: float
    window_start_h: float
    window_end_h: float
    at_events: bool = False
    critical_soc: float = float("nan")
    cheap_rank: float = float("nan")
    dear_rank: float = float("nan")
    discharge_above: float = float("nan")
    floor_soc: float = float("nan")
    discharge_kw: float = float("nan")
    network: F64 | None = None


def price_rank(hours: F64) -> F64:
    """Where the first hour's price lies between the cheapest (0) and the dearest (1) of `hours`.

    Args:
        hours: prices, shape (..., n_hours, n_stations): axis -2 is the hours, the first one is now.

    Returns:
        shape (..., n_stations); 0 where every hour has the same price.

    >>> price_rank(np.array([[0.2, 0.1], [0.4, 0.1], [0.1, 0.1]])).tolist()
    [0.3333333333333333, 0.0]
    """
    lo, hi = hours.min(axis=-2), hours.max(axis=-2)
    span = np.where(hi > lo, hi - lo, 1.0)
    return np.where(hi > lo, (hours[..., 0, :] - lo) / span, 0.0)


class WaitingJobs(NamedTuple):
    """Jobs released and not yet assigned (state ARRIVED), in release order.

    Attributes:
        job: job ids (global, 0-based in release order over the run), int64.
        release_s: release times, s, int64.
        pickup_zone, dropoff_zone: zone indices, int32.
        distance_km: recorded trip distance, km.
        fare: the trip's fare (revenue if completed).
        expires_s: time after which the job is REJECTED (release + patience), s, int64.
    """

    job: I64
    release_s: I64
    pickup_zone: I32
    dropoff_zone: I32
    distance_km: F64
    fare: F64
    expires_s: I64


class DemandResponseEvents(NamedTuple):
    """Demand-response events announced by now and not yet over, in start order.

    Attributes:
        station: station index of each cap (-1: the fleet-wide limit), int64.
        start_s, end_s: the event is in force over [start_s, end_s), s, int64.
        cap_kw: the cap in force then, kW (grid side).
        announced_s: when the event was announced (start - notice), s, int64.
    """

    station: I64
    start_s: I64
    end_s: I64
    cap_kw: F64
    announced_s: I64


class StepStats(NamedTuple):
    """What happened during one `advance_until` call (for rewards and progress).

    Attributes:
        t0_s, t1_s: the interval simulated, s.
        jobs_released, jobs_completed, jobs_rejected, jobs_failed: job counts in the interval.
        revenue: fares of jobs completed in the interval.
        capacity_loss_kwh: fleet capacity lost in the interval, kWh (sum over vehicles).
        energy_grid_kwh: grid-side charging energy in the interval, kWh.
        grid_peak_kw: highest tick-mean fleet grid power in the interval, kW.
        grid_excess_kwh: energy drawn above `delta_kw` (the grid limit, else the RL delta), kWh:
            sum over ticks of max(0, P_tick - delta) * tick_h.
        strandings: vehicles that reached 0 kWh in the interval.
    """

    t0_s: int
    t1_s: int
    jobs_released: int
    jobs_completed: int
    jobs_rejected: int
    jobs_failed: int
    revenue: float
    capacity_loss_kwh: float
    energy_grid_kwh: float
    grid_peak_kw: float
    grid_excess_kwh: float
    strandings: int


_VIEW_ARRAYS = (
    "status", "zone", "dest_zone", "depot", "soc", "soh", "energy_kwh", "capacity_kwh", "odometer_km",
    "busy_until_s", "job", "station", "charge_rate_kw", "charge_target_soc", "charge_pending", "discharging",
    "held",
    "power_kw", "station_zone", "station_ports", "station_port_max_kw", "station_max_kw", "station_limit_kw",
    "station_efficiency", "station_discharge_max_kw", "station_discharge_efficiency", "station_ports_busy",
    "station_queue_len", "station_power_kw", "station_down", "station_ports_down", "zone_ids",
)
_VIEW_STATIC = (
    "tick_s", "decision_interval_s", "horizon_s", "start_weekday", "n_vehicles", "n_stations", "n_zones",
    "capacity_nominal_kwh", "vehicle_max_charge_kw", "grid_limit_kw", "delta_kw",
)


class _Dynamic(Generic[T]):
    """A time-varying scalar of a SimView, read from its source at each access (`_ViewSource.view_dynamic`)."""

    def __init__(self, cast: Callable[[int | float], T]) -> None:
        self._cast = cast

    def __set_name__(self, owner: type, name: str) -> None:
        self._name = name

    @overload
    def __get__(self, view: None, owner: type) -> _Dynamic[T]: ...

    @overload
    def __get__(self, view: SimView, owner: type) -> T: ...

    def __get__(self, view: SimView | None, owner: type) -> _Dynamic[T] | T:
        if view is None:
            return self
        return self._cast(view._src.view_dynamic(self._name))


class SimView:
    """Read-only view of the simulator at a decision time (the policy's only window on it).

    Arrays are read-only numpy views of the live state: they are current whenever read, and must be
    copied by a policy that wants to keep a snapshot. Vehicle arrays have shape (n_vehicles,), station
    arrays shape (n_stations,). The engine builds one SimView per Simulator and reuses it.

    Attributes (time):
        t_s: current time, s since the scenario start (midnight, weekday `start_weekday`).
        tick_s, decision_interval_s, horizon_s: the clock, s.
        n_vehicles, n_stations, n_zones: sizes.
        start_weekday: weekday of t = 0 (0 = Monday).
        time_bucket: traffic-model time bucket of t_s.

    Attributes (vehicles):
        status: VehicleStatus values, int64.
        zone: zone index where the vehicle is (the origin of its current leg while driving), int64.
        dest_zone: zone index where its current leg ends (= zone when not driving), int64.
        depot: depot zone index, int64.
        soc: state of charge, fraction of current capacity.
        soh: state of health, fraction of nameplate capacity.
        energy_kwh, capacity_kwh: stored energy and current capacity, kWh (soc is energy / capacity;
            batteries are advanced at decision times, so both are current when a policy decides).
        odometer_km: distance driven since t = 0, km.
        busy_until_s: end of the current leg, charging-to-target estimate or recovery, s (for an IDLE
            vehicle: when it became idle).
        job: job being served (-1 none), int64.
        station: station heading to, queued at or plugged into (-1 none), int64.
        charge_rate_kw: requested grid-side charging power of the active or pending charge order, kW.
        charge_target_soc: target SoC of that order (NaN: until told).
        charge_pending: a charge order deferred until drop-off, bool.
        discharging: the vehicle's charge order is a DISCHARGE (vehicle-to-grid), bool.
        held: the vehicle is held by a HOLD order (not dispatched), bool.
        power_kw: grid-side power the vehicle draws now, kW (negative while discharging to the grid).
        capacity_nominal_kwh: nameplate capacity, kWh (scalar).
        vehicle_max_charge_kw: battery-side maximum charging power of the vehicle, kW (scalar).

    Attributes (stations and grid):
        station_zone: zone index, int64.
        station_ports: number of ports, int64.
        station_port_max_kw: port maximum (grid side), kW.
        station_max_kw: nominal station limit, kW.
        station_limit_kw: station limit now (nominal times the grid-headroom factor, capped by a
            demand-response event in force, 0 while the station is down), kW.
        station_down: the station is down now (an outage: no power, takes no vehicle), int64 0/1.
        station_ports_down: ports down now (port outages; the highest-numbered ports), int64.
        station_efficiency: grid-to-battery efficiency.
        station_discharge_max_kw: vehicle-to-grid export limit of one port, kW (0: charge-only ports).
        station_discharge_efficiency: battery-to-grid efficiency of a discharge.
        station_ports_busy: occupied ports, int64.
        station_queue_len: vehicles waiting, int64.
        station_power_kw: grid power drawn now, kW.
        grid_limit_kw: nominal fleet-wide limit, kW (inf if none): the site limit `grid.limit_kw` or the fleet's
            own cap `policy.fleet_cap_kw`, the lower.
        grid_limit_now_kw: fleet-wide limit in force now (the nominal one capped by a demand-response event), kW.
        delta_kw: the grid-stress threshold of the indicators (grid limit, else `rl.reward_delta_kw`), kW.
        grid_power_kw: fleet grid power now, kW.

    Attributes (travel and demand):
        zone_ids: zone id of each zone index, int32.
        n_waiting: number of waiting (ARRIVED) jobs.
        jobs_completed, jobs_rejected, jobs_failed, revenue, strandings: running totals.
    """

    __slots__ = ("_src", *_VIEW_ARRAYS, *_VIEW_STATIC)

    status: I64
    zone: I64
    dest_zone: I64
    depot: I64
    soc: F64
    soh: F64
    energy_kwh: F64
    capacity_kwh: F64
    odometer_km: F64
    busy_until_s: F64
    job: I64
    station: I64
    charge_rate_kw: F64
    charge_target_soc: F64
    charge_pending: B8
    discharging: B8
    held: B8
    power_kw: F64
    station_zone: I64
    station_ports: I64
    station_port_max_kw: F64
    station_max_kw: F64
    station_limit_kw: F64
    station_efficiency: F64
    station_discharge_max_kw: F64
    station_discharge_efficiency: F64
    station_ports_busy: I64
    station_queue_len: I64
    station_power_kw: F64
    station_down: I64
    station_ports_down: I64
    zone_ids: I32
    tick_s: int
    decision_interval_s: int
    horizon_s: int
    start_weekday: int
    _src: _ViewSource
    n_vehicles: int
    n_stations: int
    n_zones: int
    capacity_nominal_kwh: float
    vehicle_max_charge_kw: float
    grid_limit_kw: float
    delta_kw: float

    def __init__(self, src: _ViewSource) -> None:
        object.__setattr__(self, "_src", src)
        arrays = src.view_arrays()
        for name in _VIEW_ARRAYS:
            a = arrays[name].view()
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        scalars = src.view_scalars()
        for name in _VIEW_STATIC:
            object.__setattr__(self, name, scalars[name])

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"SimView is read-only (tried to set {name!r})")

    # the time-varying scalars (see the class docstring)
    t_s = _Dynamic(int)
    time_bucket = _Dynamic(int)
    grid_power_kw = _Dynamic(float)
    grid_limit_now_kw = _Dynamic(float)
    n_waiting = _Dynamic(int)
    jobs_completed = _Dynamic(int)
    jobs_rejected = _Dynamic(int)
    jobs_failed = _Dynamic(int)
    revenue = _Dynamic(float)
    strandings = _Dynamic(int)

    def demand_response(self) -> DemandResponseEvents:
        """Demand-response events announced by now and not yet over (current and coming caps)."""
        return self._src.view_demand_response()

    def energy_price_per_kwh(self, t_s: npt.ArrayLike | None = None) -> F64:
        """Import energy price of each station's tariff at sim time(s) t_s (default now), per kWh.

        Shape (n_stations,) for a scalar time, (k, n_stations) for k times; zeros without a tariff.
        """
        return self._src.view_energy_price(self.t_s if t_s is None else t_s)

    def waiting_jobs(self) -> WaitingJobs:
        """The waiting (ARRIVED) jobs, in release order (a fresh copy)."""
        return self._src.view_waiting_jobs()

    def expected_duration_s(self, bucket: int | None = None) -> F64:
        """Expected travel time between zone indices, s, shape (n_zones, n_zones) (default: current bucket)."""
        return self._src.view_expected_duration_s(bucket)

    def nearest_station(self, zone: npt.ArrayLike | None = None) -> I64:
        """Nearest station (expected travel time, current bucket) of zone indices (default: vehicle zones)."""
        return self._src.view_nearest_station(zone)


class _ViewSource(Protocol):
    """What a SimView reads from (implemented by `evfleet.sim.engine.Simulator`)."""

    def view_arrays(self) -> dict[str, npt.NDArray[np.generic]]: ...

    def view_scalars(self) -> dict[str, int | float]: ...

    def view_dynamic(self, name: str) -> int | float: ...

    def view_waiting_jobs(self) -> WaitingJobs: ...

    def view_expected_duration_s(self, bucket: int | None) -> F64: ...

    def view_nearest_station(self, zone: npt.ArrayLike | None) -> I64: ...

    def view_demand_response(self) -> DemandResponseEvents: ...

    def view_energy_price(self, t_s: npt.ArrayLike) -> F64: ...


@runtime_checkable
class Policy(Protocol):
    """A charging (and optionally dispatching) policy: reads a SimView, returns Orders.

    Policies are found by name through `evfleet.policies.make_policy` ("eighty-twenty", "threshold",
    "uncontrolled", "module:Class", or a registered prefix such as "ppo:PATH.zip").
    """

    name: str

    def reset(self, view: SimView, seed: int) -> None:
        """Called once before the first decision of a run or episode (seed: the run's policy stream)."""
        ...

    def decide(self, view: SimView) -> Orders:
        """Orders for every vehicle at the current decision time."""
        ...


#: What a policy remembers between decisions (forecasts, its last plan), as named plain arrays; the
#: checkpoint stores it (`.npz`, no pickles), so a resumed run decides as the uninterrupted one would.
PolicyState = dict[str, npt.NDArray[np.generic]]


def policy_state(policy: Policy) -> PolicyState:
    """`policy.state_dict()`; {} for a policy without one (it declares itself stateless that way).

    A policy that remembers anything between decisions implements `state_dict() -> PolicyState` and
    `load_state_dict(state)`, called after `reset` on resume; the built-in ones all do.

    >>> class Memo:
    ...     def state_dict(self): return {"n": np.array(3)}
    >>> int(policy_state(Memo())["n"]), policy_state(object())
    (3, {})
    """
    fn = getattr(policy, "state_dict", None)
    return dict(fn()) if callable(fn) else {}


def load_policy_state(policy: Policy, state: PolicyState) -> None:
    """Give a policy, just `reset`, the state `policy_state` saved (nothing to do for a stateless one).

    Raises:
        SimulationError: the checkpoint holds state but the policy has no `load_state_dict`.
    """
    fn = getattr(policy, "load_state_dict", None)
    if callable(fn):
        fn(state)
    elif state:
        raise SimulationError(f"policy {getattr(policy, 'name', policy)!r} has state to restore but no "
                              "load_state_dict(state)")
