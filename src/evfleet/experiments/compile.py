"""Compiling the engine before its first run: whether numba's on-disk cache holds it, and a two-process compile.

numba compiles the kernel (`evfleet.sim.kernel`) the first time a run calls it and caches the machine
code on disk (`__pycache__` beside the sources, or `NUMBA_CACHE_DIR`); every later run loads it in about a
second. `compile_engine` does that first compile ahead of time, in two processes where the machine has
two cores: a helper process compiles the tick (`kernel.tick`, with the events, dispatch, charging and
recording under it) while this one compiles the decision-time half (`sync_all`, `_apply_orders`, the
native policies); then `advance` is compiled here, loading both halves from the cache. numba compiles in
one thread, so this about halves the wait on two cores. `evfleet compile` calls it; so does `evfleet run`
on a cold cache, after printing `first_run_notice()`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from typing import Any

import numba as nb
import numpy as np

from evfleet.sim import kernel as K

#: Wall time of `compile_engine` from an empty cache on a 2-core machine, in 2 processes and in 1
#: (benchmarks/bench_compile.py).
COMPILE_ESTIMATE_S = {2: 40, 1: 75}


def engine_cached() -> bool:
    """Whether numba's cache holds the compiled engine for these sources (so a run starts at once)."""
    if getattr(nb.config, "DISABLE_JIT", False):
        return True  # nothing is compiled
    try:
        entries: tuple[Any, ...] = (K.advance, K.prepare, K.index_idle)
        return all(bool(d._cache._cache_file._load_index()) for d in entries)
    except Exception:  # noqa: BLE001 - a cache numba cannot read counts as cold; the run compiles
        return False


def _processes(processes: int | None) -> int:
    return processes if processes is not None else min(2, os.cpu_count() or 1)


def first_run_notice(processes: int | None = None) -> str:
    """The line shown before the engine is compiled."""
    return f"compiling the simulation engine, first run only: about {COMPILE_ESTIMATE_S[_processes(processes)]} s"


def ensure_compiled(notify: Callable[[str], None]) -> None:
    """Compile the engine when numba's cache does not hold it, telling `notify` first (then it is fast)."""
    if not engine_cached():
        notify(first_run_notice())
        compile_engine()


def _sample_types() -> dict[str, Any]:
    """The numba types of the kernel's arguments, read off a one-day run of the embedded demo city."""
    from evfleet.config import load_builtin
    from evfleet.experiments.runner import prepare
    from evfleet.sim.engine import Simulator

    sc = load_builtin("demo").with_overrides({"clock.horizon_days": 1.0})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctx = prepare(sc, None)
    sim = Simulator(sc, ctx.replay(sc), ctx.travel, record=False)  # compiles prepare and index_idle
    return {"ref": nb.typeof(sim.kernel_state), "fleet": nb.typeof(sim.state.fleet),
            "orders": nb.typeof(sim._native_orders), "pol": nb.typeof(np.zeros(1))}


Work = list[tuple[Any, tuple[Any, ...]]]


def _phases(ty: dict[str, Any]) -> list[tuple[Work, Work]]:
    """(this process's, the helper's) kernel functions of each phase, with their signatures as the kernel calls them.

    Phase 1 compiles the transitions every part shares (under `_apply_orders`: the battery advance, leg
    starts, plugging, becoming idle) here, and parts that use none of them in the helper; phase 2, from the
    cache of phase 1, the rest of what the tick calls. About equal compile times per phase; `tick` and
    `advance`, above them all, are compiled last, here.
    """
    ref, orders, pol = ty["ref"], ty["orders"], ty["pol"]
    i64, f64 = nb.int64, nb.float64
    return [
        ([(K._apply_orders, (ref, orders))],
         [(K._record_tick, (ref, f64, i64)), (K._allocate, (ref, f64, f64)),
          (K._native_decide, (ty["fleet"], pol, i64, orders)), (K._nearest_idle, (ref, i64, i64)),
          (K._dispatch_batch, (ref, i64))]),
        ([(K.sync_all, (ref, f64)), (K._dispatch, (ref, i64)), (K._release_job, (ref, i64, f64)),
          (K._try_reposition, (ref, i64, f64)), (K._take_waiting, (ref, i64, f64)),
          (K._apply_downtime, (ref, i64)), (K._apply_vehicle_downtime, (ref, i64))],
         [(K._on_event, (ref, i64, f64, f64))]),
    ]


def _compile_helper_part() -> None:
    """The helper process: its part of each phase, starting the next one when told (a line on stdin)."""
    phases = _phases(_sample_types())
    for i, (_, theirs) in enumerate(phases):
        if i and not sys.stdin.readline():
            return  # the main process is gone
        for fn, sig in theirs:
            fn.compile(sig)
        print(i, flush=True)


def compile_engine(processes: int | None = None) -> float:
    """Compile the engine into numba's cache (nothing to do when it is cached); returns the seconds spent.

    Args:
        processes: 1 compiles in this process only; default two where the machine has two cores or more.
    """
    if engine_cached():
        return 0.0
    t0 = time.perf_counter()
    n = _processes(processes)
    helper = None
    if n > 1:
        code = "from evfleet.experiments.compile import _compile_helper_part; _compile_helper_part()"
        helper = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL, text=True)
    try:
        ty = _sample_types()
        phases = _phases(ty)
        for i, (mine, _) in enumerate(phases):
            for fn, sig in mine:
                fn.compile(sig)
            if helper is not None:  # a failed helper only costs time: what it did not compile is compiled below
                helper.stdout.readline()  # type: ignore[union-attr]
                if helper.poll() is None and i + 1 < len(phases):
                    helper.stdin.write("next\n")  # type: ignore[union-attr]
                    helper.stdin.flush()  # type: ignore[union-attr]
        ref, orders = ty["ref"], ty["orders"]
        K.tick.compile((ref,))
        K.advance.compile((ref, nb.int64, ty["pol"], orders))
        K.apply_orders.compile((ref, orders))
    finally:
        if helper is not None:
            if helper.poll() is None:
                helper.kill()
            helper.communicate()
    return time.perf_counter() - t0
