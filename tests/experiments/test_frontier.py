"""The frontier table: seeds averaged per point, the threshold front marked, the figure drawn."""

from __future__ import annotations

from pathlib import Path

import pytest

from evfleet.experiments.frontier import markdown, points
from evfleet.io import read_rows


def _row(label: str, policy: str, seed: int, rev: float, soh: float, peak: float) -> dict[str, object]:
    return {"city": "c", "policy": policy, "label": label, "seed": seed, "years": 5.0, "run_dir": "x",
            "revenue_total": rev, "revenue_retired": rev, "soh_median_end": soh, "grid_peak_kw": peak,
            "grid_p95_kw": peak / 2, "strandings": 0.0, "capacity_loss_kwh": 1.0}


def test_points_average_seeds_and_mark_only_non_dominated_thresholds() -> None:
    """Two seeds average to one point; a threshold point worse on everything is off the front."""
    rows = [_row("a", "threshold", 0, 10.0, 0.9, 400.0), _row("a", "threshold", 1, 12.0, 0.9, 400.0),
            _row("b", "threshold", 0, 9.0, 0.8, 500.0), _row("80-20", "eighty-twenty", 0, 11.0, 0.7, 700.0)]
    pts = {p["label"]: p for p in points(rows)}
    assert pts["a"]["n_seeds"] == 2 and pts["a"]["revenue_total"] == pytest.approx(11.0)
    assert pts["a"]["frontier"] and not pts["b"]["frontier"] and "frontier" not in pts["80-20"]
    assert "| c | a (frontier) | 2 |" in markdown(list(pts.values()))


def test_a_seed_run_twice_counts_once() -> None:
    """The same reference run found in two searches (same city, label and seed) is one run of the point."""
    rows = [_row("80-20", "eighty-twenty", 0, 11.0, 0.7, 700.0), _row("80-20", "eighty-twenty", 0, 11.0, 0.7, 700.0),
            _row("80-20", "eighty-twenty", 1, 13.0, 0.7, 700.0)]
    (pt,) = points(rows)
    assert pt["n_seeds"] == 2 and pt["seeds"] == "0 1" and pt["revenue_total"] == pytest.approx(12.0)


def test_figure_is_a_png() -> None:
    """The Pareto picture renders (matplotlib installed)."""
    pytest.importorskip("matplotlib")
    from evfleet.experiments.frontier import figure_png

    pts = points([_row("a", "threshold", 0, 10.0, 0.9, 400.0), _row("80-20", "eighty-twenty", 0, 11.0, 0.7, 700.0)])
    assert figure_png(pts)[:8] == b"\x89PNG\r\n\x1a\n"


def test_main_writes_its_tables_atomically_and_refuses_a_file_as_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
) -> None:
    """The tables, Markdown and figure go through evfleet.io (no temp file left); --out a file: one line, exit 1."""
    pytest.importorskip("matplotlib")
    from evfleet.experiments import frontier

    rows = [_row("a", "threshold", 0, 10.0, 0.9, 400.0), _row("80-20", "eighty-twenty", 0, 11.0, 0.7, 700.0)]
    monkeypatch.setattr(frontier, "collect", lambda paths, bound=False: rows)
    out = tmp_path / "out"
    assert frontier.main(["ignored", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["frontier.csv", "frontier.parquet", "frontier.png", "points.csv", "points.md", "points.parquet"]
    assert [r["label"] for r in read_rows(out / "points.parquet")] == ["80-20", "a"]
    capsys.readouterr()
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert frontier.main(["ignored", "--out", str(afile)]) == 1
    err = capsys.readouterr().err
    assert "exists and is a file" in err and len(err.strip().splitlines()) == 1 and afile.read_text() == "x"
