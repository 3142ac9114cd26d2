"""Bad input files: one clear DataError naming the file and the problem, and no partial output left behind."""

from __future__ import annotations

import datetime as dt
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from trip_files import write_chicago, write_green  # noqa: E402

from evfleet.cli import main  # noqa: E402
from evfleet.data import load_trips  # noqa: E402
from evfleet.errors import DataError  # noqa: E402


def _err(path: Path, **kw: object) -> str:
    with pytest.raises(DataError) as info:
        load_trips(path, **kw)  # type: ignore[arg-type]  # kw: city only
    msg = str(info.value)
    assert str(path) in msg, msg  # every message names the file
    return msg


def test_truncated_parquet(tmp_path: Path) -> None:
    """A Parquet file cut in half is reported as truncated or corrupt."""
    data = write_green(tmp_path / "src").read_bytes()
    bad = tmp_path / "green_tripdata_2024-01.parquet"
    bad.write_bytes(data[: len(data) // 2])
    assert "truncated or corrupt" in _err(bad)


def test_empty_file(tmp_path: Path) -> None:
    """A 0-byte file is reported as empty."""
    bad = tmp_path / "trips.csv"
    bad.write_bytes(b"")
    assert "empty" in _err(bad)


def test_header_only_csv(tmp_path: Path) -> None:
    """A CSV with a header and no rows is reported as having no data rows."""
    bad = tmp_path / "green.csv"
    bad.write_text("lpep_pickup_datetime,lpep_dropoff_datetime,PULocationID,DOLocationID,trip_distance\n")
    assert "no data rows" in _err(bad)


def test_parquet_without_rows(tmp_path: Path) -> None:
    """A Parquet file with the TLC schema and zero rows is reported as having no data rows."""
    bad = tmp_path / "green_tripdata_2024-01.parquet"
    pq.write_table(pq.read_table(write_green(tmp_path / "src")).slice(0, 0), bad)
    assert "no data rows" in _err(bad)


def test_csv_missing_required_columns(tmp_path: Path) -> None:
    """A TLC-looking CSV without the zone columns names the missing columns."""
    bad = tmp_path / "yellow.csv"
    bad.write_text(
        "tpep_pickup_datetime,tpep_dropoff_datetime,trip_distance\n2019-03-01 10:00:00,2019-03-01 10:10:00,1.0\n"
    )
    msg = _err(bad)
    assert "lacks required column(s)" in msg and "pulocationid" in msg and "dolocationid" in msg


def test_csv_all_rows_unparseable_names_the_column(tmp_path: Path) -> None:
    """A CSV whose every distance is text is refused, naming the column and the first bad value."""
    bad = tmp_path / "yellow_tripdata_2019-03.csv"
    bad.write_text(
        "tpep_pickup_datetime,tpep_dropoff_datetime,PULocationID,DOLocationID,trip_distance\n"
        "2019-03-01 10:00:00,2019-03-01 10:10:00,4,5,near\n"
        "2019-03-01 11:00:00,2019-03-01 11:10:00,4,5,far\n"
    )
    msg = _err(bad)
    assert "2 of 2 rows cannot be parsed" in msg and "'trip_distance'" in msg and "'near'" in msg


_HEADER = "tpep_pickup_datetime,tpep_dropoff_datetime,PULocationID,DOLocationID,trip_distance\n"
_GOOD = "2019-03-01 10:{m:02d}:00,2019-03-01 10:{m2:02d}:00,4,5,1.5\n"


def test_dirty_rows_are_counted_by_reason_and_the_rest_kept(tmp_path: Path) -> None:
    """One garbage line, a bad date, a text distance, a '4x2' zone and fractional seconds do not reject a CSV."""
    good = [_GOOD.format(m=m, m2=m + 9) for m in range(0, 40, 2)]  # 20 clean rows
    dirty = [
        "garbage,row\n",                                              # wrong number of fields
        "notadate,2019-03-01 10:10:00,4,5,1.2\n",                     # unparseable time
        "2019-03-01 10:01:00,2019-03-01 10:10:00,4,5,banana\n",       # unparseable distance
        "2019-03-01 10:03:00,2019-03-01 10:10:00,4x2,5,1.2\n",        # unparseable zone
        "2019-03-01 10:05:25.000000,2019-03-01 10:14:00.500000,4,5,1.5\n",  # valid: fractional seconds
    ]
    path = tmp_path / "yellow_tripdata_2019-03.csv"
    path.write_text(_HEADER + "".join(good[:10] + dirty + good[10:]))
    table, report = load_trips(path)
    assert report.rows_read == 25 and table.num_rows == report.rows_kept == 21
    assert report.dropped["malformed_row"] == 1 and report.dropped["unparseable_value"] == 3
    assert report.rows_dropped == 4


def test_parquet_text_zones_with_spaces_are_read(tmp_path: Path) -> None:
    """A text zone column like ' 7 ' in Parquet reads as zone 7; a 'x' among them is counted, not fatal."""
    n = 10
    t = pa.table({
        "tpep_pickup_datetime": pa.array([f"2019-03-01 10:{i:02d}:00" for i in range(n)]).cast(pa.timestamp("us")),
        "tpep_dropoff_datetime": pa.array([f"2019-03-01 10:{i + 9:02d}:00" for i in range(n)]).cast(pa.timestamp("us")),
        "PULocationID": pa.array([" 7 "] * (n - 1) + ["x"]),
        "DOLocationID": pa.array([5] * n, pa.int64()),
        "trip_distance": pa.array([1.5] * n),
    })
    path = tmp_path / "yellow_tripdata_2019-03.parquet"
    pq.write_table(t, path)
    table, report = load_trips(path)
    assert table.num_rows == n - 1 and set(table["pickup_zone"].to_pylist()) == {7}
    assert report.dropped["unparseable_value"] == 1


def test_csv_unparseable_time(tmp_path: Path) -> None:
    """A pickup time that is not a time is a wrong-type error naming the column."""
    bad = tmp_path / "yellow_tripdata_2019-03.csv"
    bad.write_text(
        "tpep_pickup_datetime,tpep_dropoff_datetime,PULocationID,DOLocationID,trip_distance\n"
        "yesterday,2019-03-01 10:10:00,4,5,1.2\n"
    )
    assert "'tpep_pickup_datetime'" in _err(bad)


def test_parquet_wrong_types(tmp_path: Path) -> None:
    """Parquet columns of the wrong type (text distance, integer times) name the column."""
    raw = pq.read_table(write_green(tmp_path / "src", n=100))
    text = raw.set_column(raw.column_names.index("trip_distance"), "trip_distance",
                          pa.array(["x"] * 100, pa.string()))
    bad = tmp_path / "green_tripdata_2024-01.parquet"
    pq.write_table(text, bad)
    assert "'trip_distance'" in _err(bad)
    ints = raw.set_column(1, "lpep_pickup_datetime", raw["lpep_pickup_datetime"].cast(pa.int64()))
    pq.write_table(ints, bad)
    msg = _err(bad)
    assert "'lpep_pickup_datetime'" in msg and "expected a timestamp" in msg


def test_text_community_area_not_a_number(tmp_path: Path) -> None:
    """A Chicago community area that is neither blank nor a number is a wrong-type error."""
    bad = tmp_path / "Taxi_Trips_2022-03-01_full_day.parquet"
    t = pa.table({
        "trip_start_timestamp": pa.array([dt.datetime.fromisoformat("2022-03-01T08:00")], pa.timestamp("us")),
        "trip_end_timestamp": pa.array([dt.datetime.fromisoformat("2022-03-01T08:15")], pa.timestamp("us")),
        "trip_seconds": [600.0], "trip_miles": [2.0], "pickup_community_area": ["Loop"],
        "dropoff_community_area": ["8"],
    })
    pq.write_table(t, bad)
    assert "'pickup_community_area'" in _err(bad)


def test_city_mismatch(tmp_path: Path) -> None:
    """A NYC file read as Chicago (and vice versa) is a city mismatch naming both cities."""
    msg = _err(write_green(tmp_path), city="chicago")
    assert "'nyc'" in msg and "'chicago'" in msg
    assert "city 'nyc' was requested" in _err(write_chicago(tmp_path), city="nyc")


def test_mixed_cities_in_one_import(tmp_path: Path) -> None:
    """Files of two cities cannot be imported together."""
    with pytest.raises(DataError, match="one city"):
        load_trips([write_green(tmp_path), write_chicago(tmp_path)])


def test_unknown_format(tmp_path: Path) -> None:
    """A CSV whose columns match no reader lists the known formats; a non-data file is an unknown format."""
    bad = tmp_path / "other.csv"
    bad.write_text("a,b\n1,2\n")
    msg = _err(bad)
    assert "unrecognised trip format" in msg and "tpep_pickup_datetime" in msg
    prov = tmp_path / "notes.md"
    prov.write_text("# not data\n")
    assert "unknown file format" in _err(prov)
    # The cleaned seaborn sample (nyc/samples/seaborn/taxis.csv) has zone names instead of ids: no reader claims it.
    seaborn = tmp_path / "taxis.csv"
    seaborn.write_text(
        "pickup,dropoff,passengers,distance,fare,tip,tolls,total,color,payment,pickup_zone,dropoff_zone,"
        "pickup_borough,dropoff_borough\n"
        "2019-03-23 20:21:09,2019-03-23 20:27:24,1,1.6,7.0,2.15,0.0,12.95,yellow,credit card,Lenox Hill West,"
        "UN/Turtle Bay South,Manhattan,Manhattan\n"
    )
    assert "unrecognised" in _err(seaborn)


def test_missing_file(tmp_path: Path) -> None:
    """A path that does not exist is reported as not found."""
    assert "not found" in _err(tmp_path / "nope.parquet")


def test_cli_failure_leaves_no_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet data import` on a bad file exits 1 with the error and writes nothing into the output folder."""
    bad = tmp_path / "in" / "yellow.csv"
    bad.parent.mkdir()
    bad.write_text("tpep_pickup_datetime,trip_distance\n2019-03-01 10:00:00,1.0\n")
    out = tmp_path / "out"
    out.mkdir()
    rc = main(["data", "import", str(bad), "--city", "nyc", "--out", str(out / "trips.parquet")])
    assert rc == 1
    assert "lacks required column" in capsys.readouterr().err
    assert list(out.iterdir()) == []


def test_write_failure_leaves_no_partial_file(tmp_path: Path) -> None:
    """When the table cannot be renamed into place (a folder is in the way) no file or temp file is left."""
    src = write_green(tmp_path / "src")
    out = tmp_path / "out"
    (out / "trips.parquet").mkdir(parents=True)
    (out / "trips.parquet" / "keep").write_text("x")
    rc = main(["data", "import", str(src), "--city", "nyc", "--out", str(out / "trips.parquet")])
    assert rc == 1
    assert sorted(p.name for p in out.iterdir()) == ["trips.parquet"]
    assert (out / "trips.parquet").is_dir()


def test_directory_instead_of_file(tmp_path: Path) -> None:
    """A directory given as a trip file is reported as such."""
    assert "is a directory" in _err(tmp_path)
