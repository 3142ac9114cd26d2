"""The one I/O module: atomic writes, JSON/CSV/Parquet, sha256, git revision, UTC time, run-folder names and locks.

Every file evfleet publishes (run folders, sweeps, searches, models, reports, figures, caches) goes through
`atomic_path`: the writer fills a hidden temporary file beside the destination (`.NAME.PID.RANDOM.tmp`,
created with the process umask like any other file), the file is fsynced, renamed onto the destination,
and the folder is fsynced, so a crash or a full disk leaves either the old file or the new one, never a
half-written one, and a power cut cannot lose a rename that was reported as done. `remove_temp_files`
deletes the hidden temporary files a killed writer left (a resume calls it).

`RUN_FILES` is the registry of the file names of a run folder (docs/run-directory.md). A module that writes
a new file into a run folder adds one `RunFile` line there: `--overwrite` clears exactly these names, and a
test checks that a run writes nothing that is not registered (a stale table from an older run would
otherwise stay beside a new summary).

`folder_lock` gives a run, sweep or search folder one owner at a time (an advisory `flock` on
`FOLDER/.evfleet.lock`, released when the process ends, even by kill -9).
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import errno
import fcntl
import functools
import hashlib
import json
import math
import os
import secrets
import shutil
import subprocess
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evfleet.errors import ConfigError, DataError

StrPath = str | os.PathLike[str]

# ------------------------------------------------------------------------------------------ atomic writes

#: Suffix of the hidden temporary files of `atomic_path` (their names start with a dot).
TEMP_SUFFIX = ".tmp"


def temp_path(final: Path) -> Path:
    """A fresh hidden temporary name beside `final` (same folder, so the rename is atomic)."""
    return final.with_name(f".{final.name}.{os.getpid()}.{secrets.token_hex(4)}{TEMP_SUFFIX}")


def is_temp_name(name: str) -> bool:
    """Whether a file name is one of `atomic_path`'s temporary files.

    >>> is_temp_name(".summary.json.123.ab12cd34.tmp"), is_temp_name("summary.json")
    (True, False)
    """
    return name.startswith(".") and name.endswith(TEMP_SUFFIX)


def fsync_file(path: StrPath) -> None:
    """Flush a written file's data to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: StrPath) -> None:
    """Flush a folder's entries (a rename in it) to the disk; a filesystem that cannot is ignored."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:  # e.g. EINVAL on filesystems without directory fsync
        if exc.errno not in (errno.EINVAL, errno.EBADF, errno.ENOTSUP):
            raise
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: StrPath) -> Iterator[Path]:
    """Yield a temporary path beside `path` for the caller to write; on success it is published onto `path`.

    Publishing is fsync(file), rename, fsync(folder). On an exception (a full disk, Ctrl-C) the temporary
    file is removed and `path` keeps its old content (or stays absent). The folder is created if needed.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_path(d / "x.txt") as tmp:
    ...     _ = tmp.write_text("hello")
    >>> (d / "x.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('hello', ['x.txt'])
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(final)
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    fsync_dir(final.parent)


def write_bytes(path: StrPath, data: bytes) -> Path:
    """Write `data` to `path` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: StrPath, text: str) -> Path:
    """Write UTF-8 text atomically."""
    return write_bytes(path, text.encode("utf-8"))


def jsonable(obj: Any) -> Any:
    """`obj` with numpy scalars made Python values and non-finite floats made None (JSON null).

    >>> jsonable({"a": float("nan"), "b": (1, 2.5)})
    {'a': None, 'b': [1, 2.5]}
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if hasattr(obj, "item") and type(obj).__module__ == "numpy":
        return jsonable(obj.item())
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    return obj


def json_text(obj: Any, *, sort_keys: bool = True) -> str:
    """Indented JSON text of `obj` (see `jsonable`), ending in a newline."""
    return json.dumps(jsonable(obj), indent=2, sort_keys=sort_keys, allow_nan=False) + "\n"


def write_json(path: StrPath, obj: Any, *, sort_keys: bool = True) -> Path:
    """Write `obj` as indented JSON atomically (non-finite floats become null)."""
    return write_text(path, json_text(obj, sort_keys=sort_keys))


def write_csv(path: StrPath, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV file (header line, then rows) atomically."""
    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return Path(path)


def write_parquet(path: StrPath, table: Any, *, compression: str = "zstd") -> Path:
    """Write a pyarrow Table as Parquet atomically."""
    import pyarrow.parquet as pq

    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression=compression)
    return Path(path)


def columns_table(columns: Mapping[str, Any], metadata: Mapping[str, str] | None = None) -> Any:
    """A pyarrow Table of numpy columns (in the given order), with optional string schema metadata."""
    import pyarrow as pa

    table = pa.table({k: pa.array(v) for k, v in columns.items()})
    if metadata:
        table = table.replace_schema_metadata({k.encode(): v.encode() for k, v in metadata.items()})
    return table


def rows_table(rows: Sequence[Mapping[str, Any]], metadata: Mapping[str, str] | None = None) -> Any:
    """A pyarrow Table of row dicts: columns are the union of the keys in first-seen order.

    A column pyarrow cannot hold in one type (numbers and strings, nested lists or objects) is stored as
    JSON text; an all-null column is a string column.
    """
    import pyarrow as pa

    names: list[str] = list(dict.fromkeys(k for r in rows for k in r))
    cols = {}
    for n in names:
        vals = [jsonable(r.get(n)) for r in rows]
        try:
            if any(isinstance(v, list | dict) for v in vals):
                raise pa.ArrowInvalid("nested")
            arr = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arr = pa.array([None if v is None else json.dumps(v) for v in vals], type=pa.string())
        if pa.types.is_null(arr.type):
            arr = arr.cast(pa.string())
        cols[n] = arr
    table = pa.table(cols) if cols else pa.table({"index": pa.array([], pa.int64())})
    return table.replace_schema_metadata(dict(metadata)) if metadata else table


def write_rows(rows: Sequence[Mapping[str, Any]], parquet_path: StrPath, csv_path: StrPath | None = None,
               metadata: Mapping[str, str] | None = None) -> None:
    """Write row dicts as a Parquet table (and the same table as CSV), each atomically (see `rows_table`)."""
    import pyarrow.csv as pacsv

    table = rows_table(rows, metadata)
    write_parquet(parquet_path, table, compression="snappy")
    if csv_path is not None:
        with atomic_path(csv_path) as tmp:
            pacsv.write_csv(table, tmp)


def read_rows(path: StrPath) -> list[dict[str, Any]]:
    """Read a Parquet table written by `write_rows` as a list of row dicts.

    Raises:
        DataError: the file is missing or not readable Parquet (naming it).
    """
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: not found")
    try:
        return list(pq.read_table(p).to_pylist())
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(f"{p}: cannot be read as Parquet: {exc}") from None


def read_text(path: StrPath, error: type[Exception] = ConfigError) -> str:
    r"""Read a UTF-8 text file; a file that is not UTF-8 or cannot be read raises `error` naming where.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "s.toml"
    >>> _ = p.write_bytes(b"# caf\xe9\n")
    >>> try:
    ...     read_text(p)
    ... except ConfigError as exc:
    ...     print(str(exc).split(": ", 1)[1])
    line 1: byte 0xe9 is not UTF-8 text (save the file as UTF-8)
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        bad = data[exc.start]
        raise error(f"{p}: line {line}: byte 0x{bad:02x} is not UTF-8 text (save the file as UTF-8)") from None


def remove_temp_files(folder: StrPath, *, recursive: bool = True) -> list[Path]:
    """Delete the hidden temporary files a killed writer left under `folder`; returns what was removed.

    Only names made by `temp_path` (leading dot, `.tmp` suffix) are touched. Call it while holding the
    folder's lock: another writer's live temporary file would be removed too.
    """
    root = Path(folder)
    if not root.is_dir():
        return []
    found = root.rglob(f".*{TEMP_SUFFIX}") if recursive else root.glob(f".*{TEMP_SUFFIX}")
    removed = []
    for p in sorted(found):
        if p.is_file() and is_temp_name(p.name):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
            removed.append(p)
    return removed


# ------------------------------------------------------------------------------------------ hashes, revision, time


def sha256_file(path: StrPath) -> str:
    """Return the hex sha256 digest of a file's bytes.

    >>> import tempfile, os
    >>> with tempfile.NamedTemporaryFile(delete=False) as f:
    ...     _ = f.write(b"abc")
    >>> sha256_file(f.name)[:16]
    'ba7816bf8f01cfea'
    >>> os.remove(f.name)
    """
    try:
        with open(path, "rb") as f:
            return hashlib.file_digest(f, "sha256").hexdigest()
    except OSError as exc:
        raise DataError(f"{path}: cannot read file to checksum it: {exc.strerror or exc}") from None


@functools.cache
def git_revision() -> str | None:
    """The commit of the evfleet source checkout (with "+dirty" when tracked files changed), or None.

    None outside a git checkout (an installed wheel) or without a usable `git`. Computed once per process.
    """
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return None
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    if not rev:
        return None
    return f"{rev}+dirty" if dirty else rev


def utc_now_iso() -> str:
    """The current UTC time as ISO 8601 text to the second, e.g. "2026-12-16T16:40:26Z"."""
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


# ------------------------------------------------------------------------------------------ run-folder registry


@dataclass(frozen=True)
class RunFile:
    """One file (or folder) name of the run-folder contract (docs/run-directory.md).

    Attributes:
        name: the file name inside the run folder.
        what: one line on its content (shown by `evfleet run --overwrite` refusals and the docs).
    """

    name: str
    what: str


SCENARIO_FILE = "scenario.toml"
MANIFEST_FILE = "manifest.json"
SUMMARY_FILE = "summary.json"
TIMESERIES_FILE = "timeseries.parquet"
VEHICLES_DAILY_FILE = "vehicles_daily.parquet"
JOBS_FILE = "jobs.parquet"
JOBS_ZONE_HOUR_FILE = "jobs_zone_hour.parquet"
PICKUP_WAIT_FILE = "pickup_wait.parquet"
SESSIONS_FILE = "sessions.parquet"
STRANDINGS_FILE = "strandings.parquet"
POWER_HIST_FILE = "power_hist.parquet"
EVENTS_FILE = "events.parquet"
DATA_QUALITY_FILE = "data_quality.json"
BILL_FILE = "bill.parquet"
REPORT_FILE = "report.html"
CHECKPOINT_DIR = "checkpoint"
LOCK_FILE = ".evfleet.lock"

#: Every name a run may write into its folder. ADD A LINE HERE for a new table (and document it in
#: docs/run-directory.md): `--overwrite` removes exactly these, and tests/test_io.py fails for a run file
#: that is missing here. `summary.json` stays the file written last (a folder without it is unfinished).
RUN_FILES: tuple[RunFile, ...] = (
    RunFile(SCENARIO_FILE, "the resolved scenario"),
    RunFile(MANIFEST_FILE, "provenance: version, git revision, seed, hashes, times"),
    RunFile(SUMMARY_FILE, "the headline indicators; written last"),
    RunFile(TIMESERIES_FILE, "fleet time series"),
    RunFile(VEHICLES_DAILY_FILE, "per-vehicle end-of-day state"),
    RunFile(JOBS_FILE, "one row per released job (output.job_outcomes)"),
    RunFile(JOBS_ZONE_HOUR_FILE, "request outcomes and passenger seconds per pickup zone and hour"),
    RunFile(PICKUP_WAIT_FILE, "histogram of the wait from request to pickup"),
    RunFile(SESSIONS_FILE, "one row per charging session"),
    RunFile(STRANDINGS_FILE, "one row per stranding"),
    RunFile(POWER_HIST_FILE, "distribution of fleet grid power"),
    RunFile(EVENTS_FILE, "the event log"),
    RunFile(DATA_QUALITY_FILE, "cleaning report of the demand input"),
    RunFile(BILL_FILE, "monthly electricity bills per station (runs with an [economics] section)"),
    RunFile(REPORT_FILE, "the HTML report of the run"),
    RunFile(CHECKPOINT_DIR, "last checkpoint of a run in progress (folder)"),
)


#: The contract keys of `summary.json` (docs/run-directory.md) and their JSON types, in the documented order:
#: the one definition read by the summary parser (`experiments.rundir`) and the search objectives
#: (`config.sweep.SUMMARY_NUMERIC_KEYS`). Further keys a run writes are extensions (kept, not checked).
SUMMARY_KEYS: Mapping[str, str] = {
    "revenue_total": "float", "jobs_released": "int", "jobs_completed": "int", "jobs_rejected": "int",
    "jobs_failed": "int", "jobs_pending": "int", "strandings": "int", "n_vehicles": "int", "vehicles_retired": "int",
    "horizon_days": "float", "soh_median_end": "float", "soh_q25_end": "float", "soh_q75_end": "float",
    "soh_yearly": "list", "grid_peak_kw": "float", "grid_p95_kw": "float", "grid_limit_kw": "float|null",
    "hours_above_limit": "float", "energy_charged_grid_kwh": "float", "energy_charged_battery_kwh": "float",
    "distance_km": "float", "deadhead_km": "float", "event_log_sha256": "str|null", "wall_time_s": "float",
}


def summary_keys(kind: str) -> tuple[str, ...]:
    """The `SUMMARY_KEYS` of one JSON type ("int", "float", ...), in order.

    >>> summary_keys("int")[:2]
    ('jobs_released', 'jobs_completed')
    """
    return tuple(k for k, t in SUMMARY_KEYS.items() if t == kind)


def run_file_names() -> frozenset[str]:
    """The registered run-folder names (`RUN_FILES`)."""
    return frozenset(f.name for f in RUN_FILES)


def run_files_present(folder: StrPath) -> list[str]:
    """The registered run-folder names present in `folder`, in registry order."""
    root = Path(folder)
    return [f.name for f in RUN_FILES if (root / f.name).exists()]


def file_hashes(folder: StrPath, names: Iterable[str]) -> dict[str, str]:
    """{name: sha256} of the files `names` (relative to `folder`) that exist, for a manifest to record."""
    root = Path(folder)
    return {n: sha256_file(root / n) for n in names if (root / n).is_file()}


def damaged_files(folder: StrPath, recorded: Mapping[str, str]) -> list[str]:
    """What is wrong with the files a manifest recorded ({name: sha256}), one "PATH: why" per bad file.

    >>> import tempfile
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = (d / "a.txt").write_text("abc")
    >>> rec = file_hashes(d, ["a.txt"])
    >>> damaged_files(d, rec)
    []
    >>> _ = (d / "a.txt").write_text("abd")
    >>> [line.split(": ", 1)[1] for line in damaged_files(d, {**rec, "b.txt": "0"})]
    ['damaged (its sha256 is not the one recorded when it was written)', 'missing']
    >>> shutil.rmtree(d)
    """
    root = Path(folder)
    out = []
    for name, digest in recorded.items():
        p = root / name
        if not p.is_file():
            out.append(f"{p}: missing")
        elif sha256_file(p) != digest:
            out.append(f"{p}: damaged (its sha256 is not the one recorded when it was written)")
    return out


#: The file that marks each kind of folder evfleet writes other than a run folder (its run files mark that).
FOLDER_MARKERS: dict[str, str] = {"sweep.json": "sweep", "search.json": "search", "reproduce.json": "reproduction"}


def folder_kind(folder: StrPath) -> tuple[str, str] | None:
    """What an evfleet folder holds, as (kind, the file that says so); None for a new or foreign folder.

    The kinds are "run", "sweep", "search" and "reproduction".
    """
    root = Path(folder)
    if not root.is_dir():
        return None
    for name, kind in FOLDER_MARKERS.items():
        if (root / name).is_file():
            return kind, name
    present = run_files_present(root)
    return ("run", present[0]) if present else None


def check_folder_kind(folder: StrPath, kind: str) -> None:
    """Refuse to write a `kind` folder's files into a folder that holds another kind.

    Never mixed, also with --overwrite: replacing a sweep by a run is not what an overwrite of a run means.

    Raises:
        ConfigError: naming the folder, what it holds and the file that says so.
    """
    held = folder_kind(folder)
    if held is not None and held[0] != kind:
        raise ConfigError(f"--out {folder}: holds a {held[0]} ({held[1]}); a {kind} is never written into a "
                          f"{held[0]} folder, also not with --overwrite: choose another --out")


def clear_run_files(folder: StrPath) -> list[str]:
    """Remove every registered run file (and temporary file) from `folder`; other files are left alone.

    Returns the names removed. `summary.json` goes first, so a crash half-way leaves an unfinished folder.
    """
    root = Path(folder)
    order = [SUMMARY_FILE, MANIFEST_FILE, *(f.name for f in RUN_FILES if f.name not in (SUMMARY_FILE, MANIFEST_FILE))]
    removed = []
    for name in order:
        p = root / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
            removed.append(name)
        elif p.exists() or p.is_symlink():
            p.unlink()
            removed.append(name)
    remove_temp_files(root)
    return removed


# ------------------------------------------------------------------------------------------ folder ownership


class FolderBusyError(ConfigError):
    """The folder is locked by another running evfleet process."""


def check_out_dir_writable(path: StrPath, flag: str = "--out") -> Path:
    """Check that `path` can be (or is) a folder this process may write, before any work starts.

    Raises:
        ConfigError: `path` is an existing file, or its nearest existing parent is not writable
            (read-only filesystem or no permission), naming the path.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{flag} {p}: exists and is a file, not a folder")
    probe = p
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"{flag} {p}: {probe} is a file, not a folder")
    _check_writable(probe, f"{flag} {p}")
    return p


def check_file_writable(path: StrPath, flag: str = "--out") -> Path:
    """Check that a file can be written at `path` (not a folder; its folder writable), before any work starts.

    Raises:
        ConfigError: `path` is a folder, or its folder cannot be written (naming it).
    """
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{flag} {p}: is a folder; give a file name")
    check_out_dir_writable(p.parent if str(p.parent) else Path("."), flag=f"{flag} {p}: folder")
    return p


def _check_writable(folder: Path, what: str) -> None:
    """Create and remove a probe file: catches read-only mounts and missing permissions (also as root)."""
    probe = temp_path(folder / "write-probe")
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise ConfigError(f"{what}: cannot write in {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        probe.unlink()


@contextlib.contextmanager
def folder_lock(folder: StrPath, what: str = "run") -> Iterator[Path]:
    """Hold the exclusive lock of an evfleet folder (created if needed) for the duration of the block.

    The lock is an `flock` on `FOLDER/.evfleet.lock` (which holds the owner's pid for the message); the
    kernel releases it when the process ends in any way, so a killed run never leaves a stale lock. A
    folder this call created and in which the block wrote nothing (a config error found after the lock
    was taken) is removed again, so a refused command leaves nothing behind.

    Raises:
        FolderBusyError: another process holds it (the message names the folder and that pid).
        ConfigError: the folder cannot be created or written.
    """
    root = Path(folder)
    created = not root.exists()
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd = os.open(root / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise ConfigError(f"{root}: cannot create the {what} folder's lock: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise FolderBusyError(
                f"{root}: another evfleet process (pid {owner}) is writing this {what} folder; wait for it to "
                "finish or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield root
    finally:
        if created and [p.name for p in root.iterdir()] == [LOCK_FILE]:  # refused before it wrote anything
            (root / LOCK_FILE).unlink()
            root.rmdir()
        os.close(fd)  # releases the flock


def refuse_overwrite_of(out: StrPath, inputs: Iterable[StrPath], flag: str = "--out",
                        allow: Iterable[str] = ()) -> None:
    """Refuse an output path that is one of the inputs, or a file inside a run folder.

    Args:
        out: the output path.
        inputs: the command's input files or folders.
        flag: the option name for the message.
        allow: run-file names this output may replace (e.g. `report.html` for `evfleet report`).

    Raises:
        ConfigError: `out` resolves to an input, or sits in a folder that holds a run (`summary.json` or
            `scenario.toml` beside it) under a registered run-file name.
    """
    p = Path(out).resolve()
    for src in inputs:
        if Path(src).resolve() == p:
            raise ConfigError(f"{flag} {out}: is also an input; writing it would destroy that input")
    in_run = (p.parent / SUMMARY_FILE).is_file() or (p.parent / SCENARIO_FILE).is_file()
    if p.name in run_file_names() - set(allow) and in_run:
        raise ConfigError(f"{flag} {out}: is a file of the run folder {p.parent}; choose a path outside run folders")


__all__ = [
    "BILL_FILE", "CHECKPOINT_DIR", "DATA_QUALITY_FILE", "EVENTS_FILE", "JOBS_FILE", "LOCK_FILE", "MANIFEST_FILE",
    "POWER_HIST_FILE", "REPORT_FILE", "RUN_FILES", "SCENARIO_FILE", "SESSIONS_FILE", "STRANDINGS_FILE",
    "SUMMARY_FILE", "SUMMARY_KEYS", "TEMP_SUFFIX", "TIMESERIES_FILE", "VEHICLES_DAILY_FILE", "FolderBusyError",
    "RunFile", "atomic_path", "check_file_writable", "check_out_dir_writable", "clear_run_files", "columns_table",
    "folder_lock", "fsync_dir", "fsync_file", "git_revision", "is_temp_name", "json_text", "jsonable",
    "read_rows", "read_text", "refuse_overwrite_of", "remove_temp_files", "rows_table", "run_file_names",
    "run_files_present", "sha256_file", "summary_keys", "temp_path", "utc_now_iso", "write_bytes", "write_csv",
    "write_json", "write_parquet", "write_rows", "write_text",
]
