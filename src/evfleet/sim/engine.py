"""The Simulator: owns the struct-of-arrays state, loads jobs, validates orders, runs the compiled kernel.

One `advance_until(t_s)` path serves `evfleet run` and the RL environment (STYLE.md section 2). The
Simulator does no I/O: metrics go to its `Recorder` (arrays); `evfleet.experiments.runner` writes files.
See `evfleet.sim.kernel` for the rules of a tick and `evfleet.sim.api` for the scheduler API.
"""

from __future__ import annotations

import datetime as dt
import hashlib
from typing import Any

import numpy as np
import numpy.typing as npt

from evfleet.battery.state import BatteryState, make_params, new_state
from evfleet.charging.power import SHARING_NAMES
from evfleet.charging.stations import StationArrays, StationBlocks, make_stations, station_views
from evfleet.config.scenario import Scenario
from evfleet.demand.jobs import JobState
from evfleet.demand.replay import JobTable, TripReplay
from evfleet.errors import ConfigError, SimulationError
from evfleet.fleet.state import FleetArrays, FleetBlocks, fleet_views, new_fleet
from evfleet.fleet.status import VehicleStatus
from evfleet.rng import kernel_state, stream
from evfleet.sim import kernel as K
from evfleet.sim.api import DISPATCH_NAMES, NativePolicySpec, OrderKind, Orders, SimView, StepStats, WaitingJobs
from evfleet.sim.recorder import Recorder
from evfleet.traffic.kernel import TravelKernel, time_bucket
from evfleet.traffic.protocol import TravelModel
from evfleet.units import SECONDS_PER_DAY

#: Bin width of the internal (tick-resolution) power histogram, kW; outputs aggregate it.
HIST_BIN_KW = 0.1

_SERVABLE = np.zeros(len(VehicleStatus), dtype=np.bool_)
_SERVABLE[[VehicleStatus.IDLE, VehicleStatus.WAITING, VehicleStatus.CHARGING]] = True


def _start_day_of_year(replay: TripReplay) -> int:
    start = dt.date(1970, 1, 1) + dt.timedelta(days=replay.period_start_epoch_s // SECONDS_PER_DAY)
    return start.timetuple().tm_yday - 1


def draw_depots(scenario: Scenario, replay: TripReplay, travel: TravelModel) -> npt.NDArray[np.int64]:
    """Depot zone index of each vehicle.

    `fleet.depot_zones` round-robin when given, else drawn (stream "fleet") from the pickup-zone
    distribution of the first demand cycle.
    """
    n = scenario.fleet.size
    if scenario.fleet.depot_zones:
        ids = np.array(scenario.fleet.depot_zones, dtype=np.int64)
        try:
            idx = travel.zone_index(ids)
        except Exception as exc:
            raise ConfigError(f"fleet.depot_zones: {exc}") from None
        return np.asarray(idx[np.arange(n) % len(ids)], dtype=np.int64)
    pu = replay.cycle(0).pickup_zone
    zones, counts = np.unique(pu, return_counts=True)
    gen = stream(scenario.seed, "fleet")
    drawn = gen.choice(zones, size=n, p=counts / counts.sum())
    return np.asarray(travel.zone_index(drawn), dtype=np.int64)


class Simulator:
    """A fleet simulation of one scenario over [start_s, start_s + horizon_s).

    Args:
        scenario: the resolved scenario.
        replay: the demand replay (jobs by time window).
        travel: the travel model (zone indices, expected times, compiled sampler).
        seed: root seed of the random streams (default: scenario.seed).
        start_s: simulation start, s (a multiple of the tick; default 0).
        horizon_s: simulated time, s (default: clock.horizon_s, rounded down to whole ticks).
        soc0, soh0: initial SoC / SoH per vehicle or scalar (default: fleet.initial_soc / initial_soh).
        record: collect time series, daily rows, sessions and strandings (off for fast RL rollouts).
        record_events: keep the event log and its hash (default: output.event_log).
        keep_events: keep event rows in memory (tests; implies record_events).
    """

    def __init__(
        self,
        scenario: Scenario,
        replay: TripReplay,
        travel: TravelModel,
        *,
        seed: int | None = None,
        start_s: int = 0,
        horizon_s: int | None = None,
        soc0: float | npt.ArrayLike | None = None,
        soh0: float | npt.ArrayLike | None = None,
        record: bool = True,
        record_events: bool | None = None,
        keep_events: bool = False,
    ) -> None:
        self.scenario = scenario
        self.replay = replay
        self.travel = travel
        self.seed = scenario.seed if seed is None else int(seed)
        clk = scenario.clock
        self.tick_s = clk.tick_s
        self.decision_interval_s = clk.decision_interval_s
        if start_s % self.tick_s:
            raise ConfigError(f"start_s = {start_s} must be a multiple of clock.tick_s = {self.tick_s}")
        h = clk.horizon_s if horizon_s is None else int(horizon_s)
        h = h - h % self.tick_s
        if h <= 0:
            raise ConfigError(f"horizon {h} s is shorter than one tick ({self.tick_s} s)")
        self.start_s = int(start_s)
        self.horizon_s = h
        self.end_s = self.start_s + h
        n = scenario.fleet.size
        self.n_vehicles = n
        self.bp = make_params(scenario.battery, scenario.fleet.vehicle)
        soc_init = scenario.fleet.initial_soc if soc0 is None else soc0
        soh_init = scenario.fleet.initial_soh if soh0 is None else soh0
        self.bs: BatteryState = new_state(n, self.bp, soc_init, soh_init)
        depots = draw_depots(scenario, replay, travel)
        self.fleet_blocks: FleetBlocks = new_fleet(
            depots, self.bs.energy_kwh / self.bs.capacity_kwh, self.bs.capacity_kwh / self.bp.capacity_nom_kwh,
            float(self.start_s),
        )
        self.F: FleetArrays = fleet_views(self.fleet_blocks)
        self.station_blocks: StationBlocks = make_stations(
            scenario.stations, travel.zone_index, n, scenario.station_names
        )
        self.S: StationArrays = station_views(self.station_blocks)
        self.tk: TravelKernel = travel.kernel(_start_day_of_year(replay))
        self.zone_ids = np.asarray(travel.zone_ids, dtype=np.int32)
        exp = self.tk.expected_duration_s
        self.nearest = np.ascontiguousarray(np.argmin(exp[:, :, self.S.zone], axis=2), dtype=np.int64)
        # range check of dispatch (policy.range_check): energy a job needs beyond the pickup drive = its trip
        # plus the drive from its drop-off to the nearest station (longest over time buckets), plus the reserve
        pol = scenario.policy
        bi = np.arange(exp.shape[0])[:, None]
        zi = np.arange(exp.shape[1])[None, :]
        self._dropoff_reserve_km = self.tk.expected_distance_km[bi, zi, self.S.zone[self.nearest]].max(axis=0)
        self._range_check = bool(pol.range_check)
        self._reserve_kwh = float(pol.reserve_kwh)
        grid = scenario.grid
        limit = np.inf if grid.limit_kw is None else float(grid.limit_kw)
        self.delta_kw = limit if grid.limit_kw is not None else float(scenario.rl.reward_delta_kw)
        rec_events = scenario.output.event_log if record_events is None else bool(record_events)
        rec_events = rec_events or keep_events
        self.record = bool(record)
        self.record_events = rec_events
        retire = scenario.battery.retire_below_soh
        ep = np.zeros(K.N_EP)
        ep[K.EP_TICK] = self.tick_s
        ep[K.EP_TSINT] = scenario.output.timeseries_interval_s
        ep[K.EP_PATIENCE] = scenario.demand.patience_s
        ep[K.EP_RECOVERY] = scenario.fleet.recovery_s
        ep[K.EP_GRID_LIMIT] = limit
        ep[K.EP_DELTA] = self.delta_kw
        ep[K.EP_SHARING] = int(SHARING_NAMES[grid.sharing])
        ep[K.EP_DISPATCH] = int(DISPATCH_NAMES[scenario.policy.dispatch])
        ep[K.EP_MAXPICKUP] = float(scenario.policy.max_pickup_s)
        ep[K.EP_WEEKDAY] = int(replay.start_weekday)
        ep[K.EP_RETIRE] = -1.0 if retire is None else float(retire)
        ep[K.EP_REC_EVENTS] = 1.0 if rec_events else 0.0
        ep[K.EP_RECORD] = 1.0 if record else 0.0
        ep[K.EP_HISTBIN] = HIST_BIN_KW
        ep[K.EP_TOL] = grid.tolerance_kw
        self.ep = ep
        self.grid_limit_kw = limit
        self.headroom_hours = np.asarray(grid.headroom_hours, dtype=np.float64)
        self.headroom_factors = np.asarray(grid.headroom_factors, dtype=np.float64)
        m = len(scenario.stations)
        pmax = float(min(limit, self.S.max_kw.sum()))
        self.ev = np.zeros((max(1 << 15, 40 * n + 256) if rec_events else 1, K.EV_COLS))
        self.se = np.zeros((max(2048, 8 * n + 64) if record else 1, K.SE_COLS))
        self.sd = np.zeros((max(512, 4 * n + 64) if record else 1, K.SD_COLS))
        self.ts = np.zeros((1024 if record else 1, K.TS_FIXED + m))
        self.dy = np.zeros((n * 32 if record else 1, K.DY_COLS))
        self.hist = np.zeros(3 + int(np.ceil(pmax / HIST_BIN_KW)), dtype=np.int64)
        self.heap_t = np.zeros(n + 1)
        self.heap_v = np.zeros(n + 1, dtype=np.int64)
        self.scratch = np.zeros(n)
        self.rng = kernel_state(stream(self.seed, "traffic"))
        self.ctr = np.zeros(K.N_CTR, dtype=np.int64)
        self.acc = np.zeros(K.N_ACC, dtype=np.float64)
        self.ctr[K.C_T] = self.start_s
        self.ctr[K.C_LOADED_UNTIL] = self.start_s
        self.ctr[K.C_LAST_DECISION] = -1
        self.ctr[K.C_NIDLE] = n
        self._pol_off = np.zeros(K.N_POL)
        self._ok = np.zeros(n, np.int8)
        self._oj = np.zeros(n, np.int64)
        self._os = np.zeros(n, np.int64)
        self._orate = np.zeros(n)
        self._otarget = np.zeros(n)
        self.ji, self.jf = _empty_jobs(1024)
        self.recorder = Recorder(self, keep_events=keep_events)
        self._load_jobs_until(self.start_s + self.tick_s)
        K.prepare(self.station_blocks.sf, self.ji, self.ep, self.headroom_hours, self.headroom_factors, self.ctr,
                  self.ev)
        self.view = SimView(self)

    def _world(self) -> tuple[Any, ...]:
        fb, sb = self.fleet_blocks, self.station_blocks
        return (
            fb.vi, fb.vb, fb.vf, sb.si, sb.sf, sb.port, sb.queue, self.ji, self.jf, self.ep, self.headroom_hours,
            self.headroom_factors, self.nearest, self.ctr, self.acc, self.ev, self.se, self.sd, self.ts, self.dy,
            self.hist, self.heap_t, self.heap_v, self.scratch, self.bp, self.bs, self.tk, self.rng,
        )

    # ------------------------------------------------------------------ clock
    @property
    def t_s(self) -> int:
        """Current time, s."""
        return int(self.ctr[K.C_T])

    @property
    def done(self) -> bool:
        """The horizon has been reached."""
        return self.t_s >= self.end_s

    @property
    def next_decision_s(self) -> int:
        """The next decision time (or the horizon end), s."""
        k = (self.t_s - self.start_s) // self.decision_interval_s + 1
        return min(self.end_s, self.start_s + k * self.decision_interval_s)

    # ------------------------------------------------------------------ jobs
    @property
    def jobs_loaded(self) -> int:
        """Jobs loaded so far (ids 0..jobs_loaded-1)."""
        return int(self.ctr[K.C_LOADED])

    def _load_jobs_until(self, t_s: int) -> None:
        """Load jobs so that every job released before t_s (and one boundary further) is present."""
        until = int(self.ctr[K.C_LOADED_UNTIL])
        if until > t_s:
            return
        new_until = (t_s // SECONDS_PER_DAY + 1) * SECONDS_PER_DAY
        jt: JobTable = self.replay.jobs(until, new_until)
        k = jt.size
        n0 = self.jobs_loaded
        if n0 + k > self.ji.shape[1]:
            cap = max(2 * self.ji.shape[1], n0 + k + 1024)
            self.ji, self.jf = _grow_jobs(self.ji, self.jf, n0, cap)
        if k:
            sl = slice(n0, n0 + k)
            ji, jf = self.ji, self.jf
            ji[K.JI_RELEASE, sl] = jt.release_s
            ji[K.JI_PU, sl] = self.travel.zone_index(jt.pickup_zone)
            ji[K.JI_DO, sl] = self.travel.zone_index(jt.dropoff_zone)
            ji[K.JI_STATE, sl] = JobState.ARRIVED
            ji[K.JI_VEHICLE, sl] = -1
            jf[K.JF_DIST, sl] = jt.distance_km
            jf[K.JF_DUR, sl] = jt.duration_s
            jf[K.JF_FARE, sl] = jt.fare
            if self._range_check:
                km = jt.distance_km + self._dropoff_reserve_km[ji[K.JI_DO, sl]]
                jf[K.JF_NEED_KWH, sl] = km * self.bp.consumption_kwh_per_km + self._reserve_kwh
            else:
                jf[K.JF_NEED_KWH, sl] = -np.inf
            jf[K.JF_PICKUP, sl] = -1.0
            jf[K.JF_DROPOFF, sl] = -1.0
        self.ctr[K.C_LOADED] = n0 + k
        self.ctr[K.C_LOADED_UNTIL] = new_until

    # ------------------------------------------------------------------ orders and time
    def apply_orders(self, orders: Orders) -> None:
        """Validate and apply a policy's orders at the current time (see evfleet.sim.api for the rules).

        Raises:
            SimulationError: naming the vehicle and the broken rule; nothing is applied then.
        """
        n = self.n_vehicles
        orders.validate(n, len(self.scenario.stations))
        self.ctr[K.C_LAST_DECISION] = self.ctr[K.C_T]
        kind = np.asarray(orders.kind, dtype=np.int8)
        if not kind.any():
            return
        job = np.asarray(orders.job, dtype=np.int64)
        if job.max() >= 0:
            vs = np.flatnonzero((kind == OrderKind.SERVE) & (job >= 0))
            jobs = job[vs]
            fr = int(self.ctr[K.C_RELEASED])
            for v, j in zip(vs.tolist(), jobs.tolist(), strict=True):
                status = VehicleStatus(int(self.F.status[v]))
                if status in (VehicleStatus.RECOVERY, VehicleStatus.RETIRED):
                    continue
                if j >= fr:
                    raise SimulationError(f"vehicle {v}: serve job {j}: no such released job (released: 0..{fr - 1})")
                js = JobState(int(self.ji[K.JI_STATE, j]))
                if js != JobState.ARRIVED:
                    raise SimulationError(
                        f"vehicle {v}: serve job {j}: the job is {js.name}; only waiting (ARRIVED) jobs can be served"
                    )
                if not _SERVABLE[status]:
                    raise SimulationError(
                        f"vehicle {v}: serve job {j}: the vehicle is {status.name}; only IDLE, WAITING or CHARGING "
                        "vehicles can take a job (a vehicle on a job or driving finishes its leg first)"
                    )
        w = self._world()
        K.apply_orders(
            w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[9], w[12], w[13], w[14], w[15], w[16], w[21], w[22],
            self.bp, self.bs, self.tk, self.rng,
            kind, job, np.asarray(orders.station, dtype=np.int64),
            np.asarray(orders.rate_kw, dtype=np.float64), np.asarray(orders.target_soc, dtype=np.float64),
        )

    def native_policy_array(self, spec: NativePolicySpec) -> npt.NDArray[np.float64]:
        """The kernel's parameter array for a compiled threshold policy."""
        pol = np.zeros(K.N_POL)
        pol[K.POL_ON] = 1.0
        pol[K.POL_KIND] = spec.kind
        pol[K.POL_LOW] = spec.low_soc
        pol[K.POL_HIGH] = spec.high_soc
        pol[K.POL_RATE] = spec.rate_kw
        pol[K.POL_LEVEL] = spec.level_soc
        pol[K.POL_WSTART] = spec.window_start_h
        pol[K.POL_WEND] = spec.window_end_h
        pol[K.POL_INTERVAL] = self.decision_interval_s
        pol[K.POL_START] = self.start_s
        return pol

    def advance_until(self, t_s: int, native: NativePolicySpec | None = None) -> StepStats:
        """Simulate until t_s (a tick multiple, <= the horizon end); return what happened meanwhile.

        Args:
            t_s: the time to reach, s.
            native: a compiled threshold policy deciding at every decision time on the way (the fast path
                of `evfleet run`); None: no decisions (the caller applies orders between calls).
        """
        t_s = int(t_s)
        t0 = self.t_s
        if t_s < t0 or t_s > self.end_s or (t_s - self.start_s) % self.tick_s:
            raise SimulationError(
                f"advance_until({t_s}): must be a multiple of the tick ({self.tick_s} s) in [{t0}, {self.end_s}]"
            )
        c0 = self.ctr.copy()
        a0 = self.acc.copy()
        self.acc[K.A_STEP_PEAK_KW] = 0.0
        while self.t_s < t_s:
            self._load_jobs_until(min(t_s, self.t_s + SECONDS_PER_DAY) + self.tick_s)
            pol = self._pol_off if native is None else self.native_policy_array(native)
            code = K.advance(  # type: ignore[call-arg]
                *self._world(), t_s, pol, self._ok, self._oj, self._os, self._orate, self._otarget
            )
            if code == K.NEED_FLUSH:
                self.recorder.drain()
            elif code == K.NEED_GROW:  # a tick may log more events than the buffer holds: enlarge it
                self.ev = np.zeros((2 * self.ev.shape[0], K.EV_COLS))
        excess = max(self.acc[K.A_MAX_STATION_EXCESS_KW], self.acc[K.A_MAX_GRID_EXCESS_KW])
        if excess > self.scenario.grid.tolerance_kw:
            raise SimulationError(
                f"a station or grid limit was exceeded by {excess:.3g} kW, more than grid.tolerance_kw = "
                f"{self.scenario.grid.tolerance_kw:g} (an engine bug: allocations must respect the limits)"
            )
        return StepStats(
            t0_s=t0,
            t1_s=self.t_s,
            jobs_released=int(self.ctr[K.C_RELEASED] - c0[K.C_RELEASED]),
            jobs_completed=int(self.ctr[K.C_COMPLETED] - c0[K.C_COMPLETED]),
            jobs_rejected=int(self.ctr[K.C_REJECTED] - c0[K.C_REJECTED]),
            jobs_failed=int(self.ctr[K.C_FAILED] - c0[K.C_FAILED]),
            revenue=float(self.acc[K.A_REVENUE] - a0[K.A_REVENUE]),
            capacity_loss_kwh=float(self.acc[K.A_CAP_LOSS_KWH] - a0[K.A_CAP_LOSS_KWH]),
            energy_grid_kwh=float(self.acc[K.A_GRID_KWH] - a0[K.A_GRID_KWH]),
            grid_peak_kw=float(self.acc[K.A_STEP_PEAK_KW]),
            grid_excess_kwh=float(self.acc[K.A_EXCESS_KWH] - a0[K.A_EXCESS_KWH]),
            strandings=int(self.ctr[K.C_STRANDINGS] - c0[K.C_STRANDINGS]),
        )

    # ------------------------------------------------------------------ totals
    def totals(self) -> dict[str, Any]:
        """Running totals (counts, energies, distances) since the start."""
        c, a = self.ctr, self.acc
        released = int(c[K.C_RELEASED])
        done = int(c[K.C_COMPLETED] + c[K.C_REJECTED] + c[K.C_FAILED])
        return {
            "t_s": self.t_s,
            "jobs_released": released,
            "jobs_completed": int(c[K.C_COMPLETED]),
            "jobs_rejected": int(c[K.C_REJECTED]),
            "jobs_failed": int(c[K.C_FAILED]),
            "jobs_pending": released - done,
            "strandings": int(c[K.C_STRANDINGS]),
            "vehicles_retired": int(c[K.C_RETIRED]),
            "revenue_total": float(a[K.A_REVENUE]),
            "energy_charged_grid_kwh": float(a[K.A_GRID_KWH]),
            "energy_charged_battery_kwh": float(a[K.A_BATT_KWH]),
            "energy_recovery_kwh": float(a[K.A_RECOVERY_KWH]),
            "distance_km": float(a[K.A_DIST_KM]),
            "deadhead_km": float(a[K.A_DEADHEAD_KM]),
            "capacity_loss_kwh": float(a[K.A_CAP_LOSS_KWH]),
            "grid_peak_kw": float(a[K.A_PEAK_KW]),
            "grid_excess_kwh": float(a[K.A_EXCESS_KWH]),
            "seconds_above_delta": int(c[K.C_ABOVE_TICKS]) * self.tick_s,
            "max_station_excess_kw": float(a[K.A_MAX_STATION_EXCESS_KW]),
            "max_grid_excess_kw": float(a[K.A_MAX_GRID_EXCESS_KW]),
        }

    def _state_items(self) -> list[tuple[str, npt.NDArray[Any]]]:
        n = self.jobs_loaded
        items: list[tuple[str, npt.NDArray[Any]]] = [
            ("vi", self.fleet_blocks.vi), ("vb", self.fleet_blocks.vb), ("vf", self.fleet_blocks.vf),
            ("si", self.station_blocks.si), ("sf", self.station_blocks.sf), ("port", self.station_blocks.port),
            ("queue", self.station_blocks.queue), ("ji", self.ji[:, :n]), ("jf", self.jf[:, :n]),
            ("ctr", self.ctr), ("acc", self.acc), ("rng", self.rng), ("hist", self.hist),
        ]
        items += [(f"bs.{name}", arr) for name, arr in zip(self.bs._fields, self.bs, strict=True)]
        return items

    def state_hash(self) -> str:
        """sha256 over the whole mutable state (determinism checks; buffer counters excluded)."""
        h = hashlib.sha256()
        for name, arr in self._state_items():
            if name == "ctr":
                arr = arr.copy()
                arr[[K.C_NEV, K.C_NSESS, K.C_NSTRAND, K.C_NTS, K.C_NDAILY, K.C_HEAP]] = 0
            elif name == "acc":
                arr = arr.copy()
                arr[K.A_STEP_PEAK_KW] = 0.0  # a per-call statistic
            h.update(np.ascontiguousarray(arr).tobytes())
        return h.hexdigest()

    def state_arrays(self) -> dict[str, npt.NDArray[Any]]:
        """Every array of the mutable state, by name (checkpoints; restore with `load_state_arrays`)."""
        self.recorder.drain()
        return {name: arr.copy() for name, arr in self._state_items()}

    def load_state_arrays(self, arrays: dict[str, npt.NDArray[Any]]) -> None:
        """Restore the state written by `state_arrays` (in place, so views stay valid)."""
        self.recorder.drain()
        n = int(arrays["ctr"][K.C_LOADED])
        self.ji, self.jf = _empty_jobs(max(1024, n + 1024))
        np.copyto(self.ctr, arrays["ctr"])  # first: the job slices below use its job count
        for name, arr in self._state_items():
            if name in ("ji", "jf"):
                arr[:, :n] = arrays[name]
            else:
                np.copyto(arr, arrays[name])
        for c in (K.C_NEV, K.C_NSESS, K.C_NSTRAND, K.C_NTS, K.C_NDAILY):
            self.ctr[c] = 0

    # ------------------------------------------------------------------ SimView source
    def view_arrays(self) -> dict[str, npt.NDArray[np.generic]]:
        """Live arrays behind a SimView."""
        F, S = self.F, self.S
        return {
            "status": F.status, "zone": F.zone, "dest_zone": F.dest, "depot": F.depot, "soc": F.soc,
            "soh": F.soh, "energy_kwh": self.bs.energy_kwh, "capacity_kwh": self.bs.capacity_kwh,
            "odometer_km": F.odometer_km, "busy_until_s": F.busy_until_s, "job": F.job, "station": F.station,
            "charge_rate_kw": F.rate_kw, "charge_target_soc": F.target_soc, "charge_pending": F.charge_pending,
            "held": F.held, "power_kw": F.power_kw, "station_zone": S.zone, "station_ports": S.n_ports,
            "station_port_max_kw": S.port_max_kw, "station_max_kw": S.max_kw, "station_limit_kw": S.limit_kw,
            "station_efficiency": S.efficiency, "station_ports_busy": S.busy, "station_queue_len": S.queue_len,
            "station_power_kw": S.power_kw, "zone_ids": self.zone_ids,
        }

    def view_scalars(self) -> dict[str, int | float]:
        """Constant scalars of a SimView."""
        return {
            "tick_s": self.tick_s, "decision_interval_s": self.decision_interval_s, "horizon_s": self.horizon_s,
            "start_weekday": int(self.replay.start_weekday), "n_vehicles": self.n_vehicles,
            "n_stations": len(self.scenario.stations), "n_zones": int(self.tk.n_zones),
            "capacity_nominal_kwh": float(self.bp.capacity_nom_kwh),
            "vehicle_max_charge_kw": float(self.bp.max_charge_kw), "grid_limit_kw": float(self.grid_limit_kw),
            "delta_kw": float(self.delta_kw),
        }

    def view_dynamic(self, name: str) -> int | float:
        """Time-varying scalars of a SimView."""
        c, a = self.ctr, self.acc
        if name == "t_s":
            return int(c[K.C_T])
        if name == "time_bucket":
            return int(time_bucket(self.tk, float(c[K.C_T]), int(self.ep[K.EP_WEEKDAY])))
        if name == "grid_power_kw":
            return float(self.S.power_kw.sum())
        if name == "n_waiting":
            h, fr = int(c[K.C_HEAD]), int(c[K.C_RELEASED])
            return int(np.count_nonzero(self.ji[K.JI_STATE, h:fr] == JobState.ARRIVED))
        if name == "jobs_completed":
            return int(c[K.C_COMPLETED])
        if name == "jobs_rejected":
            return int(c[K.C_REJECTED])
        if name == "jobs_failed":
            return int(c[K.C_FAILED])
        if name == "revenue":
            return float(a[K.A_REVENUE])
        if name == "strandings":
            return int(c[K.C_STRANDINGS])
        raise AttributeError(name)

    def view_waiting_jobs(self) -> WaitingJobs:
        """Waiting (ARRIVED) jobs, in release order."""
        h, fr = int(self.ctr[K.C_HEAD]), int(self.ctr[K.C_RELEASED])
        idx = h + np.flatnonzero(self.ji[K.JI_STATE, h:fr] == JobState.ARRIVED)
        rel = self.ji[K.JI_RELEASE, idx]
        return WaitingJobs(
            job=idx.astype(np.int64), release_s=rel.copy(), pickup_zone=self.ji[K.JI_PU, idx].astype(np.int32),
            dropoff_zone=self.ji[K.JI_DO, idx].astype(np.int32), distance_km=self.jf[K.JF_DIST, idx],
            fare=self.jf[K.JF_FARE, idx], expires_s=rel + self.scenario.demand.patience_s,
        )

    def view_expected_duration_s(self, bucket: int | None) -> npt.NDArray[np.float64]:
        """Expected travel times of a bucket (read-only)."""
        b = int(self.view_dynamic("time_bucket")) if bucket is None else int(bucket)
        out = self.tk.expected_duration_s[b].view()
        out.flags.writeable = False
        return out

    def view_nearest_station(self, zone: npt.ArrayLike | None) -> npt.NDArray[np.int64]:
        """Nearest station of zone indices in the current bucket."""
        b = int(self.view_dynamic("time_bucket"))
        z = self.F.zone if zone is None else np.asarray(zone, dtype=np.int64)
        return self.nearest[b, z]


def _empty_jobs(cap: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    ji = np.zeros((K.N_JI, cap), np.int64)
    ji[K.JI_VEHICLE] = -1
    jf = np.zeros((K.N_JF, cap))
    jf[K.JF_PICKUP] = -1.0
    jf[K.JF_DROPOFF] = -1.0
    return ji, jf


def _grow_jobs(
    ji: npt.NDArray[np.int64], jf: npt.NDArray[np.float64], n: int, cap: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    ji2, jf2 = _empty_jobs(cap)
    ji2[:, :n] = ji[:, :n]
    jf2[:, :n] = jf[:, :n]
    return ji2, jf2
