"""The compiled engine: numba kernels that advance the fleet tick by tick between decision times.

Rules (the plain-Python reference engine in tests/sim implements the same ones; both must produce the
same event sequence):

At every tick boundary t0 (the state is "prepared" for t0 at the end of the previous tick): jobs with
release <= t0 are visible (ARRIVED); ARRIVED jobs with t0 - release > patience are REJECTED; station
limits are nominal x the grid-headroom factor at t0. A decision time applies the policy's orders first
(`apply_orders`, in vehicle index order). Then the tick [t0, t0 + tick):

1. dispatch waiting jobs to available vehicles (IDLE, not held): nearest-vehicle (jobs in release order,
   each to the closest vehicle by expected travel time at t0, ties to the lower index, bounded by
   `max_pickup_s`) or batch (min-cost assignment); departures sample their leg now, in job order;
2. allocate charging power to every plugged vehicle (`evfleet.charging.allocate_kw`; request =
   min(rate, port max, taper limit / efficiency), shared under the station and grid limits);
3. process vehicle events in (time, vehicle index) order at their true times: a leg ends (pickup,
   drop-off, arrival at a station), a battery runs empty (stranding), charging reaches its target or
   full, a recovery ends. A vehicle that plugs in mid-tick (a free port on arrival, or the head of the
   queue when a port frees) gets min(its request, station headroom, grid headroom) at that instant, so
   limits hold at every instant; power freed mid-tick is redistributed at the next tick;
4. charging batteries are advanced to the tick end (the battery's exact CC-CV `charge_energy` at the
   allocated power), and the tick is recorded.

Legs are never interrupted. A leg's time and distance are sampled from the traffic model at departure
(a passenger trip uses the trip's recorded duration and distance when both are positive and finite);
energy = distance x consumption, spread uniformly over the leg. Batteries of driving and parked
vehicles are advanced lazily (at their events, before any change of their state, at every whole hour
and at the end of each `advance` call, i.e. at decision times): one discharge segment per leg, or per
part of a leg between such times, in chronological order with its true duration (battery spec 3.2).
A vehicle whose energy would run out mid-leg strands when it reaches 0 kWh (time interpolated along the
leg): its job FAILS, it is in RECOVERY for `recovery_s`, then reappears IDLE at its depot, refilled to
full (one charge segment at the vehicle's maximum power, counted as recovery energy, not grid energy).
An event exactly at a tick boundary belongs to the tick starting there (after that tick's dispatch).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt

from evfleet.battery.kernel import apply_segment, charge_energy, drive_energy_kwh, idle, max_charge_kw, temperature_c
from evfleet.battery.state import BatteryParams, BatteryState
from evfleet.charging.power import allocate_kw, headroom_factor
from evfleet.charging.stations import (
    SF_EFF,
    SF_ENERGY,
    SF_LIMIT,
    SF_MAX,
    SF_PORTMAX,
    SF_POWER,
    SF_USED,
    SI_BUSY,
    SI_PORTS,
    SI_QLEN,
    SI_ZONE,
)
from evfleet.fleet.state import (
    VB_ACTIVE,
    VB_HELD,
    VB_PENDING,
    VB_STRAND,
    VF_BUSY,
    VF_CHARGED,
    VF_CHARGED_GRID,
    VF_CHE,
    VF_CHH,
    VF_CURSOR,
    VF_DEADHEAD,
    VF_EVENT,
    VF_KM,
    VF_KWH,
    VF_ODO,
    VF_POWER,
    VF_RATE,
    VF_REVENUE,
    VF_S_ARRIVE,
    VF_S_GRID0,
    VF_S_KWH0,
    VF_S_SOC0,
    VF_S_START,
    VF_SOC,
    VF_SOH,
    VF_T0,
    VF_T1,
    VF_TARGET,
    VI_DEPOT,
    VI_DEST,
    VI_ILIST,
    VI_IPOS,
    VI_JOB,
    VI_PLUGSEQ,
    VI_PORT,
    VI_PSTATION,
    VI_ROUTE,
    VI_STATION,
    VI_STATUS,
    VI_TRIPS,
    VI_ZONE,
)
from evfleet.sim.dispatch import FORBIDDEN_COST, linear_sum_assignment, nearest_vehicle
from evfleet.traffic.kernel import TravelKernel, sample_travel, time_bucket


def _drop_stale_cache() -> None:
    """Drop this module's numba cache when a module it compiles in changed since the cache was written.

    Numba keys its on-disk cache on this file alone, but these kernels inline compiled code of other
    modules (battery, traffic, charging, fleet layout); in a development checkout a change there would
    otherwise leave a stale (or, after a layout change, crashing) cache.
    """
    import hashlib
    from pathlib import Path

    if getattr(nb.config, "CACHE_DIR", ""):
        return  # a user-chosen cache layout: leave it alone
    here = Path(__file__).resolve()
    pkg = here.parents[1]
    deps = ("battery/kernel.py", "battery/state.py", "traffic/kernel.py", "charging/power.py",
            "charging/stations.py", "fleet/state.py", "sim/dispatch.py", "rng.py")
    digest = hashlib.sha256()
    for rel in deps:
        try:
            digest.update((pkg / rel).read_bytes())
        except OSError:
            digest.update(rel.encode())
    cache = here.parent / "__pycache__"
    stamp = cache / "kernel.deps-sha256"
    try:
        if stamp.read_text() == digest.hexdigest():
            return
    except OSError:
        pass
    try:
        for f in cache.glob("kernel.*.nb[ic]"):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest.hexdigest())
    except OSError:
        pass  # read-only install: the cache cannot be stale there


_drop_stale_cache()

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
B8 = npt.NDArray[np.bool_]
U64 = npt.NDArray[np.uint64]

# Vehicle statuses (evfleet.fleet.VehicleStatus) and job states (evfleet.demand.JobState) as literals for
# the compiled code; tests/sim checks that they match the enums.
IDLE, TO_PICKUP, WITH_PASSENGER, TO_CHARGER, WAITING, CHARGING, RECOVERY, RETIRED = 0, 1, 2, 3, 4, 5, 6, 7
J_ARRIVED, J_ASSIGNED, J_IN_PROGRESS, J_COMPLETE, J_REJECTED, J_FAILED = 0, 1, 2, 3, 4, 5
K_KEEP, K_SERVE, K_CHARGE, K_HOLD = 0, 1, 2, 3

# Event kinds of the event log (evfleet.sim.events.EventKind).
EV_DISPATCH, EV_PICKUP, EV_DROPOFF, EV_TO_CHARGER, EV_QUEUE, EV_PLUG = 1, 2, 3, 4, 5, 6
EV_UNPLUG, EV_FULL, EV_STRAND, EV_RECOVERED, EV_REJECT, EV_RETIRE, EV_IDLE_AT_STATION = 7, 8, 9, 10, 11, 12, 13

# Job blocks: ji int64 rows, jf float64 rows (index = global job id of the run, release order).
JI_RELEASE, JI_PU, JI_DO, JI_STATE, JI_VEHICLE = 0, 1, 2, 3, 4
N_JI = 5
JF_DIST, JF_DUR, JF_FARE, JF_PICKUP, JF_DROPOFF, JF_NEED_KWH = 0, 1, 2, 3, 4, 5
N_JF = 6

# Engine parameters (ep, float64).
EP_TICK, EP_TSINT, EP_PATIENCE, EP_RECOVERY, EP_GRID_LIMIT, EP_DELTA, EP_SHARING, EP_DISPATCH = 0, 1, 2, 3, 4, 5, 6, 7
EP_MAXPICKUP, EP_WEEKDAY, EP_RETIRE, EP_REC_EVENTS, EP_RECORD, EP_HISTBIN, EP_TOL = 8, 9, 10, 11, 12, 13, 14
N_EP = 16

# Native (compiled) threshold policies (pol, float64): the same rules as evfleet.policies.baseline.
POL_ON, POL_KIND, POL_LOW, POL_HIGH, POL_RATE, POL_LEVEL, POL_WSTART, POL_WEND, POL_INTERVAL, POL_START = range(10)
N_POL = 12
POLICY_THRESHOLD, POLICY_UNCONTROLLED = 0, 1

# Integer counters (ctr) and float accumulators (acc).
C_T, C_RELEASED, C_HEAD, C_LOADED, C_COMPLETED, C_REJECTED, C_FAILED, C_STRANDINGS = 0, 1, 2, 3, 4, 5, 6, 7
C_RETIRED, C_NEV, C_NSESS, C_NSTRAND, C_NTS, C_NDAILY, C_PLUGSEQ, C_ABOVE_TICKS = 8, 9, 10, 11, 12, 13, 14, 15
C_LOADED_UNTIL, C_TICKS, C_TS_TICKS, C_HEAP, C_LAST_DECISION, C_NIDLE = 16, 17, 18, 19, 20, 21
N_CTR = 24
A_REVENUE, A_GRID_KWH, A_BATT_KWH, A_DIST_KM, A_DEADHEAD_KM, A_PEAK_KW, A_STEP_PEAK_KW = 0, 1, 2, 3, 4, 5, 6
A_EXCESS_KWH, A_RECOVERY_KWH, A_CAP_LOSS_KWH, A_TS_GRID_KWH, A_TS_PEAK_KW, A_GRID_USED_KW = 7, 8, 9, 10, 11, 12
A_MAX_STATION_EXCESS_KW, A_MAX_GRID_EXCESS_KW = 13, 14
N_ACC = 16

# Recorder buffer layouts (float64 rows).
EV_COLS = 5  # t_s, vehicle, kind, a (job or station), soc after the event
SE_COLS = 9  # vehicle, station, arrive_s, start_s, end_s, energy_battery_kwh, energy_grid_kwh, soc_start, soc_end
SD_COLS = 5  # vehicle, time_s, zone, job, status
TS_FIXED = 16  # time_s, grid_kw, grid_kw_peak, 8 status counts, jobs_waiting, completed_cum, revenue_cum,
# soh_median, spare; then one mean-kW column per station
DY_COLS = 11  # day, vehicle, soh, soc, odometer_km, charged_kwh_cum, trips_cum, revenue_cum, status, retired, zone

#: SoC within this of a target counts as reached (avoids endless sub-second top-ups from rounding).
SOC_EPS = 1e-9

#: Return codes of `advance`.
DONE, NEED_FLUSH, NEED_GROW = 0, 1, 2


# ----------------------------------------------------------------------------------------------------
# small helpers


@nb.njit(cache=True)
def _log(ep: F64, ev: F64, ctr: I64, t: float, v: int, kind: int, a: int, x: float) -> None:
    if ep[EP_REC_EVENTS] == 0.0:
        return
    i = ctr[C_NEV]
    ev[i, 0] = t
    ev[i, 1] = v
    ev[i, 2] = kind
    ev[i, 3] = a
    ev[i, 4] = x
    ctr[C_NEV] = i + 1


@nb.njit(cache=True)
def _heap_push(ht: F64, hv: I64, ctr: I64, t: float, v: int) -> None:
    i = ctr[C_HEAP]
    ctr[C_HEAP] = i + 1
    ht[i] = t
    hv[i] = v
    while i > 0:
        p = (i - 1) // 2
        if ht[p] < ht[i] or (ht[p] == ht[i] and hv[p] < hv[i]):
            break
        ht[p], ht[i] = ht[i], ht[p]
        hv[p], hv[i] = hv[i], hv[p]
        i = p


@nb.njit(cache=True)
def _heap_pop(ht: F64, hv: I64, ctr: I64) -> tuple[float, int]:
    t = ht[0]
    v = hv[0]
    n = ctr[C_HEAP] - 1
    ctr[C_HEAP] = n
    ht[0] = ht[n]
    hv[0] = hv[n]
    i = 0
    while True:
        a = 2 * i + 1
        if a >= n:
            break
        b = a + 1
        c = a
        if b < n and (ht[b] < ht[a] or (ht[b] == ht[a] and hv[b] < hv[a])):
            c = b
        if ht[i] < ht[c] or (ht[i] == ht[c] and hv[i] < hv[c]):
            break
        ht[c], ht[i] = ht[i], ht[c]
        hv[c], hv[i] = hv[i], hv[c]
        i = c
    return t, v


@nb.njit(cache=True)
def _sync(vf: F64, bp: BatteryParams, bs: BatteryState, v: int) -> None:
    q = bs.capacity_kwh[v]
    vf[VF_SOC, v] = bs.energy_kwh[v] / q if q > 0.0 else 0.0
    vf[VF_SOH, v] = q / bp.capacity_nom_kwh


@nb.njit(cache=True)
def _target(vf: F64, v: int) -> float:
    t = vf[VF_TARGET, v]
    return 1.0 if np.isnan(t) else t


@nb.njit(cache=True)
def _request_kw(vi: I64, vf: F64, sf: F64, bp: BatteryParams, v: int) -> float:
    """Grid-side power vehicle v's port could deliver alone: min(rate, port max, taper / efficiency)."""
    if vf[VF_SOC, v] >= _target(vf, v) - SOC_EPS:
        return 0.0
    s = vi[VI_STATION, v]
    r = min(vf[VF_RATE, v], sf[SF_PORTMAX, s])
    return max(0.0, min(r, max_charge_kw(bp, vf[VF_SOC, v]) / sf[SF_EFF, s]))


# ----------------------------------------------------------------------------------------------------
# battery advance


@nb.njit(cache=True)
def _advance_to(vi: I64, vf: F64, sf: F64, acc: F64, bp: BatteryParams, bs: BatteryState, v: int,
                t: float) -> None:
    """Advance vehicle v's battery (and odometer, energy counters) from its cursor to t."""
    t_c = vf[VF_CURSOR, v]
    dt = t - t_c
    if dt <= 0.0:
        return
    st = vi[VI_STATUS, v]
    if st == RETIRED:
        vf[VF_CURSOR, v] = t
        return
    q0 = bs.capacity_kwh[v]
    temp = temperature_c(bp, t_c)
    if st == TO_PICKUP or st == WITH_PASSENGER or st == TO_CHARGER:
        frac = dt / (vf[VF_T1, v] - vf[VF_T0, v])
        de = vf[VF_KWH, v] * frac
        dk = vf[VF_KM, v] * frac
        if de > 0.0:
            apply_segment(bp, bs, v, -de, dt / 3600.0, temp)
        else:
            idle(bp, bs, v, dt / 3600.0, temp)
        vf[VF_ODO, v] += dk
        acc[A_DIST_KM] += dk
        if st != WITH_PASSENGER:
            vf[VF_DEADHEAD, v] += dk
            acc[A_DEADHEAD_KM] += dk
    elif st == CHARGING:
        # the charge planned tick by tick since the cursor, applied as one segment (spec 3.2: same-sign
        # sub-segments merge); its energy was counted when planned (_charge_plan)
        e = vf[VF_CHE, v]
        h = min(vf[VF_CHH, v], dt / 3600.0)
        if e > 0.0 and h > 0.0:
            apply_segment(bp, bs, v, e, h, temp)
            rest = dt / 3600.0 - h
            if rest > 0.0:
                idle(bp, bs, v, rest, temperature_c(bp, t_c + h * 3600.0))
        else:
            idle(bp, bs, v, dt / 3600.0, temp)
        vf[VF_CHE, v] = 0.0
        vf[VF_CHH, v] = 0.0
    else:
        idle(bp, bs, v, dt / 3600.0, temp)
    vf[VF_CURSOR, v] = t
    acc[A_CAP_LOSS_KWH] += q0 - bs.capacity_kwh[v]
    _sync(vf, bp, bs, v)


# ----------------------------------------------------------------------------------------------------
# the set of IDLE vehicles (for dispatch at job releases without scanning the fleet)


@nb.njit(cache=True)
def _idle_add(vi: I64, ctr: I64, v: int) -> None:
    if vi[VI_IPOS, v] >= 0:
        return
    k = ctr[C_NIDLE]
    vi[VI_ILIST, k] = v
    vi[VI_IPOS, v] = k
    ctr[C_NIDLE] = k + 1


@nb.njit(cache=True)
def _idle_remove(vi: I64, ctr: I64, v: int) -> None:
    p = vi[VI_IPOS, v]
    if p < 0:
        return
    k = ctr[C_NIDLE] - 1
    w = vi[VI_ILIST, k]
    vi[VI_ILIST, p] = w
    vi[VI_IPOS, w] = p
    vi[VI_IPOS, v] = -1
    vi[VI_ILIST, k] = -1
    ctr[C_NIDLE] = k


# ----------------------------------------------------------------------------------------------------
# transitions (each is called with the vehicle's battery already advanced to t)


@nb.njit(cache=True)
def _start_leg(vi: I64, vb: B8, vf: F64, ctr: I64, bp: BatteryParams, bs: BatteryState, v: int, t: float,
               dest: int, status: int, dur_s: float, dist_km: float) -> None:
    _idle_remove(vi, ctr, v)
    vi[VI_STATUS, v] = status
    vi[VI_DEST, v] = dest
    vf[VF_T0, v] = t
    vf[VF_T1, v] = t + dur_s
    vf[VF_KM, v] = dist_km
    e = drive_energy_kwh(bp, dist_km)
    vf[VF_KWH, v] = e
    vf[VF_POWER, v] = 0.0
    have = bs.energy_kwh[v]
    if e > have:
        vb[VB_STRAND, v] = True
        vf[VF_EVENT, v] = t + dur_s * (have / e)
    else:
        vb[VB_STRAND, v] = False
        vf[VF_EVENT, v] = t + dur_s
    vf[VF_BUSY, v] = vf[VF_EVENT, v]


@nb.njit(cache=True)
def _depart_pickup(vi: I64, vb: B8, vf: F64, ji: I64, ep: F64, ev: F64, ctr: I64, bp: BatteryParams,
                   bs: BatteryState, tk: TravelKernel, rng: U64, v: int, j: int, t: float) -> None:
    ji[JI_STATE, j] = J_ASSIGNED
    ji[JI_VEHICLE, j] = v
    vi[VI_JOB, v] = j
    vb[VB_HELD, v] = False
    b = time_bucket(tk, t, int(ep[EP_WEEKDAY]))
    dur, dist = sample_travel(tk, vi[VI_ZONE, v], ji[JI_PU, j], b, rng)
    _start_leg(vi, vb, vf, ctr, bp, bs, v, t, ji[JI_PU, j], TO_PICKUP, dur, dist)
    _log(ep, ev, ctr, t, v, EV_DISPATCH, j, vf[VF_SOC, v])


@nb.njit(cache=True)
def _depart_charger(vi: I64, vb: B8, vf: F64, si: I64, ep: F64, near: I64, ev: F64, ctr: I64,
                    bp: BatteryParams, bs: BatteryState, tk: TravelKernel, rng: U64, v: int, s: int,
                    t: float) -> None:
    b = time_bucket(tk, t, int(ep[EP_WEEKDAY]))
    if s < 0:
        s = near[b, vi[VI_ZONE, v]]
    vi[VI_STATION, v] = s
    vi[VI_ROUTE, v] = s
    vb[VB_ACTIVE, v] = True
    vb[VB_PENDING, v] = False
    vi[VI_PSTATION, v] = -1
    dur, dist = sample_travel(tk, vi[VI_ZONE, v], si[SI_ZONE, s], b, rng)
    _start_leg(vi, vb, vf, ctr, bp, bs, v, t, si[SI_ZONE, s], TO_CHARGER, dur, dist)
    _log(ep, ev, ctr, t, v, EV_TO_CHARGER, s, vf[VF_SOC, v])


@nb.njit(cache=True)
def _become_idle(vi: I64, vb: B8, vf: F64, ep: F64, ev: F64, ctr: I64, v: int, t: float) -> None:
    vi[VI_JOB, v] = -1
    vi[VI_STATION, v] = -1
    vi[VI_ROUTE, v] = -1
    vi[VI_PORT, v] = -1
    vi[VI_DEST, v] = vi[VI_ZONE, v]
    vf[VF_POWER, v] = 0.0
    vb[VB_ACTIVE, v] = False
    vb[VB_STRAND, v] = False
    vf[VF_EVENT, v] = np.inf
    vf[VF_BUSY, v] = t
    if ep[EP_RETIRE] > 0.0 and vf[VF_SOH, v] < ep[EP_RETIRE]:
        vi[VI_STATUS, v] = RETIRED
        vb[VB_PENDING, v] = False
        vb[VB_HELD, v] = False
        ctr[C_RETIRED] += 1
        _idle_remove(vi, ctr, v)
        _log(ep, ev, ctr, t, v, EV_RETIRE, -1, vf[VF_SOC, v])
    else:
        vi[VI_STATUS, v] = IDLE
        _idle_add(vi, ctr, v)


@nb.njit(cache=True)
def _charge_plan(vi: I64, vf: F64, sf: F64, acc: F64, bp: BatteryParams, bs: BatteryState, v: int, t: float,
                 t_end: float) -> None:
    """Plan vehicle v's charging over [t, t_end) at its allocated power; sets its event.

    The battery is not touched: the energy and time are added to the vehicle's pending charge segment
    (applied by `_advance_to`), the SoC mirror is set to the planned SoC at the end of the interval, and the
    energy is counted (vehicle, station, fleet) for this tick.
    """
    target = _target(vf, v)
    vf[VF_EVENT, v] = np.inf
    if vf[VF_SOC, v] >= target - SOC_EPS:
        if not np.isnan(vf[VF_TARGET, v]):
            vf[VF_EVENT, v] = t  # target reached: unplug now
        vf[VF_BUSY, v] = t
        return
    s = vi[VI_STATION, v]
    pb = vf[VF_POWER, v] * sf[SF_EFF, s]
    if pb <= 0.0:
        vf[VF_BUSY, v] = np.inf
        return
    avail_h = (t_end - t) / 3600.0
    q = bs.capacity_kwh[v]
    e0 = bs.energy_kwh[v] + vf[VF_CHE, v]
    e, h = charge_energy(bp, q, e0, pb, avail_h, target)
    vf[VF_CHE, v] += e
    vf[VF_CHH, v] += h
    vf[VF_SOC, v] = (e0 + e) / q if q > 0.0 else 0.0
    g = e / sf[SF_EFF, s]
    vf[VF_CHARGED, v] += e
    vf[VF_CHARGED_GRID, v] += g
    acc[A_BATT_KWH] += e
    acc[A_GRID_KWH] += g
    sf[SF_ENERGY, s] += g
    acc[A_TS_GRID_KWH] += g
    if h < avail_h:
        vf[VF_EVENT, v] = t + h * 3600.0
        vf[VF_BUSY, v] = vf[VF_EVENT, v]
    else:
        left = target * q - e0 - e
        vf[VF_BUSY, v] = t_end + max(0.0, left) / pb * 3600.0


@nb.njit(cache=True)
def _plug(vi: I64, vf: F64, sf: F64, si: I64, pv: I64, ep: F64, ev: F64, ht: F64, hv: I64, ctr: I64, acc: F64,
          bp: BatteryParams, bs: BatteryState, v: int, s: int, p: int, t: float, in_tick: bool,
          t_end: float) -> None:
    pv[s, p] = v
    si[SI_BUSY, s] += 1
    vi[VI_STATUS, v] = CHARGING
    vi[VI_PORT, v] = p
    vi[VI_STATION, v] = s
    vi[VI_PLUGSEQ, v] = ctr[C_PLUGSEQ]
    ctr[C_PLUGSEQ] += 1
    vf[VF_S_START, v] = t
    vf[VF_S_KWH0, v] = vf[VF_CHARGED, v]
    vf[VF_S_GRID0, v] = vf[VF_CHARGED_GRID, v]
    vf[VF_S_SOC0, v] = vf[VF_SOC, v]
    vf[VF_POWER, v] = 0.0
    vf[VF_EVENT, v] = np.inf
    _log(ep, ev, ctr, t, v, EV_PLUG, s, vf[VF_SOC, v])
    if in_tick:
        r = _request_kw(vi, vf, sf, bp, v)
        head = min(sf[SF_LIMIT, s] - sf[SF_USED, s], ep[EP_GRID_LIMIT] - acc[A_GRID_USED_KW])
        x = max(0.0, min(r, head))
        vf[VF_POWER, v] = x
        sf[SF_USED, s] += x
        acc[A_GRID_USED_KW] += x
        _charge_plan(vi, vf, sf, acc, bp, bs, v, t, t_end)
        if vf[VF_EVENT, v] < t_end:
            _heap_push(ht, hv, ctr, vf[VF_EVENT, v], v)


@nb.njit(cache=True)
def _free_port(si: I64, pv: I64, s: int) -> int:
    for p in range(si[SI_PORTS, s]):
        if pv[s, p] < 0:
            return p
    return -1


@nb.njit(cache=True)
def _dequeue(si: I64, qu: I64, s: int, v: int) -> None:
    n = si[SI_QLEN, s]
    k = 0
    for i in range(n):
        w = qu[s, i]
        if w != v:
            qu[s, k] = w
            k += 1
    si[SI_QLEN, s] = k
    for i in range(k, n):
        qu[s, i] = -1


@nb.njit(cache=True)
def _unplug(vi: I64, vf: F64, sf: F64, si: I64, pv: I64, qu: I64, ep: F64, ev: F64, se: F64, ht: F64, hv: I64,
            ctr: I64, acc: F64, bp: BatteryParams, bs: BatteryState, v: int, t: float, in_tick: bool,
            t_end: float) -> None:
    """End v's session at t (its battery already advanced to t); give the port to the queue head."""
    s = vi[VI_STATION, v]
    p = vi[VI_PORT, v]
    if ep[EP_RECORD] != 0.0:
        i = ctr[C_NSESS]
        se[i, 0] = v
        se[i, 1] = s
        se[i, 2] = vf[VF_S_ARRIVE, v]
        se[i, 3] = vf[VF_S_START, v]
        se[i, 4] = t
        se[i, 5] = vf[VF_CHARGED, v] - vf[VF_S_KWH0, v]
        se[i, 6] = vf[VF_CHARGED_GRID, v] - vf[VF_S_GRID0, v]
        se[i, 7] = vf[VF_S_SOC0, v]
        se[i, 8] = vf[VF_SOC, v]
        ctr[C_NSESS] = i + 1
    _log(ep, ev, ctr, t, v, EV_UNPLUG, s, vf[VF_SOC, v])
    pv[s, p] = -1
    si[SI_BUSY, s] -= 1
    sf[SF_USED, s] = max(0.0, sf[SF_USED, s] - vf[VF_POWER, v])
    acc[A_GRID_USED_KW] = max(0.0, acc[A_GRID_USED_KW] - vf[VF_POWER, v])
    vf[VF_POWER, v] = 0.0
    vi[VI_PORT, v] = -1
    if si[SI_QLEN, s] > 0:
        w = qu[s, 0]
        _dequeue(si, qu, s, w)
        _advance_to(vi, vf, sf, acc, bp, bs, w, t)
        _plug(vi, vf, sf, si, pv, ep, ev, ht, hv, ctr, acc, bp, bs, w, s, p, t, in_tick, t_end)


@nb.njit(cache=True)
def _strand(vi: I64, vb: B8, vf: F64, ji: I64, ep: F64, ev: F64, sd: F64, ctr: I64, acc: F64, bp: BatteryParams,
            bs: BatteryState, v: int, t: float) -> None:
    """Vehicle v's battery reaches 0 kWh at t mid-leg: the rest of its energy is spent, it enters RECOVERY."""
    t_c = vf[VF_CURSOR, v]
    dt = t - t_c
    if dt > 0.0:
        q0 = bs.capacity_kwh[v]
        dk = vf[VF_KM, v] * dt / (vf[VF_T1, v] - vf[VF_T0, v])
        e = bs.energy_kwh[v]
        temp = temperature_c(bp, t_c)
        if e > 0.0:
            apply_segment(bp, bs, v, -e, dt / 3600.0, temp)
        else:
            idle(bp, bs, v, dt / 3600.0, temp)
        vf[VF_ODO, v] += dk
        acc[A_DIST_KM] += dk
        if vi[VI_STATUS, v] != WITH_PASSENGER:
            vf[VF_DEADHEAD, v] += dk
            acc[A_DEADHEAD_KM] += dk
        acc[A_CAP_LOSS_KWH] += q0 - bs.capacity_kwh[v]
        vf[VF_CURSOR, v] = t
    _sync(vf, bp, bs, v)
    j = vi[VI_JOB, v]
    if ep[EP_RECORD] != 0.0:
        i = ctr[C_NSTRAND]
        sd[i, 0] = v
        sd[i, 1] = t
        sd[i, 2] = vi[VI_ZONE, v]
        sd[i, 3] = j
        sd[i, 4] = vi[VI_STATUS, v]
        ctr[C_NSTRAND] = i + 1
    _log(ep, ev, ctr, t, v, EV_STRAND, j, vf[VF_SOC, v])
    if j >= 0:
        ji[JI_STATE, j] = J_FAILED
        ctr[C_FAILED] += 1
    ctr[C_STRANDINGS] += 1
    vi[VI_JOB, v] = -1
    vi[VI_STATUS, v] = RECOVERY
    vi[VI_STATION, v] = -1
    vi[VI_ROUTE, v] = -1
    vb[VB_ACTIVE, v] = False
    vb[VB_PENDING, v] = False
    vb[VB_HELD, v] = False
    vb[VB_STRAND, v] = False
    vf[VF_EVENT, v] = t + ep[EP_RECOVERY]
    vf[VF_BUSY, v] = vf[VF_EVENT, v]


@nb.njit(cache=True)
def _recover(vi: I64, vb: B8, vf: F64, ep: F64, ev: F64, ctr: I64, acc: F64, bp: BatteryParams, bs: BatteryState,
             v: int, t: float) -> None:
    vi[VI_ZONE, v] = vi[VI_DEPOT, v]
    q0 = bs.capacity_kwh[v]
    de = q0 - bs.energy_kwh[v]
    if de > 0.0:
        apply_segment(bp, bs, v, de, de / bp.max_charge_kw, temperature_c(bp, t))
        acc[A_RECOVERY_KWH] += de
        acc[A_CAP_LOSS_KWH] += q0 - bs.capacity_kwh[v]
    _sync(vf, bp, bs, v)
    _log(ep, ev, ctr, t, v, EV_RECOVERED, -1, vf[VF_SOC, v])
    _become_idle(vi, vb, vf, ep, ev, ctr, v, t)


@nb.njit(cache=True)
def _on_event(vi: I64, vb: B8, vf: F64, si: I64, sf: F64, pv: I64, qu: I64, ji: I64, jf: F64, ep: F64, near: I64,
              ctr: I64, acc: F64, ev: F64, se: F64, sd: F64, ht: F64, hv: I64, bp: BatteryParams,
              bs: BatteryState, tk: TravelKernel, rng: U64, v: int, t: float, t_end: float) -> None:
    st = vi[VI_STATUS, v]
    if vb[VB_STRAND, v] and (st == TO_PICKUP or st == WITH_PASSENGER or st == TO_CHARGER):
        _strand(vi, vb, vf, ji, ep, ev, sd, ctr, acc, bp, bs, v, t)
        return
    _advance_to(vi, vf, sf, acc, bp, bs, v, t)
    if st == TO_PICKUP:
        vi[VI_ZONE, v] = vi[VI_DEST, v]
        j = vi[VI_JOB, v]
        ji[JI_STATE, j] = J_IN_PROGRESS
        jf[JF_PICKUP, j] = t
        _log(ep, ev, ctr, t, v, EV_PICKUP, j, vf[VF_SOC, v])
        dur = jf[JF_DUR, j]
        dist = jf[JF_DIST, j]
        if not (dur > 0.0 and dist > 0.0 and np.isfinite(dur) and np.isfinite(dist)):
            b = time_bucket(tk, t, int(ep[EP_WEEKDAY]))
            dur, dist = sample_travel(tk, vi[VI_ZONE, v], ji[JI_DO, j], b, rng)
        _start_leg(vi, vb, vf, ctr, bp, bs, v, t, ji[JI_DO, j], WITH_PASSENGER, dur, dist)
    elif st == WITH_PASSENGER:
        vi[VI_ZONE, v] = vi[VI_DEST, v]
        j = vi[VI_JOB, v]
        ji[JI_STATE, j] = J_COMPLETE
        jf[JF_DROPOFF, j] = t
        ctr[C_COMPLETED] += 1
        acc[A_REVENUE] += jf[JF_FARE, j]
        vi[VI_TRIPS, v] += 1
        vf[VF_REVENUE, v] += jf[JF_FARE, j]
        _log(ep, ev, ctr, t, v, EV_DROPOFF, j, vf[VF_SOC, v])
        vi[VI_JOB, v] = -1
        if vb[VB_PENDING, v]:
            _depart_charger(vi, vb, vf, si, ep, near, ev, ctr, bp, bs, tk, rng, v, vi[VI_PSTATION, v], t)
        else:
            _become_idle(vi, vb, vf, ep, ev, ctr, v, t)
    elif st == TO_CHARGER:
        vi[VI_ZONE, v] = vi[VI_DEST, v]
        if not vb[VB_ACTIVE, v]:
            _log(ep, ev, ctr, t, v, EV_IDLE_AT_STATION, vi[VI_ROUTE, v], vf[VF_SOC, v])
            _become_idle(vi, vb, vf, ep, ev, ctr, v, t)
            return
        s = vi[VI_STATION, v]
        if s != vi[VI_ROUTE, v]:
            _depart_charger(vi, vb, vf, si, ep, near, ev, ctr, bp, bs, tk, rng, v, s, t)
            return
        vf[VF_S_ARRIVE, v] = t
        vf[VF_EVENT, v] = np.inf
        p = _free_port(si, pv, s)
        if p >= 0:
            _plug(vi, vf, sf, si, pv, ep, ev, ht, hv, ctr, acc, bp, bs, v, s, p, t, True, t_end)
        else:
            vi[VI_STATUS, v] = WAITING
            vf[VF_POWER, v] = 0.0
            vf[VF_BUSY, v] = np.inf
            qu[s, si[SI_QLEN, s]] = v
            si[SI_QLEN, s] += 1
            _log(ep, ev, ctr, t, v, EV_QUEUE, s, vf[VF_SOC, v])
    elif st == CHARGING:
        s = vi[VI_STATION, v]
        if np.isnan(vf[VF_TARGET, v]):
            # "until told": full; it stays plugged, draws nothing and frees its share of the limits
            sf[SF_USED, s] = max(0.0, sf[SF_USED, s] - vf[VF_POWER, v])
            acc[A_GRID_USED_KW] = max(0.0, acc[A_GRID_USED_KW] - vf[VF_POWER, v])
            vf[VF_POWER, v] = 0.0
            vf[VF_EVENT, v] = np.inf
            vf[VF_BUSY, v] = t
            _log(ep, ev, ctr, t, v, EV_FULL, s, vf[VF_SOC, v])
        else:
            _unplug(vi, vf, sf, si, pv, qu, ep, ev, se, ht, hv, ctr, acc, bp, bs, v, t, True, t_end)
            _become_idle(vi, vb, vf, ep, ev, ctr, v, t)
    elif st == RECOVERY:
        _recover(vi, vb, vf, ep, ev, ctr, acc, bp, bs, v, t)
    else:
        raise RuntimeError("engine: event for a vehicle in a status without events")


# ----------------------------------------------------------------------------------------------------
# boundary preparation, dispatch, allocation


@nb.njit(cache=True)
def _prepare_boundary(sf: F64, ji: I64, ep: F64, hh: F64, hf: F64, ctr: I64, ev: F64, t: int) -> None:
    """Make the state consistent for tick boundary t: visible jobs, rejections, station limits."""
    fr = ctr[C_RELEASED]
    loaded = ctr[C_LOADED]
    while fr < loaded and ji[JI_RELEASE, fr] <= t:
        fr += 1
    if fr == loaded and ctr[C_LOADED_UNTIL] <= t:
        raise RuntimeError("engine: jobs are not loaded up to the current time")
    ctr[C_RELEASED] = fr
    patience = ep[EP_PATIENCE]
    j = ctr[C_HEAD]
    while j < fr and t - ji[JI_RELEASE, j] > patience:
        if ji[JI_STATE, j] == J_ARRIVED:
            ji[JI_STATE, j] = J_REJECTED
            ctr[C_REJECTED] += 1
            _log(ep, ev, ctr, float(t), -1, EV_REJECT, j, 0.0)
        j += 1
    h = ctr[C_HEAD]
    while h < fr and ji[JI_STATE, h] != J_ARRIVED:
        h += 1
    ctr[C_HEAD] = h
    f = headroom_factor(hh, hf, float(t))
    for s in range(sf.shape[1]):
        sf[SF_LIMIT, s] = sf[SF_MAX, s] * f


@nb.njit(cache=True)
def _dispatch(vi: I64, vb: B8, vf: F64, sf: F64, ji: I64, jf: F64, ep: F64, ctr: I64, acc: F64, ev: F64,
              bp: BatteryParams, bs: BatteryState, tk: TravelKernel, rng: U64, t: int) -> None:
    n = vi.shape[1]
    na = 0
    for v in range(n):
        if vi[VI_STATUS, v] == IDLE and not vb[VB_HELD, v]:
            na += 1
    if na == 0:
        return
    h = ctr[C_HEAD]
    fr = ctr[C_RELEASED]
    nj = 0
    for j in range(h, fr):
        if ji[JI_STATE, j] == J_ARRIVED:
            nj += 1
    if nj == 0:
        return
    avail = np.empty(na, np.int64)
    k = 0
    for v in range(n):
        if vi[VI_STATUS, v] == IDLE and not vb[VB_HELD, v]:
            avail[k] = v
            k += 1
    jobs = np.empty(nj, np.int64)
    k = 0
    for j in range(h, fr):
        if ji[JI_STATE, j] == J_ARRIVED:
            jobs[k] = j
            k += 1
    ft = float(t)
    b = time_bucket(tk, ft, int(ep[EP_WEEKDAY]))
    exp = tk.expected_duration_s
    max_pickup = ep[EP_MAXPICKUP]
    if ep[EP_DISPATCH] == 0.0:
        taken = np.zeros(na, np.bool_)
        row = np.empty(na)
        left = na
        for jj in range(nj):
            j = jobs[jj]
            pz = ji[JI_PU, j]
            for i in range(na):
                z = vi[VI_ZONE, avail[i]]
                row[i] = exp[b, z, pz] if _has_range(bs, bp, tk, jf, b, z, pz, avail[i], j) else np.inf
            i = nearest_vehicle(row, avail, taken, max_pickup)
            if i < 0:
                continue
            taken[i] = True
            v = avail[i]
            _advance_to(vi, vf, sf, acc, bp, bs, v, ft)
            _depart_pickup(vi, vb, vf, ji, ep, ev, ctr, bp, bs, tk, rng, v, j, ft)
            left -= 1
            if left == 0:
                break
        return
    cost = np.empty((nj, na))
    for jj in range(nj):
        pz = ji[JI_PU, jobs[jj]]
        for i in range(na):
            z = vi[VI_ZONE, avail[i]]
            c = exp[b, z, pz]
            ok = c <= max_pickup and _has_range(bs, bp, tk, jf, b, z, pz, avail[i], jobs[jj])
            cost[jj, i] = c if ok else FORBIDDEN_COST
    col = linear_sum_assignment(cost)
    for jj in range(nj):
        i = col[jj]
        if i >= 0 and cost[jj, i] < FORBIDDEN_COST:
            v = avail[i]
            _advance_to(vi, vf, sf, acc, bp, bs, v, ft)
            _depart_pickup(vi, vb, vf, ji, ep, ev, ctr, bp, bs, tk, rng, v, jobs[jj], ft)


@nb.njit(cache=True, inline="always")
def _has_range(bs: BatteryState, bp: BatteryParams, tk: TravelKernel, jf: F64, b: int, z: int, pz: int,
               v: int, j: int) -> bool:
    """Range check of dispatch: v's energy covers the pickup drive plus what job j needs (JF_NEED_KWH)."""
    need = jf[JF_NEED_KWH, j] + tk.expected_distance_km[b, z, pz] * bp.consumption_kwh_per_km
    return bs.energy_kwh[v] >= need


@nb.njit(cache=True)
def _release_job(vi: I64, vb: B8, vf: F64, sf: F64, ji: I64, jf: F64, ep: F64, ctr: I64, acc: F64, ev: F64,
                 bp: BatteryParams, bs: BatteryState, tk: TravelKernel, rng: U64, j: int, t: float) -> None:
    """Job j is released at t (mid-tick): it goes to the nearest available vehicle, if any (ties: lower index)."""
    ctr[C_RELEASED] = j + 1
    k = ctr[C_NIDLE]
    if k == 0:
        return
    b = time_bucket(tk, t, int(ep[EP_WEEKDAY]))
    exp = tk.expected_duration_s
    pz = ji[JI_PU, j]
    max_pickup = ep[EP_MAXPICKUP]
    best = -1
    best_c = np.inf
    for i in range(k):
        v = vi[VI_ILIST, i]
        if vb[VB_HELD, v]:
            continue
        z = vi[VI_ZONE, v]
        c = exp[b, z, pz]
        better = c < best_c or (c == best_c and v < best)
        if c <= max_pickup and better and _has_range(bs, bp, tk, jf, b, z, pz, v, j):
            best = v
            best_c = c
    if best >= 0:
        _advance_to(vi, vf, sf, acc, bp, bs, best, t)
        _depart_pickup(vi, vb, vf, ji, ep, ev, ctr, bp, bs, tk, rng, best, j, t)


@nb.njit(cache=True)
def _take_waiting(vi: I64, vb: B8, vf: F64, ji: I64, jf: F64, ep: F64, ctr: I64, ev: F64, bp: BatteryParams,
                  bs: BatteryState, tk: TravelKernel, rng: U64, v: int, t: float) -> None:
    """Vehicle v became available at t (mid-tick): it takes the oldest waiting job it can reach in time.

    Every waiting job had no reachable available vehicle before, so this is the job-centric
    nearest-vehicle rule applied at t.
    """
    b = time_bucket(tk, t, int(ep[EP_WEEKDAY]))
    exp = tk.expected_duration_s
    z = vi[VI_ZONE, v]
    max_pickup = ep[EP_MAXPICKUP]
    patience = ep[EP_PATIENCE]
    for j in range(ctr[C_HEAD], ctr[C_RELEASED]):
        if ji[JI_STATE, j] != J_ARRIVED or t - ji[JI_RELEASE, j] > patience:
            continue
        if exp[b, z, ji[JI_PU, j]] <= max_pickup and _has_range(bs, bp, tk, jf, b, z, ji[JI_PU, j], v, j):
            _depart_pickup(vi, vb, vf, ji, ep, ev, ctr, bp, bs, tk, rng, v, j, t)
            return


@nb.njit(cache=True)
def _allocate(vi: I64, vf: F64, sf: F64, ep: F64, ht: F64, hv: I64, ctr: I64, acc: F64, bp: BatteryParams,
              bs: BatteryState, t0: float, t1: float) -> None:
    n = vi.shape[1]
    m = sf.shape[1]
    k = 0
    for v in range(n):
        if vi[VI_STATUS, v] == CHARGING:
            k += 1
    for s in range(m):
        sf[SF_USED, s] = 0.0
        sf[SF_POWER, s] = 0.0
    acc[A_GRID_USED_KW] = 0.0
    if k == 0:
        return
    idx = np.empty(k, np.int64)
    req = np.empty(k)
    sof = np.empty(k, np.int64)
    pri = np.empty(k, np.int64)
    k = 0
    for v in range(n):
        if vi[VI_STATUS, v] == CHARGING:
            idx[k] = v
            req[k] = _request_kw(vi, vf, sf, bp, v)
            sof[k] = vi[VI_STATION, v]
            pri[k] = vi[VI_PLUGSEQ, v]
            k += 1
    x = allocate_kw(req, sof, sf[SF_LIMIT], ep[EP_GRID_LIMIT], int(ep[EP_SHARING]), pri)
    tot = 0.0
    for i in range(k):
        v = idx[i]
        vf[VF_POWER, v] = x[i]
        sf[SF_USED, sof[i]] += x[i]
        tot += x[i]
        _charge_plan(vi, vf, sf, acc, bp, bs, v, t0, t1)
        if vf[VF_EVENT, v] < t1:
            _heap_push(ht, hv, ctr, vf[VF_EVENT, v], v)
    for s in range(m):
        sf[SF_POWER, s] = sf[SF_USED, s]
    acc[A_GRID_USED_KW] = tot


@nb.njit(cache=True)
def _check_limits(sf: F64, ep: F64, acc: F64) -> None:
    for s in range(sf.shape[1]):
        ex = sf[SF_USED, s] - sf[SF_LIMIT, s]
        if ex > acc[A_MAX_STATION_EXCESS_KW]:
            acc[A_MAX_STATION_EXCESS_KW] = ex
    ex = acc[A_GRID_USED_KW] - ep[EP_GRID_LIMIT]
    if ex > acc[A_MAX_GRID_EXCESS_KW]:
        acc[A_MAX_GRID_EXCESS_KW] = ex


# ----------------------------------------------------------------------------------------------------
# recording


@nb.njit(cache=True)
def sync_all(vi: I64, vf: F64, sf: F64, acc: F64, bp: BatteryParams, bs: BatteryState, t: float) -> None:
    """Advance every battery to t (before a decision or a recorded snapshot)."""
    for v in range(vi.shape[1]):
        _advance_to(vi, vf, sf, acc, bp, bs, v, t)


@nb.njit(cache=True)
def _record_tick(vi: I64, vf: F64, sf: F64, ji: I64, ep: F64, ctr: I64, acc: F64, ts: F64, dy: F64, hist: I64,
                 scr: F64, grid_kwh: float, t1: int) -> None:
    tick_s = int(ep[EP_TICK])
    dt = float(tick_s)
    p = grid_kwh * 3600.0 / dt
    if p > acc[A_PEAK_KW]:
        acc[A_PEAK_KW] = p
    if p > acc[A_STEP_PEAK_KW]:
        acc[A_STEP_PEAK_KW] = p
    if p > acc[A_TS_PEAK_KW]:
        acc[A_TS_PEAK_KW] = p
    if p > ep[EP_DELTA] + ep[EP_TOL]:
        acc[A_EXCESS_KWH] += (p - ep[EP_DELTA]) * dt / 3600.0
        ctr[C_ABOVE_TICKS] += 1
    nbins = hist.shape[0]
    if p <= 0.0:
        hist[0] += tick_s
    else:
        i = 1 + int(p / ep[EP_HISTBIN])
        hist[min(i, nbins - 1)] += tick_s
    ctr[C_TICKS] += 1
    ctr[C_TS_TICKS] += 1
    if ep[EP_RECORD] == 0.0:
        return
    n = vi.shape[1]
    ts_row = t1 % int(ep[EP_TSINT]) == 0
    day_end = t1 % 86_400 == 0
    if ts_row:
        r = ctr[C_NTS]
        nt = float(ctr[C_TS_TICKS])
        ts[r, 0] = t1 - nt * dt
        ts[r, 1] = acc[A_TS_GRID_KWH] * 3600.0 / (nt * dt)
        ts[r, 2] = acc[A_TS_PEAK_KW]
        for c in range(8):
            ts[r, 3 + c] = 0.0
        for v in range(n):
            ts[r, 3 + vi[VI_STATUS, v]] += 1.0
        w = 0
        for j in range(ctr[C_HEAD], ctr[C_RELEASED]):
            if ji[JI_STATE, j] == J_ARRIVED:
                w += 1
        ts[r, 11] = w
        ts[r, 12] = ctr[C_COMPLETED]
        ts[r, 13] = acc[A_REVENUE]
        for v in range(n):
            scr[v] = vf[VF_SOH, v]
        ts[r, 14] = np.median(scr)
        ts[r, 15] = 0.0
        for s in range(sf.shape[1]):
            ts[r, TS_FIXED + s] = sf[SF_ENERGY, s] * 3600.0 / (nt * dt)
            sf[SF_ENERGY, s] = 0.0
        acc[A_TS_GRID_KWH] = 0.0
        acc[A_TS_PEAK_KW] = 0.0
        ctr[C_TS_TICKS] = 0
        ctr[C_NTS] = r + 1
    if day_end:
        day = t1 // 86_400 - 1
        r = ctr[C_NDAILY]
        for v in range(n):
            dy[r + v, 0] = day
            dy[r + v, 1] = v
            dy[r + v, 2] = vf[VF_SOH, v]
            dy[r + v, 3] = vf[VF_SOC, v]
            dy[r + v, 4] = vf[VF_ODO, v]
            dy[r + v, 5] = vf[VF_CHARGED, v]
            dy[r + v, 6] = vi[VI_TRIPS, v]
            dy[r + v, 7] = vf[VF_REVENUE, v]
            dy[r + v, 8] = vi[VI_STATUS, v]
            dy[r + v, 9] = 1.0 if vi[VI_STATUS, v] == RETIRED else 0.0
            dy[r + v, 10] = vi[VI_ZONE, v]
        ctr[C_NDAILY] = r + n


# ----------------------------------------------------------------------------------------------------
# public kernels


@nb.njit(cache=True)
def tick(vi: I64, vb: B8, vf: F64, si: I64, sf: F64, pv: I64, qu: I64, ji: I64, jf: F64, ep: F64, hh: F64, hf: F64,
         near: I64, ctr: I64, acc: F64, ev: F64, se: F64, sd: F64, ts: F64, dy: F64, hist: I64, ht: F64, hv: I64,
         scr: F64, bp: BatteryParams, bs: BatteryState, tk: TravelKernel, rng: U64) -> None:
    """Simulate one tick [t0, t0 + tick_s) from a prepared boundary t0 = ctr[C_T] (see the module docstring)."""
    t0 = ctr[C_T]
    t1 = t0 + int(ep[EP_TICK])
    ft0 = float(t0)
    ft1 = float(t1)
    n = vi.shape[1]
    ctr[C_HEAP] = 0
    g0 = acc[A_GRID_KWH]
    if ctr[C_NIDLE] > 0 and ctr[C_HEAD] < ctr[C_RELEASED]:  # else nothing to match (skip the call)
        _dispatch(vi, vb, vf, sf, ji, jf, ep, ctr, acc, ev, bp, bs, tk, rng, t0)
    _allocate(vi, vf, sf, ep, ht, hv, ctr, acc, bp, bs, ft0, ft1)
    for v in range(n):
        if vi[VI_STATUS, v] != CHARGING and vf[VF_EVENT, v] < ft1:
            _heap_push(ht, hv, ctr, vf[VF_EVENT, v], v)
    _check_limits(sf, ep, acc)
    cont = ep[EP_DISPATCH] == 0.0  # nearest-vehicle dispatch also acts at true times inside the tick
    nxt = ctr[C_RELEASED]
    loaded = ctr[C_LOADED]
    while True:
        th = ht[0] if ctr[C_HEAP] > 0 else np.inf
        tr = np.inf
        if cont and nxt < loaded and ji[JI_RELEASE, nxt] < t1:
            tr = float(ji[JI_RELEASE, nxt])
        if th == np.inf and tr == np.inf:
            break
        if tr < th:  # at equal times vehicle events come first
            _release_job(vi, vb, vf, sf, ji, jf, ep, ctr, acc, ev, bp, bs, tk, rng, nxt, tr)
            v = ji[JI_VEHICLE, nxt]
            nxt += 1
            if v >= 0 and vf[VF_EVENT, v] < ft1:
                _heap_push(ht, hv, ctr, vf[VF_EVENT, v], v)
            continue
        te, v = _heap_pop(ht, hv, ctr)
        if te != vf[VF_EVENT, v]:
            raise RuntimeError("engine: stale event in the tick heap")
        _on_event(vi, vb, vf, si, sf, pv, qu, ji, jf, ep, near, ctr, acc, ev, se, sd, ht, hv, bp, bs, tk, rng,
                  v, te, ft1)
        _check_limits(sf, ep, acc)
        if cont and vi[VI_STATUS, v] == IDLE and not vb[VB_HELD, v]:
            _take_waiting(vi, vb, vf, ji, jf, ep, ctr, ev, bp, bs, tk, rng, v, te)
        if vf[VF_EVENT, v] < ft1 and vi[VI_STATUS, v] != CHARGING:
            _heap_push(ht, hv, ctr, vf[VF_EVENT, v], v)  # a plug-in pushes its own charging event
    ctr[C_T] = t1
    if t1 % 3600 == 0:
        # hourly sync point of the lazily advanced batteries (independent of what is recorded)
        sync_all(vi, vf, sf, acc, bp, bs, float(t1))
    _record_tick(vi, vf, sf, ji, ep, ctr, acc, ts, dy, hist, scr, acc[A_GRID_KWH] - g0, t1)
    _prepare_boundary(sf, ji, ep, hh, hf, ctr, ev, t1)


@nb.njit(cache=True)
def advance(vi: I64, vb: B8, vf: F64, si: I64, sf: F64, pv: I64, qu: I64, ji: I64, jf: F64, ep: F64, hh: F64,
            hf: F64, near: I64, ctr: I64, acc: F64, ev: F64, se: F64, sd: F64, ts: F64, dy: F64, hist: I64,
            ht: F64, hv: I64, scr: F64, bp: BatteryParams, bs: BatteryState, tk: TravelKernel, rng: U64,
            t_end: int, pol: F64, ok: npt.NDArray[np.int8], oj: I64, os_: I64, orate: F64, otarget: F64) -> int:
    """Run ticks until ctr[C_T] >= t_end, then advance every battery to it.

    With `pol[POL_ON]`, a compiled threshold policy decides at every decision time (scratch order arrays
    ok, oj, os_, orate, otarget of shape (n,)), exactly as the Python loop `apply_orders(decide(view));
    advance_until(next decision)` would. Returns NEED_FLUSH early, at a boundary, when a buffer is nearly
    full or more jobs must be loaded.
    """
    n = vi.shape[1]
    tick_s = int(ep[EP_TICK])
    rec_ev = ep[EP_REC_EVENTS] != 0.0
    rec = ep[EP_RECORD] != 0.0
    native = pol[POL_ON] != 0.0
    interval = int(pol[POL_INTERVAL]) if native else 1
    start = int(pol[POL_START]) if native else 0
    while ctr[C_T] < t_end:
        if rec_ev:
            # room for the tick's vehicle events and for rejecting every job visible at its end
            t1 = ctr[C_T] + tick_s
            visible = np.searchsorted(ji[JI_RELEASE, : ctr[C_LOADED]], t1, side="right")
            need = 14 * n + 64 + (visible - ctr[C_HEAD])
            if ev.shape[0] - ctr[C_NEV] < need:
                return NEED_GROW if ctr[C_NEV] == 0 else NEED_FLUSH
        if rec and (se.shape[0] - ctr[C_NSESS] < 3 * n + 8 or sd.shape[0] - ctr[C_NSTRAND] < n + 8
                    or ts.shape[0] - ctr[C_NTS] < 2 or dy.shape[0] - ctr[C_NDAILY] < n):
            return NEED_FLUSH
        if ctr[C_LOADED_UNTIL] <= ctr[C_T] + tick_s:
            return NEED_FLUSH
        t = ctr[C_T]
        if native and (t - start) % interval == 0 and ctr[C_LAST_DECISION] != t:
            ctr[C_LAST_DECISION] = t
            sync_all(vi, vf, sf, acc, bp, bs, float(t))
            _native_decide(vi, vb, vf, pol, t, ok, oj, os_, orate, otarget)
            _apply_orders(vi, vb, vf, si, sf, pv, qu, ji, ep, near, ctr, acc, ev, se, ht, hv, bp, bs, tk, rng,
                          ok, oj, os_, orate, otarget)
        tick(vi, vb, vf, si, sf, pv, qu, ji, jf, ep, hh, hf, near, ctr, acc, ev, se, sd, ts, dy, hist, ht, hv, scr,
             bp, bs, tk, rng)
    sync_all(vi, vf, sf, acc, bp, bs, float(ctr[C_T]))
    return DONE


@nb.njit(cache=True)
def _native_decide(vi: I64, vb: B8, vf: F64, pol: F64, t: int, ok: npt.NDArray[np.int8], oj: I64, os_: I64,
                   orate: F64, otarget: F64) -> None:
    """The threshold / uncontrolled rules of evfleet.policies.baseline, compiled (identical orders)."""
    n = vi.shape[1]
    for v in range(n):
        ok[v] = K_KEEP
        oj[v] = -1
        os_[v] = -1
        orate[v] = np.inf
        otarget[v] = np.nan
    ws = pol[POL_WSTART]
    we = pol[POL_WEND]
    if not np.isnan(ws):
        h = (t % 86_400) / 3600.0
        inside = (ws <= h < we) if ws <= we else (h >= ws or h < we)
        if not inside:
            return
    unc = pol[POL_KIND] == POLICY_UNCONTROLLED
    for v in range(n):
        st = vi[VI_STATUS, v]
        free = vi[VI_STATION, v] < 0 and not vb[VB_PENDING, v]
        if not free:
            continue
        need = st != RECOVERY and st != RETIRED and vf[VF_SOC, v] < pol[POL_LOW]
        if unc and st == IDLE and vf[VF_SOC, v] < pol[POL_LEVEL]:
            need = True
        if need:
            ok[v] = K_CHARGE
            orate[v] = pol[POL_RATE]
            otarget[v] = pol[POL_HIGH]


@nb.njit(cache=True)
def prepare(sf: F64, ji: I64, ep: F64, hh: F64, hf: F64, ctr: I64, ev: F64) -> None:
    """Prepare the boundary at the current time (call once at the start, after loading jobs)."""
    _prepare_boundary(sf, ji, ep, hh, hf, ctr, ev, ctr[C_T])


@nb.njit(cache=True)
def apply_orders(vi: I64, vb: B8, vf: F64, si: I64, sf: F64, pv: I64, qu: I64, ji: I64, ep: F64, near: I64,
                 ctr: I64, acc: F64, ev: F64, se: F64, ht: F64, hv: I64, bp: BatteryParams, bs: BatteryState,
                 tk: TravelKernel, rng: U64, kind: npt.NDArray[np.int8], job: I64, station: I64, rate_kw: F64,
                 target_soc: F64) -> None:
    """Apply validated orders at the current boundary, in vehicle index order (rules: evfleet.sim.api)."""
    _apply_orders(vi, vb, vf, si, sf, pv, qu, ji, ep, near, ctr, acc, ev, se, ht, hv, bp, bs, tk, rng, kind, job,
                  station, rate_kw, target_soc)


@nb.njit(cache=True)
def _apply_orders(vi: I64, vb: B8, vf: F64, si: I64, sf: F64, pv: I64, qu: I64, ji: I64, ep: F64, near: I64,
                  ctr: I64, acc: F64, ev: F64, se: F64, ht: F64, hv: I64, bp: BatteryParams, bs: BatteryState,
                  tk: TravelKernel, rng: U64, kind: npt.NDArray[np.int8], job: I64, station: I64, rate_kw: F64,
                  target_soc: F64) -> None:
    t = float(ctr[C_T])
    ctr[C_HEAP] = 0
    n = vi.shape[1]
    for v in range(n):
        k = kind[v]
        st = vi[VI_STATUS, v]
        if k == K_KEEP or st == RECOVERY or st == RETIRED:
            continue
        _advance_to(vi, vf, sf, acc, bp, bs, v, t)
        if k == K_SERVE or k == K_HOLD:
            vb[VB_HELD, v] = k == K_HOLD
            vb[VB_PENDING, v] = False
            vi[VI_PSTATION, v] = -1
            if st == WAITING:
                _dequeue(si, qu, vi[VI_STATION, v], v)
                _become_idle(vi, vb, vf, ep, ev, ctr, v, t)
            elif st == CHARGING:
                _unplug(vi, vf, sf, si, pv, qu, ep, ev, se, ht, hv, ctr, acc, bp, bs, v, t, False, t)
                _become_idle(vi, vb, vf, ep, ev, ctr, v, t)
            elif st == TO_CHARGER:
                vb[VB_ACTIVE, v] = False
            if k == K_SERVE and job[v] >= 0 and vi[VI_STATUS, v] == IDLE:
                _depart_pickup(vi, vb, vf, ji, ep, ev, ctr, bp, bs, tk, rng, v, job[v], t)
            continue
        # CHARGE
        vb[VB_HELD, v] = False
        vf[VF_RATE, v] = rate_kw[v]
        vf[VF_TARGET, v] = target_soc[v]
        s = station[v]
        if st == IDLE:
            _depart_charger(vi, vb, vf, si, ep, near, ev, ctr, bp, bs, tk, rng, v, s, t)
        elif st == TO_PICKUP or st == WITH_PASSENGER:
            vb[VB_PENDING, v] = True
            vi[VI_PSTATION, v] = s
        elif st == TO_CHARGER:
            vb[VB_ACTIVE, v] = True
            if s >= 0:
                vi[VI_STATION, v] = s
        elif st == WAITING:
            if s >= 0 and s != vi[VI_STATION, v]:
                _dequeue(si, qu, vi[VI_STATION, v], v)
                _depart_charger(vi, vb, vf, si, ep, near, ev, ctr, bp, bs, tk, rng, v, s, t)
        elif st == CHARGING:
            if s >= 0 and s != vi[VI_STATION, v]:
                _unplug(vi, vf, sf, si, pv, qu, ep, ev, se, ht, hv, ctr, acc, bp, bs, v, t, False, t)
                _depart_charger(vi, vb, vf, si, ep, near, ev, ctr, bp, bs, tk, rng, v, s, t)
