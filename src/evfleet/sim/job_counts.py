"""Outcomes of ride requests counted per pickup zone and hour of day.

This is what a run keeps of the requests by default (one row per request only when `output.job_outcomes`
asks), so memory does not grow with the demand. Besides the counts it keeps what `evfleet validate` reads
from the job rows otherwise: the seconds with a passenger (per zone and hour) and the distribution of the
wait from request to pickup (whole seconds, as jobs.parquet stores the times), so both figures are exact.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from evfleet.arrays import F64, I32, I64
from evfleet.demand.jobs import JobState
from evfleet.units import SECONDS_PER_DAY

#: Count columns of the zone-hour table, in order (`pending` = released - completed - rejected - failed).
COUNT_COLUMNS = ("released", "completed", "rejected", "failed")
_STATE_COL = {JobState.COMPLETE: 1, JobState.REJECTED: 2, JobState.FAILED: 3}
_N_STATES = len(JobState)
_PASSENGER = len(COUNT_COLUMNS)  # column of counts: seconds with a passenger (picked up and dropped off)


def whole_seconds(t: F64) -> I64:
    """Event times rounded to whole seconds, -1 where the event did not happen (negative): jobs.parquet's rule."""
    return np.where(t < 0, -1, np.round(t)).astype(np.int64)


class ZoneHourCounts:
    """Counts of released, completed, rejected and failed requests by (pickup zone index, hour of release).

    Also the seconds with a passenger by zone and hour, and a histogram of pickup waits (`wait_hist[w]`:
    requests picked up w whole seconds after their release).

    Args:
        n_zones: number of zones (indices 0..n_zones-1).
    """

    def __init__(self, n_zones: int) -> None:
        self.counts = np.zeros((int(n_zones) * 24, len(COUNT_COLUMNS) + 1), dtype=np.int64)
        self.wait_hist = np.zeros(0, dtype=np.int64)

    def add(self, release_s: I64, zone: I64, state: npt.NDArray[Any],
            pickup_s: F64 | None = None, dropoff_s: F64 | None = None) -> None:
        """Count requests released at release_s (sim s; hour = hour of day) in zone indices, by their state.

        pickup_s, dropoff_s: their pickup and drop-off times (negative: not yet / never), for the passenger
        seconds and the wait histogram.
        """
        rel = np.asarray(release_s, np.int64)
        key = np.asarray(zone, np.int64) * 24 + (rel % SECONDS_PER_DAY) // 3600
        m = self.counts.shape[0]
        by_state = np.bincount(key * _N_STATES + np.asarray(state, np.int64), minlength=m * _N_STATES)
        by_state = by_state.reshape(m, _N_STATES)
        self.counts[:, 0] += by_state.sum(axis=1)
        for s, col in _STATE_COL.items():
            self.counts[:, col] += by_state[:, s]
        if pickup_s is None or dropoff_s is None:
            return
        got = np.flatnonzero(np.asarray(pickup_s) >= 0)  # picked up (most requests of a dense city never are)
        pu, do, key, rel = whole_seconds(pickup_s[got]), whole_seconds(dropoff_s[got]), key[got], rel[got]
        done = do >= 0
        self.counts[:, _PASSENGER] += np.bincount(key[done], weights=(do - pu)[done], minlength=m).astype(np.int64)
        if got.size:
            w = np.bincount(pu - rel)
            if w.size > self.wait_hist.size:
                self.wait_hist = np.concatenate([self.wait_hist, np.zeros(w.size - self.wait_hist.size, np.int64)])
            self.wait_hist[: w.size] += w

    def merged(self, extra: ZoneHourCounts | None) -> ZoneHourCounts:
        """These counts plus `extra`'s (a new object)."""
        out = ZoneHourCounts(self.counts.shape[0] // 24)
        out.counts += self.counts
        out.wait_hist = self.wait_hist.copy()
        if extra is not None:
            out.counts += extra.counts
            k = max(out.wait_hist.size, extra.wait_hist.size)
            out.wait_hist = np.pad(out.wait_hist, (0, k - out.wait_hist.size))
            out.wait_hist[: extra.wait_hist.size] += extra.wait_hist
        return out

    def columns(self, zone_ids: I32, extra: ZoneHourCounts | None = None) -> dict[str, Any]:
        """Rows with at least one release: zone (id), hour, the counts (plus `extra`'s), pending, passenger_s."""
        c = self.merged(extra).counts
        rows = np.flatnonzero(c[:, 0] > 0)
        out: dict[str, Any] = {
            "zone": np.asarray(zone_ids, np.int32)[rows // 24], "hour": (rows % 24).astype(np.int8),
        }
        for i, name in enumerate(COUNT_COLUMNS):
            out[name] = c[rows, i]
        out["pending"] = c[rows, 0] - c[rows, 1:_PASSENGER].sum(axis=1)
        out["passenger_s"] = c[rows, _PASSENGER]
        return out

    def wait_columns(self, extra: ZoneHourCounts | None = None) -> dict[str, Any]:
        """The pickup-wait histogram (plus `extra`'s): wait_s (whole seconds) and jobs, bins with a job only."""
        h = self.merged(extra).wait_hist
        w = np.flatnonzero(h)
        return {"wait_s": w.astype(np.int64), "jobs": h[w]}
