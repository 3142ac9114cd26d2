"""The recorder: drains the kernel's preallocated buffers into column arrays (no per-tick Python objects).

The kernel appends rows to fixed-size float64 buffers; whenever one is nearly full (and at the end) the
Recorder copies the filled rows into a list of chunks and resets the counters. `tables()` returns plain
numpy columns for every output table; `evfleet.experiments` turns them into files.
"""

from __future__ import annotations

import hashlib
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from evfleet.sim import state as KS

Columns = dict[str, npt.NDArray[Any]]


class RecordSource(Protocol):
    """What the recorder reads: the kernel state (re-read on every call: groups are replaced when they grow)."""

    @property
    def state(self) -> KS.KernelState:
        """The kernel state whose record buffers and counters are drained."""
        ...

    @property
    def record_events(self) -> bool:
        """The event log is recorded."""
        ...

    @property
    def n_vehicles(self) -> int:
        """Fleet size."""
        ...

    @property
    def n_stations(self) -> int:
        """Number of stations (time-series columns)."""
        ...

    @property
    def zone_ids(self) -> npt.NDArray[np.int32]:
        """Zone id of each zone index."""
        ...


STATUS_COLUMNS = (
    "n_idle", "n_to_pickup", "n_with_passenger", "n_to_charger", "n_waiting", "n_charging", "n_recovery", "n_retired",
    "n_repositioning",
)
assert len(STATUS_COLUMNS) == KS.N_STATUS


class Recorder:
    """Collects the drained buffer rows of one Simulator.

    Args:
        sim: the simulator (or any `RecordSource`) whose buffers are drained.
        keep_events: keep event-log rows in memory (the hash is always kept when events are recorded).
    """

    def __init__(self, sim: RecordSource, keep_events: bool = False) -> None:
        self._sim = sim
        self.keep_events = keep_events
        self.chunks: dict[str, list[npt.NDArray[np.float64]]] = {key: [] for key in KS.Records._fields}
        self._hash = hashlib.sha256()
        self.n_events = 0

    def drain(self) -> None:
        """Move filled buffer rows into chunks and reset the kernel's counters."""
        state = self._sim.state
        ctr = state.counters.ctr
        for key, buf, c in zip(KS.Records._fields, state.records, KS.RECORD_COUNTERS, strict=True):
            k = int(ctr[c])
            if k == 0:
                continue
            rows = buf[:k].copy()
            if key == "ev":
                self._hash.update(rows.tobytes())
                self.n_events += k
                if self.keep_events:
                    self.chunks["ev"].append(rows)
            else:
                self.chunks[key].append(rows)
            ctr[c] = 0

    @property
    def event_log_sha256(self) -> str | None:
        """sha256 of the event-log rows (float64, C order) so far; None when events are not recorded.

        With `keep_events` the digest is computed over the kept rows, so it survives a checkpoint and
        resume; otherwise it is accumulated as the buffers drain.
        """
        if not self._sim.record_events:
            return None
        self.drain()
        if self.keep_events:
            return hashlib.sha256(self._rows("ev", KS.EV_COLS).tobytes()).hexdigest()
        return self._hash.hexdigest()

    def _rows(self, key: str, cols: int) -> npt.NDArray[np.float64]:
        self.drain()
        parts = self.chunks[key]
        if not parts:
            return np.zeros((0, cols))
        if len(parts) > 1:
            self.chunks[key] = [np.concatenate(parts)]
        return self.chunks[key][0]

    def event_rows(self) -> npt.NDArray[np.float64]:
        """Event log rows (when kept), shape (n, EV_COLS): t_s, vehicle, kind, a, soc."""
        return self._rows("ev", KS.EV_COLS)

    def events(self) -> Columns:
        """Event log (when kept): t_s, vehicle, kind (evfleet.sim.events.EventKind), a (job or station), soc."""
        r = self._rows("ev", KS.EV_COLS)
        return {
            "t_s": r[:, KS.LOG_T], "vehicle": r[:, KS.LOG_VEHICLE].astype(np.int32),
            "kind": r[:, KS.LOG_KIND].astype(np.int8), "a": r[:, KS.LOG_A].astype(np.int64), "soc": r[:, KS.LOG_SOC],
        }

    def sessions(self) -> Columns:
        """Charging sessions (docs/run-directory.md, sessions.parquet)."""
        r = self._rows("se", KS.SE_COLS)

        def t(col: int) -> npt.NDArray[np.int64]:
            return np.round(r[:, col]).astype(np.int64)

        return {
            "vehicle": r[:, KS.SE_VEHICLE].astype(np.int32), "station": r[:, KS.SE_STATION].astype(np.int32),
            "arrive_s": t(KS.SE_ARRIVE), "start_s": t(KS.SE_START), "end_s": t(KS.SE_END),
            "energy_battery_kwh": r[:, KS.SE_KWH], "energy_grid_kwh": r[:, KS.SE_GRID_KWH],
            "soc_start": r[:, KS.SE_SOC_START], "soc_end": r[:, KS.SE_SOC_END],
        }

    def strandings(self) -> Columns:
        """Strandings (strandings.parquet); zone as a zone id."""
        r = self._rows("sd", KS.SD_COLS)
        zone_ids = self._sim.zone_ids
        return {
            "vehicle": r[:, KS.SD_VEHICLE].astype(np.int32), "time_s": np.round(r[:, KS.SD_T]).astype(np.int64),
            "zone": zone_ids[r[:, KS.SD_ZONE].astype(np.int64)].astype(np.int32),
            "job": r[:, KS.SD_JOB].astype(np.int64), "status": r[:, KS.SD_STATUS].astype(np.int8),
        }

    def timeseries(self) -> Columns:
        """Fleet time series (timeseries.parquet)."""
        m = self._sim.n_stations
        r = self._rows("ts", KS.TS_FIXED + m)
        out: Columns = {
            "time_s": r[:, KS.TS_T].astype(np.int64), "grid_kw": r[:, KS.TS_GRID_KW],
            "grid_kw_peak": r[:, KS.TS_PEAK_KW],
        }
        for s in range(m):
            out[f"station_{s}_kw"] = r[:, KS.TS_FIXED + s]
        for i, name in enumerate(STATUS_COLUMNS):
            out[name] = r[:, KS.TS_STATUS + i].astype(np.int32)
        out["jobs_waiting"] = r[:, KS.TS_WAITING].astype(np.int32)
        out["completed_cum"] = r[:, KS.TS_COMPLETED].astype(np.int64)
        out["revenue_cum"] = r[:, KS.TS_REVENUE]
        out["soh_median"] = r[:, KS.TS_SOH_MEDIAN]
        return out

    def daily(self) -> Columns:
        """Per-vehicle daily state (vehicles_daily.parquet); per-day quantities differenced from cumulatives."""
        n = self._sim.n_vehicles
        r = self._rows("dy", KS.DY_COLS)
        days = r.shape[0] // n
        r = r[: days * n]

        def per_day(col: int) -> npt.NDArray[np.float64]:
            cum = r[:, col].reshape(days, n)
            d = np.diff(cum, axis=0, prepend=np.zeros((1, n)))
            return d.reshape(-1)

        return {
            "day": r[:, KS.DY_DAY].astype(np.int32), "vehicle": r[:, KS.DY_VEHICLE].astype(np.int32),
            "soh": r[:, KS.DY_SOH], "soc": r[:, KS.DY_SOC], "odometer_km": r[:, KS.DY_ODO],
            "energy_charged_kwh": per_day(KS.DY_CHARGED), "trips": per_day(KS.DY_TRIPS).astype(np.int32),
            "revenue": per_day(KS.DY_REVENUE), "status": r[:, KS.DY_STATUS].astype(np.int8),
            "retired": r[:, KS.DY_RETIRED] > 0.5,
        }

    def jobs(self) -> Columns:
        """Job outcomes of every released job (jobs.parquet); zones as zone ids."""
        state = self._sim.state
        n = int(state.counters.ctr[KS.C_RELEASED])
        ji, jf = state.jobs
        z = self._sim.zone_ids

        def t(a: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
            return np.where(a < 0, -1, np.round(a)).astype(np.int64)

        return {
            "job": np.arange(n, dtype=np.int64), "release_s": ji[KS.JI_RELEASE, :n].copy(),
            "pickup_zone": z[ji[KS.JI_PU, :n]], "dropoff_zone": z[ji[KS.JI_DO, :n]],
            "state": ji[KS.JI_STATE, :n].astype(np.int8), "vehicle": ji[KS.JI_VEHICLE, :n].astype(np.int32),
            "pickup_s": t(jf[KS.JF_PICKUP, :n]), "dropoff_s": t(jf[KS.JF_DROPOFF, :n]),
            "fare": jf[KS.JF_FARE, :n].copy(),
        }

    def power_hist(self, bin_kw: float = 10.0) -> Columns:
        """Seconds of fleet grid power per bin (power_hist.parquet): an exact-0 bin, then `bin_kw` bins from 0."""
        state = self._sim.state
        h = state.counters.hist
        w = state.params.ep[KS.EP_HISTBIN]
        lo_fine = (np.arange(1, h.shape[0]) - 1) * w
        k = np.floor(lo_fine / bin_kw + 1e-9).astype(np.int64)
        nb = int(k.max()) + 1 if k.size else 1
        secs = np.bincount(k, weights=h[1:], minlength=nb).astype(np.int64)
        last = int(np.flatnonzero(secs)[-1]) + 1 if secs.any() else 0
        secs = secs[:last]
        lo = np.arange(last) * bin_kw
        return {
            "bin_lo_kw": np.concatenate([[0.0], lo]), "bin_hi_kw": np.concatenate([[0.0], lo + bin_kw]),
            "seconds": np.concatenate([[int(h[0])], secs]).astype(np.int64),
        }

    def grid_quantile_kw(self, q: float) -> float:
        """Quantile q of the tick-mean fleet grid power over all ticks so far, kW (within 0.1 kW below)."""
        state = self._sim.state
        h = state.counters.hist.astype(np.float64)
        tot = h.sum()
        if tot <= 0:
            return 0.0
        c = np.cumsum(h) / tot
        i = int(np.searchsorted(c, q, side="left"))
        if i == 0:
            return 0.0
        return float((i - 1) * state.params.ep[KS.EP_HISTBIN])  # lower edge of its bin: never above the true value

    def state_arrays(self) -> dict[str, npt.NDArray[Any]]:
        """Recorded rows so far (for checkpoints)."""
        self.drain()
        out: dict[str, npt.NDArray[Any]] = {}
        for key, buf in zip(KS.Records._fields, self._sim.state.records, strict=True):
            out[f"rec.{key}"] = self._rows(key, buf.shape[1])
        return out

    def load_state_arrays(self, arrays: dict[str, npt.NDArray[Any]]) -> None:
        """Restore rows written by `state_arrays`."""
        for key in KS.Records._fields:
            a = arrays[f"rec.{key}"]
            self.chunks[key] = [a.copy()] if a.shape[0] else []
        self.n_events = int(self.chunks["ev"][0].shape[0]) if self.chunks["ev"] else 0
