"""A canonical trip table is checked row by row where it enters, like a raw file; a model refuses another city."""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from trip_files import write_chicago, write_green  # noqa: E402

from evfleet.cli import main  # noqa: E402
from evfleet.data import load_trips, write_trips  # noqa: E402


def _edited(tmp_path: Path) -> tuple[Path, int]:
    """A canonical NYC table, then edited by hand: zone 999, a negative distance, an infinite and a NaN fare."""
    table, report = load_trips(write_green(tmp_path / "raw"), "nyc")
    out = tmp_path / "trips.parquet"
    write_trips(table, out, report)
    t = pq.read_table(out)
    cols = {name: t[name].to_numpy(zero_copy_only=False).copy() for name in ("pickup_zone", "distance_km", "fare")}
    cols["pickup_zone"][0] = 999
    cols["distance_km"][1] = -3.0
    cols["fare"][2] = np.inf
    cols["fare"][3] = np.nan
    for name, values in cols.items():
        i = t.column_names.index(name)
        t = t.set_column(i, t.schema.field(name), pa.array(values, t.schema.field(name).type))
    pq.write_table(t, out)  # its schema metadata, the stored quality report among it, stays as it was
    return out, table.num_rows


def test_edited_canonical_rows_are_dropped_and_counted(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`data import` of an edited canonical table drops each bad row under its reason and prints this file's report."""
    edited, n = _edited(tmp_path)
    assert main(["data", "import", str(edited), "--city", "nyc", "--out", str(tmp_path / "again.parquet"),
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["rows_read"] == n and rep["rows_kept"] == n - 3
    assert {k: v for k, v in rep["dropped"].items() if v} == {
        "unknown_pickup_zone": 1, "distance_too_short": 1, "unparseable_value": 1}
    assert [s["path"] for s in rep["sources"]] == [str(edited.resolve())]
    trips, _ = load_trips(edited, "nyc")  # a run reads it through the same checks
    assert trips.num_rows == n - 3 and np.isfinite(trips["distance_km"].to_numpy()).all()
    assert (trips["distance_km"].to_numpy() > 0).all() and 999 not in trips["pickup_zone"].to_pylist()


def test_traffic_evaluate_refuses_trips_of_another_city(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A model fitted on Chicago trips evaluated on NYC trips is refused naming both zone sets (ids overlap)."""
    model = tmp_path / "chi.npz"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a 200-trip fit leaves zones disconnected
        assert main(["traffic", "fit", str(write_chicago(tmp_path / "chi")), "--city", "chicago", "--out",
                     str(model)]) == 0
    capsys.readouterr()
    assert main(["traffic", "evaluate", str(model), str(write_green(tmp_path / "nyc"))]) == 1
    err = capsys.readouterr().err
    assert "trips of the zone set 'nyc_taxi_zones'" in err and "fitted on 'chicago_community_areas'" in err
