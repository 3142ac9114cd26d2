"""Figure data and drawing on small synthetic run directories (docs/run-directory.md)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_rundir import write_run  # noqa: E402

from evfleet.errors import DataError  # noqa: E402
from evfleet.experiments import plots  # noqa: E402
from evfleet.experiments.rundir import Timeseries, read_run  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> list[plots.Series]:
    root = tmp_path_factory.mktemp("runs")
    base = read_run(write_run(root / "base", seed=1, fade_per_day=0.006, retire_below_soh=0.8, days=70))
    ppo = read_run(write_run(root / "ppo", policy="ppo:model.zip", seed=2, fade_per_day=0.003,
                             retire_below_soh=0.8, days=70))
    return [plots.Series("80-20", base, "City"), plots.Series("PPO", ppo, "City")]


def test_soh_band_quantiles_ordered_and_match_numpy(pair: list[plots.Series]) -> None:
    """Daily SoH quantiles are ordered, in [0, 1], and equal numpy's quantiles of that day's vehicles."""
    run = pair[0].run
    band = plots.soh_band(run)
    vd = run.vehicles_daily()
    assert vd is not None
    assert np.all(band.q25 <= band.median) and np.all(band.median <= band.q75)
    assert np.all((band.q25 >= 0) & (band.q75 <= 1))
    d = 17
    np.testing.assert_allclose(band.median[band.day == d], np.median(vd.soh[vd.day == d]))
    np.testing.assert_allclose(band.q75[band.day == d], np.quantile(vd.soh[vd.day == d], 0.75))
    assert band.n_vehicles[0] == run.summary.n_vehicles


def test_soh_band_falls_back_to_summary_yearly(tmp_path: Path) -> None:
    """Without vehicles_daily.parquet the SoH band is the summary's yearly quantiles, at year ends."""
    run = read_run(write_run(tmp_path / "r", days=400, n_vehicles=3, fade_per_day=0.0005,
                             with_vehicles_daily=False, interval_s=86_400))
    band = plots.soh_band(run)
    assert band.median.tolist() == [run.summary.soh_yearly[0].median]
    assert band.year[0] == 1.0  # day 364 ends year 1: the plots' year is the summary's (365 days)


def test_revenue_daily_is_end_of_day_cumulative(pair: list[plots.Series]) -> None:
    """Daily revenue points are the time series' last cumulative value of each day, non-decreasing."""
    ts = pair[0].run.timeseries()
    curve = plots.revenue_daily(ts)
    assert curve.day.tolist() == list(range(70))
    assert curve.revenue_cum[3] == ts.revenue_cum[4 * 24 - 1]
    assert np.all(np.diff(curve.revenue_cum) >= 0)
    assert curve.revenue_cum[-1] == pytest.approx(pair[0].run.summary.revenue_total)


def test_hourly_resampling_means_and_peaks(tmp_path: Path) -> None:
    """A 15-min series is averaged to hours (mean power) with the hour's maximum tick peak."""
    ts = read_run(write_run(tmp_path / "r", days=2, interval_s=900)).timeseries()
    t, mean_kw, peak_kw = plots.hourly(ts)
    assert t.tolist()[:3] == [0, 3600, 7200] and t.size == 48
    np.testing.assert_allclose(mean_kw[5], ts.grid_kw[20:24].mean())
    assert peak_kw[5] == ts.grid_kw_peak[20:24].max()


def test_typical_week_is_median_week_and_skips_warmup() -> None:
    """The typical week is a full week after the first whose mean power is closest to the median week."""
    # Ten hourly weeks at mean levels 1 kW (the warm-up week), then 10, 20, ..., 90 kW in a shuffled order,
    # each with a zero-mean daily swing. The median of weeks 1-9 is 50 kW, held by week 7; counting the
    # warm-up week the median would be 45 kW and the answer week 5 (40 kW, the first of the tie).
    levels = np.array([1.0, 30, 70, 90, 10, 40, 20, 50, 80, 60])
    t = np.arange(10 * 168, dtype=np.int64) * 3600
    kw = levels[t // (7 * 86_400)] + 5.0 * np.sin(2 * np.pi * (t % 86_400) / 86_400)
    n = t.size
    ts = Timeseries(time_s=t, grid_kw=kw, grid_kw_peak=kw, revenue_cum=np.zeros(n), soh_median=np.ones(n),
                    n_retired=np.zeros(n, dtype=np.int64), station_kw={})
    start = plots.typical_week_start(ts)
    assert start == 7 * 7 * 86_400
    w = plots.week_power(ts, start)
    assert w.hour.tolist() == list(range(168))
    np.testing.assert_allclose(w.grid_kw.mean(), 50.0, atol=1e-9)


def test_typical_week_of_short_run_is_its_start(tmp_path: Path) -> None:
    """A run shorter than a week draws from its start (only the hours it has)."""
    ts = read_run(write_run(tmp_path / "r", days=3)).timeseries()
    assert plots.typical_week_start(ts) == 0
    assert plots.week_power(ts, 0).hour.size == 72


def test_power_shares_sum_to_one_with_idle_apart(pair: list[plots.Series]) -> None:
    """Bin shares plus the exact-0 kW share sum to 1, and the 0 kW bin is not among the bars."""
    p = plots.power_shares(pair[0].run)
    assert p.idle_share > 0
    assert p.share.sum() + p.idle_share == pytest.approx(1.0)
    assert np.all(p.bin_hi_kw > p.bin_lo_kw)


def test_crossover_year_finds_last_overtake() -> None:
    """The crossover is the first sample after b was last behind a; None when b ends behind."""
    t = np.arange(1.0, 7.0)
    a = np.array([10.0, 20, 30, 40, 45, 48])
    b = np.array([8.0, 21, 29, 39, 46, 55])
    assert plots.crossover_year(t, a, t, b) == 5.0
    assert plots.crossover_year(t, b, t, a) is None
    assert plots.crossover_year(t, a, t, a + 1) == 0.0


def test_limit_line_prefers_grid_limit_then_rl_delta(tmp_path: Path) -> None:
    """The drawn limit is the grid limit when set, else the RL reward's delta, labelled as not enforced."""
    with_limit = read_run(write_run(tmp_path / "a", days=2, grid_limit_kw=300.0))
    without = read_run(write_run(tmp_path / "b", days=2, grid_limit_kw=None))
    assert plots.limit_line(with_limit)[0] == 300.0
    kw, label = plots.limit_line(without)
    assert kw == without.scenario.rl.reward_delta_kw and "not enforced" in label


@pytest.mark.parametrize("name", ["soh", "revenue", "week_power", "chicago", "power_dist", "sensitivity"])
def test_every_figure_writes_png_and_data(pair: list[plots.Series], tmp_path: Path, name: str) -> None:
    """Each figure writes a non-empty PNG and a CSV with a header and one row per drawn point or more."""
    out = plots.make_figure(name, pair, tmp_path)
    assert out.png == tmp_path / f"{name}.png" and out.data == tmp_path / f"{name}.csv"
    assert out.png.read_bytes()[:8] == PNG_MAGIC and out.png.stat().st_size > 5000
    rows = _csv(out.data)
    assert len(rows) >= 2 and {r["series"] for r in rows} == {"80-20", "PPO"}
    assert out.caption


def test_soh_csv_columns_and_ranges(pair: list[plots.Series], tmp_path: Path) -> None:
    """soh.csv has the documented columns, ordered quantiles in [0, 1] and increasing years."""
    rows = _csv(plots.make_figure("soh", pair, tmp_path).data)
    assert list(rows[0]) == ["group", "series", "day", "year", "soh_q25", "soh_median", "soh_q75", "n_vehicles"]
    for r in rows:
        assert 0 <= float(r["soh_q25"]) <= float(r["soh_median"]) <= float(r["soh_q75"]) <= 1
    years = [float(r["year"]) for r in rows if r["series"] == "PPO"]
    assert years == sorted(years) and len(years) == 70


def test_revenue_csv_nondecreasing_and_retirement_recorded(pair: list[plots.Series], tmp_path: Path) -> None:
    """revenue.csv is non-decreasing per series and carries the retired count; retirement stops revenue."""
    rows = _csv(plots.make_figure("revenue", pair, tmp_path).data)
    base = [r for r in rows if r["series"] == "80-20"]
    rev = np.array([float(r["revenue_cum"]) for r in base])
    retired = np.array([int(r["n_retired"]) for r in base])
    assert np.all(np.diff(rev) >= 0)
    assert retired[-1] == pair[0].run.summary.n_vehicles  # 0.6 %/day fade: all below 80 % by day 70
    assert rev[-1] == rev[-2]


def test_power_dist_csv_groups_panels(tmp_path: Path) -> None:
    """power_dist draws one panel per group and its CSV lists each series' 0 kW share first."""
    root = tmp_path / "runs"
    series = [
        plots.Series(f"{city} {pol}", read_run(write_run(root / f"{city}{pol}", city=city, days=5, seed=i)), city)
        for i, (city, pol) in enumerate([("nyc", "a"), ("nyc", "b"), ("chicago", "a"), ("chicago", "b")])
    ]
    out = plots.make_figure("power_dist", series, tmp_path / "fig")
    rows = _csv(out.data)
    assert {r["group"] for r in rows} == {"nyc", "chicago"}
    firsts = {r["series"]: r for r in reversed(rows)}
    assert all(float(r["bin_hi_kw"]) == 0.0 for r in firsts.values())


def test_week_power_csv_has_limit_and_hours(pair: list[plots.Series], tmp_path: Path) -> None:
    """week_power.csv gives 168 hours per series with the limit that was drawn."""
    rows = _csv(plots.make_figure("week_power", pair, tmp_path).data)
    assert len(rows) == 2 * 168
    assert {float(r["limit_kw"]) for r in rows} == {400.0}
    assert all(float(r["grid_kw"]) >= 0 for r in rows)


def test_missing_power_hist_is_a_clear_error(tmp_path: Path) -> None:
    """Drawing the power distribution of a run without power_hist.parquet names the run and the file."""
    run = read_run(write_run(tmp_path / "r", days=2, with_power_hist=False))
    with pytest.raises(DataError, match="power_hist.parquet is missing"):
        plots.make_figure("power_dist", [plots.Series("x", run)], tmp_path / "fig")


def test_unknown_figure_lists_choices(pair: list[plots.Series], tmp_path: Path) -> None:
    """An unknown figure name is refused with the list of figure names."""
    with pytest.raises(DataError, match="choose one of soh, revenue"):
        plots.make_figure("fig9", pair, tmp_path)


def test_default_series_disambiguates_labels(tmp_path: Path) -> None:
    """Two runs with the same scenario and policy get distinct labels (by directory name)."""
    a = read_run(write_run(tmp_path / "a", days=2))
    b = read_run(write_run(tmp_path / "b", days=2))
    labels = [s.label for s in plots.default_series([a, b])]
    assert len(set(labels)) == 2 and labels[0].endswith("[a]")


def test_matplotlib_only_imported_when_drawing(tmp_path: Path) -> None:
    """Importing the experiment modules and computing figure data does not import matplotlib."""
    run_dir = write_run(tmp_path / "r", days=2)
    code = (
        "import sys\n"
        "from evfleet.experiments import plots, report, rundir\n"
        f"r = rundir.read_run({str(run_dir)!r})\n"
        "plots.soh_band(r); plots.power_shares(r); plots.revenue_daily(r.timeseries())\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith('matplotlib'))))\n"
    )
    res = subprocess.run([sys.executable, "-c", "import json\n" + code], capture_output=True, text=True,
                         check=True)
    assert json.loads(res.stdout) == []
