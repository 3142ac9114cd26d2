"""Parquet tables written as a run goes, row group by row group, published atomically at the end.

Rows arrive in blocks, row groups are appended, so memory holds at most one row group of a table however
long the run.

    s = ParquetStream(out / "jobs.parquet", empty=columns_of_zero_rows)
    s.write(columns)            # any number of times, any block sizes
    s.close()                   # the last row group, then rename onto out/jobs.parquet

Until `close`, rows go to a hidden temporary file beside the destination (`evfleet.io.temp_path`:
`.NAME.PID.RANDOM.tmp`, removed by `evfleet.io.remove_temp_files` after a crash), so a run that dies never
leaves a half-written table under the real name; `close` publishes it as `evfleet.io.atomic_path` does
(fsync of the file, rename, fsync of the folder; mode from the umask). Checkpoints: `seal()` closes the rows
written so far as a numbered part file in `parts_dir` and returns the part names; a resumed run reopens the
stream with those parts (`parts=`), and `close` copies their row groups, one at a time, before its own rows
into the published file. A table read back equals the concatenation of the written blocks (column types from
`empty`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq

from evfleet.io import atomic_path, fsync_dir, fsync_file, temp_path

Columns = Mapping[str, npt.NDArray[Any]]

#: Rows per row group (and the most rows a stream buffers): about 14 MB of job rows.
ROW_GROUP_ROWS = 1 << 18


class ParquetStream:
    """One Parquet table written block by block (see the module docstring).

    Args:
        path: the destination file (published by `close`).
        empty: zero-row numpy columns giving the column names, order and types.
        metadata: string schema metadata (e.g. station names).
        row_group_rows: rows per row group (default `ROW_GROUP_ROWS`); blocks are buffered until one is full.
        parts_dir: where `seal` puts part files (needed only with checkpoints).
        parts: part files sealed by an earlier process (resume), in order.
        compression: Parquet compression codec.
    """

    def __init__(
        self,
        path: Path,
        *,
        empty: Columns,
        metadata: Mapping[str, str] | None = None,
        row_group_rows: int | None = None,
        parts_dir: Path | None = None,
        parts: Sequence[Path] = (),
        compression: str = "zstd",
    ) -> None:
        self.path = Path(path)
        schema = pa.table({k: pa.array(v) for k, v in empty.items()}).schema
        if metadata:
            schema = schema.with_metadata({k.encode(): v.encode() for k, v in metadata.items()})
        self.schema = schema
        self.row_group_rows = int(ROW_GROUP_ROWS if row_group_rows is None else row_group_rows)
        self.parts_dir = parts_dir
        self.parts = [Path(p) for p in parts]
        self.compression = compression
        self.rows_written = sum(pq.ParquetFile(p).metadata.num_rows for p in self.parts)
        self._buf: list[pa.Table] = []
        self._buf_rows = 0
        self._tmp: Path | None = None
        self._writer: pq.ParquetWriter | None = None

    def write(self, columns: Columns) -> None:
        """Append a block of rows (numpy columns of equal length, the names and types of `empty`)."""
        t = pa.table({name: pa.array(columns[name], type=f.type) for name, f in zip(self.schema.names, self.schema,
                                                                                    strict=True)})
        if t.num_rows == 0:
            return
        self._buf.append(t)
        self._buf_rows += t.num_rows
        self.rows_written += t.num_rows
        while self._buf_rows >= self.row_group_rows:
            self._flush(self.row_group_rows)

    def _open(self) -> pq.ParquetWriter:
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = temp_path(self.path)
            self._writer = pq.ParquetWriter(self._tmp, self.schema, compression=self.compression)
        return self._writer

    def _flush(self, rows: int | None = None) -> None:
        """Write `rows` buffered rows (all when None) as one row group."""
        if not self._buf:
            return
        t = pa.concat_tables(self._buf)
        k = t.num_rows if rows is None else min(rows, t.num_rows)
        self._open().write_table(t.slice(0, k), row_group_size=max(1, k))
        rest = t.slice(k)
        self._buf = [rest] if rest.num_rows else []
        self._buf_rows = rest.num_rows

    def _finish_temp(self) -> Path | None:
        """Flush and close the current temporary file; its path (None if nothing was opened)."""
        self._flush()
        if self._writer is None:
            return None
        self._writer.close()
        self._writer = None
        tmp, self._tmp = self._tmp, None
        assert tmp is not None
        fsync_file(tmp)
        return tmp

    def seal(self) -> list[Path]:
        """Close the rows written so far as the next part file in `parts_dir`; return all part files, in order."""
        if self.parts_dir is None:
            raise ValueError(f"{self.path.name}: seal() needs a parts_dir")
        tmp = self._finish_temp()
        if tmp is not None:
            self.parts_dir.mkdir(parents=True, exist_ok=True)
            part = self.parts_dir / f"{self.path.name}.{len(self.parts):04d}"
            os.replace(tmp, part)
            fsync_dir(self.parts_dir)
            self.parts.append(part)
        return list(self.parts)

    def close(self) -> Path:
        """Write the last rows and publish the table onto `path` atomically (an empty table if no rows)."""
        tmp = self._finish_temp()
        if self.parts:  # the sealed parts' row groups, then this process's rows, into one published file
            with atomic_path(self.path) as out, pq.ParquetWriter(out, self.schema, compression=self.compression) as w:
                for p in [*self.parts, *([tmp] if tmp is not None else [])]:
                    f = pq.ParquetFile(p)
                    for g in range(f.num_row_groups):
                        w.write_table(f.read_row_group(g), row_group_size=max(1, f.metadata.row_group(g).num_rows))
            if tmp is not None:
                tmp.unlink()
        elif tmp is None:
            with atomic_path(self.path) as out:
                pq.write_table(self.schema.empty_table(), out, compression=self.compression)
        else:  # the temporary file is complete and fsynced: publish it as atomic_path does
            os.replace(tmp, self.path)
            fsync_dir(self.path.parent)
        for p in self.parts:
            p.unlink(missing_ok=True)
        self.parts = []
        return self.path

    def abort(self) -> None:
        """Drop the unpublished rows (the temporary file); sealed parts are left for a resume."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
        self._buf, self._buf_rows = [], 0
