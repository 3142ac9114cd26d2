"""Realistic-operations benchmark: realistic-nyc 5 years, 50 vehicles, 80-20, with and without repositioning.

Prints the wall time of the plain run (reposition = "none", everything else realistic) and of the run with
demand-seeking repositioning, measured in the same process, and their ratio (target: repositioning
<= 2x the plain run; the realistic run < 60 s).

Usage: python benchmarks/bench_operations.py [--data-dir ../shared/data] [--years 5] [--scenario realistic-nyc]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

from evfleet.config import load_builtin
from evfleet.experiments.runner import prepare, run_scenario


def timed(scenario_name: str, years: float, reposition: str, data_dir: str) -> float:
    sc = load_builtin(scenario_name).with_overrides(
        {"clock.horizon_days": 365.0 * years, "policy.reposition": reposition})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctx = prepare(sc, data_dir)
    run_scenario(sc.with_overrides({"clock.horizon_days": 1.0}), None, context=ctx)  # compile and warm up
    t0 = time.perf_counter()
    s = run_scenario(sc, None, context=ctx)
    wall = time.perf_counter() - t0
    vd = s["n_vehicles"] * s["horizon_days"]
    print(f"{scenario_name} {years:g} y, reposition={reposition}: wall {wall:.1f} s; served "
          f"{s['jobs_completed'] / max(1, s['jobs_released']):.1%}, km/vehicle-day {s['distance_km'] / vd:.0f}, "
          f"strandings {s['strandings']}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", default=os.environ.get("EVFLEET_DATA", "../shared/data"))
    ap.add_argument("--years", type=float, default=5.0)
    ap.add_argument("--scenario", default="realistic-nyc")
    a = ap.parse_args()
    plain = timed(a.scenario, a.years, "none", a.data_dir)
    repos = timed(a.scenario, a.years, "demand-seeking", a.data_dir)
    print(f"repositioning / plain: {repos / plain:.2f}x (target <= 2x: {'OK' if repos <= 2 * plain else 'MISSED'}); "
          f"realistic run < 60 s: {'OK' if repos < 60 else 'MISSED'}")


if __name__ == "__main__":
    main()
