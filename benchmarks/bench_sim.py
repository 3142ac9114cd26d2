"""Engine benchmarks: paper-nyc 5 years (80-20), fleet-size scaling on dense NYC yellow demand, and the speed-up
over the plain-Python reference engine (tests/sim/reference.py) measured in the same run.

Usage: python benchmarks/bench_sim.py [--data-dir ../shared/data] [--quick] [--skip-5y] [--sizes 100,1000,5000]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from evfleet.config import StationConfig, load_builtin
from evfleet.data import load_trips, sha256_file
from evfleet.data.schema import with_metadata
from evfleet.demand import TripReplay
from evfleet.experiments.runner import prepare, run_scenario
from evfleet.policies import EightyTwentyPolicy
from evfleet.sim.engine import Simulator
from evfleet.traffic import load_or_fit

HERE = Path(__file__).resolve().parent
YELLOW = "nyc/yellow/yellow_tripdata_2022-01_first100k_rows.parquet"


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def bench_paper_nyc(data_dir: str, years: float) -> float:
    sc = load_builtin("paper-nyc").with_overrides({"clock.horizon_days": 365.0 * years})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctx = prepare(sc, data_dir)
    t0, c0 = time.perf_counter(), time.process_time()
    s = run_scenario(sc, None, context=ctx)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"paper-nyc {years:g} years, 80-20, 60-s tick: wall {wall:.1f} s (cpu {cpu:.1f} s), "
          f"{s['jobs_released'] / wall:,.0f} jobs/s, peak RSS {rss_mb():,.0f} MB; "
          f"completed {s['jobs_completed']:,}, SoH median {s['soh_median_end']:.4f}, strandings {s['strandings']:,}")
    print(f"  target < 60 s wall: {'OK' if wall < 60 else 'MISSED'} ({wall / 60:.2f} of the budget)")
    return wall


def yellow_day(data_dir: str) -> tuple[pa.Table, np.ndarray, str]:
    """Every yellow-taxi trip of 2022-01-01 as a one-day canonical table (cycled by the replay)."""
    path = Path(data_dir) / YELLOW
    trips, _ = load_trips(path, "nyc")
    day0 = pa.scalar(1_640_995_200, pa.int64()).cast(pa.timestamp("s"))  # 2022-01-01 00:00
    day1 = pa.scalar(1_641_081_600, pa.int64()).cast(pa.timestamp("s"))
    t = trips.column("pickup_time")
    trips = trips.filter(pc.and_(pc.greater_equal(t, day0), pc.less(t, day1)))
    trips = with_metadata(trips, period_start="2022-01-01", period_end="2022-01-02")
    from evfleet.data.zones import valid_zone_ids

    return trips, np.asarray(valid_zone_ids("nyc")), sha256_file(path) + ":2022-01-01"


def bench_scale(data_dir: str, sizes: list[int], days: float) -> None:
    trips, zone_ids, h = yellow_day(data_dir)
    base = load_builtin("paper-nyc")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = load_or_fit(trips, zone_ids, base.traffic, h)
    pu = np.asarray(trips.column("pickup_zone").to_numpy())
    zones, counts = np.unique(pu, return_counts=True)
    top = zones[np.argsort(-counts, kind="stable")]
    print(f"scale: NYC yellow 2022-01-01 ({trips.num_rows:,} trips/day, cycled), 80-20, 60-s tick, {days:g} days; "
          "demand and stations scale with the fleet (61k trips and 20 stations per 1,000 vehicles)")
    base_rate: float | None = None
    for n in sizes:
        n_st = max(2, n // 50)
        stations = tuple(StationConfig(name=f"s{i}", zone=int(top[i % len(top)]), ports=20, port_max_kw=50.0,
                                       max_kw=1000.0, efficiency=0.9) for i in range(n_st))
        f = n / 1000
        over = {"fleet.size": n, "clock.horizon_days": days, "demand.share": min(1.0, f), "demand.scale": max(1.0, f)}
        sc = dataclasses.replace(base.with_overrides(over), stations=stations)
        replay = TripReplay(trips, sc.demand, sc.seed)
        sim = Simulator(sc, replay, model)
        spec = EightyTwentyPolicy().native_spec()
        t0, c0 = time.perf_counter(), time.process_time()
        while not sim.done:
            sim.advance_until(min(sim.end_s, sim.t_s + 86_400), native=spec)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        tot = sim.totals()
        vh = n * days * 24
        rate = vh / wall
        base_rate = rate if base_rate is None else base_rate
        print(f"  {n:>5} vehicles, {n_st:>3} stations, {tot['jobs_released'] / days:>9,.0f} jobs/day: "
              f"wall {wall:6.1f} s "
              f"(cpu {cpu:6.1f} s), {rate:>10,.0f} vehicle-h/s, {tot['jobs_released'] / wall:>9,.0f} jobs/s, "
              f"completed {tot['jobs_completed'] / n / days:5.1f} trips/vehicle/day, RSS {rss_mb():,.0f} MB, "
              f"wall per vehicle-h relative to the smallest fleet x{base_rate / rate:.2f}")
        if n == 1000:
            print(f"  1,000 vehicles x {days:g} days target < 60 s wall: {'OK' if wall < 60 else 'MISSED'}")


def bench_reference(hours: float) -> None:
    sys.path.insert(0, str(HERE.parent / "tests" / "sim"))
    from reference import ReferenceEngine

    from conftest import base_scenario  # the tiny city of the engine tests
    from evfleet.data.synthetic import make_demo_trips
    from evfleet.traffic import fit_travel_model

    sc = base_scenario(**{"fleet.size": 30, "clock.horizon_days": hours / 24, "fleet.initial_soc": 0.4,
                          "demand.synthetic.trips_per_day": 3000.0})
    trips, zone_ids = make_demo_trips(sc.demand.synthetic, 7)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, _ = fit_travel_model(trips, zone_ids)
    pol = EightyTwentyPolicy()
    end = int(hours * 3600)

    def run_fast(native: bool) -> float:
        sim = Simulator(sc, TripReplay(trips, sc.demand, sc.seed), model, keep_events=True)
        t0 = time.perf_counter()
        if native:
            sim.advance_until(end, native=pol.native_spec())
        else:
            while not sim.done:
                sim.apply_orders(pol.decide(sim.view))
                sim.advance_until(sim.next_decision_s)
        return time.perf_counter() - t0

    run_fast(False)  # untimed: loads the compiled kernels from the cache
    run_fast(True)
    fast_py, fast_native = run_fast(False), run_fast(True)
    sim = Simulator(sc, TripReplay(trips, sc.demand, sc.seed), model, keep_events=True)
    ref = ReferenceEngine(sim)
    ref.apply_orders(pol.decide(_RefView(ref)))  # type: ignore[arg-type]
    ref.advance_until(3600)  # untimed warm-up of the primitives it calls
    ref = ReferenceEngine(Simulator(sc, TripReplay(trips, sc.demand, sc.seed), model, keep_events=True))
    t0 = time.perf_counter()
    t = 0
    while t < end:
        ref.apply_orders(pol.decide(_RefView(ref)))  # type: ignore[arg-type]
        t = min(end, t + 3600)
        ref.advance_until(t)
    t_ref = time.perf_counter() - t0
    print(f"reference ratio: {hours:g} h of the tiny city, 30 vehicles, 80-20: reference (plain Python) {t_ref:.2f} s; "
          f"fast engine with the Python policy {fast_py * 1e3:.1f} ms ({t_ref / fast_py:,.0f}x), "
          f"with the compiled policy {fast_native * 1e3:.1f} ms ({t_ref / fast_native:,.0f}x)")


class _RefView:
    """The fields of a SimView the 80-20 policy reads, from the reference engine."""

    def __init__(self, ref: object) -> None:
        vs = ref.v  # type: ignore[attr-defined]
        self.n_vehicles = len(vs)
        self.soc = np.array([v.soc for v in vs])
        self.status = np.array([v.status for v in vs])
        self.station = np.array([v.station for v in vs])
        self.charge_pending = np.array([v.pending for v in vs])
        self.t_s = ref.t  # type: ignore[attr-defined]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--data-dir", default=os.environ.get("EVFLEET_DATA", str(HERE.parents[1] / "shared" / "data")))
    ap.add_argument("--quick", action="store_true", help="short horizons (smoke run)")
    ap.add_argument("--skip-5y", action="store_true")
    ap.add_argument("--sizes", default="100,1000,5000")
    ap.add_argument("--scale-days", type=float, default=30.0)
    args = ap.parse_args()
    print(f"evfleet engine benchmark on {os.cpu_count()} CPUs (shared machine: wall times are noisy; cpu shown too)")
    bench_reference(2.0 if args.quick else 24.0)
    if not args.skip_5y:
        bench_paper_nyc(args.data_dir, 0.1 if args.quick else 5.0)
    bench_scale(args.data_dir, [int(x) for x in args.sizes.split(",")], 2.0 if args.quick else args.scale_days)
    return 0


if __name__ == "__main__":
    sys.exit(main())
