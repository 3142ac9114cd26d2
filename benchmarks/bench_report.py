"""Time the paper figures + report of a full-size (50 vehicles, 5 years) synthetic reproduction folder.

Baseline measured in the same run: the per-day `np.quantile` loop the SoH band would need without the
(day, vehicle) grid reshape. Usage: python benchmarks/bench_report.py [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "experiments"))
from synthetic_rundir import write_run  # noqa: E402

from evfleet.experiments import plots  # noqa: E402
from evfleet.experiments.reproduce import INDEX_FILE, load_paper_runs, paper_plan, write_paper_outputs  # noqa: E402


def build(root: Path) -> None:
    roles = {}
    for i, r in enumerate(paper_plan(learned_policy="ppo:/x/m.zip")):
        write_run(root / "runs" / r.role, policy=r.scenario.policy.name, city=r.city, name=r.scenario.name,
                  days=1826, n_vehicles=50, seed=i, fade_per_day=0.25 / 1826,
                  retire_below_soh=r.scenario.battery.retire_below_soh, interval_s=3600, grid_limit_kw=None,
                  overrides={"battery.model": r.scenario.battery.model})
        roles[r.role] = {"dir": f"runs/{r.role}"}
    (root / INDEX_FILE).write_text(json.dumps({"quick": False, "learned_policy": "ppo:/x/m.zip", "runs": roles}))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", type=Path, help="build the folder here and keep it")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        t0 = time.perf_counter()
        build(root)
        print(f"built 10 synthetic runs (50 vehicles x 1826 days, hourly series) in {time.perf_counter() - t0:.1f} s")
        paper = load_paper_runs(root)
        run = paper.runs["nyc_baseline_soh"]
        vd = run.vehicles_daily()
        assert vd is not None
        t0 = time.perf_counter()
        days = np.unique(vd.day)
        loop = np.array([np.quantile(vd.soh[vd.day == d], [0.25, 0.5, 0.75]) for d in days])
        t_loop = time.perf_counter() - t0
        t0 = time.perf_counter()
        band = plots.soh_band(run)
        t_band = time.perf_counter() - t0
        assert np.allclose(loop[:, 1], band.median)
        print(f"SoH band of one run: per-day loop {t_loop * 1000:.0f} ms, soh_band {t_band * 1000:.0f} ms "
              f"(ratio loop/soh_band {t_loop / t_band:.1f}x)")
        t0 = time.perf_counter()
        write_paper_outputs(paper)
        t_all = time.perf_counter() - t0
        size = (root / "report.html").stat().st_size
        print(f"all 6 paper figures + tables + report.html ({size / 1e6:.2f} MB): {t_all:.1f} s")


if __name__ == "__main__":
    main()
