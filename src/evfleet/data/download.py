"""Download official trip data (NYC TLC monthly Parquet, City of Chicago Socrata API) into the cache.

Files land in the same relative layout as the shared data folder, so built-in scenarios find them:

- TLC month: `{tlc}/trip-data/{service}_tripdata_{YYYY-MM}.parquet`
  -> `nyc/{service}/{service}_tripdata_{YYYY-MM}.parquet`
- TLC zone lookup: `{tlc}/misc/taxi_zone_lookup.csv` -> `nyc/zones/taxi_zone_lookup.csv`
- Chicago trips: `{chicago}/resource/wrvz-psew.csv` (paged) -> `chicago/trips/Taxi_Trips_{start}_{end}.parquet`
  (end exclusive; one day is named `Taxi_Trips_{start}_full_day.parquet`, as in the shared data)

Single files stream into `<file>.part` and resume with an HTTP Range request after a dropped connection
(automatically `retries` times, and again on the next run). The received size must equal the server's
Content-Length (or Content-Range total); the sha256 and size of every finished file are recorded in
`<cache>/manifest.json`, and a file already there with a matching manifest entry is not fetched again.
Chicago trips come in pages of `$limit` rows (finished pages are kept, so a rerun resumes) and the row
count is checked against the API's `count(*)`. Only the standard library's urllib is used.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import http.client
import json
import os
import re
import shutil
import sys
import urllib.error
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evfleet.data.files import StrPath
from evfleet.errors import DataError
from evfleet.io import atomic_path, fsync_dir, fsync_file, sha256_file, utc_now_iso

TLC_BASE_URL = "https://d37ci6vzurychx.cloudfront.net"
CHICAGO_BASE_URL = "https://data.cityofchicago.org"
TLC_BASE_ENV = "EVFLEET_TLC_BASE_URL"
CHICAGO_BASE_ENV = "EVFLEET_CHICAGO_BASE_URL"
CHICAGO_DATASET = "wrvz-psew"
TLC_SERVICES = ("yellow", "green", "fhvhv")
MANIFEST_NAME = "manifest.json"
CHUNK_BYTES = 1 << 20

#: Chicago portal columns read as timestamps / numbers when pages are combined (all others as text).
_CHICAGO_TIMES = ("trip_start_timestamp", "trip_end_timestamp")
_CHICAGO_NUMBERS = (
    "trip_seconds", "trip_miles", "pickup_census_tract", "dropoff_census_tract", "fare", "tips", "tolls",
    "extras", "trip_total", "pickup_centroid_latitude", "pickup_centroid_longitude",
    "dropoff_centroid_latitude", "dropoff_centroid_longitude",
)


class DownloadError(DataError):
    """A download failed (HTTP error, dropped connection past the retries, size or checksum mismatch)."""


@dataclass(frozen=True, kw_only=True)
class DownloadResult:
    """One file in the cache.

    Attributes:
        path: the file.
        rel: its path relative to the cache root (the shared-data layout).
        url: where it came from.
        size_bytes: its size.
        sha256: hex digest of its bytes.
        cached: True when it was already in the cache (nothing fetched).
        resumed: True when a partial download was continued with a Range request.
    """

    path: Path
    rel: str
    url: str
    size_bytes: int
    sha256: str
    cached: bool = False
    resumed: bool = False


def default_cache() -> Path:
    """The download cache root: `evfleet.config.default_cache_dir() / "data"`."""
    from evfleet.config import default_cache_dir

    return default_cache_dir() / "data"


def tlc_base_url(override: str | None = None) -> str:
    """TLC base URL: `override`, else $EVFLEET_TLC_BASE_URL, else the official CloudFront host."""
    return (override or os.environ.get(TLC_BASE_ENV) or TLC_BASE_URL).rstrip("/")


def chicago_base_url(override: str | None = None) -> str:
    """Chicago portal base URL: `override`, else $EVFLEET_CHICAGO_BASE_URL, else data.cityofchicago.org."""
    return (override or os.environ.get(CHICAGO_BASE_ENV) or CHICAGO_BASE_URL).rstrip("/")


# --------------------------------------------------------------------------------------------- manifest


def read_manifest(cache_root: StrPath) -> dict[str, dict[str, Any]]:
    """Entries of `<cache_root>/manifest.json` by relative path ({} when absent)."""
    p = Path(cache_root) / MANIFEST_NAME
    if not p.is_file():
        return {}
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
        files = data["files"]
        if not isinstance(files, dict):
            raise TypeError("files is not an object")
        return files
    except (ValueError, KeyError, TypeError) as exc:
        raise DownloadError(f"{p}: malformed download manifest ({exc}); delete it to start afresh") from None


def _record(cache_root: Path, rel: str, entry: dict[str, Any]) -> None:
    files = read_manifest(cache_root)
    files[rel] = entry
    with atomic_path(cache_root / MANIFEST_NAME) as tmp:
        tmp.write_text(json.dumps({"files": dict(sorted(files.items()))}, indent=2) + "\n", encoding="utf-8")


def _cached(cache_root: Path, rel: str, url: str) -> DownloadResult | None:
    """The cached file when present and matching its manifest entry (size and sha256), else None."""
    entry = read_manifest(cache_root).get(rel)
    path = cache_root / rel
    if entry is None or not path.is_file() or entry.get("url") != url:
        return None
    if path.stat().st_size != entry.get("size_bytes") or sha256_file(path) != entry.get("sha256"):
        return None
    return DownloadResult(path=path, rel=rel, url=url, size_bytes=int(entry["size_bytes"]),
                          sha256=str(entry["sha256"]), cached=True)


# ------------------------------------------------------------------------------------------ one file


def _user_agent() -> str:
    from evfleet import __version__

    return f"evfleet/{__version__} (+urllib)"


def _open(url: str, headers: dict[str, str], timeout_s: float) -> http.client.HTTPResponse:
    req = urllib.request.Request(url, headers={"User-Agent": _user_agent(), **headers})
    resp: http.client.HTTPResponse = urllib.request.urlopen(req, timeout=timeout_s)
    return resp


def _check_scheme(url: str) -> None:
    if urllib.parse.urlsplit(url).scheme not in ("http", "https"):
        raise DownloadError(f"{url}: only http(s) URLs can be downloaded")


_CONTENT_RANGE = re.compile(r"bytes (\d+)-(\d+)/(\d+|\*)")


def fetch_file(
    url: str,
    cache_root: StrPath,
    rel: str,
    *,
    progress: bool = True,
    timeout_s: float = 60.0,
    retries: int = 3,
) -> DownloadResult:
    """Download `url` to `cache_root / rel`, resuming a partial `.part` file, checking size, recording sha256.

    Args:
        url: http(s) URL.
        cache_root: cache root directory.
        rel: destination relative to the root (shared-data layout).
        progress: show a tqdm progress bar on stderr.
        timeout_s: socket timeout per request, s.
        retries: how many times a dropped connection is resumed within this call.

    Raises:
        DownloadError: HTTP error (404 ...), connection still dropped after `retries` resumes (the
            `.part` file is kept, so a rerun resumes), or the file size does not match the server's.
    """
    _check_scheme(url)
    root = Path(cache_root)
    hit = _cached(root, rel, url)
    if hit is not None:
        return hit
    dest = root / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    state_path = dest.with_name(dest.name + ".part.json")
    state = _read_state(state_path, url)
    resumed = False
    last_problem = ""
    for _attempt in range(retries + 1):
        offset = part.stat().st_size if part.is_file() else 0
        headers: dict[str, str] = {}
        if offset:
            headers["Range"] = f"bytes={offset}-"
            if state.get("validator"):
                headers["If-Range"] = str(state["validator"])
        try:
            resp = _open(url, headers, timeout_s)
        except urllib.error.HTTPError as exc:
            if exc.code == 416 and offset:
                # The partial file does not fit the remote file (it changed or the part is bogus): restart.
                part.unlink(missing_ok=True)
                last_problem = f"server refused to resume at byte {offset:,} (HTTP 416); restarting"
                continue
            hint = " (not published? TLC months appear about two months late)" if exc.code == 404 else ""
            raise DownloadError(f"{url}: HTTP {exc.code} {exc.reason}{hint}") from None
        except (urllib.error.URLError, OSError) as exc:
            last_problem = f"cannot connect: {getattr(exc, 'reason', exc)}"
            continue
        with resp:
            total, append = _response_extent(resp, offset)
            if append and state.get("total") not in (None, total):
                # Remote size changed since the partial download began: the partial bytes are stale.
                last_problem = f"remote size changed from {state.get('total')} to {total} bytes; restarting"
                resp.close()
                part.unlink(missing_ok=True)
                state = {}
                continue
            if not append:
                offset = 0
            validator = resp.headers.get("ETag") or resp.headers.get("Last-Modified")
            state = {"url": url, "total": total, "validator": validator}
            _write_state(state_path, state)
            resumed = resumed or append
            got = _stream(resp, part, append=append, offset=offset, total=total, label=Path(rel).name,
                          progress=progress)
        if got is not None:
            last_problem = got
            continue
        size = part.stat().st_size
        if total is not None and size != total:
            last_problem = f"received {size:,} of {total:,} bytes"
            continue
        digest = sha256_file(part)
        fsync_file(part)
        os.replace(part, dest)
        fsync_dir(dest.parent)
        state_path.unlink(missing_ok=True)
        _record(root, rel, {"url": url, "size_bytes": size, "sha256": digest, "downloaded_at": utc_now_iso()})
        return DownloadResult(path=dest, rel=rel, url=url, size_bytes=size, sha256=digest, resumed=resumed)
    kept = part.stat().st_size if part.is_file() else 0
    total_s = f" of {state['total']:,}" if isinstance(state.get("total"), int) else ""
    raise DownloadError(
        f"{url}: download incomplete after {retries + 1} attempt(s): {last_problem}. "
        f"{kept:,}{total_s} bytes are kept in {part}; rerun the same command to resume"
    )


def _response_extent(resp: http.client.HTTPResponse, offset: int) -> tuple[int | None, bool]:
    """(total size of the remote file or None, whether the body continues at `offset`)."""
    length = resp.headers.get("Content-Length")
    if resp.status == 206:
        m = _CONTENT_RANGE.match(resp.headers.get("Content-Range", ""))
        if not m:
            raise DownloadError(f"{resp.url}: HTTP 206 without a usable Content-Range header")
        start = int(m.group(1))
        total = int(m.group(3)) if m.group(3) != "*" else None
        if start != offset:
            raise DownloadError(f"{resp.url}: asked to resume at byte {offset:,}, server answered from {start:,}")
        return total, True
    return (int(length) if length is not None else None), False


def _stream(
    resp: http.client.HTTPResponse, part: Path, *, append: bool, offset: int, total: int | None, label: str,
    progress: bool,
) -> str | None:
    """Copy the response body into `part`; return None when the body ended, else what broke the copy."""
    from tqdm import tqdm

    with open(part, "ab" if append else "wb") as out, tqdm(
        total=total, initial=offset, unit="B", unit_scale=True, unit_divisor=1024, desc=label,
        disable=not progress, file=sys.stderr, leave=False,
    ) as bar:
        while True:
            try:
                chunk = resp.read(CHUNK_BYTES)
            except (http.client.IncompleteRead, OSError) as exc:
                return f"connection dropped ({type(exc).__name__})"
            if not chunk:
                return None
            out.write(chunk)
            bar.update(len(chunk))


def _read_state(path: Path, url: str) -> dict[str, Any]:
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return state if isinstance(state, dict) and state.get("url") == url else {}


def _write_state(path: Path, state: dict[str, Any]) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(state), encoding="utf-8")


# ------------------------------------------------------------------------------------------ NYC TLC


def parse_month(month: str) -> str:
    """Validate a YYYY-MM month (TLC trip records start in 2009-01).

    >>> parse_month("2024-01")
    '2024-01'
    """
    m = re.fullmatch(r"(\d{4})-(\d{2})", month)
    if not m or not 1 <= int(m.group(2)) <= 12 or int(m.group(1)) < 2009:
        raise DownloadError(f"month {month!r} must be YYYY-MM, 2009-01 or later")
    return month


def download_nyc(
    service: str,
    month: str,
    *,
    cache_dir: StrPath | None = None,
    base_url: str | None = None,
    progress: bool = True,
    timeout_s: float = 60.0,
    retries: int = 3,
) -> list[DownloadResult]:
    """Fetch one TLC monthly trip file and the taxi zone lookup into the cache.

    Args:
        service: "yellow", "green" or "fhvhv".
        month: "YYYY-MM".
        cache_dir: cache root (default `default_cache()`).
        base_url: TLC host (default $EVFLEET_TLC_BASE_URL or the official CloudFront URL).
        progress: show progress bars.
        timeout_s: socket timeout per request, s.
        retries: resumes per file after a dropped connection.

    Returns:
        [trip file, zone lookup].
    """
    if service not in TLC_SERVICES:
        raise DownloadError(f"service {service!r} is not one of {', '.join(TLC_SERVICES)}")
    parse_month(month)
    root = Path(cache_dir) if cache_dir is not None else default_cache()
    base = tlc_base_url(base_url)
    name = f"{service}_tripdata_{month}.parquet"
    trips = fetch_file(f"{base}/trip-data/{name}", root, f"nyc/{service}/{name}", progress=progress,
                       timeout_s=timeout_s, retries=retries)
    zones = fetch_file(f"{base}/misc/taxi_zone_lookup.csv", root, "nyc/zones/taxi_zone_lookup.csv",
                       progress=progress, timeout_s=timeout_s, retries=retries)
    return [trips, zones]


# ------------------------------------------------------------------------------------------ Chicago


def chicago_query_url(base: str, params: dict[str, str]) -> str:
    """Socrata resource URL of the Chicago Taxi Trips dataset with query `params`.

    >>> chicago_query_url("http://h", {"$limit": "5"})
    'http://h/resource/wrvz-psew.csv?%24limit=5'
    """
    return f"{base}/resource/{CHICAGO_DATASET}.csv?" + urllib.parse.urlencode(params, quote_via=urllib.parse.quote)


def _chicago_where(start: dt.date, end: dt.date) -> str:
    return (
        f"trip_start_timestamp >= '{start.isoformat()}T00:00:00' AND "
        f"trip_start_timestamp < '{end.isoformat()}T00:00:00'"
    )


def chicago_trips_rel(start: dt.date, end: dt.date) -> str:
    """Cache path of Chicago trips starting in [start, end), end exclusive.

    One day is `..._<start>_full_day.parquet` (the name the shared data and `paper-chicago` use), a longer
    range `..._<start>_<end>.parquet`.

    >>> chicago_trips_rel(dt.date(2022, 3, 1), dt.date(2022, 3, 2))
    'chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet'
    >>> chicago_trips_rel(dt.date(2022, 3, 1), dt.date(2022, 4, 1))
    'chicago/trips/Taxi_Trips_2022-03-01_2022-04-01.parquet'
    """
    tail = "full_day" if end - start == dt.timedelta(days=1) else end.isoformat()
    return f"chicago/trips/Taxi_Trips_{start.isoformat()}_{tail}.parquet"


def _get_text(url: str, timeout_s: float, retries: int) -> bytes:
    """GET a small response body in full, retrying dropped connections."""
    _check_scheme(url)
    problem = ""
    for _attempt in range(retries + 1):
        try:
            with _open(url, {}, timeout_s) as resp:
                body = resp.read()
                length = resp.headers.get("Content-Length")
                if length is not None and len(body) != int(length):
                    problem = f"received {len(body):,} of {int(length):,} bytes"
                    continue
                return bytes(body)
        except urllib.error.HTTPError as exc:
            raise DownloadError(f"{url}: HTTP {exc.code} {exc.reason}") from None
        except (urllib.error.URLError, http.client.HTTPException, OSError) as exc:
            problem = f"{type(exc).__name__}: {getattr(exc, 'reason', exc)}"
    raise DownloadError(f"{url}: failed after {retries + 1} attempt(s): {problem}")


def download_chicago(
    start: dt.date,
    end: dt.date,
    *,
    cache_dir: StrPath | None = None,
    base_url: str | None = None,
    page_rows: int = 50_000,
    progress: bool = True,
    timeout_s: float = 120.0,
    retries: int = 3,
) -> DownloadResult:
    """Fetch Chicago taxi trips with trip_start_timestamp in [start, end) as one portal-schema Parquet.

    Pages of `page_rows` rows (`$limit`/`$offset`, ordered by trip_id) are stored under a hidden
    `.<file>.pages/` folder until all have arrived, so a rerun resumes; the row total must match the
    API's `count(*)`. The result keeps the portal's columns (community areas as text, naive local
    timestamps) and is written to `chicago_trips_rel(start, end)`.

    Raises:
        DownloadError: empty or inverted range, HTTP error, or a row count that does not match.
    """
    if end <= start:
        raise DownloadError(f"--end {end} must be after --start {start} (end is exclusive)")
    if page_rows < 1:
        raise DownloadError(f"page_rows = {page_rows} must be >= 1")
    root = Path(cache_dir) if cache_dir is not None else default_cache()
    base = chicago_base_url(base_url)
    where = _chicago_where(start, end)
    rel = chicago_trips_rel(start, end)
    source_url = chicago_query_url(base, {"$where": where})
    hit = _cached(root, rel, source_url)
    if hit is not None:
        return hit
    count_body = _get_text(chicago_query_url(base, {"$select": "count(*) AS n", "$where": where}), timeout_s, retries)
    expected = _parse_count(count_body, source_url)
    if expected == 0:
        raise DownloadError(f"{source_url}: no Chicago taxi trips start in {start} .. {end} (exclusive)")
    dest = root / rel
    pages_dir = dest.with_name(f".{dest.name}.pages")
    pages_dir.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    n_pages = -(-expected // page_rows)
    with tqdm(total=expected, unit="rows", desc=dest.name, disable=not progress, file=sys.stderr,
              leave=False) as bar:
        for k in range(n_pages):
            page = pages_dir / f"page_{k:06d}.csv"
            if not page.is_file():
                url = chicago_query_url(base, {"$where": where, "$order": "trip_id", "$limit": str(page_rows),
                                               "$offset": str(k * page_rows)})
                body = _get_text(url, timeout_s, retries)
                with atomic_path(page) as tmp:
                    tmp.write_bytes(body)
            bar.update(min(page_rows, expected - k * page_rows))
    pages = [pages_dir / f"page_{k:06d}.csv" for k in range(n_pages)]
    table = _combine_pages(pages, source_url)
    if table.num_rows != expected:
        shutil.rmtree(pages_dir, ignore_errors=True)
        raise DownloadError(
            f"{source_url}: size mismatch: received {table.num_rows:,} rows, the API counts {expected:,}; "
            "the dataset changed while paging, rerun to fetch it afresh"
        )
    import pyarrow.parquet as pq

    with atomic_path(dest) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    shutil.rmtree(pages_dir, ignore_errors=True)
    digest = sha256_file(dest)
    size = dest.stat().st_size
    _record(root, rel, {"url": source_url, "size_bytes": size, "sha256": digest, "rows": expected,
                        "downloaded_at": utc_now_iso()})
    return DownloadResult(path=dest, rel=rel, url=source_url, size_bytes=size, sha256=digest)


def _parse_count(body: bytes, url: str) -> int:
    lines = [ln.strip().strip('"') for ln in body.decode("utf-8", errors="replace").splitlines() if ln.strip()]
    try:
        return int(lines[1])
    except (IndexError, ValueError):
        raise DownloadError(f"{url}: unexpected count(*) answer {body[:200]!r}") from None


def _combine_pages(pages: list[Path], url: str) -> Any:
    """Read the CSV pages with fixed column types and concatenate them (one pyarrow Table)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    from evfleet.data.files import read_csv_header

    tables = []
    for page in pages:
        header = read_csv_header(page)
        types: dict[str, pa.DataType] = {}
        for col in header:
            if col in _CHICAGO_TIMES:
                types[col] = pa.timestamp("ms")
            elif col in _CHICAGO_NUMBERS:
                types[col] = pa.float64()
            else:
                types[col] = pa.string()
        try:
            t = pacsv.read_csv(page, convert_options=pacsv.ConvertOptions(
                column_types=types, timestamp_parsers=[pacsv.ISO8601], strings_can_be_null=True))
        except pa.ArrowException as exc:
            raise DownloadError(f"{url}: page {page.name} is not readable CSV: {exc}") from None
        for col in _CHICAGO_TIMES:
            if col in t.column_names:
                t = t.set_column(t.column_names.index(col), col, t[col].cast(pa.timestamp("us")))
        tables.append(t)
    with contextlib.suppress(pa.ArrowInvalid):
        return pa.concat_tables(tables)
    raise DownloadError(f"{url}: pages have different columns; delete the pages folder and rerun")

