"""Read finished run directories (docs/run-directory.md) into typed results: the one place that parses them.

Everything that consumes a run (figures, reports, the paper reproduction) goes through `read_run`, so
the file contract is checked in one place and every problem is reported as a `DataError` that names the
file, the row or key, and what is wrong with it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from evfleet import io
from evfleet.arrays import B8, F64, I64
from evfleet.config import Scenario, load_scenario_text
from evfleet.config.sweep import ECONOMICS_SUMMARY_KEYS
from evfleet.errors import ConfigError, DataError
from evfleet.io import SUMMARY_KEYS, summary_keys
from evfleet.units import SECONDS_PER_YEAR


@dataclass(frozen=True, kw_only=True)
class SohYear:
    """SoH quantiles across vehicles at the end of one simulated year (fractions of nameplate)."""

    year: int
    median: float
    q25: float
    q75: float


#: Cost and profit keys of summary.json, present when the run had an [economics] section.
ECONOMICS_KEYS = (*ECONOMICS_SUMMARY_KEYS, "discount_rate")


@dataclass(frozen=True, kw_only=True)
class Summary:
    """The headline indicators of one run (`summary.json`); see docs/run-directory.md for each key.

    Attributes:
        economics: the cost and profit keys (`ECONOMICS_KEYS`), or None when the run was not costed.
        extra: keys present in the file beyond the contract (kept, not interpreted).
    """

    revenue_total: float
    jobs_released: int
    jobs_completed: int
    jobs_rejected: int
    jobs_failed: int
    jobs_pending: int
    strandings: int
    n_vehicles: int
    vehicles_retired: int
    horizon_days: float
    soh_median_end: float
    soh_q25_end: float
    soh_q75_end: float
    soh_yearly: tuple[SohYear, ...]
    grid_peak_kw: float
    grid_p95_kw: float
    grid_limit_kw: float | None
    hours_above_limit: float
    energy_charged_grid_kwh: float
    energy_charged_battery_kwh: float
    distance_km: float
    deadhead_km: float
    event_log_sha256: str | None
    wall_time_s: float
    economics: Mapping[str, float] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def service_rate(self) -> float:
        """Completed share of released jobs (NaN when no job was released)."""
        return self.jobs_completed / self.jobs_released if self.jobs_released else math.nan


@dataclass(frozen=True, kw_only=True)
class Manifest:
    """Provenance of one run (`manifest.json`).

    Attributes:
        input_hashes: {input path: sha256} of every file the run read.
        extra: keys present in the file beyond the contract.
    """

    evfleet_version: str
    git_rev: str | None
    seed: int
    scenario_hash: str
    input_hashes: Mapping[str, str]
    policy: str
    started_at: str
    finished_at: str
    wall_time_s: float
    status: str
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class Timeseries:
    """The fleet time series (`timeseries.parquet`), one entry per output interval.

    Attributes:
        time_s: interval start, s from scenario start, shape (n,).
        grid_kw: mean fleet grid power over the interval, kW, shape (n,).
        grid_kw_peak: maximum tick power in the interval, kW, shape (n,).
        revenue_cum: cumulative revenue at interval end (currency of the source), shape (n,).
        soh_median: median SoH across vehicles, fraction, shape (n,).
        n_retired: retired vehicles at interval end, shape (n,).
        station_kw: mean power per station column name (`station_<i>_kw`), kW.
    """

    time_s: I64
    grid_kw: F64
    grid_kw_peak: F64
    revenue_cum: F64
    soh_median: F64
    n_retired: I64
    station_kw: Mapping[str, F64]

    @property
    def interval_s(self) -> int:
        """Spacing of the series, s (0 when it has fewer than two rows)."""
        return int(self.time_s[1] - self.time_s[0]) if len(self.time_s) > 1 else 0


@dataclass(frozen=True, kw_only=True)
class VehiclesDaily:
    """Per-vehicle end-of-day state (`vehicles_daily.parquet`), one entry per (day, vehicle).

    Attributes:
        day: 0-based simulated day, shape (n,).
        vehicle: vehicle index, shape (n,).
        soh: state of health, fraction of nameplate, shape (n,).
        revenue: revenue earned that day, shape (n,).
        retired: whether the vehicle is retired at the end of that day, shape (n,).
    """

    day: I64
    vehicle: I64
    soh: F64
    revenue: F64
    retired: B8


@dataclass(frozen=True, kw_only=True)
class PowerHist:
    """Tick-resolution distribution of fleet grid power (`power_hist.parquet`).

    Attributes:
        bin_lo_kw, bin_hi_kw: bin edges, kW (the exact-0 bin has lo = hi = 0), shape (n,).
        seconds: time the fleet drew power in the bin, s, shape (n,).
    """

    bin_lo_kw: F64
    bin_hi_kw: F64
    seconds: I64

    @property
    def total_s(self) -> int:
        """Total time covered by the histogram, s."""
        return int(self.seconds.sum())


@dataclass(frozen=True)
class RunDir:
    """One finished run directory, with its scenario, manifest and summary parsed.

    Tables are read on demand with `timeseries()`, `vehicles_daily()` and `power_hist()`.

    Attributes:
        path: the directory.
        scenario: the resolved scenario the run used.
        scenario_text: `scenario.toml` as written.
        manifest: provenance.
        summary: headline indicators.
        data_quality: the demand cleaning report, or None when the run read no raw file.
    """

    path: Path
    scenario: Scenario
    scenario_text: str
    manifest: Manifest
    summary: Summary
    data_quality: Mapping[str, Any] | None

    @property
    def policy(self) -> str:
        """Policy name the run used (from the manifest)."""
        return self.manifest.policy

    @property
    def city(self) -> str:
        """Demand city of the run: "nyc", "chicago" or "synthetic"."""
        return self.scenario.demand.city

    @property
    def label(self) -> str:
        """Short human label: scenario name and policy."""
        return f"{self.scenario.name} / {policy_label(self.policy)}"

    def has(self, file_name: str) -> bool:
        """Whether the run directory contains `file_name`."""
        return (self.path / file_name).is_file()

    def timeseries(self) -> Timeseries:
        """Read `timeseries.parquet` (required by the contract)."""
        cols = _read_parquet(self.path / io.TIMESERIES_FILE)
        p = self.path / io.TIMESERIES_FILE
        station = {k: _float(cols, k, p) for k in sorted(cols, key=_station_order) if _is_station_col(k)}
        ts = Timeseries(
            time_s=_int(cols, "time_s", p),
            grid_kw=_float(cols, "grid_kw", p),
            grid_kw_peak=_float(cols, "grid_kw_peak", p),
            revenue_cum=_float(cols, "revenue_cum", p),
            soh_median=_float(cols, "soh_median", p),
            n_retired=_int(cols, "n_retired", p),
            station_kw=station,
        )
        _check_increasing(ts.time_s, p, "time_s")
        return ts

    def vehicles_daily(self) -> VehiclesDaily | None:
        """Read `vehicles_daily.parquet`, or None when the run did not write it."""
        p = self.path / io.VEHICLES_DAILY_FILE
        if not p.is_file():
            return None
        cols = _read_parquet(p)
        return VehiclesDaily(
            day=_int(cols, "day", p),
            vehicle=_int(cols, "vehicle", p),
            soh=_float(cols, "soh", p),
            revenue=_float(cols, "revenue", p),
            retired=_column(cols, "retired", p).astype(np.bool_),
        )

    def table(self, file_name: str) -> dict[str, npt.NDArray[Any]] | None:
        """Columns of the run's Parquet file `file_name` (e.g. "jobs.parquet"), or None when absent."""
        p = self.path / file_name
        return _read_parquet(p) if p.is_file() else None

    def power_hist(self) -> PowerHist | None:
        """Read `power_hist.parquet`, or None when the run did not write it."""
        p = self.path / io.POWER_HIST_FILE
        if not p.is_file():
            return None
        cols = _read_parquet(p)
        hist = PowerHist(
            bin_lo_kw=_float(cols, "bin_lo_kw", p),
            bin_hi_kw=_float(cols, "bin_hi_kw", p),
            seconds=_int(cols, "seconds", p),
        )
        bad = np.flatnonzero((hist.bin_hi_kw < hist.bin_lo_kw) | (hist.seconds < 0))
        if bad.size:
            raise DataError(f"{p}: row {int(bad[0])}: bin_hi_kw < bin_lo_kw or negative seconds")
        return hist


def table_problems(run: RunDir) -> list[str]:
    """What is wrong with a run's tables: a table the report reads that is missing, or any damaged table.

    Missing counts for the tables a report needs (`timeseries.parquet`, and `vehicles_daily.parquet` when
    the scenario writes it); every table present is checked by reading its Parquet footer (a truncated
    file has none), which is cheap even for a large event log. Returns one line per problem, naming the
    file; empty when all is well.
    """
    import pyarrow.parquet as pq

    expected = [
        (io.TIMESERIES_FILE, True), (io.VEHICLES_DAILY_FILE, run.scenario.output.vehicle_daily), (io.JOBS_FILE, False),
        (io.SESSIONS_FILE, False), (io.STRANDINGS_FILE, False), (io.POWER_HIST_FILE, False), (io.EVENTS_FILE, False),
        (io.BILL_FILE, False), (io.JOBS_ZONE_HOUR_FILE, False), (io.PICKUP_WAIT_FILE, False),
    ]
    problems = []
    for name, wanted in expected:
        p = run.path / name
        if not p.is_file():
            if wanted:
                problems.append(f"{p}: missing (the run's scenario writes it and the report reads it)")
            continue
        try:
            pq.ParquetFile(p).metadata  # noqa: B018  (reads and checks the footer)
        except Exception as exc:  # pyarrow raises several unrelated types for a damaged file
            problems.append(f"{p}: not a readable Parquet file (truncated or corrupt?): {exc}")
    return problems


def policy_label(policy: str) -> str:
    """A short display name for a policy string ("ppo:/x/model.zip" -> "PPO (model.zip)").

    >>> policy_label("eighty-twenty")
    '80-20'
    >>> policy_label("ppo:/models/nyc.zip")
    'PPO (nyc.zip)'
    """
    if policy == "eighty-twenty":
        return "80-20"
    if policy.startswith("ppo:"):
        return f"PPO ({Path(policy[4:]).name})"
    return policy


def is_learned_policy(policy: str) -> bool:
    """Whether a policy string names a learned (PPO) policy.

    >>> is_learned_policy("ppo:model.zip"), is_learned_policy("eighty-twenty")
    (True, False)
    """
    return policy.startswith("ppo:")


def is_run_dir(path: str | Path) -> bool:
    """Whether `path` is a finished run directory (it has `summary.json`, written last)."""
    return (Path(path) / io.SUMMARY_FILE).is_file()


def read_run(path: str | Path) -> RunDir:
    """Parse a finished run directory; a missing or malformed file raises DataError naming it.

    Args:
        path: the run directory (as written by `evfleet run --out DIR`).
    """
    root = Path(path)
    if not root.is_dir():
        raise DataError(f"run directory {str(root)!r} does not exist")
    if not (root / io.SUMMARY_FILE).is_file():
        raise DataError(
            f"{root}: no {io.SUMMARY_FILE}; the run is not finished (summary.json is written last) "
            "or this is not a run directory"
        )
    scen_path = root / io.SCENARIO_FILE
    if not scen_path.is_file():
        raise DataError(f"{scen_path}: missing; a run directory must contain its resolved scenario")
    text = scen_path.read_text(encoding="utf-8")
    try:
        scenario = load_scenario_text(text, str(scen_path))
    except ConfigError as exc:
        raise DataError(f"{scen_path}: cannot be loaded as a scenario: {exc}") from None
    manifest = parse_manifest(_read_json(root / io.MANIFEST_FILE), root / io.MANIFEST_FILE)
    summary = parse_summary(_read_json(root / io.SUMMARY_FILE), root / io.SUMMARY_FILE)
    dq_path = root / io.DATA_QUALITY_FILE
    dq = _read_json(dq_path) if dq_path.is_file() else None
    return RunDir(
        path=root, scenario=scenario, scenario_text=text, manifest=manifest, summary=summary, data_quality=dq
    )


def read_runs(paths: Sequence[str | Path]) -> list[RunDir]:
    """Read several run directories, in the given order."""
    return [read_run(p) for p in paths]


_SUMMARY_INT = summary_keys("int")
_SUMMARY_FLOAT = summary_keys("float")


def parse_summary(data: Any, source: Path) -> Summary:
    """Validate a parsed `summary.json` into a Summary (DataError names the file and key)."""
    if not isinstance(data, dict):
        raise DataError(f"{source}: must hold a JSON object, got {type(data).__name__}")
    known = set(SUMMARY_KEYS)
    kw: dict[str, Any] = {}
    for k in _SUMMARY_INT:
        kw[k] = _json_int(data, k, source)
    for k in _SUMMARY_FLOAT:
        kw[k] = _json_float(data, k, source)
    kw["grid_limit_kw"] = _json_float(data, "grid_limit_kw", source, nullable=True)
    sha = _require(data, "event_log_sha256", source)
    if sha is not None and not isinstance(sha, str):
        raise DataError(f"{source}: key 'event_log_sha256' must be a string or null, got {sha!r}")
    kw["event_log_sha256"] = sha
    years = _require(data, "soh_yearly", source)
    if not isinstance(years, list):
        raise DataError(f"{source}: key 'soh_yearly' must be a list, got {type(years).__name__}")
    parsed = []
    for i, row in enumerate(years):
        where = Path(f"{source} soh_yearly[{i}]")
        if not isinstance(row, dict):
            raise DataError(f"{where}: must be an object with year, median, q25, q75")
        parsed.append(
            SohYear(
                year=_json_int(row, "year", where),
                median=_json_float(row, "median", where),
                q25=_json_float(row, "q25", where),
                q75=_json_float(row, "q75", where),
            )
        )
    kw["soh_yearly"] = tuple(parsed)
    if "profit" in data:
        kw["economics"] = {k: _json_float(data, k, source) for k in ECONOMICS_KEYS}
        known |= set(ECONOMICS_KEYS)
    kw["extra"] = {k: v for k, v in data.items() if k not in known}
    return Summary(**kw)


def parse_manifest(data: Any, source: Path) -> Manifest:
    """Validate a parsed `manifest.json` into a Manifest (DataError names the file and key)."""
    if not isinstance(data, dict):
        raise DataError(f"{source}: must hold a JSON object, got {type(data).__name__}")
    strs = ("evfleet_version", "scenario_hash", "policy", "started_at", "finished_at", "status")
    kw: dict[str, Any] = {k: _json_str(data, k, source) for k in strs}
    rev = _require(data, "git_rev", source)
    if rev is not None and not isinstance(rev, str):
        raise DataError(f"{source}: key 'git_rev' must be a string or null, got {rev!r}")
    kw["git_rev"] = rev
    kw["seed"] = _json_int(data, "seed", source)
    kw["wall_time_s"] = _json_float(data, "wall_time_s", source)
    hashes = _require(data, "input_hashes", source)
    if not isinstance(hashes, dict) or not all(isinstance(v, str) for v in hashes.values()):
        raise DataError(f"{source}: key 'input_hashes' must be an object of path -> sha256 strings")
    kw["input_hashes"] = dict(hashes)
    kw["extra"] = {k: v for k, v in data.items() if k not in set(strs) | {"git_rev", "seed", "wall_time_s",
                                                                            "input_hashes"}}
    return Manifest(**kw)


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise DataError(f"{path}: missing (required by docs/run-directory.md)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None


def _require(data: Mapping[str, Any], key: str, source: Path) -> Any:
    if key not in data:
        raise DataError(f"{source}: missing key {key!r}")
    return data[key]


def _json_float(data: Mapping[str, Any], key: str, source: Path, *, nullable: bool = False) -> Any:
    v = _require(data, key, source)
    if v is None and nullable:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise DataError(f"{source}: key {key!r} must be a number{' or null' if nullable else ''}, got {v!r}")
    return float(v)


def _json_int(data: Mapping[str, Any], key: str, source: Path) -> int:
    v = _require(data, key, source)
    if isinstance(v, bool) or not isinstance(v, int):
        if isinstance(v, float) and v.is_integer():
            return int(v)
        raise DataError(f"{source}: key {key!r} must be an integer, got {v!r}")
    return v


def _json_str(data: Mapping[str, Any], key: str, source: Path) -> str:
    v = _require(data, key, source)
    if not isinstance(v, str):
        raise DataError(f"{source}: key {key!r} must be a string, got {v!r}")
    return v


def _read_parquet(path: Path) -> dict[str, npt.NDArray[Any]]:
    import pyarrow.parquet as pq

    if not path.is_file():
        raise DataError(f"{path}: missing (required by docs/run-directory.md)")
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several unrelated types for a corrupt file
        raise DataError(f"{path}: not a readable Parquet file: {exc}") from None
    out: dict[str, npt.NDArray[Any]] = {}
    for name in table.column_names:
        col = table.column(name)
        if col.null_count:
            raise DataError(f"{path}: column {name!r} has {col.null_count} null values")
        out[name] = col.to_numpy()
    return out


def _column(cols: Mapping[str, npt.NDArray[Any]], name: str, path: Path) -> npt.NDArray[Any]:
    if name not in cols:
        raise DataError(f"{path}: missing column {name!r} (has: {', '.join(cols) or 'none'})")
    return cols[name]


def _float(cols: Mapping[str, npt.NDArray[Any]], name: str, path: Path) -> F64:
    a = _column(cols, name, path)
    if not np.issubdtype(a.dtype, np.number):
        raise DataError(f"{path}: column {name!r} must be numeric, got {a.dtype}")
    return a.astype(np.float64)


def _int(cols: Mapping[str, npt.NDArray[Any]], name: str, path: Path) -> I64:
    a = _column(cols, name, path)
    if not np.issubdtype(a.dtype, np.integer):
        raise DataError(f"{path}: column {name!r} must be an integer column, got {a.dtype}")
    return a.astype(np.int64)


def _is_station_col(name: str) -> bool:
    return name.startswith("station_") and name.endswith("_kw") and name[len("station_"):-3].isdigit()


def _station_order(name: str) -> tuple[int, str]:
    mid = name[len("station_"):-3]
    return (int(mid) if mid.isdigit() else 1 << 30, name)


def _check_increasing(a: I64, path: Path, name: str) -> None:
    bad = np.flatnonzero(np.diff(a) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise DataError(f"{path}: row {i}: column {name!r} must increase ({int(a[i - 1])} then {int(a[i])})")


__all__ = [
    "ECONOMICS_KEYS", "SECONDS_PER_YEAR", "Manifest", "PowerHist", "RunDir", "SohYear", "Summary", "Timeseries",
    "VehiclesDaily", "is_learned_policy", "is_run_dir", "parse_manifest", "parse_summary", "policy_label", "read_run",
    "read_runs", "table_problems",
]
