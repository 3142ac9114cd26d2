"""Sweep throughput and per-run overhead on the local pool (issue 8 targets).

Runs the same N-run sweep of the demo scenario (stations[0].ports varied, so every run shares one
demand table and travel model) three ways, all measured in this process run:

1. baseline: an in-process loop: `prepare` once, then `run_scenario` N times (no pool, no sweep files);
2. the sweep on a 1-worker local pool;
3. the sweep on a 2-worker local pool (or --workers).

It prints the throughput of each (runs/s), the ratio 2-worker / 1-worker (target: near 2x on 2 cores),
and the per-run overhead of the sweep machinery: (1-worker sweep wall time - baseline wall time) / N,
which holds pool start-up, pickling, context lookup, records and table writes (target: < 2 s). The cold
`prepare` time (demand + travel model load, paid once per worker thanks to the per-worker cache) is
printed too, with the overhead a run would pay without the cache.

    python benchmarks/bench_sweep.py --runs 8 --days 3
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

from evfleet.config import load_builtin
from evfleet.config.sweep import SweepConfig
from evfleet.experiments.executor import LocalPoolExecutor, available_cpus
from evfleet.experiments.sweep import run_sweep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=8, help="runs per sweep (default 8)")
    ap.add_argument("--days", type=float, default=3.0, help="simulated days per run (default 3)")
    ap.add_argument("--fleet", type=int, default=30, help="vehicles (default 30, the demo fleet)")
    ap.add_argument("--workers", type=int, default=2, help="workers of the parallel sweep (default 2)")
    ap.add_argument("--keep", action="store_true", help="keep the sweep directories")
    args = ap.parse_args()

    from evfleet.experiments.runner import prepare, run_scenario

    base = load_builtin("demo").with_overrides({"clock.horizon_days": args.days, "fleet.size": args.fleet})
    ports = [1 + i for i in range(args.runs)]
    cfg = SweepConfig(name="bench", base="demo", grid=(("stations[0].ports", tuple(ports)),),
                      overrides=(("clock.horizon_days", args.days), ("fleet.size", args.fleet)))
    tmp = Path(tempfile.mkdtemp(prefix="evfleet-bench-sweep-"))
    print(f"evfleet sweep benchmark: {args.runs} runs of demo, {args.days:g} days, {args.fleet} vehicles; "
          f"cores available: {available_cpus()}, os.cpu_count: {os.cpu_count()}")
    try:
        # 1. Baseline: in-process, one context for all runs (the least a sweep could cost).
        t0 = time.perf_counter()
        ctx = prepare(base)
        prepare_s = time.perf_counter() - t0
        run_times = []
        t1 = time.perf_counter()
        for i, p in enumerate(ports):
            s = base.with_overrides({"stations[0].ports": p})
            t = time.perf_counter()
            run_scenario(s, tmp / "baseline" / f"{i:04d}", context=ctx)
            run_times.append(time.perf_counter() - t)
        base_wall = time.perf_counter() - t1
        print(f"cold prepare (demand + travel model): {prepare_s:.2f} s; in-process run: mean "
              f"{statistics.mean(run_times):.2f} s, median {statistics.median(run_times):.2f} s")
        print(f"baseline in-process loop: {base_wall:.2f} s for {args.runs} runs = {args.runs / base_wall:.3f} runs/s")

        results = {}
        for n in (1, args.workers):
            out = tmp / f"sweep-{n}"
            t = time.perf_counter()
            with LocalPoolExecutor(n) as ex:
                res = run_sweep(cfg, out, executor=ex, progress=False)
            wall = time.perf_counter() - t
            if res.n_complete != args.runs:
                bad = [o.error for o in res.outcomes.values() if o.status != "complete"]
                print(f"sweep with {n} worker(s) had failures: {bad[:3]}", file=sys.stderr)
                return 1
            outs = list(res.outcomes.values())
            cold = [o.prepare_s for o in outs if not o.context_reused]
            mean_run = statistics.mean(o.run_s for o in outs)
            results[n] = wall
            print(f"sweep, {n} worker(s): {wall:.2f} s = {args.runs / wall:.3f} runs/s; contexts prepared: "
                  f"{len(cold)} (mean {statistics.mean(cold) if cold else 0:.2f} s), reused: "
                  f"{sum(o.context_reused for o in outs)}; mean in-worker run {mean_run:.2f} s")
        ratio = (args.runs / results[args.workers]) / (args.runs / results[1])
        overhead = (results[1] - base_wall) / args.runs
        print(f"throughput ratio {args.workers} workers / 1 worker: {ratio:.2f}x (ideal {args.workers}x)")
        print(f"per-run overhead of the sweep (1-worker sweep - baseline) / runs: {overhead:.2f} s "
              f"(target < 2 s); without the per-worker context cache each run would add ~{prepare_s:.2f} s")
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
