"""The hindsight bound is never worse than what any policy realised on the same driving."""

from __future__ import annotations

from pathlib import Path

import pytest

from evfleet.config import load_builtin
from evfleet.experiments.bound import hindsight_bound
from evfleet.experiments.runner import prepare, run_scenario

POLICIES = [{"policy.name": "eighty-twenty"}, {"policy.name": "uncontrolled"},
            {"policy.name": "threshold", "policy.low_soc": 0.3, "policy.high_soc": 0.7, "policy.rate_kw": 25.0},
            {"policy.name": "rolling-lp"}, {"policy.name": "valley-lp"}]


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three-day demo runs of five policies (80-20, uncontrolled, a threshold rule, the two LPs)."""
    base = load_builtin("demo").with_overrides({"clock.horizon_days": 3.0})
    ctx = prepare(base)
    out = []
    for i, over in enumerate(POLICIES):
        sc = base.with_overrides(over)
        d = tmp_path_factory.mktemp(f"run{i}")
        run_scenario(sc, d, context=ctx)
        out.append(d)
    return out


def test_bound_is_never_above_any_realised_peak_or_capacity_loss(demo_runs: list[Path]) -> None:
    """For every policy's run, the bound's peak and capacity loss are at most the run's own."""
    for d in demo_runs:
        b = hindsight_bound(d)
        assert b.weeks == 1
        assert 0.0 < b.peak_kw <= b.realised_peak_kw + 1e-6, d
        assert 0.0 <= b.capacity_loss_kwh <= b.realised_capacity_loss_kwh, d
        assert all(g >= 0.0 for g in b.gaps().values())
