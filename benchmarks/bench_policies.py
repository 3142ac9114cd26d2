"""Charging policies: decision time per call (50 vehicles) and wall time of a whole run per policy.

Usage:
    python benchmarks/bench_policies.py [--scenario paper-nyc] [--data-dir ../shared/data] [--days 7]
                                        [--policies eighty-twenty cap-lp valley-lp rolling-lp ppo:paper-nyc-per-vehicle]

For each policy the same scenario runs --days days in this process (one prepared context, so loading and
the travel model are not timed) and the script prints the run's wall time, its ratio to the 80-20 run
(the baseline, measured first in the same process, on the compiled fast path), the extrapolation to
5 years, and the decision time per call (wall and CPU, mean and p95) for policies that time themselves:
`cap-lp`, `rolling-lp` and `valley-lp` (LP build + HiGHS solve; cap-lp and valley-lp also the whole decision)
and PPO (torch network vs the compiled batched actor on the same observations). A per-vehicle PPO model
also runs through its Python loop (`decide` every hour, the same orders; "(python loop)"), the path every
PPO run took before the kernel evaluated the network. Use --days 1825 for a real 5-year wall time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from evfleet.config import load_builtin
from evfleet.experiments.runner import prepare, run_scenario
from evfleet.policies import make_policy

FIVE_YEARS_D = 1825.0


def _ppo_decision_times(policy: object, view: object, repeat: int = 200) -> str:
    from evfleet.rl.networks import deterministic_action

    obs = policy.encoder.encode(view)  # type: ignore[attr-defined]
    out = []
    for name, fn in (("torch", lambda: deterministic_action(policy.model.policy, obs)),  # type: ignore[attr-defined]
                     ("compiled batched", lambda: policy.act(obs))):  # type: ignore[attr-defined]
        t = time.perf_counter()
        for _ in range(repeat):
            fn()
        out.append(f"{name} {1e6 * (time.perf_counter() - t) / repeat:.0f} us/call")
    return ", ".join(out)


class _PythonLoop:
    """A policy without its compiled form: `evfleet run` calls its `decide` at every decision time."""

    def __init__(self, policy: object) -> None:
        self.policy = policy
        self.name = f"{policy.name} (python loop)"  # type: ignore[attr-defined]

    def reset(self, view: object, seed: int) -> None:
        self.policy.reset(view, seed)  # type: ignore[attr-defined]

    def decide(self, view: object) -> object:
        return self.policy.decide(view)  # type: ignore[attr-defined]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper-nyc")
    ap.add_argument("--data-dir", default=None)
    ap.add_argument("--days", type=float, default=7.0)
    ap.add_argument("--policies", nargs="+",
                    default=["eighty-twenty", "cap-lp", "valley-lp", "rolling-lp", "ppo:paper-nyc-per-vehicle"])
    a = ap.parse_args()
    base = load_builtin(a.scenario).with_overrides({"clock.horizon_days": a.days})
    t = time.perf_counter()
    ctx = prepare(base, a.data_dir)
    print(f"{a.scenario}, {base.fleet.size} vehicles, {a.days:g} days; prepare {time.perf_counter() - t:.1f} s")
    names = ["eighty-twenty", *[p for p in a.policies if p != "eighty-twenty"]]
    baseline = None
    runs = [(name, loop) for name in names for loop in ((False, True) if name.startswith("ppo:") else (False,))]
    for name, loop in runs:
        if name.startswith("ppo:"):
            import evfleet.rl  # noqa: F401  (registers the prefix)
        sc = base.with_overrides({"policy.name": name})
        pol = make_policy(sc.policy, sc)
        if loop:
            pol = _PythonLoop(pol)  # type: ignore[assignment]
            name = pol.name
        t, c = time.perf_counter(), time.process_time()
        s = run_scenario(sc, None, context=ctx, policy=pol)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        baseline = wall if baseline is None else baseline
        line = (f"{name:32s} wall {wall:8.1f} s (cpu {cpu:7.1f} s, x{wall / baseline:5.1f} vs 80-20), "
                f"5-year estimate {wall * FIVE_YEARS_D / a.days:7.0f} s; revenue {s['revenue_total']:.4g}, "
                f"SoH {s['soh_median_end']:.4f}, peak {s['grid_peak_kw']:.0f} kW")
        print(line)
        st = getattr(pol, "solve_times_s", None)
        if st:
            cpu_s = getattr(pol, "solve_cpu_s", None)
            cpu_txt = (f"; cpu mean {1e3 * np.mean(cpu_s):.1f} ms, p95 {1e3 * np.percentile(cpu_s, 95):.1f} ms"
                       if cpu_s else "")
            print(f"{'':32s} LP per solve: wall mean {1e3 * np.mean(st):.1f} ms, p95 "
                  f"{1e3 * np.percentile(st, 95):.1f} ms{cpu_txt} ({len(st)} solves)")
        dt = getattr(pol, "decide_times_s", None)
        if dt:  # the whole decision: forecast update, LP, orders
            print(f"{'':32s} per decision: wall mean {1e3 * np.mean(dt):.1f} ms, p95 "
                  f"{1e3 * np.percentile(dt, 95):.1f} ms, max {1e3 * np.max(dt):.1f} ms ({len(dt)} decisions)")
        if name.startswith("ppo:") and not loop:
            from evfleet.sim.engine import Simulator

            sim = Simulator(sc, ctx.replay(sc), ctx.travel)
            pol.reset(sim.view, 0)
            print(f"{'':32s} PPO per decision: {_ppo_decision_times(pol, sim.view)}")


if __name__ == "__main__":
    main()
