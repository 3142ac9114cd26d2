"""Canonical table round trip (write_trips / load_trips), the quality report, and `evfleet data import|zones`."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from evfleet.cli import main
from evfleet.data import DataQualityReport, load_trips, quality_report_path, read_canonical, write_trips
from evfleet.data.quality import REASON_KEYS
from evfleet.data.schema import get_metadata
from evfleet.errors import DataError

GREEN = "nyc/green/green_tripdata_2024-01.parquet"
CHICAGO = "chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet"


def test_write_then_load_returns_table_unchanged(shared_file: Callable[[str], Path], tmp_path: Path) -> None:
    """A canonical Parquet written by write_trips loads back unchanged (values, schema, metadata) with its report."""
    table, report = load_trips(shared_file(GREEN), "nyc")
    out = tmp_path / "trips.parquet"
    side = write_trips(table, out, report)
    assert side == quality_report_path(out) == tmp_path / "trips.parquet.quality.json"
    again, rep2 = load_trips(out, "nyc")
    assert again.equals(table)
    assert again.schema.equals(table.schema, check_metadata=False)
    assert rep2 == report
    meta = get_metadata(again)
    assert {k: meta[k] for k in ("city", "zone_set", "period_start", "period_end")} == {
        "city": "nyc", "zone_set": "nyc_taxi_zones", "period_start": "2024-01-01", "period_end": "2024-02-01"}
    assert json.loads(meta["sources"])[0]["sha256"] == report.sources[0].sha256
    assert json.loads(side.read_text()) == report.to_dict()
    # Cleaning settings do not apply to an already-canonical file.
    from evfleet.config.cleaning import CleaningConfig

    assert load_trips(out, cleaning=CleaningConfig(max_speed_kmh=5.0))[0].num_rows == table.num_rows


def test_canonical_city_mismatch(shared_file: Callable[[str], Path], tmp_path: Path) -> None:
    """A canonical NYC table loaded as Chicago is an error naming the file."""
    table, report = load_trips(shared_file(GREEN))
    out = tmp_path / "trips.parquet"
    write_trips(table, out, report)
    with pytest.raises(DataError, match=r"trips\.parquet.*'nyc'.*'chicago'"):
        load_trips(out, "chicago")


def test_canonical_without_report_gets_one(shared_file: Callable[[str], Path], tmp_path: Path) -> None:
    """A canonical table written by other tools (metadata city, no report) loads with a no-cleaning report."""
    table, _ = load_trips(shared_file(CHICAGO))
    out = tmp_path / "plain.parquet"
    md = {k: v for k, v in (table.schema.metadata or {}).items() if k != b"evfleet.quality"}
    pq.write_table(table.replace_schema_metadata(md), out)
    again, rep = read_canonical(out)
    assert again.num_rows == rep.rows_read == rep.rows_kept == table.num_rows
    assert rep.city == "chicago" and rep.sources[0].format == "canonical"


def test_write_rejects_non_canonical_table(tmp_path: Path, shared_file: Callable[[str], Path]) -> None:
    """write_trips refuses a table that is not of TRIP_SCHEMA and writes nothing."""
    table, report = load_trips(shared_file(CHICAGO))
    with pytest.raises(DataError, match="distance_km"):
        write_trips(table.set_column(4, "distance_km", table["distance_km"].cast(pa.float32())),
                    tmp_path / "x.parquet", report)
    assert list(tmp_path.iterdir()) == []


def test_canonical_mixed_with_raw_is_an_error(shared_file: Callable[[str], Path], tmp_path: Path) -> None:
    """A canonical file cannot be imported together with raw files."""
    table, report = load_trips(shared_file(GREEN))
    out = tmp_path / "trips.parquet"
    write_trips(table, out, report)
    with pytest.raises(DataError, match="already a canonical trip table"):
        load_trips([shared_file(GREEN), out])


def test_report_round_trip_and_summary(shared_file: Callable[[str], Path]) -> None:
    """The report survives to_json/from_json, counts every reason, and its summary names non-zero reasons."""
    _, report = load_trips(shared_file(CHICAGO))
    again = DataQualityReport.from_json(report.to_json())
    assert again == report
    d = report.to_dict()
    assert list(d["dropped"]) == list(REASON_KEYS)
    assert d["rows_read"] - d["rows_kept"] == sum(d["dropped"].values()) == d["rows_dropped"]
    text = "\n".join(report.summary_lines())
    assert "14,636 rows read" in text and "unknown_pickup_zone" in text and "sha256" in text
    assert "negative_fare" not in text  # zero counts are not printed
    with pytest.raises(DataError, match="inconsistent"):
        DataQualityReport(city="nyc", rows_read=10, rows_kept=9, dropped={}, null_fare_kept=0,
                          period_start=None, period_end=None)
    with pytest.raises(DataError, match="malformed"):
        DataQualityReport.from_dict({"city": "nyc"})


def test_cli_import_several_files(shared_file: Callable[[str], Path], tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet data import A B --json` concatenates, re-sorts, writes table + report and prints the JSON report."""
    a, b = shared_file("nyc/green/green_tripdata_2024-07.parquet"), shared_file(GREEN)
    out = tmp_path / "trips.parquet"
    rc = main(["data", "import", str(a), str(b), "--city", "nyc", "--out", str(out), "--json"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    table, report = load_trips(out)
    assert printed == report.to_dict()
    assert [s["path"] for s in printed["sources"]] == [str(a.resolve()), str(b.resolve())]
    one_a, one_b = load_trips(a)[0], load_trips(b)[0]
    assert table.num_rows == one_a.num_rows + one_b.num_rows
    t = table["pickup_time"].cast(pa.int64()).to_numpy()
    assert np.all(np.diff(t) >= 0)
    assert (printed["period_start"], printed["period_end"]) == ("2024-01-01", "2024-08-01")


def test_cli_import_text_and_overrides(shared_file: Callable[[str], Path], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """The text report is printed; --set and --missing-fare reach the cleaning config; a bad key is an error."""
    out = tmp_path / "t.parquet"
    rc = main(["data", "import", str(shared_file(GREEN)), "--city", "nyc", "--out", str(out),
               "--set", "max_speed_kmh=30", "--missing-fare", "drop"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "speed_too_high" in text and f"wrote {out}" in text
    _, report = load_trips(out)
    assert report.cleaning["max_speed_kmh"] == 30.0 and report.cleaning["missing_fare"] == "drop"
    rc = main(["data", "import", str(shared_file(GREEN)), "--city", "nyc", "--out", str(out), "--set", "speed=3"])
    assert rc == 1 and "unknown key cleaning.speed" in capsys.readouterr().err


def test_cli_zones(shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet data zones nyc --out zones.csv` writes the 263-zone table and prints a summary."""
    out = tmp_path / "zones.csv"
    assert main(["data", "zones", "nyc", "--data-dir", str(shared_data), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "263 zones (260 with centroids)" in text and "Newark Airport" in text
    assert len(out.read_text().splitlines()) == 264
    assert main(["data", "zones", "chicago", "--data-dir", str(shared_data), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 77 and rows[75]["name"] == "Ohare"
