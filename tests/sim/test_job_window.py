"""The engine's job window: finished jobs leave the job arrays, so memory stays flat as the horizon grows.

What leaves is counted per zone and hour and, when asked, kept row for row.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from conftest import base_scenario
from evfleet.sim import state as KS
from evfleet.sim.engine import Simulator
from evfleet.sim.recorder import TABLE_BUFFERS

DENSE = {"demand.scale": 6.0, "fleet.size": 4}  # 3,000 requests a day for 4 vehicles: nearly all rejected


def _drop(columns: dict[str, Any]) -> None:
    """A sink that forgets the rows."""


def _run(sim: Simulator) -> Simulator:
    while not sim.done:
        sim.advance_until(min(sim.end_s, sim.t_s + 6 * 3600))
    return sim


def test_job_arrays_do_not_grow_with_the_horizon(make_sim: Callable[..., Simulator]) -> None:
    """With job rows off and tables streamed, 16 days hold no more job columns or rows than 4 days."""
    sizes = {}
    for days in (4, 16):
        sc = base_scenario(**DENSE, **{"clock.horizon_days": float(days)})
        sinks = {name: _drop for name in TABLE_BUFFERS if name != "events"}
        sim = _run(make_sim(sc, keep_jobs=False, sinks=sinks))
        rec = sim.recorder
        assert not rec.job_chunks and not any(rec.chunks.values())
        sizes[days] = (sim.ji.shape[1], sim.jf.shape[1], sim.totals()["jobs_released"])
    assert sizes[16][2] > 3.5 * sizes[4][2]  # four times the requests ...
    assert sizes[16][:2] == sizes[4][:2]  # ... in the same arrays


def test_dropped_jobs_are_kept_row_for_row_and_counted(make_sim: Callable[..., Simulator]) -> None:
    """After jobs left the arrays, `jobs()` lists every released job once and the zone-hour counts add up."""
    sim = _run(make_sim(base_scenario(**DENSE, **{"clock.horizon_days": 3.0})))
    assert sim.job_base > 0
    jobs = sim.recorder.jobs()
    tot = sim.totals()
    np.testing.assert_array_equal(jobs["job"], np.arange(tot["jobs_released"]))
    assert np.all(np.diff(jobs["release_s"]) >= 0)
    assert int((jobs["state"] == 3).sum()) == tot["jobs_completed"]
    zh = sim.recorder.zone_hour()
    for name in ("released", "completed", "rejected", "failed", "pending"):
        assert int(zh[name].sum()) == tot[f"jobs_{name}"], name
    # the per-zone, per-hour split is the one of the job rows
    key = jobs["pickup_zone"].astype(np.int64) * 24 + (jobs["release_s"] % 86_400) // 3600
    k, n = np.unique(key, return_counts=True)
    np.testing.assert_array_equal(np.sort(zh["zone"].astype(np.int64) * 24 + zh["hour"]), k)
    order = np.argsort(zh["zone"].astype(np.int64) * 24 + zh["hour"])
    np.testing.assert_array_equal(zh["released"][order], n)


def test_waiting_jobs_keep_their_ids_after_the_window_moves(make_sim: Callable[..., Simulator]) -> None:
    """Waiting jobs are reported with their run-wide ids (release order), whatever left the arrays before."""
    sim = _run(make_sim(base_scenario(**DENSE, **{"clock.horizon_days": 2.5})))
    assert sim.job_base > 0
    w = sim.view_waiting_jobs()
    assert w.job.size and w.job.min() >= sim.job_base
    jobs = sim.recorder.jobs()
    np.testing.assert_array_equal(jobs["release_s"][w.job], w.release_s)
    assert int(sim.ctr[KS.C_HEAD]) <= int(w.job.min())


def test_dropping_jobs_changes_nothing_with_the_demand_forecast(
    make_sim: Callable[..., Simulator], monkeypatch: Any
) -> None:
    """Demand-seeking repositioning counts past days' requests from the job arrays: the window keeps them.

    The event log of a 4-day run equals that of the same run with nothing ever dropped.
    """
    sc = base_scenario(**DENSE, **{"clock.horizon_days": 4.0, "policy.reposition": "demand-seeking"})
    a = _run(make_sim(sc, keep_events=True))
    assert a.job_base > 0 and int(a.ctr[KS.C_FC_DAYS]) >= 3
    monkeypatch.setattr(Simulator, "_drop_finished_jobs", lambda self: None)
    b = _run(make_sim(sc, keep_events=True))
    assert b.job_base == 0
    assert a.recorder.event_log_sha256 == b.recorder.event_log_sha256
    np.testing.assert_array_equal(a.state.ops.forecast, b.state.ops.forecast)
