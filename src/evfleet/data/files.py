"""File helpers of the data layer: format sniffing, CSV headers and data-root lookup (writes: `evfleet.io`)."""

from __future__ import annotations

import gzip
import os
from pathlib import Path

from evfleet.errors import DataError

#: Environment variable naming a data root (the shared-data layout); same name as evfleet.config.DATA_ENV_VAR.
DATA_ENV_VAR = "EVFLEET_DATA"

StrPath = str | os.PathLike[str]


def sniff_format(path: Path) -> str:
    """Guess a file's container from its magic bytes and name: "parquet", "csv" or "unknown".

    Raises:
        DataError: the file is missing or empty.
    """
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise DataError(f"{path}: file not found") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot open file: {exc.strerror or exc}") from None
    if path.is_dir():
        raise DataError(f"{path}: is a directory, not a trip file")
    if size == 0:
        raise DataError(f"{path}: file is empty (0 bytes)")
    with open(path, "rb") as f:
        head = f.read(4)
    name = path.name.lower()
    if head == b"PAR1" or name.endswith((".parquet", ".pq")):
        return "parquet"
    if name.endswith((".csv", ".csv.gz", ".csv.bz2", ".txt", ".txt.gz")):
        return "csv"
    return "unknown"


def read_csv_header(path: Path) -> list[str]:
    """Column names of a CSV (plain, .gz or .bz2), from its first line.

    Raises:
        DataError: the file cannot be decoded or has no header line.
    """
    import bz2
    import csv
    import io

    try:
        with open(path, "rb") as raw:
            magic = raw.read(3)
        stream: io.BufferedIOBase
        if magic[:2] == b"\x1f\x8b":
            stream = gzip.open(path, "rb")
        elif magic == b"BZh":
            stream = bz2.open(path, "rb")
        else:
            stream = open(path, "rb")
        with stream:
            first = stream.readline(1 << 20)
    except (OSError, EOFError) as exc:
        raise DataError(f"{path}: cannot read CSV header: {exc}") from None
    # splitlines: a file with CR-only line endings reads as one long "line"; its header is the first piece.
    text = (first.decode("utf-8-sig", errors="replace").splitlines() or [""])[0]
    if not text.strip():
        raise DataError(f"{path}: CSV file has no header line")
    return [c.strip() for c in next(csv.reader([text]))]


def data_roots(data_dir: StrPath | None = None) -> list[Path]:
    """Data roots searched in priority order: `data_dir`, $EVFLEET_DATA, then the download cache.

    >>> data_roots("/tmp/x")[0]
    PosixPath('/tmp/x')
    """
    from evfleet.config import default_cache_dir

    roots: list[Path] = []
    for r in (data_dir, os.environ.get(DATA_ENV_VAR)):
        if r:
            roots.append(Path(r).expanduser())
    roots.append(default_cache_dir() / "data")
    return roots


def find_in_roots(rel: str, data_dir: StrPath | None = None) -> Path | None:
    """First existing `root / rel` over `data_roots(data_dir)`, or None."""
    for root in data_roots(data_dir):
        cand = root / rel
        if cand.is_file():
            return cand
    return None
