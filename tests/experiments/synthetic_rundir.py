"""Small synthetic run directories written per docs/run-directory.md, for the figure and report tests.

The values are made up but shaped like a fleet run (SoH falling per vehicle, revenue accumulating,
charging spikes), so every reader and figure has something non-trivial to draw. Import with
`sys.path.insert(0, str(Path(__file__).parent))` from a test module (pytest runs in importlib mode).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from evfleet.config import load_builtin
from evfleet.units import DAYS_PER_YEAR, SECONDS_PER_DAY

DAY_S = SECONDS_PER_DAY


def write_run(
    out: Path,
    *,
    policy: str = "eighty-twenty",
    city: str = "synthetic",
    name: str | None = None,
    days: int = 21,
    n_vehicles: int = 6,
    seed: int = 0,
    fade_per_day: float = 0.004,
    retire_below_soh: float | None = None,
    grid_limit_kw: float | None = 400.0,
    interval_s: int = 3600,
    with_vehicles_daily: bool = True,
    with_power_hist: bool = True,
    data_quality: dict[str, Any] | None = None,
    overrides: dict[str, Any] | None = None,
) -> Path:
    """Write a finished synthetic run directory at `out` and return it.

    Args:
        out: directory to create.
        policy: policy name recorded in the scenario and manifest.
        city: "synthetic", "nyc" or "chicago" (non-synthetic cities get a file demand source).
        name: scenario name (default: "<city>-synthetic").
        days: simulated days.
        n_vehicles: fleet size.
        seed: seed of the made-up values.
        fade_per_day: mean SoH loss per vehicle-day, fraction.
        retire_below_soh: retirement threshold recorded in the scenario (vehicles below it earn nothing).
        grid_limit_kw: grid limit recorded in the scenario and summary (None = no limit).
        interval_s: time series interval, s.
        with_vehicles_daily: write vehicles_daily.parquet.
        with_power_hist: write power_hist.parquet.
        data_quality: content of data_quality.json (None = no file).
        overrides: further scenario fields by dotted path (e.g. {"battery.model": "yuhas2025_reference"}).
    """
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    scen: dict[str, Any] = {
        "name": name or f"{city}-synthetic",
        "seed": seed,
        "policy.name": policy,
        "fleet.size": n_vehicles,
        "clock.horizon_days": float(days),
        "output.timeseries_interval_s": interval_s,
        "battery.retire_below_soh": retire_below_soh,
        "grid.limit_kw": grid_limit_kw,
    }
    if city != "synthetic":
        scen.update({"demand.path": f"{city}/trips.parquet", "demand.city": city, "demand.source": "file"})
    scenario = load_builtin("demo").with_overrides({**scen, **(overrides or {})})
    (out / "scenario.toml").write_text(scenario.to_toml(), encoding="utf-8")

    # Per-vehicle SoH falls linearly at a vehicle-specific rate; retired vehicles stop earning and aging.
    rate = fade_per_day * rng.uniform(0.6, 1.4, n_vehicles)
    day = np.repeat(np.arange(days, dtype=np.int32), n_vehicles)
    vehicle = np.tile(np.arange(n_vehicles, dtype=np.int32), days)
    soh = 1.0 - rate[vehicle] * (day + 1)
    retired = np.zeros(day.size, dtype=bool)
    if retire_below_soh is not None:
        retired = soh < retire_below_soh
        first = np.full(n_vehicles, days)
        for v in range(n_vehicles):
            below = np.flatnonzero(retired[vehicle == v])
            if below.size:
                first[v] = below[0]
        soh = np.where(retired, 1.0 - rate[vehicle] * (first[vehicle] + 1), soh)
    revenue = np.where(retired, 0.0, rng.uniform(150.0, 250.0, day.size))
    if with_vehicles_daily:
        pq.write_table(
            pa.table({
                "day": day, "vehicle": vehicle, "soh": soh, "soc": rng.uniform(0.2, 0.8, day.size),
                "odometer_km": (day + 1.0) * 200.0, "energy_charged_kwh": rng.uniform(20, 40, day.size),
                "trips": rng.integers(10, 25, day.size).astype(np.int32), "revenue": revenue,
                "status": np.zeros(day.size, dtype=np.int8), "retired": retired,
            }),
            out / "vehicles_daily.parquet",
        )

    n = days * DAY_S // interval_s
    time_s = np.arange(n, dtype=np.int64) * interval_s
    hour = (time_s // 3600) % 24
    base = np.where((hour >= 1) & (hour < 6), 150.0, 40.0)
    grid_kw = np.clip(base + rng.normal(0.0, 30.0, n), 0.0, None)
    grid_kw[rng.random(n) < 0.3] = 0.0
    grid_kw_peak = grid_kw * rng.uniform(1.0, 1.8, n)
    daily_rev = revenue.reshape(days, n_vehicles).sum(axis=1)
    per_interval = np.repeat(daily_rev / (DAY_S // interval_s), DAY_S // interval_s)
    n_retired_daily = retired.reshape(days, n_vehicles).sum(axis=1)
    ts: dict[str, Any] = {
        "time_s": time_s, "grid_kw": grid_kw, "grid_kw_peak": grid_kw_peak,
        "station_0_kw": grid_kw * 0.6, "station_1_kw": grid_kw * 0.4,
    }
    for col in ("n_idle", "n_to_pickup", "n_with_passenger", "n_to_charger", "n_waiting", "n_charging",
                "n_recovery"):
        ts[col] = np.zeros(n, dtype=np.int32)
    ts["n_retired"] = np.repeat(n_retired_daily, DAY_S // interval_s).astype(np.int32)
    ts["jobs_waiting"] = np.zeros(n, dtype=np.int32)
    ts["completed_cum"] = np.arange(1, n + 1, dtype=np.int64) * 3
    ts["revenue_cum"] = np.cumsum(per_interval)
    ts["soh_median"] = np.repeat(np.median(soh.reshape(days, n_vehicles), axis=1), DAY_S // interval_s)
    pq.write_table(pa.table(ts), out / "timeseries.parquet")

    if with_power_hist:
        seconds = np.full(n, interval_s, dtype=np.int64)
        lo = np.floor(grid_kw / 10.0) * 10.0
        bins = np.unique(lo[grid_kw > 0])
        sec = [int(seconds[(grid_kw > 0) & (lo == b)].sum()) for b in bins]
        pq.write_table(
            pa.table({
                "bin_lo_kw": np.r_[0.0, bins], "bin_hi_kw": np.r_[0.0, bins + 10.0],
                "seconds": np.array([int(seconds[grid_kw == 0].sum()), *sec], dtype=np.int64),
            }),
            out / "power_hist.parquet",
        )

    last = soh[day == days - 1]
    yearly = [
        {"year": y, "median": float(np.median(soh[day == d])), "q25": float(np.quantile(soh[day == d], 0.25)),
         "q75": float(np.quantile(soh[day == d], 0.75))}
        for y, d in ((y, DAYS_PER_YEAR * y - 1) for y in range(1, 11)) if d < days  # as run_outputs: 365-day years
    ]
    manifest = {
        "evfleet_version": "0.1.0", "git_rev": None, "seed": seed, "scenario_hash": scenario.hash(),
        "input_hashes": {}, "policy": policy, "started_at": "2025-01-01T00:00:00Z",
        "finished_at": "2025-01-01T00:01:00Z", "wall_time_s": 60.0, "status": "complete",
    }
    (out / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
    if data_quality is not None:
        (out / "data_quality.json").write_text(json.dumps(data_quality), encoding="utf-8")
    summary = {
        "revenue_total": float(revenue.sum()), "jobs_released": 1000, "jobs_completed": 900,
        "jobs_rejected": 80, "jobs_failed": 5, "jobs_pending": 15, "strandings": 1, "n_vehicles": n_vehicles,
        "vehicles_retired": int(retired[day == days - 1].sum()), "horizon_days": float(days),
        "soh_median_end": float(np.median(last)), "soh_q25_end": float(np.quantile(last, 0.25)),
        "soh_q75_end": float(np.quantile(last, 0.75)), "soh_yearly": yearly,
        "grid_peak_kw": float(grid_kw_peak.max()), "grid_p95_kw": float(np.quantile(grid_kw, 0.95)),
        "grid_limit_kw": grid_limit_kw,
        "hours_above_limit": float((grid_kw > (grid_limit_kw or 500.0)).sum() * interval_s / 3600),
        "energy_charged_grid_kwh": float(grid_kw.sum() * interval_s / 3600),
        "energy_charged_battery_kwh": float(grid_kw.sum() * interval_s / 3600 * 0.9),
        "distance_km": 1.0e5, "deadhead_km": 2.0e4, "event_log_sha256": None, "wall_time_s": 60.0,
    }
    (out / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    return out
