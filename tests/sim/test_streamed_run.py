"""A run's streamed tables read back equal the in-memory tables of the same simulation, row for row."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import base_scenario
from evfleet.config.sim import OutputConfig
from evfleet.experiments import table_stream
from evfleet.experiments.runner import prepare, run_scenario
from evfleet.io import is_temp_name
from evfleet.policies import make_policy
from evfleet.sim.engine import Simulator
from evfleet.units import SECONDS_PER_DAY


def test_streamed_tables_equal_the_in_memory_tables(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every streamed file (tiny row groups, job rows and event log on) equals the recorder's in-memory table."""
    monkeypatch.setattr(table_stream, "ROW_GROUP_ROWS", 500)
    sc = base_scenario(**{"demand.scale": 3.0, "clock.horizon_days": 3.0, "output.job_outcomes": True,
                          "output.event_log": True, "output.timeseries_interval_s": 900,
                          "traffic.cache_dir": str(tmp_path / "cache")})
    ctx = prepare(sc)
    out = tmp_path / "run"
    summary = run_scenario(sc, out, context=ctx)
    sim = Simulator(sc, ctx.replay(sc), ctx.travel, keep_events=True)
    native = make_policy(sc.policy, sc).native_spec()  # type: ignore[attr-defined]
    while not sim.done:  # the runner's compiled fast path, day by day
        sim.advance_until(min(sim.end_s, (sim.t_s // SECONDS_PER_DAY + 1) * SECONDS_PER_DAY), native=native)
    rec = sim.recorder
    assert sim.job_base > 0  # jobs left the arrays on the way
    expected: dict[str, dict[str, Any]] = {
        "jobs": rec.jobs(), "events": rec.events(), "sessions": rec.sessions(), "strandings": rec.strandings(),
        "vehicles_daily": rec.daily(), "timeseries": rec.timeseries(), "jobs_zone_hour": rec.zone_hour(),
    }
    assert summary["event_log_sha256"] == rec.event_log_sha256
    for name, cols in expected.items():
        t = pq.read_table(out / f"{name}.parquet")
        assert t.column_names == list(cols), name
        n = len(next(iter(cols.values())))
        assert t.num_rows == n and (n > 0 or name == "strandings"), name  # none strand here: an empty table
        for k, v in cols.items():
            got = t.column(k).to_numpy()
            assert got.dtype == np.asarray(v).dtype, (name, k)
            np.testing.assert_array_equal(got, v, err_msg=f"{name}.{k}")
    assert pq.ParquetFile(out / "jobs.parquet").metadata.num_row_groups > 1
    assert not [p.name for p in out.iterdir() if is_temp_name(p.name)]  # no temporary file left


def test_job_rows_are_off_by_default_and_the_counts_match_the_summary(tmp_path: Path) -> None:
    """By default a run writes no per-job table, and its zone-hour counts sum to the summary's job counts."""
    sc = base_scenario(**{"clock.horizon_days": 1.0, "traffic.cache_dir": str(tmp_path / "cache")})
    assert OutputConfig().job_outcomes is False
    out = tmp_path / "run"
    s = run_scenario(sc, out, context=prepare(sc))
    assert not (out / "jobs.parquet").exists()
    zh = pq.read_table(out / "jobs_zone_hour.parquet")
    for name in ("released", "completed", "rejected", "failed", "pending"):
        assert int(np.sum(zh.column(name).to_numpy())) == s[f"jobs_{name}"], name


def test_figures_without_job_rows_equal_those_from_jobs_parquet(tmp_path: Path) -> None:
    """A run that kept no job rows gives the same passenger hours, median wait and map counts (from the counts)."""
    from evfleet.experiments.plots import zone_outcomes
    from evfleet.experiments.rundir import read_run
    from evfleet.experiments.validate import operating_figures

    sc = base_scenario(**{"demand.scale": 3.0, "clock.horizon_days": 3.0, "output.job_outcomes": True,
                          "traffic.cache_dir": str(tmp_path / "cache")})
    out = tmp_path / "run"
    run_scenario(sc, out, context=prepare(sc))
    with_rows = {f.key: f.value for f in operating_figures(read_run(out))}
    map_rows = zone_outcomes(read_run(out))
    (out / "jobs.parquet").unlink()
    counts = {f.key: f.value for f in operating_figures(read_run(out))}
    assert with_rows["passenger_hours_per_vehicle_day"] > 0 and with_rows["median_pickup_wait_min"] > 0
    np.testing.assert_equal(counts, with_rows)  # NaN where the summary lacks a key, in both
    map_counts = zone_outcomes(read_run(out))
    for k in ("zone", "served", "lost", "strandings"):
        np.testing.assert_array_equal(getattr(map_counts, k), getattr(map_rows, k), err_msg=k)
