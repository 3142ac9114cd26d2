"""Streamed Parquet tables (evfleet.experiments.table_stream): what is read back equals what was written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from evfleet.experiments.table_stream import ParquetStream


def _block(rng: np.random.Generator, n: int, start: int) -> dict[str, np.ndarray]:
    return {
        "job": np.arange(start, start + n, dtype=np.int64),
        "zone": rng.integers(1, 264, n).astype(np.int32),
        "state": rng.integers(0, 6, n).astype(np.int8),
        "fare": rng.random(n),
        "ok": rng.random(n) < 0.5,
    }


def _empty() -> dict[str, np.ndarray]:
    return {k: v[:0] for k, v in _block(np.random.default_rng(0), 0, 0).items()}


def _concat(blocks: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([b[k] for b in blocks]) for k in blocks[0]}


def _blocks(sizes: list[int]) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(1)
    out, start = [], 0
    for n in sizes:
        out.append(_block(rng, n, start))
        start += n
    return out


def _assert_table_equals(path: Path, expected: dict[str, np.ndarray]) -> None:
    t = pq.read_table(path)
    assert t.column_names == list(expected)
    for k, v in expected.items():
        got = t.column(k).to_numpy()
        assert got.dtype == v.dtype, k
        np.testing.assert_array_equal(got, v)


def test_streamed_table_equals_the_in_memory_table_in_row_groups(tmp_path: Path) -> None:
    """Blocks of any size written through a stream read back as their concatenation, in bounded row groups."""
    blocks = _blocks([0, 5, 1000, 37, 2500, 1])
    s = ParquetStream(tmp_path / "t.parquet", empty=_empty(), row_group_rows=700, metadata={"a": "b"})
    for b in blocks:
        s.write(b)
        assert s._buf_rows < 700  # never more than one row group buffered
    assert not (tmp_path / "t.parquet").exists()  # nothing under the real name before close
    s.close()
    _assert_table_equals(tmp_path / "t.parquet", _concat(blocks))
    meta = pq.ParquetFile(tmp_path / "t.parquet").metadata
    assert meta.num_row_groups == 6 and max(meta.row_group(g).num_rows for g in range(6)) == 700
    assert pq.read_schema(tmp_path / "t.parquet").metadata[b"a"] == b"b"
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]  # no temporary file left


def test_a_stream_without_rows_publishes_an_empty_table_with_its_types(tmp_path: Path) -> None:
    """Closing a stream that got no rows writes a zero-row table with the declared columns and types."""
    ParquetStream(tmp_path / "e.parquet", empty=_empty()).close()
    _assert_table_equals(tmp_path / "e.parquet", _empty())


def test_sealed_parts_and_a_resumed_stream_give_the_uninterrupted_table(tmp_path: Path) -> None:
    """Rows sealed at a checkpoint, then written by a new stream that reopens the parts, equal one stream's rows."""
    blocks = _blocks([300, 40, 900, 0, 77])
    s = ParquetStream(tmp_path / "t.parquet", empty=_empty(), row_group_rows=256, parts_dir=tmp_path / "parts")
    s.write(blocks[0])
    s.write(blocks[1])
    parts = s.seal()
    s.write(blocks[2])  # rows after the checkpoint that a crash loses
    s.abort()
    assert [p.name for p in parts] == ["t.parquet.0000"]
    r = ParquetStream(tmp_path / "t.parquet", empty=_empty(), row_group_rows=256, parts_dir=tmp_path / "parts",
                      parts=parts)
    assert r.rows_written == 340
    for b in blocks[2:]:
        r.write(b)
    r.seal()
    r.write(blocks[4])
    r.close()
    _assert_table_equals(tmp_path / "t.parquet", _concat([*blocks, blocks[4]]))
    assert not list((tmp_path / "parts").iterdir())


def test_seal_needs_a_parts_folder(tmp_path: Path) -> None:
    """A stream created without a parts folder refuses to seal (checkpoints must say where parts go)."""
    with pytest.raises(ValueError, match="parts_dir"):
        ParquetStream(tmp_path / "t.parquet", empty=_empty()).seal()
