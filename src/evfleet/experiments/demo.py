"""The main job: a year of the embedded city under two charging policies, side by side (`evfleet demo`).

It shows, without any download, what evfleet answers: how a charging policy trades revenue against
battery wear and grid stress. The `demo` scenario (30 taxis on shifts, realistic operations, one year)
runs under the paper's 80-20 rule and under a gentler threshold rule (charge below 25 % to 65 % at 30 kW:
a lower mean state of charge ages the battery more slowly, a lower rate draws less power), then one
report compares them and the terminal shows the three indicators and the real-fleet check of each.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evfleet.config import load_builtin
from evfleet.experiments.report import write_report
from evfleet.experiments.rundir import read_run
from evfleet.experiments.runner import prepare, run_scenario
from evfleet.experiments.validate import operating_figures
from evfleet.units import DAYS_PER_YEAR


@dataclass(frozen=True)
class DemoPolicy:
    """One policy of the comparison: its folder name, its label and its scenario overrides."""

    folder: str
    label: str
    overrides: dict[str, Any]


#: The two policies compared: the paper's rule, and one that trades a little revenue for the battery and grid.
POLICIES = (
    DemoPolicy("80-20", "80-20 (the paper's rule)", {}),
    DemoPolicy("25-65-at-30kw", "25-65 % at 30 kW", {"policy.name": "threshold", "policy.low_soc": 0.25,
                                                     "policy.high_soc": 0.65, "policy.rate_kw": 30.0}),
)


@dataclass(frozen=True)
class DemoResult:
    """The run folders (in `POLICIES` order), their summaries and real-fleet checks, and the report."""

    run_dirs: list[Path]
    summaries: list[dict[str, Any]]
    in_range: list[tuple[int, int]]
    report: Path


def run_demo(out_dir: str | Path, *, years: float = 1.0, overwrite: bool = False, progress: bool = False,
             log: Callable[[str], None] = print) -> DemoResult:
    """Run the `demo` scenario for `years` under each of `POLICIES` into out_dir/<folder>, then one report.

    Args:
        out_dir: folder of the comparison (created): one run folder per policy and report.html.
        years: simulated years (365 days each).
        overwrite: replace runs already in the folders.
        progress: progress bars on stderr.
        log: where the progress lines go.
    """
    out = Path(out_dir)
    base = load_builtin("demo").with_overrides({"clock.horizon_days": DAYS_PER_YEAR * years})
    ctx = prepare(base, None)
    dirs, summaries, in_range = [], [], []
    for p in POLICIES:
        log(f"simulating {years:g} year(s) of the demo city under {p.label} ...")
        run_dir = out / p.folder
        summaries.append(run_scenario(base.with_overrides(p.overrides) if p.overrides else base, run_dir,
                                      context=ctx, progress=progress, overwrite=overwrite))
        figs = [f for f in operating_figures(read_run(run_dir)) if f.reference is not None]
        in_range.append((sum(f.status == "in range" for f in figs), len(figs)))
        dirs.append(run_dir)
    report = write_report(dirs, out / "report.html", title="evfleet demo: two charging policies over a year",
                          notes=[f"{p.label}: {p.folder}/" for p in POLICIES])
    return DemoResult(dirs, summaries, in_range, report)


def format_comparison(res: DemoResult) -> str:
    """The three indicators (and the fleet's operation) of each policy, side by side, as text."""
    a, b = res.summaries[0], res.summaries[1]

    def rel(key: str) -> str:
        return f"({(b[key] / a[key] - 1.0) * 100:+.1f} %)" if a[key] else ""

    rows = [
        ("", POLICIES[0].label, POLICIES[1].label),
        ("revenue", f"{a['revenue_total']:,.0f}", f"{b['revenue_total']:,.0f} {rel('revenue_total')}"),
        ("battery SoH at the end (median)", f"{a['soh_median_end']:.4f}", f"{b['soh_median_end']:.4f}"),
        ("battery capacity lost, fleet (kWh)", f"{a['capacity_loss_kwh']:,.0f}",
         f"{b['capacity_loss_kwh']:,.0f} {rel('capacity_loss_kwh')}"),
        ("grid power peak (kW)", f"{a['grid_peak_kw']:,.0f}", f"{b['grid_peak_kw']:,.0f} {rel('grid_peak_kw')}"),
        ("grid power 95th percentile (kW)", f"{a['grid_p95_kw']:,.0f}",
         f"{b['grid_p95_kw']:,.0f} {rel('grid_p95_kw')}"),
        ("requests served", f"{a['jobs_completed'] / max(1, a['jobs_released']):.1%}",
         f"{b['jobs_completed'] / max(1, b['jobs_released']):.1%}"),
        ("strandings", f"{a['strandings']:,}", f"{b['strandings']:,}"),
        ("operating figures in real-fleet ranges", *(f"{k} of {n} (evfleet validate)" for k, n in res.in_range)),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    lines = [f"{r[0]:<{w0}}  {r[1]:>{w1}}  {r[2]}" for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)
