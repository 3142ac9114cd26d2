"""`evfleet validate`: operating figures from a run directory's files, beside cited real-fleet ranges."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from synthetic_rundir import write_run  # noqa: E402

from evfleet.cli import main  # noqa: E402
from evfleet.errors import DataError  # noqa: E402
from evfleet.experiments.rundir import read_run  # noqa: E402
from evfleet.experiments.validate import load_references, operating_figures  # noqa: E402


def _run(tmp_path: Path) -> Path:
    """A 10-day, 2-vehicle run with known distance, jobs, sessions and strandings."""
    out = write_run(tmp_path / "run", days=10, n_vehicles=2)
    s = json.loads((out / "summary.json").read_text())
    s.update({"distance_km": 6000.0, "deadhead_km": 2400.0, "pickup_km": 1500.0, "reposition_km": 600.0,
              "to_charger_km": 300.0, "jobs_completed": 3, "jobs_released": 4, "strandings": 1,
              "energy_charged_grid_kwh": 1200.0, "n_vehicles": 2, "horizon_days": 10.0})
    (out / "summary.json").write_text(json.dumps(s))
    pq.write_table(pa.table({
        "job": np.arange(4), "release_s": np.array([0, 100, 200, 300]), "pickup_zone": np.array([1, 1, 2, 3], np.int32),
        "dropoff_zone": np.array([2, 2, 3, 1], np.int32), "state": np.array([3, 3, 3, 4], np.int8),
        "vehicle": np.array([0, 1, 0, -1], np.int32), "pickup_s": np.array([60, 400, 500, -1]),
        "dropoff_s": np.array([3660, 4000, 2300, -1]), "fare": np.ones(4)}), out / "jobs.parquet")
    pq.write_table(pa.table({
        "vehicle": np.array([0, 1], np.int32), "station": np.array([0, 0], np.int32),
        "arrive_s": np.array([0, 0]), "start_s": np.array([0, 600]), "end_s": np.array([3600, 7200]),
        "energy_battery_kwh": np.ones(2), "energy_grid_kwh": np.ones(2), "soc_start": np.zeros(2),
        "soc_end": np.ones(2)}), out / "sessions.parquet")
    pq.write_table(pa.table({"vehicle": np.array([1], np.int32), "time_s": np.array([5000]),
                             "zone": np.array([3], np.int32), "job": np.array([-1]), "status": np.array([3], np.int8)}),
                   out / "strandings.parquet")
    return out


def test_figures_are_computed_from_the_files(tmp_path: Path) -> None:
    """Each figure equals its definition over the run's files (20 vehicle-days here)."""
    figs = {f.key: f for f in operating_figures(read_run(_run(tmp_path)))}
    assert figs["km_per_vehicle_day"].value == pytest.approx(300.0)
    assert figs["empty_share"].value == pytest.approx(0.4)
    assert figs["pickup_share"].value == pytest.approx(0.25)
    assert figs["reposition_share"].value == pytest.approx(0.1)
    assert figs["to_charger_share"].value == pytest.approx(0.05)
    assert figs["trips_per_vehicle_day"].value == pytest.approx(3 / 20)
    assert figs["passenger_hours_per_vehicle_day"].value == pytest.approx((3600 + 3600 + 1800) / 3600 / 20)
    assert figs["charging_stops_per_vehicle_day"].value == pytest.approx(0.1)
    assert figs["charging_hours_per_vehicle_day"].value == pytest.approx(3.0 / 20)
    assert figs["grid_kwh_per_100km"].value == pytest.approx(20.0)
    assert figs["strandings_per_1000_vehicle_days"].value == pytest.approx(50.0)
    assert figs["share_served"].value == pytest.approx(0.75)
    assert figs["median_pickup_wait_min"].value == pytest.approx(5.0)


def test_out_of_range_is_flagged(tmp_path: Path) -> None:
    """A figure outside its cited range is flagged, one inside is not, one without a range says so."""
    figs = {f.key: f for f in operating_figures(read_run(_run(tmp_path)))}
    assert figs["km_per_vehicle_day"].status == "in range"
    assert figs["strandings_per_1000_vehicle_days"].status == "OUT OF RANGE"
    assert figs["share_served"].status == "no reference"


def test_every_shipped_reference_has_a_source_and_a_figure(tmp_path: Path) -> None:
    """The shipped reference file cites a source for each range and names only figures validate computes."""
    refs = load_references()
    keys = {f.key for f in operating_figures(read_run(_run(tmp_path)), refs)}
    assert refs and all(r.source and r.low <= r.high for r in refs.values())
    assert set(refs) <= keys


def test_bad_reference_file_names_the_entry(tmp_path: Path) -> None:
    """A malformed reference entry is a one-line error naming the file and the entry."""
    p = tmp_path / "r.toml"
    p.write_text('[[reference]]\nfigure = "x"\nlow = 2.0\nhigh = 1.0\nsource = "s"\n')
    with pytest.raises(DataError, match=r"r.toml: reference\[0\] \(x\)"):
        load_references(p)


def test_cli_json_and_text(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet validate RUN_DIR --json` prints every figure with its status; the text form flags too."""
    run = _run(tmp_path)
    assert main(["validate", str(run), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    by = {f["figure"]: f for f in doc["figures"]}
    assert by["strandings_per_1000_vehicle_days"]["status"] == "OUT OF RANGE"
    assert by["km_per_vehicle_day"]["reference"]["source"]
    assert main(["validate", str(run)]) == 0
    assert "OUT OF RANGE" in capsys.readouterr().out


def test_map_counts_served_and_lost_per_zone(tmp_path: Path) -> None:
    """The map's data counts completed requests as served and rejected/failed ones as lost, per pickup zone."""
    from evfleet.experiments.plots import zone_outcomes

    o = zone_outcomes(read_run(_run(tmp_path)))
    assert o.zone.tolist() == [1, 2, 3]
    assert o.served.tolist() == [2, 1, 0]
    assert o.lost.tolist() == [0, 0, 1]
    assert o.strandings.tolist() == [0, 0, 1]


def test_map_draws_from_the_zone_files(tmp_path: Path, shared_data: Path) -> None:
    """With the shared NYC zone GeoJSON, the map figure is drawn and its CSV holds every counted zone."""
    pytest.importorskip("matplotlib")
    from evfleet.experiments.plots import default_series, make_figure

    out = write_run(tmp_path / "nyc", city="nyc", days=10, n_vehicles=2, overrides={"data_dir": str(shared_data)})
    _run_files = _run(tmp_path)  # reuse its jobs / strandings tables
    for f in ("jobs.parquet", "strandings.parquet"):
        (out / f).write_bytes((_run_files / f).read_bytes())
    ff = make_figure("map", default_series([read_run(out)]), tmp_path / "fig")
    assert ff.png.stat().st_size > 10_000
    assert len(ff.data.read_text().splitlines()) == 1 + 3


def test_on_duty_hours_leave_out_off_shift_hours(tmp_path: Path) -> None:
    """Hours on duty are 24 h per vehicle-day less the daily off-shift hours ([shifts]) of vehicles_daily."""
    out = _run(tmp_path)
    before = {f.key: f for f in operating_figures(read_run(out))}["on_duty_hours_per_vehicle_day"].value
    daily = pq.read_table(out / "vehicles_daily.parquet")
    daily = daily.append_column("off_shift_h", pa.array(np.full(daily.num_rows, 13.0)))
    pq.write_table(daily, out / "vehicles_daily.parquet")
    after = {f.key: f for f in operating_figures(read_run(out))}["on_duty_hours_per_vehicle_day"].value
    assert after == pytest.approx(before - 13.0)
