"""The main job (`evfleet demo`): two policies on the same demand, side by side, with one report."""

from __future__ import annotations

from pathlib import Path

import pytest

from evfleet.cli import main
from evfleet.experiments.demo import POLICIES, format_comparison, run_demo


def test_demo_compares_two_policies_on_the_same_demand(tmp_path: Path) -> None:
    """Both policies see the same requests; the 30-kW rule's fleet peak stays under the 12 ports x 30 kW it allows."""
    res = run_demo(tmp_path / "demo", years=20 / 365, log=lambda _: None)
    a, b = res.summaries
    assert a["jobs_released"] == b["jobs_released"] > 0
    assert b["grid_peak_kw"] <= 12 * 30.0 + 1e-6 < a["grid_peak_kw"]
    assert res.report.is_file() and all((d / "summary.json").is_file() for d in res.run_dirs)
    text = format_comparison(res)
    assert all(p.label in text for p in POLICIES) and "grid power peak" in text


def test_demo_cli_refuses_a_horizon_out_of_range(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet demo --years 0` is one error line and writes nothing."""
    assert main(["demo", "--years", "0", "--out", str(tmp_path / "d")]) == 1
    assert "--years" in capsys.readouterr().err and not (tmp_path / "d").exists()
