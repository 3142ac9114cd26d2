"""Engine compile time: a 1-day demo run from an empty numba cache, serially and as `evfleet compile` does it.

Each run is a fresh subprocess with `NUMBA_CACHE_DIR` (and `XDG_CACHE_HOME`, the traffic-fit cache) in a new
folder. First the run compiles the whole engine itself, in one process: it prints numba's own timers of the
slowest compiled functions (dispatcher metadata, per signature; a function's time includes the callees
compiled inside it) and the number of specialisations. Then, in another empty cache, `compile_engine` (two
processes where there are two cores) followed by the same run, and that run again warm: the baseline the
compile costs are measured against.

Usage: python benchmarks/bench_compile.py [--top 10] [--days 1]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
if sys.argv[2] == "ahead":
    from evfleet.experiments.compile import compile_engine
    compile_engine()
from evfleet.config import load_builtin
from evfleet.experiments.runner import prepare, run_scenario
sc = load_builtin("demo").with_overrides({"clock.horizon_days": float(sys.argv[1])})
ctx = prepare(sc, None)
t1 = time.perf_counter()
run_scenario(sc, None, context=ctx)
t2 = time.perf_counter()
from numba.core.dispatcher import Dispatcher
rows, n_sigs = [], 0
for name, mod in sorted(sys.modules.items()):
    if not name.startswith("evfleet"):
        continue
    for attr, d in sorted(vars(mod).items()):
        if not isinstance(d, Dispatcher) or getattr(d, "__module__", None) != name:
            continue
        for sig in d.signatures:
            n_sigs += 1
            timers = (d.get_metadata(sig) or {}).get("timers", {})
            total = timers.get("compiler_lock", 0.0)  # the whole compile; llvm_lock is a part of it
            if total:
                rows.append((total, timers.get("llvm_lock", 0.0), f"{name}.{attr}", str(len(d.signatures))))
rows.sort(reverse=True)
print(json.dumps({"import_prepare_s": t1 - t0, "run_s": t2 - t1, "n_sigs": n_sigs, "rows": rows}))
"""


def child_run(days: float, cache: str, mode: str = "run") -> tuple[float, dict[str, object]]:
    env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(cache, "numba"), XDG_CACHE_HOME=os.path.join(cache, "xdg"))
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, str(days), mode], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode:
        sys.exit(f"the run failed (exit {out.returncode}):\n{out.stderr[-4000:]}")
    return wall, json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--days", type=float, default=1.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="evfleet-compile-") as cache:
        cold, info = child_run(a.days, cache)
        report_cold(cold, info, a.top)
    with tempfile.TemporaryDirectory(prefix="evfleet-compile-") as cache:
        ahead, _ = child_run(a.days, cache, "ahead")
        warm, winfo = child_run(a.days, cache)
    print(f"compile_engine then the run (empty cache): {ahead:.1f} s wall")
    print(f"warm (cached):      {warm:.1f} s wall (import+prepare {winfo['import_prepare_s']:.1f} s, "
          f"run {winfo['run_s']:.1f} s)")
    print(f"compile cost: serial {cold - warm:.1f} s, compile_engine {ahead - warm:.1f} s "
          f"(cold / warm = {cold / warm:.1f}x and {ahead / warm:.1f}x)")


def report_cold(cold: float, info: dict[str, object], top: int) -> None:
    print(f"cold (empty cache): {cold:.1f} s wall (import+prepare {info['import_prepare_s']:.1f} s, "
          f"run incl. compile {info['run_s']:.1f} s), {info['n_sigs']} specialisations compiled")
    print(f"{'function':<48} {'sigs':>4} {'total s':>8} {'llvm s':>7}  (a function's time includes its callees')")
    for total, llvm, name, n in info["rows"][:top]:  # type: ignore[index]
        print(f"{name:<48} {n:>4} {total:8.1f} {llvm:7.1f}", flush=True)


if __name__ == "__main__":
    main()
