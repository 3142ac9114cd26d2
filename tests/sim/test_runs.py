"""Whole runs: determinism, 30-s vs 60-s ticks, checkpoint/resume, the demo end to end, native fast path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import base_scenario
from evfleet.cli import main
from evfleet.config import load_builtin
from evfleet.experiments.rundir import read_run
from evfleet.experiments.runner import RunContext, prepare, resume_run, run_scenario
from evfleet.policies import EightyTwentyPolicy
from evfleet.sim.api import Orders, SimView

SUMMARY_KEYS = {
    "revenue_total", "jobs_released", "jobs_completed", "jobs_rejected", "jobs_failed", "jobs_pending",
    "strandings", "n_vehicles", "vehicles_retired", "horizon_days", "soh_median_end", "soh_q25_end",
    "soh_q75_end", "soh_yearly", "grid_peak_kw", "grid_p95_kw", "grid_limit_kw", "hours_above_limit",
    "energy_charged_grid_kwh", "energy_charged_battery_kwh", "distance_km", "deadhead_km", "event_log_sha256",
    "wall_time_s",
}


@pytest.fixture(scope="module")
def tiny_ctx(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, RunContext]:
    """The tiny scenario with the event log on, and its prepared inputs (travel model cached in a temp dir)."""
    cache = tmp_path_factory.mktemp("traffic")
    sc = base_scenario(**{"output.event_log": True, "traffic.cache_dir": str(cache), "fleet.initial_soc": 0.35})
    return sc, prepare(sc)


@pytest.fixture(scope="module")
def demo_ctx(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, RunContext]:
    """The built-in demo scenario and its prepared inputs (travel model cached in a temp dir)."""
    cache = tmp_path_factory.mktemp("traffic-demo")
    sc = load_builtin("demo").with_overrides({"traffic.cache_dir": str(cache)})
    return sc, prepare(sc)


def _strip(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if k != "wall_time_s"}


def test_same_seed_same_summary_and_event_hash(tiny_ctx: tuple[Any, RunContext]) -> None:
    """Two runs with one seed give the same summary and the same event-log hash."""
    sc, ctx = tiny_ctx
    a = run_scenario(sc, None, context=ctx)
    b = run_scenario(sc, None, context=ctx)
    assert a["event_log_sha256"] is not None
    assert _strip(a) == _strip(b)


def test_different_seed_different_thinning(tiny_ctx: tuple[Any, RunContext]) -> None:
    """Another seed thins the demand differently, so the released jobs and the event hash differ."""
    sc, ctx = tiny_ctx
    s1 = sc.with_overrides({"demand.share": 0.6, "seed": 1})
    s2 = sc.with_overrides({"demand.share": 0.6, "seed": 2})
    j1, j2 = ctx.replay(s1).jobs(0, 86_400), ctx.replay(s2).jobs(0, 86_400)
    assert not np.array_equal(j1.trip_row[: min(j1.size, j2.size)], j2.trip_row[: min(j1.size, j2.size)])
    a, b = run_scenario(s1, None, context=ctx), run_scenario(s2, None, context=ctx)
    assert a["event_log_sha256"] != b["event_log_sha256"]


def test_native_fast_path_equals_python_policy(tiny_ctx: tuple[Any, RunContext]) -> None:
    """The compiled 80-20 fast path gives the same run as the Python policy driven decision by decision."""

    class PythonEightyTwenty(EightyTwentyPolicy):
        def decide(self, view: SimView) -> Orders:
            """The inherited rules, with the fast path disabled (decide is overridden)."""
            return super().decide(view)

    sc, ctx = tiny_ctx
    sc = sc.with_overrides({"clock.horizon_days": 2.0})
    a = run_scenario(sc, None, context=ctx)
    b = run_scenario(sc, None, context=ctx, policy=PythonEightyTwenty())
    assert PythonEightyTwenty().native_spec() is None and EightyTwentyPolicy().native_spec() is not None
    assert _strip(a) == _strip(b)


def test_30s_and_60s_ticks_agree(demo_ctx: tuple[Any, RunContext]) -> None:
    """Revenue, SoH loss and grid energy of the demo week agree within 2 %, 5 % and 2 % at 30-s and 60-s ticks."""
    sc, ctx = demo_ctx
    res: dict[int, list[float]] = {}
    for tick in (30, 60):
        vals = np.zeros(3)
        for seed in (1, 2, 3):
            s = run_scenario(sc.with_overrides({"clock.tick_s": tick, "seed": seed}), None, context=ctx)
            vals += [s["revenue_total"], 1.0 - s["soh_median_end"], s["energy_charged_grid_kwh"]]
        res[tick] = list(vals / 3)
    rel = np.abs(np.array(res[30]) - np.array(res[60])) / np.array(res[60])
    assert rel[0] < 0.02 and rel[1] < 0.05 and rel[2] < 0.02, rel


class _Interrupt(EightyTwentyPolicy):
    """80-20 driven from Python that raises KeyboardInterrupt (like Ctrl-C) once past a time."""

    def __init__(self, stop_s: float | None) -> None:
        super().__init__()
        self.stop_s = stop_s

    def decide(self, view: SimView) -> Orders:
        """80-20 orders, or a KeyboardInterrupt past stop_s."""
        if self.stop_s is not None and view.t_s >= self.stop_s:
            raise KeyboardInterrupt
        return super().decide(view)


def test_checkpoint_resume_identical(tiny_ctx: tuple[Any, RunContext], tmp_path: Path) -> None:
    """A run interrupted (Ctrl-C) and resumed from its checkpoint writes the same results as an uninterrupted one."""
    sc, ctx = tiny_ctx
    sc = sc.with_overrides({"output.checkpoint_every_days": 0.25, "clock.horizon_days": 1.5,
                            "output.job_outcomes": True})
    full, cut = tmp_path / "full", tmp_path / "cut"
    a = run_scenario(sc, full, context=ctx)
    with pytest.raises(KeyboardInterrupt):
        run_scenario(sc, cut, context=ctx, policy=_Interrupt(1.3 * 86_400))  # after the second day's jobs load
    assert not (cut / "summary.json").exists() and (cut / "checkpoint" / "state.npz").exists()
    b = resume_run(cut, context=ctx, policy=_Interrupt(None))
    assert _strip(a) == _strip(b)
    for name in ("timeseries", "vehicles_daily", "jobs", "jobs_zone_hour", "sessions", "strandings", "power_hist",
                 "events"):
        ta, tb = pq.read_table(full / f"{name}.parquet"), pq.read_table(cut / f"{name}.parquet")
        assert ta.equals(tb), name
    assert json.loads((cut / "manifest.json").read_text())["resumed"] is True
    assert not (cut / "checkpoint").exists(), "a finished run removes its checkpoint"


def test_demo_end_to_end(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet run --scenario demo --out DIR` writes the whole run directory and a one-screen summary."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    assert main(["run", "--scenario", "demo", "--days", "2", "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "revenue" in text and "SoH at end" in text
    for name in ("scenario.toml", "manifest.json", "summary.json", "timeseries.parquet", "vehicles_daily.parquet",
                 "jobs_zone_hour.parquet", "sessions.parquet", "strandings.parquet", "power_hist.parquet"):
        assert (out / name).is_file(), name
    assert not (out / "jobs.parquet").exists()  # one row per request only when output.job_outcomes asks
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["jobs_completed"] > 500 and summary["energy_charged_grid_kwh"] > 0
    run = read_run(out)
    ts = run.timeseries()
    assert len(ts.time_s) == 48 and ts.interval_s == 3600
    daily = pq.read_table(out / "vehicles_daily.parquet")
    assert daily.num_rows == 2 * 30
    assert int(np.sum(daily.column("trips").to_numpy())) == summary["jobs_completed"]
    hist = pq.read_table(out / "power_hist.parquet")
    assert int(np.sum(hist.column("seconds").to_numpy())) == 2 * 86_400


@pytest.mark.parametrize("name", ["threshold", "uncontrolled"])
def test_native_fast_path_other_policies(tiny_ctx: tuple[Any, RunContext], name: str) -> None:
    """The compiled fast path of the threshold (with a daily window) and uncontrolled policies equals Python."""
    from evfleet.policies import make_policy

    sc, ctx = tiny_ctx
    sc = sc.with_overrides({"policy.name": name, "policy.low_soc": 0.4, "policy.high_soc": 0.7,
                            "policy.window_start_h": 20.0, "policy.window_end_h": 8.0, "policy.rate_kw": 25.0})
    fast = make_policy(sc.policy)
    assert fast.native_spec() is not None  # type: ignore[attr-defined]

    class Slow:
        """The same rules driven from Python (no native_spec)."""

        name = "slow"

        def reset(self, view: SimView, seed: int) -> None:
            """Nothing to reset."""

        def decide(self, view: SimView) -> Orders:
            """Delegate to the fast policy's Python rules."""
            return fast.decide(view)

    a = run_scenario(sc, None, context=ctx)
    b = run_scenario(sc, None, context=ctx, policy=Slow())
    assert _strip(a) == _strip(b)
