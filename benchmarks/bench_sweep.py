"""Sweep throughput and per-run overhead on the local pool (issue 8 targets).

Runs the same N-run sweep of a scenario (default demo; stations[0].ports varied, so every run shares one
demand table and travel model) three ways, all measured in this process run:

1. baseline: an in-process loop: `prepare` once, then `run_scenario` N times (no pool, no sweep files);
2. the sweep on a 1-worker local pool;
3. the sweep on a 2-worker local pool (or --workers).

It prints the throughput of each (runs/s), the ratio 2-worker / 1-worker (target: near 2x on 2 cores),
and the per-run overhead of the sweep machinery: (1-worker sweep wall time - time spent inside
`run_scenario`) / N, both from the same sweep so machine load affects them alike; it holds pool start-up,
imports, pickling, context preparation, records and table writes (target: < 2 s). The cold
`prepare` time (demand + travel model load, paid once per worker thanks to the per-worker cache) is
printed too, with the overhead a run would pay without the cache.

    python benchmarks/bench_sweep.py --runs 8 --days 30 --repeat 2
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

from evfleet.config import load_scenario
from evfleet.config.sweep import SweepConfig
from evfleet.experiments.executor import LocalPoolExecutor, available_cpus
from evfleet.experiments.sweep import run_sweep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="demo", help="base scenario, built-in name or file (default demo)")
    ap.add_argument("--data-dir", default=None, help="data root for file demand (e.g. ../shared/data)")
    ap.add_argument("--runs", type=int, default=8, help="runs per sweep (default 8)")
    ap.add_argument("--days", type=float, default=3.0, help="simulated days per run (default 3)")
    ap.add_argument("--fleet", type=int, default=None, help="vehicles (default: the base scenario's)")
    ap.add_argument("--workers", type=int, default=2, help="workers of the parallel sweep (default 2)")
    ap.add_argument("--repeat", type=int, default=2, help="alternating repeats of each sweep (default 2)")
    ap.add_argument("--keep", action="store_true", help="keep the sweep directories")
    args = ap.parse_args()

    from evfleet.experiments.runner import prepare, run_scenario

    fixed: dict[str, object] = {"clock.horizon_days": args.days}
    if args.fleet is not None:
        fixed["fleet.size"] = args.fleet
    base = load_scenario(args.base).with_overrides(fixed)
    ports = [1 + i for i in range(args.runs)]
    cfg = SweepConfig(name="bench", base=args.base, grid=(("stations[0].ports", tuple(ports)),),
                      overrides=tuple(fixed.items()), data_dir=args.data_dir)
    tmp = Path(tempfile.mkdtemp(prefix="evfleet-bench-sweep-"))
    print(f"evfleet sweep benchmark: {args.runs} runs of {args.base}, {args.days:g} days, {base.fleet.size} vehicles; "
          f"cores available: {available_cpus()}; load average at start {os.getloadavg()[0]:.2f}")
    try:
        # 1. Baseline: in-process, one context for all runs (the least a sweep could cost).
        t0 = time.perf_counter()
        ctx = prepare(base, args.data_dir)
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

        # Alternate 1-worker and N-worker sweeps and keep the best of each: other work on a shared
        # machine slows some repeats down, never speeds them up.
        results: dict[int, list[float]] = {1: [], args.workers: []}
        overheads: list[float] = []
        cpu_total: dict[int, list[float]] = {1: [], args.workers: []}
        for rep in range(args.repeat):
            for n in (1, args.workers):
                out = tmp / f"sweep-{n}-{rep}"
                t = time.perf_counter()
                with LocalPoolExecutor(n) as ex:
                    res = run_sweep(cfg, out, executor=ex, progress=False)
                wall = time.perf_counter() - t
                if res.n_complete != args.runs:
                    bad = [o.error for o in res.outcomes.values() if o.status != "complete"]
                    print(f"sweep with {n} worker(s) had failures: {bad[:3]}", file=sys.stderr)
                    return 1
                outs = list(res.outcomes.values())
                cold = [o for o in outs if not o.context_reused]
                startup = statistics.mean(o.task_s - o.run_s - o.prepare_s for o in cold)
                mean_run = statistics.mean(o.run_s for o in outs)
                results[n].append(wall)
                cpu_share = sum(o.cpu_s for o in outs) / (wall * n)
                cpu_total[n].append(sum(o.cpu_s for o in outs))
                if n == 1:
                    # Same sweep, same load: wall time not spent inside run_scenario, per run.
                    overheads.append((wall - sum(o.run_s for o in outs)) / args.runs)
                print(f"[{rep}] sweep, {n} worker(s): {wall:.2f} s = {args.runs / wall:.3f} runs/s; contexts "
                      f"prepared {len(cold)} (mean {statistics.mean(o.prepare_s for o in cold):.2f} s), reused "
                      f"{len(outs) - len(cold)}; mean in-worker run {mean_run:.2f} s; first task per worker spends "
                      f"{startup:.2f} s on imports; workers busy on CPU {100 * cpu_share:.0f} % of {n} core(s) x wall; "
                      f"load average {os.getloadavg()[0]:.2f}")
        best1, bestn = min(results[1]), min(results[args.workers])
        ratio = best1 / bestn
        print(f"best of {args.repeat}: 1 worker {best1:.2f} s, {args.workers} workers {bestn:.2f} s")
        print(f"throughput ratio {args.workers} workers / 1 worker: {ratio:.2f}x (ideal {args.workers}x; "
              f"{available_cpus()} cores, shared with anything else running)")
        # Runs per worker-CPU-second: how much work a worker does per core it actually gets.
        eff1 = args.runs / min(cpu_total[1])
        effn = args.runs / min(cpu_total[args.workers])
        print(f"projection for idle cores (runs per worker-CPU-second, {args.workers} workers vs 1, times "
              f"{args.workers}): {args.workers * effn / eff1:.2f}x; a projection, not a measurement")
        print(f"per-run overhead, 1-worker sweep (wall - time inside run_scenario) / runs: min {min(overheads):.2f} s, "
              f"max {max(overheads):.2f} s (target < 2 s; pool start-up, imports, prepare, records and table "
              f"included); in-process baseline vs best 1-worker sweep: {(best1 - base_wall) / args.runs:+.2f} s/run")
        print(f"without the per-worker context cache every run would also pay the prepare: {prepare_s:.2f} s here")
    finally:
        if args.keep:
            print(f"kept {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
