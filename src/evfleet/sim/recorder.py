"""The recorder: drains the kernel's preallocated buffers into column arrays (no per-tick Python objects).

The kernel appends rows to fixed-size float64 buffers; whenever one is nearly full (and at the end) the
Recorder copies the filled rows into a list of chunks and resets the counters. `tables()` returns plain
numpy columns for every output table; `evfleet.experiments` turns them into files.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from evfleet.sim import kernel as K

if TYPE_CHECKING:  # pragma: no cover
    from evfleet.sim.engine import Simulator

Columns = dict[str, npt.NDArray[Any]]

STATUS_COLUMNS = (
    "n_idle", "n_to_pickup", "n_with_passenger", "n_to_charger", "n_waiting", "n_charging", "n_recovery", "n_retired",
)


class Recorder:
    """Collects the drained buffer rows of one Simulator.

    Args:
        sim: the simulator whose buffers are drained.
        keep_events: keep event-log rows in memory (the hash is always kept when events are recorded).
    """

    def __init__(self, sim: Simulator, keep_events: bool = False) -> None:
        self._sim = sim
        self.keep_events = keep_events
        self.chunks: dict[str, list[npt.NDArray[np.float64]]] = {"ev": [], "se": [], "sd": [], "ts": [], "dy": []}
        self._hash = hashlib.sha256()
        self.n_events = 0

    def drain(self) -> None:
        """Move filled buffer rows into chunks and reset the kernel's counters."""
        sim = self._sim
        ctr = sim.ctr
        for key, c in (("ev", K.C_NEV), ("se", K.C_NSESS), ("sd", K.C_NSTRAND), ("ts", K.C_NTS), ("dy", K.C_NDAILY)):
            k = int(ctr[c])
            if k == 0:
                continue
            rows = getattr(sim, key)[:k].copy()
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
            return hashlib.sha256(self._rows("ev", K.EV_COLS).tobytes()).hexdigest()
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
        """Event log rows (when kept), shape (n, 5): t_s, vehicle, kind, a, soc."""
        return self._rows("ev", K.EV_COLS)

    def events(self) -> Columns:
        """Event log (when kept): t_s, vehicle, kind (EventKind), a (job or station), soc (after)."""
        r = self._rows("ev", K.EV_COLS)
        return {
            "t_s": r[:, 0], "vehicle": r[:, 1].astype(np.int32), "kind": r[:, 2].astype(np.int8),
            "a": r[:, 3].astype(np.int64), "soc": r[:, 4],
        }

    def sessions(self) -> Columns:
        """Charging sessions (docs/run-directory.md, sessions.parquet)."""
        r = self._rows("se", K.SE_COLS)
        return {
            "vehicle": r[:, 0].astype(np.int32), "station": r[:, 1].astype(np.int32),
            "arrive_s": np.round(r[:, 2]).astype(np.int64), "start_s": np.round(r[:, 3]).astype(np.int64),
            "end_s": np.round(r[:, 4]).astype(np.int64), "energy_battery_kwh": r[:, 5], "energy_grid_kwh": r[:, 6],
            "soc_start": r[:, 7], "soc_end": r[:, 8],
        }

    def strandings(self) -> Columns:
        """Strandings (strandings.parquet); zone as a zone id."""
        r = self._rows("sd", K.SD_COLS)
        zone_ids = self._sim.zone_ids
        return {
            "vehicle": r[:, 0].astype(np.int32), "time_s": np.round(r[:, 1]).astype(np.int64),
            "zone": zone_ids[r[:, 2].astype(np.int64)].astype(np.int32), "job": r[:, 3].astype(np.int64),
            "status": r[:, 4].astype(np.int8),
        }

    def timeseries(self) -> Columns:
        """Fleet time series (timeseries.parquet)."""
        m = len(self._sim.scenario.stations)
        r = self._rows("ts", K.TS_FIXED + m)
        out: Columns = {"time_s": r[:, 0].astype(np.int64), "grid_kw": r[:, 1], "grid_kw_peak": r[:, 2]}
        for s in range(m):
            out[f"station_{s}_kw"] = r[:, K.TS_FIXED + s]
        for i, name in enumerate(STATUS_COLUMNS):
            out[name] = r[:, 3 + i].astype(np.int32)
        out["jobs_waiting"] = r[:, 11].astype(np.int32)
        out["completed_cum"] = r[:, 12].astype(np.int64)
        out["revenue_cum"] = r[:, 13]
        out["soh_median"] = r[:, 14]
        return out

    def daily(self) -> Columns:
        """Per-vehicle daily state (vehicles_daily.parquet); per-day quantities differenced from cumulatives."""
        n = self._sim.n_vehicles
        r = self._rows("dy", K.DY_COLS)
        days = r.shape[0] // n
        r = r[: days * n]

        def per_day(col: int) -> npt.NDArray[np.float64]:
            cum = r[:, col].reshape(days, n)
            d = np.diff(cum, axis=0, prepend=np.zeros((1, n)))
            return d.reshape(-1)

        return {
            "day": r[:, 0].astype(np.int32), "vehicle": r[:, 1].astype(np.int32), "soh": r[:, 2], "soc": r[:, 3],
            "odometer_km": r[:, 4], "energy_charged_kwh": per_day(5), "trips": per_day(6).astype(np.int32),
            "revenue": per_day(7), "status": r[:, 8].astype(np.int8), "retired": r[:, 9] > 0.5,
        }

    def jobs(self) -> Columns:
        """Job outcomes of every released job (jobs.parquet); zones as zone ids."""
        sim = self._sim
        n = int(sim.ctr[K.C_RELEASED])
        ji, jf = sim.ji, sim.jf
        z = sim.zone_ids

        def t(a: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
            return np.where(a < 0, -1, np.round(a)).astype(np.int64)

        return {
            "job": np.arange(n, dtype=np.int64), "release_s": ji[K.JI_RELEASE, :n].copy(),
            "pickup_zone": z[ji[K.JI_PU, :n]], "dropoff_zone": z[ji[K.JI_DO, :n]],
            "state": ji[K.JI_STATE, :n].astype(np.int8), "vehicle": ji[K.JI_VEHICLE, :n].astype(np.int32),
            "pickup_s": t(jf[K.JF_PICKUP, :n]), "dropoff_s": t(jf[K.JF_DROPOFF, :n]), "fare": jf[K.JF_FARE, :n].copy(),
        }

    def power_hist(self, bin_kw: float = 10.0) -> Columns:
        """Seconds of fleet grid power per bin (power_hist.parquet): an exact-0 bin, then `bin_kw` bins from 0."""
        sim = self._sim
        h = sim.hist
        w = sim.ep[K.EP_HISTBIN]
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
        sim = self._sim
        h = sim.hist.astype(np.float64)
        tot = h.sum()
        if tot <= 0:
            return 0.0
        c = np.cumsum(h) / tot
        i = int(np.searchsorted(c, q, side="left"))
        if i == 0:
            return 0.0
        return float((i - 1) * sim.ep[K.EP_HISTBIN])  # lower edge of its bin: never above the true value

    def state_arrays(self) -> dict[str, npt.NDArray[Any]]:
        """Recorded rows so far (for checkpoints)."""
        self.drain()
        out: dict[str, npt.NDArray[Any]] = {}
        for key, cols in (("ev", K.EV_COLS), ("se", K.SE_COLS), ("sd", K.SD_COLS), ("dy", K.DY_COLS)):
            out[f"rec.{key}"] = self._rows(key, cols)
        out["rec.ts"] = self._rows("ts", K.TS_FIXED + len(self._sim.scenario.stations))
        return out

    def load_state_arrays(self, arrays: dict[str, npt.NDArray[Any]]) -> None:
        """Restore rows written by `state_arrays`."""
        for key in ("ev", "se", "sd", "ts", "dy"):
            a = arrays[f"rec.{key}"]
            self.chunks[key] = [a.copy()] if a.shape[0] else []
        self.n_events = int(self.chunks["ev"][0].shape[0]) if self.chunks["ev"] else 0
