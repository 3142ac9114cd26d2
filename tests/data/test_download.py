"""The downloader end to end against a local HTTP server on 127.0.0.1 serving files from shared/data or built here.

The server (a thread in the test) speaks just enough HTTP/1.0 for the client: Range requests (206 / 416),
ETag, a one-shot dropped connection halfway through a body, a lying Content-Length, 404, and a minimal
Socrata emulation of the Chicago Taxi Trips API ($where / $order / $limit / $offset, count(*)).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import re
import sys
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from trip_files import write_green  # noqa: E402

from evfleet.cli import main  # noqa: E402
from evfleet.data import load_trips  # noqa: E402
from evfleet.data.download import (  # noqa: E402
    DownloadError,
    download_chicago,
    download_nyc,
    fetch_file,
    read_manifest,
)

GREEN = "nyc/green/green_tripdata_2024-01.parquet"
ZONES = "nyc/zones/taxi_zone_lookup.csv"
CHICAGO = "chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet"


class Server(ThreadingHTTPServer):
    """Test server state: routes, request log, and one-shot faults."""

    daemon_threads = True

    def __init__(self) -> None:
        super().__init__(("127.0.0.1", 0), Handler)
        self.routes: dict[str, bytes] = {}
        self.requests: list[tuple[str, str | None]] = []
        self.drop_after: dict[str, int] = {}  # path -> bytes sent before closing (next response only)
        self.extra_length: dict[str, int] = {}  # path -> bytes the Content-Length over-states (always)
        self.fail_once: set[str] = set()  # substrings of request targets answered with 500 once
        self.chicago: pa.Table | None = None

    @property
    def url(self) -> str:
        """Base URL of the server."""
        return f"http://127.0.0.1:{self.server_address[1]}"


class Handler(BaseHTTPRequestHandler):
    """Serves `Server.routes` and the Socrata emulation."""

    server: Server

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - signature of the base class
        """Keep the test output quiet."""

    def do_GET(self) -> None:  # noqa: N802 - http.server naming
        """Serve a route (with Range support), a fault, or the Socrata emulation."""
        srv = self.server
        srv.requests.append((self.path, self.headers.get("Range")))
        for s in list(srv.fail_once):
            if s in self.path:
                srv.fail_once.discard(s)
                self.send_error(500, "injected failure")
                return
        target = urlsplit(self.path)
        if target.path == "/resource/wrvz-psew.csv" and srv.chicago is not None:
            self._socrata(parse_qs(target.query))
            return
        body = srv.routes.get(target.path)
        if body is None:
            self.send_error(404, "Not Found")
            return
        etag = '"' + hashlib.md5(body).hexdigest() + '"'
        start = 0
        rng = self.headers.get("Range")
        if rng:
            start = int(re.fullmatch(r"bytes=(\d+)-", rng).group(1))  # type: ignore[union-attr]
            if start >= len(body):
                self.send_response(416)
                self.send_header("Content-Range", f"bytes */{len(body)}")
                self.send_header("Content-Length", "0")
                self.end_headers()
                return
            self.send_response(206)
            self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
            self.send_header("Content-Length", str(len(body) - start))
        else:
            self.send_response(200)
            self.send_header("Content-Length", str(len(body) + srv.extra_length.get(target.path, 0)))
        self.send_header("ETag", etag)
        self.end_headers()
        payload = body[start:]
        cut = srv.drop_after.pop(target.path, None)
        if cut is not None:
            self.wfile.write(payload[:cut])
            self.wfile.flush()
            self.close_connection = True
            return
        self.wfile.write(payload)

    def _socrata(self, q: dict[str, list[str]]) -> None:
        srv = self.server
        assert srv.chicago is not None
        lo, hi = re.findall(r"'(\d{4}-\d{2}-\d{2})T00:00:00'", q["$where"][0])
        t = srv.chicago
        ts = t["trip_start_timestamp"]
        t = t.filter(pc.and_(pc.greater_equal(ts, pa.scalar(dt.datetime.fromisoformat(lo), ts.type)),
                             pc.less(ts, pa.scalar(dt.datetime.fromisoformat(hi), ts.type))))
        if "$select" in q:
            text = f'"n"\n"{t.num_rows}"\n'.encode()
        else:
            assert q["$order"] == ["trip_id"]
            t = t.sort_by("trip_id").slice(int(q["$offset"][0]), int(q["$limit"][0]))
            cols = {}
            for name in t.column_names:
                col = t[name]
                if pa.types.is_timestamp(col.type):
                    col = pc.strftime(col.cast(pa.timestamp("s")), format="%Y-%m-%dT%H:%M:%S.000")
                cols[name] = col
            sink = pa.BufferOutputStream()
            pacsv.write_csv(pa.table(cols), sink)
            text = sink.getvalue().to_pybytes()
        self.send_response(200)
        self.send_header("Content-Type", "text/csv")
        self.end_headers()  # no Content-Length: Socrata streams its answers
        self.wfile.write(text)


@pytest.fixture
def server() -> Iterator[Server]:
    """A running local server, shut down after the test."""
    srv = Server()
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    try:
        yield srv
    finally:
        srv.shutdown()
        srv.server_close()
        thread.join(5)


@pytest.fixture
def tlc(server: Server, shared_data: Path) -> Server:
    """The server with the TLC routes of the green 2024-01 month and the zone lookup."""
    server.routes["/trip-data/green_tripdata_2024-01.parquet"] = (shared_data / GREEN).read_bytes()
    server.routes["/misc/taxi_zone_lookup.csv"] = (shared_data / ZONES).read_bytes()
    return server


@pytest.fixture
def fake_tlc(server: Server, tmp_path_factory: pytest.TempPathFactory) -> Server:
    """The server with the TLC routes of a green 2024-01 month built here (no real data) and a 2-zone lookup."""
    server.routes[TRIP_PATH] = write_green(tmp_path_factory.mktemp("src"), n=2000).read_bytes()
    server.routes["/misc/taxi_zone_lookup.csv"] = (
        b'"LocationID","Borough","Zone","service_zone"\n1,"EWR","Newark Airport","EWR"\n'
        b'2,"Queens","Jamaica Bay","Boro Zone"\n'
    )
    return server


def official_sha256(shared_data: Path, rel: str) -> str:
    """The checksum listed in shared/data/SHA256SUMS (computed independently of evfleet)."""
    for line in (shared_data / "SHA256SUMS").read_text().splitlines():
        digest, _, name = line.partition("  ")
        if name.strip() == rel:
            return digest
    raise KeyError(rel)


TRIP_PATH = "/trip-data/green_tripdata_2024-01.parquet"


def test_nyc_download_end_to_end(tlc: Server, shared_data: Path, tmp_path: Path) -> None:
    """A TLC month and the zone lookup land in the shared-data layout, checksums match, the manifest records them."""
    results = download_nyc("green", "2024-01", cache_dir=tmp_path, base_url=tlc.url, progress=False)
    assert [r.rel for r in results] == [GREEN, ZONES]
    for r in results:
        assert r.path == tmp_path / r.rel and not r.cached
        assert r.sha256 == official_sha256(shared_data, r.rel)
        assert r.size_bytes == (shared_data / r.rel).stat().st_size
    manifest = read_manifest(tmp_path)
    assert manifest[GREEN]["sha256"] == official_sha256(shared_data, GREEN)
    assert manifest[GREEN]["url"] == tlc.url + TRIP_PATH
    assert load_trips(tmp_path / GREEN, "nyc")[0].equals(load_trips(shared_data / GREEN, "nyc")[0])
    assert not list(tmp_path.rglob("*.part*"))
    # A second run finds both files in the cache and sends no request.
    n = len(tlc.requests)
    again = download_nyc("green", "2024-01", cache_dir=tmp_path, base_url=tlc.url, progress=False)
    assert all(r.cached for r in again) and len(tlc.requests) == n


def test_dropped_connection_then_resume(fake_tlc: Server, tmp_path: Path) -> None:
    """A connection dropped halfway leaves a .part file; the next run resumes with a Range request and completes."""
    tlc = fake_tlc
    size = len(tlc.routes[TRIP_PATH])
    tlc.drop_after[TRIP_PATH] = size // 2
    url = tlc.url + TRIP_PATH
    with pytest.raises(DownloadError, match="rerun the same command to resume") as info:
        fetch_file(url, tmp_path, GREEN, progress=False, retries=0)
    assert f"{size // 2:,} of {size:,} bytes" in str(info.value)
    part = tmp_path / (GREEN + ".part")
    assert part.stat().st_size == size // 2 and not (tmp_path / GREEN).exists()
    result = fetch_file(url, tmp_path, GREEN, progress=False, retries=0)
    assert result.resumed
    assert tlc.requests[-1] == (TRIP_PATH, f"bytes={size // 2}-")
    want = hashlib.sha256(tlc.routes[TRIP_PATH]).hexdigest()
    assert result.sha256 == want == hashlib.sha256(result.path.read_bytes()).hexdigest()
    assert not part.exists()


def test_dropped_connection_resumed_within_one_call(fake_tlc: Server, tmp_path: Path) -> None:
    """With retries the same call resumes after the drop and the checksum matches."""
    tlc = fake_tlc
    tlc.drop_after[TRIP_PATH] = 12_345
    result = fetch_file(tlc.url + TRIP_PATH, tmp_path, GREEN, progress=False, retries=2)
    assert result.resumed and result.sha256 == hashlib.sha256(tlc.routes[TRIP_PATH]).hexdigest()
    assert result.path.read_bytes() == tlc.routes[TRIP_PATH]
    assert [r for _, r in tlc.requests] == [None, "bytes=12345-"]


def test_not_found(fake_tlc: Server, tmp_path: Path) -> None:
    """A 404 is a DownloadError naming the URL and the status, leaving nothing behind."""
    with pytest.raises(DownloadError, match=r"green_tripdata_2031-01\.parquet: HTTP 404"):
        download_nyc("green", "2031-01", cache_dir=tmp_path, base_url=fake_tlc.url, progress=False)
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]


def test_size_mismatch(fake_tlc: Server, tmp_path: Path) -> None:
    """A server whose Content-Length over-states the body never yields a file: the size check fails."""
    tlc = fake_tlc
    tlc.extra_length[TRIP_PATH] = 100
    size = len(tlc.routes[TRIP_PATH])
    with pytest.raises(DownloadError, match=f"received {size:,} of {size + 100:,} bytes"):
        fetch_file(tlc.url + TRIP_PATH, tmp_path, GREEN, progress=False, retries=2)
    assert not (tmp_path / GREEN).exists()
    assert GREEN not in read_manifest(tmp_path)


def test_remote_file_changed_restarts(fake_tlc: Server, tmp_path: Path) -> None:
    """If the remote file's size changed since a partial download, the stale part is discarded and refetched."""
    tlc = fake_tlc
    tlc.drop_after[TRIP_PATH] = 1000
    with pytest.raises(DownloadError):
        fetch_file(tlc.url + TRIP_PATH, tmp_path, GREEN, progress=False, retries=0)
    new = write_green(tmp_path / "other", month=7, n=300, seed=1).read_bytes()
    assert len(new) != len(tlc.routes[TRIP_PATH])
    tlc.routes[TRIP_PATH] = new
    result = fetch_file(tlc.url + TRIP_PATH, tmp_path, GREEN, progress=False, retries=2)
    assert result.path.read_bytes() == new


def test_bad_arguments(tmp_path: Path) -> None:
    """Invalid month, service, date range or URL scheme are errors before any request."""
    with pytest.raises(DownloadError, match="YYYY-MM"):
        download_nyc("green", "2024-13", cache_dir=tmp_path)
    with pytest.raises(DownloadError, match="service"):
        download_nyc("purple", "2024-01", cache_dir=tmp_path)
    with pytest.raises(DownloadError, match="exclusive"):
        download_chicago(dt.date(2022, 3, 2), dt.date(2022, 3, 1), cache_dir=tmp_path)
    with pytest.raises(DownloadError, match="http"):
        fetch_file("file:///etc/passwd", tmp_path, "x")


def test_chicago_download_pages_resume_and_match(server: Server, shared_data: Path, tmp_path: Path) -> None:
    """Chicago trips come in $limit pages; a failed page is resumed on rerun; the result imports like the export."""
    server.chicago = pq.read_table(shared_data / CHICAGO)
    server.fail_once.add("%24offset=8000")
    start, end = dt.date(2022, 3, 1), dt.date(2022, 3, 2)
    with pytest.raises(DownloadError, match="HTTP 500"):
        download_chicago(start, end, cache_dir=tmp_path, base_url=server.url, page_rows=4000, progress=False)
    pages = sorted(p.name for p in (tmp_path / "chicago/trips").glob(".*.pages/*.csv"))
    assert pages == ["page_000000.csv", "page_000001.csv"]
    n_before = len(server.requests)
    result = download_chicago(start, end, cache_dir=tmp_path, base_url=server.url, page_rows=4000, progress=False)
    fetched = [p for p, _ in server.requests[n_before:] if "offset" in p]
    assert [re.search(r"offset=(\d+)", p).group(1) for p in fetched] == ["8000", "12000"]  # type: ignore[union-attr]
    assert result.rel == CHICAGO  # one day: the shared-data name, so paper-chicago finds it
    assert read_manifest(tmp_path)[CHICAGO]["rows"] == 14_636
    assert not list((tmp_path / "chicago/trips").glob(".*"))
    got, rep = load_trips(result.path, "chicago")
    want, rep_want = load_trips(shared_data / CHICAGO, "chicago")
    assert got.equals(want) and rep.dropped == rep_want.dropped


def test_cli_download_into_default_cache_found_by_scenario(
    fake_tlc: Server, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`evfleet data download nyc` (base URL from the env var) fills the default cache where paper-nyc looks."""
    from evfleet.config import load_builtin, resolve_data_path

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("EVFLEET_DATA", raising=False)
    monkeypatch.setenv("EVFLEET_TLC_BASE_URL", fake_tlc.url)
    assert main(["data", "download", "nyc", "--service", "green", "--month", "2024-01", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert out.count("downloaded") == 2 and "nyc/green/green_tripdata_2024-01.parquet" in out
    cache = tmp_path / "evfleet" / "data"
    assert resolve_data_path(load_builtin("paper-nyc")) == cache / GREEN
    assert json.loads((cache / "manifest.json").read_text())["files"][GREEN]["size_bytes"] > 0
    assert main(["data", "download", "nyc", "--service", "green", "--month", "2031-01", "--no-progress"]) == 1
    assert "HTTP 404" in capsys.readouterr().err
