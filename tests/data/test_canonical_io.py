"""Canonical table round trip (write_trips / load_trips), the quality report, and `evfleet data import|zones`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from trip_files import N_UNKNOWN_PICKUP, write_chicago, write_green  # noqa: E402

from evfleet.cli import main  # noqa: E402
from evfleet.data import (  # noqa: E402
    DataQualityReport,
    load_trips,
    quality_report_path,
    read_canonical,
    write_trips,
)
from evfleet.data.quality import REASON_KEYS  # noqa: E402
from evfleet.data.schema import get_metadata  # noqa: E402
from evfleet.errors import DataError  # noqa: E402


def test_write_then_load_returns_table_unchanged(tmp_path: Path) -> None:
    """A canonical Parquet written by write_trips loads back unchanged, every row kept by the re-check."""
    table, report = load_trips(write_green(tmp_path / "raw"), "nyc")
    assert table.num_rows == 200 - N_UNKNOWN_PICKUP
    out = tmp_path / "trips.parquet"
    side = write_trips(table, out, report)
    assert side == quality_report_path(out) == tmp_path / "trips.parquet.quality.json"
    assert json.loads(side.read_text()) == report.to_dict()
    again, rep2 = load_trips(out, "nyc")
    assert again.equals(table)
    assert again.schema.equals(table.schema, check_metadata=False)
    # the report is the one of this reading: the canonical file its source, nothing dropped, same thresholds
    assert rep2.rows_read == rep2.rows_kept == table.num_rows and not any(rep2.dropped.values())
    assert [(s.path, s.format) for s in rep2.sources] == [(str(out.resolve()), "canonical")]
    assert (rep2.period_start, rep2.period_end, rep2.cleaning) == (report.period_start, report.period_end,
                                                                   report.cleaning)
    meta = get_metadata(again)
    assert {k: meta[k] for k in ("city", "zone_set", "period_start", "period_end")} == {
        "city": "nyc", "zone_set": "nyc_taxi_zones", "period_start": "2024-01-01", "period_end": "2024-02-01"}
    # The re-check uses the thresholds the file was cleaned with, not other settings of the reader.
    from evfleet.config.cleaning import CleaningConfig

    assert load_trips(out, cleaning=CleaningConfig(max_speed_kmh=5.0))[0].num_rows == table.num_rows


def test_canonical_city_mismatch(tmp_path: Path) -> None:
    """A canonical NYC table loaded as Chicago is an error naming the file."""
    table, report = load_trips(write_green(tmp_path / "raw"))
    out = tmp_path / "trips.parquet"
    write_trips(table, out, report)
    with pytest.raises(DataError, match=r"trips\.parquet.*'nyc'.*'chicago'"):
        load_trips(out, "chicago")


def test_canonical_without_report_gets_one(tmp_path: Path) -> None:
    """A canonical table written by other tools (metadata city, no report) loads with a no-cleaning report."""
    table, _ = load_trips(write_chicago(tmp_path / "raw"))
    out = tmp_path / "plain.parquet"
    md = {k: v for k, v in (table.schema.metadata or {}).items() if k != b"evfleet.quality"}
    pq.write_table(table.replace_schema_metadata(md), out)
    again, rep = read_canonical(out)
    assert again.num_rows == rep.rows_read == rep.rows_kept == table.num_rows
    assert rep.city == "chicago" and rep.sources[0].format == "canonical"


def test_write_rejects_non_canonical_table(tmp_path: Path) -> None:
    """write_trips refuses a table that is not of TRIP_SCHEMA and writes nothing."""
    table, report = load_trips(write_chicago(tmp_path / "raw"))
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(DataError, match="distance_km"):
        write_trips(table.set_column(4, "distance_km", table["distance_km"].cast(pa.float32())),
                    out / "x.parquet", report)
    assert list(out.iterdir()) == []


def test_canonical_mixed_with_raw_is_an_error(tmp_path: Path) -> None:
    """A canonical file cannot be imported together with raw files."""
    raw = write_green(tmp_path / "raw")
    table, report = load_trips(raw)
    out = tmp_path / "trips.parquet"
    write_trips(table, out, report)
    with pytest.raises(DataError, match="already a canonical trip table"):
        load_trips([raw, out])


def test_report_round_trip_and_summary(tmp_path: Path) -> None:
    """The report survives to_json/from_json, counts every reason, and its summary names non-zero reasons."""
    _, report = load_trips(write_chicago(tmp_path))
    again = DataQualityReport.from_json(report.to_json())
    assert again == report
    d = report.to_dict()
    assert list(d["dropped"]) == list(REASON_KEYS)
    assert d["rows_read"] - d["rows_kept"] == sum(d["dropped"].values()) == d["rows_dropped"]
    text = "\n".join(report.summary_lines())
    assert "200 rows read" in text and "unknown_pickup_zone" in text and "sha256" in text
    assert d["dropped"]["unknown_pickup_zone"] == d["rows_dropped"] == N_UNKNOWN_PICKUP
    assert "negative_fare" not in text  # zero counts are not printed
    with pytest.raises(DataError, match="inconsistent"):
        DataQualityReport(city="nyc", rows_read=10, rows_kept=9, dropped={}, null_fare_kept=0,
                          period_start=None, period_end=None)
    with pytest.raises(DataError, match="malformed"):
        DataQualityReport.from_dict({"city": "nyc"})


def test_cli_import_several_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet data import A B --json` concatenates, re-sorts, writes table + report and prints the JSON report."""
    a, b = write_green(tmp_path / "raw", month=7, seed=1), write_green(tmp_path / "raw")
    out = tmp_path / "trips.parquet"
    rc = main(["data", "import", str(a), str(b), "--city", "nyc", "--out", str(out), "--json"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    table, report = read_canonical(out)  # the table and the report stored with it
    assert printed == report.to_dict()
    assert [s["path"] for s in printed["sources"]] == [str(a.resolve()), str(b.resolve())]
    one_a, one_b = load_trips(a)[0], load_trips(b)[0]
    assert table.num_rows == one_a.num_rows + one_b.num_rows
    t = table["pickup_time"].cast(pa.int64()).to_numpy()
    assert np.all(np.diff(t) >= 0)
    assert (printed["period_start"], printed["period_end"]) == ("2024-01-01", "2024-08-01")


def test_cli_import_text_and_overrides(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The text report is printed; --set and --missing-fare reach the cleaning config; a bad key is an error."""
    raw = write_green(tmp_path / "raw")
    out = tmp_path / "t.parquet"
    rc = main(["data", "import", str(raw), "--city", "nyc", "--out", str(out),
               "--set", "max_speed_kmh=30", "--missing-fare", "drop"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "speed_too_high" in text and f"wrote {out}" in text
    _, report = load_trips(out)
    assert report.cleaning["max_speed_kmh"] == 30.0 and report.cleaning["missing_fare"] == "drop"
    rc = main(["data", "import", str(raw), "--city", "nyc", "--out", str(out), "--set", "speed=3"])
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
