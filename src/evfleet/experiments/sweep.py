"""What-if sweeps: expand a SWEEP.toml into runs, execute them on an executor, collect a sweep table.

A sweep directory holds::

    sweep.json          kind, name, counts, executor, times (rewritten atomically as the sweep goes)
    sweep.toml          the sweep file as given (when read from a file)
    base.toml           the resolved base scenario
    runs/<run_id>/      one normal run directory per run (docs/run-directory.md); run_id = index-hash8
    records/<run_id>.json   the outcome of each finished run: status, error, timings, overrides, summary
    sweep.parquet, sweep.csv    the sweep table: one row per run (see `sweep_table`)

Runs execute in worker processes (`executor.LocalPoolExecutor` by default, or `RayExecutor`) through
`execute_run`, which never raises: a failing run is returned as status "failed" with its error text,
recorded, and the sweep goes on. Each worker keeps the loaded demand and travel model (`RunContext`)
of its last runs, keyed by what they depend on (`context_key`), so runs that differ only in fleet,
stations, grid, policy or battery settings skip the loading. `--resume` finds the runs already
complete by their scenario hash (a run directory with summary.json, written last, and a manifest with
that hash) and reruns only the missing or failed ones; every file is written atomically, so an
interrupted sweep never leaves a half-written table or record.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import shutil
import socket
import sys
import tempfile
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from evfleet import __version__
from evfleet.config import Scenario, stable_hash, to_dict
from evfleet.config.sweep import SweepConfig, SweepRun
from evfleet.errors import ConfigError, DataError
from evfleet.experiments.executor import Executor, LocalPoolExecutor

SWEEP_FILE = "sweep.json"
TABLE_STEM = "sweep"
RUNS_DIR = "runs"
RECORDS_DIR = "records"
_SUMMARY = "summary.json"
_MANIFEST = "manifest.json"

#: Signature of a pluggable simulation: (scenario, run directory, data dir) -> summary dict. None in a
#: RunTask means the engine (`evfleet.experiments.runner.run_scenario`).
SimulateFn = Callable[[Scenario, Path, str | None], Mapping[str, Any]]

RunStatus = Literal["complete", "failed"]

#: Contexts kept per worker process (each holds a demand table and a travel model).
CONTEXT_CACHE_SIZE = 2

# Per-process cache of prepared RunContexts (one per worker process; never shared or pickled). It is the
# whole point of the per-run overhead target (issue 8): loading demand and fitting/reading the travel
# model once per worker instead of once per run.
_CONTEXTS: OrderedDict[str, Any] = OrderedDict()


@dataclass(frozen=True)
class RunTask:
    """One run to execute in a worker (picklable).

    Attributes:
        index: run index in the sweep (or trial number in a search).
        run_id: directory name of the run.
        scenario: the resolved scenario.
        scenario_hash: `scenario.hash()`.
        run_dir: absolute path of the run directory to write.
        data_dir: data root passed to the run (None = the scenario's / usual lookup).
        simulate: a top-level function replacing the engine (toy objectives in tests); None = the engine.
    """

    index: int
    run_id: str
    scenario: Scenario
    scenario_hash: str
    run_dir: str
    data_dir: str | None = None
    simulate: SimulateFn | None = None


@dataclass(frozen=True)
class RunOutcome:
    """What became of one run.

    Attributes:
        index, run_id, scenario_hash: as in the task.
        status: "complete" or "failed".
        summary: the run's summary.json content (None when failed).
        error: one-line error text ("ExceptionType: message") when failed.
        traceback: the full traceback when failed in Python code.
        task_s: wall time of the task in the worker, s (loading + run + writing).
        prepare_s: time spent preparing the RunContext, s (0 when the worker's cache had it).
        run_s: time spent in `run_scenario`, s.
        context_reused: whether the worker reused a cached RunContext.
        worker: "host:pid" of the worker process.
        reused: True when the run was found complete on disk (resume) and not executed again.
        cpu_s: CPU time of the worker process during the task, s (wall time above it means the
            worker waited for a core, e.g. on a machine shared with other work).
    """

    index: int
    run_id: str
    scenario_hash: str
    status: RunStatus
    summary: dict[str, Any] | None = None
    error: str | None = None
    traceback: str | None = None
    task_s: float = 0.0
    prepare_s: float = 0.0
    run_s: float = 0.0
    context_reused: bool = False
    worker: str = ""
    reused: bool = False
    cpu_s: float = 0.0

    def to_record(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The JSON record stored in records/<run_id>.json."""
        return {
            "index": self.index, "run_id": self.run_id, "scenario_hash": self.scenario_hash,
            "status": self.status, "error": self.error, "traceback": self.traceback,
            "task_s": self.task_s, "prepare_s": self.prepare_s, "run_s": self.run_s,
            "context_reused": self.context_reused, "worker": self.worker, "cpu_s": self.cpu_s,
            "finished_at": now_iso(), "overrides": dict(overrides), "summary": self.summary,
        }


# ------------------------------------------------------------------------------------------ worker side


def context_key(scenario: Scenario, data_dir: str | None = None) -> str:
    """What a RunContext (`runner.prepare`) depends on: the demand source, the seed, the traffic settings.

    Two scenarios with the same key share the loaded demand and travel model; fleet, stations, grid,
    policy, battery, clock and output may differ between them. The demand's replay settings (share,
    scale, jitter_s, patience_s) are left out because `RunContext.replay` derives the replay per
    scenario; the seed counts only for the synthetic city, whose trips it generates (a file's trips do
    not depend on it, so a seed sweep on real data loads the file once per worker).
    """
    demand = to_dict(scenario.demand)
    for replay_only in ("share", "scale", "jitter_s", "patience_s"):
        demand.pop(replay_only, None)
    return stable_hash({
        "demand": demand,
        "seed": scenario.seed if scenario.demand.source == "synthetic" else None,
        "traffic": to_dict(scenario.traffic),
        "data_dir": data_dir if data_dir is not None else scenario.data_dir,
    })


def _context_for(scenario: Scenario, data_dir: str | None) -> tuple[Any, float, bool]:
    """The worker's RunContext for `scenario` (cached, LRU), the seconds spent preparing it, and reuse."""
    key = context_key(scenario, data_dir)
    ctx = _CONTEXTS.get(key)
    if ctx is not None:
        _CONTEXTS.move_to_end(key)
        return ctx, 0.0, True
    from evfleet.experiments.runner import prepare

    t0 = time.perf_counter()
    ctx = prepare(scenario, data_dir=data_dir)
    prepare_s = time.perf_counter() - t0
    _CONTEXTS[key] = ctx
    while len(_CONTEXTS) > CONTEXT_CACHE_SIZE:
        _CONTEXTS.popitem(last=False)
    return ctx, prepare_s, False


def clear_context_cache() -> None:
    """Drop this process's cached RunContexts (benchmarks use it to measure cold runs)."""
    _CONTEXTS.clear()


def execute_run(task: RunTask) -> RunOutcome:
    """Run one scenario into its run directory; never raises (a failure is returned as an outcome).

    This is the task function every executor runs (top-level, so it pickles by reference).
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    worker = f"{socket.gethostname()}:{os.getpid()}"
    prepare_s = 0.0
    reused = False
    run_s = 0.0
    try:
        run_dir = Path(task.run_dir)
        if task.simulate is not None:
            t1 = time.perf_counter()
            summary = dict(task.simulate(task.scenario, run_dir, task.data_dir))
            run_s = time.perf_counter() - t1
        else:
            from evfleet.experiments.runner import run_scenario

            ctx, prepare_s, reused = _context_for(task.scenario, task.data_dir)
            t1 = time.perf_counter()
            summary = dict(run_scenario(task.scenario, run_dir, data_dir=task.data_dir, context=ctx))
            run_s = time.perf_counter() - t1
    except Exception as exc:
        return RunOutcome(
            task.index, task.run_id, task.scenario_hash, "failed", None, _one_line(exc), traceback.format_exc(),
            time.perf_counter() - t0, prepare_s, run_s, reused, worker, cpu_s=time.process_time() - c0,
        )
    return RunOutcome(
        task.index, task.run_id, task.scenario_hash, "complete", summary, None, None,
        time.perf_counter() - t0, prepare_s, run_s, reused, worker, cpu_s=time.process_time() - c0,
    )


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# ------------------------------------------------------------------------------------------ files


def now_iso() -> str:
    """The current UTC time as ISO 8601 text (seconds)."""
    return datetime.now(tz=UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file in the same folder and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_json(path: Path, obj: Any) -> None:
    """Write `obj` as indented JSON, atomically (non-finite floats become null)."""
    atomic_write_bytes(path, (json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n").encode())


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def write_table(rows: Sequence[Mapping[str, Any]], parquet_path: Path, csv_path: Path | None = None) -> None:
    """Write rows as a Parquet (and CSV) table, each atomically.

    Columns are the union of the rows' keys in first-seen order. A column whose values pyarrow cannot
    hold in one type (e.g. numbers and strings, or nested lists) is stored as JSON text.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    names: list[str] = []
    for r in rows:
        names += [k for k in r if k not in names]
    cols = {}
    for n in names:
        vals = [_jsonable(r.get(n)) for r in rows]
        nested = any(isinstance(v, list | dict) for v in vals)
        try:
            if nested:
                raise pa.ArrowInvalid("nested")
            arr = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            arr = pa.array([None if v is None else json.dumps(v) for v in vals], type=pa.string())
        if pa.types.is_null(arr.type):
            arr = arr.cast(pa.string())
        cols[n] = arr
    table = pa.table(cols) if cols else pa.table({"index": pa.array([], pa.int64())})
    table = table.replace_schema_metadata({"evfleet_version": __version__})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(parquet_path, sink.getvalue().to_pybytes())
    if csv_path is not None:
        csink = pa.BufferOutputStream()
        pacsv.write_csv(table, csink)
        atomic_write_bytes(csv_path, csink.getvalue().to_pybytes())


def read_table(path: Path) -> list[dict[str, Any]]:
    """Read a table written by `write_table` as a list of row dicts."""
    import pyarrow.parquet as pq

    if not path.is_file():
        raise DataError(f"{path}: not found")
    try:
        return list(pq.read_table(path).to_pylist())
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise DataError(f"{path}: cannot be read as Parquet: {exc}") from None


class RunStore:
    """The runs/ and records/ folders of a sweep or search directory.

    Args:
        root: the sweep (or search) directory.
    """

    def __init__(self, root: Path) -> None:
        self.root = root
        self.runs_dir = root / RUNS_DIR
        self.records_dir = root / RECORDS_DIR

    def make(self) -> None:
        """Create the folders."""
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        self.records_dir.mkdir(parents=True, exist_ok=True)

    def run_dir(self, run_id: str) -> Path:
        """Where run `run_id` writes its run directory."""
        return self.runs_dir / run_id

    def record(self, run_id: str) -> dict[str, Any] | None:
        """The stored record of a run, or None (an unreadable record counts as none)."""
        p = self.records_dir / f"{run_id}.json"
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def write_record(self, outcome: RunOutcome, overrides: Mapping[str, Any]) -> None:
        """Store the outcome of a run (atomically)."""
        atomic_write_json(self.records_dir / f"{outcome.run_id}.json", outcome.to_record(overrides))

    def complete_runs(self) -> dict[str, Path]:
        """Scenario hash -> run directory, for every finished run directory in runs/.

        A run is finished when its summary.json (written last) exists; its hash comes from its
        manifest.json, or from its record when the manifest is absent (pluggable simulations).
        """
        found: dict[str, Path] = {}
        if not self.runs_dir.is_dir():
            return found
        for d in sorted(self.runs_dir.iterdir()):
            if not (d / _SUMMARY).is_file():
                continue
            h = None
            try:
                h = json.loads((d / _MANIFEST).read_text(encoding="utf-8")).get("scenario_hash")
            except (OSError, ValueError, AttributeError):
                rec = self.record(d.name)
                if rec is not None and rec.get("status") == "complete":
                    h = rec.get("scenario_hash")
            if isinstance(h, str):
                found.setdefault(h, d)
        return found

    def reuse(self, run_dir: Path, index: int, run_id: str, scenario_hash: str) -> RunOutcome:
        """The outcome of a run found complete on disk (its summary read back)."""
        try:
            summary = json.loads((run_dir / _SUMMARY).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise DataError(f"{run_dir / _SUMMARY}: unreadable ({exc})") from None
        rec = self.record(run_dir.name) or {}
        return RunOutcome(
            index, run_id, scenario_hash, "complete", summary, None, None,
            float(rec.get("task_s") or 0.0), float(rec.get("prepare_s") or 0.0), float(rec.get("run_s") or 0.0),
            bool(rec.get("context_reused")), str(rec.get("worker") or ""), reused=True,
        )

    def clear_incomplete(self, run_id: str) -> None:
        """Remove a run directory that has no summary.json (left by a failed or interrupted run)."""
        d = self.run_dir(run_id)
        if d.exists() and not (d / _SUMMARY).is_file():
            shutil.rmtree(d)


def check_out_dir(out: Path, marker: str, resume: bool, what: str) -> None:
    """Refuse to write a new sweep/search into a folder that already holds one (or anything else)."""
    if resume or not out.exists():
        return
    if (out / marker).is_file():
        raise ConfigError(f"--out {out} already holds a {what}; pass --resume to continue it, or choose another --out")
    if out.is_dir() and any(out.iterdir()):
        raise ConfigError(f"--out {out} is not empty; choose a new or empty folder")
    if not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")


# ------------------------------------------------------------------------------------------ driving runs


class Progress:
    """One tqdm bar on stderr for a sweep: runs done (complete + failed) of the total, failures, ETA."""

    def __init__(self, total: int, initial: int, desc: str, enabled: bool) -> None:
        from tqdm import tqdm

        self.failed = 0
        self.complete = initial
        self._bar = tqdm(total=total, initial=initial, desc=desc, unit="run", file=sys.stderr,
                         disable=not enabled, dynamic_ncols=True, smoothing=0.1)
        self._bar.set_postfix_str(self._text(), refresh=False)

    def _text(self) -> str:
        return f"complete={self.complete} failed={self.failed}"

    def update(self, outcome: RunOutcome) -> None:
        """Count one finished run."""
        if outcome.status == "complete":
            self.complete += 1
        else:
            self.failed += 1
        self._bar.set_postfix_str(self._text(), refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        """Finish the bar."""
        self._bar.close()


def run_tasks(tasks: Sequence[RunTask], executor: Executor) -> Iterator[RunOutcome]:
    """Execute tasks on `executor`, ordered for context reuse; yield each outcome as it finishes.

    An executor-level failure (a worker that died, a Ray error) becomes a "failed" outcome.
    """
    order = sorted(range(len(tasks)), key=lambda i: (context_key(tasks[i].scenario, tasks[i].data_dir), i))
    ordered = [tasks[i] for i in order]
    for done in executor.map_unordered(execute_run, ordered):
        task = ordered[done.position]
        if done.value is not None:
            yield done.value
        else:
            err = done.error or "unknown executor failure"
            yield RunOutcome(task.index, task.run_id, task.scenario_hash, "failed", None,
                             err.strip().splitlines()[-1], err)


@dataclass(frozen=True)
class SweepResult:
    """A finished (or interrupted) sweep.

    Attributes:
        out_dir: the sweep directory.
        runs: the expanded runs.
        outcomes: run index -> outcome (missing for runs that never finished).
        table_path, csv_path: the sweep table.
        wall_time_s: wall time of this invocation, s.
        executed: runs executed by this invocation (the others were reused on resume).
    """

    out_dir: Path
    runs: tuple[SweepRun, ...]
    outcomes: Mapping[int, RunOutcome]
    table_path: Path
    csv_path: Path
    wall_time_s: float
    executed: int

    @property
    def n_complete(self) -> int:
        """Runs complete."""
        return sum(o.status == "complete" for o in self.outcomes.values())

    @property
    def n_failed(self) -> int:
        """Runs failed."""
        return sum(o.status == "failed" for o in self.outcomes.values())

    @property
    def n_missing(self) -> int:
        """Runs never finished (interrupted sweep)."""
        return len(self.runs) - len(self.outcomes)


#: Fixed leading columns of the sweep table.
TABLE_COLUMNS = ("index", "run_id", "status", "error", "scenario_hash", "run_dir", "task_s", "prepare_s",
                 "context_reused")


def sweep_rows(
    runs: Sequence[SweepRun], outcomes: Mapping[int, RunOutcome], root: Path, run_dirs: Mapping[int, Path]
) -> list[dict[str, Any]]:
    """One row per run: fixed columns, then each override by its dotted path, then the summary keys.

    Status is "complete", "failed", or "pending" (never finished, in an interrupted sweep). Nested
    summary values (soh_yearly) and mixed-type override columns are stored as JSON text.
    """
    rows = []
    paths = list(dict.fromkeys(k for r in runs for k in r.overrides))
    for r in runs:
        o = outcomes.get(r.index)
        d = run_dirs.get(r.index, root / RUNS_DIR / r.run_id)
        row: dict[str, Any] = {
            "index": r.index, "run_id": r.run_id, "status": o.status if o else "pending",
            "error": o.error if o else None, "scenario_hash": r.scenario_hash,
            "run_dir": os.path.relpath(d, root), "task_s": o.task_s if o else None,
            "prepare_s": o.prepare_s if o else None, "context_reused": o.context_reused if o else None,
        }
        for path in paths:  # every override column on every row, in one order ([[runs]] may differ)
            row[path if path not in TABLE_COLUMNS else f"override:{path}"] = r.overrides.get(path)
        for k, v in ((o.summary or {}) if o else {}).items():
            if k not in row:
                row[k] = v
        rows.append(row)
    return rows


def run_sweep(
    config: SweepConfig,
    out_dir: str | os.PathLike[str],
    *,
    executor: Executor | None = None,
    resume: bool = False,
    data_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    simulate: SimulateFn | None = None,
    source_text: str | None = None,
    table_every_s: float = 2.0,
) -> SweepResult:
    """Expand, validate and execute a sweep into `out_dir`; return what became of every run.

    Args:
        config: the sweep.
        out_dir: the sweep directory (created; must be new or empty unless `resume`).
        executor: where runs execute; None = a local pool on all cores (closed at the end).
        resume: continue the sweep in `out_dir`: runs complete on disk (by scenario hash) are kept,
            missing and failed ones run again.
        data_dir: data root for every run (overrides config.data_dir).
        progress: show the progress bar on stderr.
        simulate: replace the engine (tests); see `SimulateFn`.
        source_text: the SWEEP.toml text, copied into the sweep directory.
        table_every_s: minimum seconds between rewrites of the table while runs finish.

    Raises:
        ConfigError: an invalid run (before anything runs) or an `out_dir` that holds something else.
    """
    t_start = time.perf_counter()
    runs = config.expand()
    out = Path(out_dir).resolve()
    check_out_dir(out, SWEEP_FILE, resume, "sweep")
    store = RunStore(out)
    store.make()
    ddir = str(data_dir) if data_dir is not None else config.data_dir
    if source_text is not None:
        atomic_write_bytes(out / "sweep.toml", source_text.encode())
    atomic_write_bytes(out / "base.toml", config.load_base().to_toml().encode())

    outcomes: dict[int, RunOutcome] = {}
    run_dirs: dict[int, Path] = {}
    complete = store.complete_runs() if resume else {}
    todo: list[RunTask] = []
    for r in runs:
        if r.scenario_hash in complete:
            run_dirs[r.index] = complete[r.scenario_hash]
            outcomes[r.index] = store.reuse(complete[r.scenario_hash], r.index, r.run_id, r.scenario_hash)
            continue
        store.clear_incomplete(r.run_id)
        run_dirs[r.index] = store.run_dir(r.run_id)
        todo.append(RunTask(r.index, r.run_id, r.scenario, r.scenario_hash, str(store.run_dir(r.run_id)),
                            ddir, simulate))

    own_executor = executor is None
    ex = executor if executor is not None else LocalPoolExecutor()
    meta: dict[str, Any] = {
        "kind": "sweep", "name": config.name, "description": config.description, "evfleet_version": __version__,
        "n_runs": len(runs), "executor": ex.describe(), "started_at": now_iso(), "finished_at": None,
        "resumed": resume, "reused": len(outcomes), "complete": None, "failed": None,
        "override_paths": list(dict.fromkeys(k for r in runs for k in r.overrides)),
    }
    atomic_write_json(out / SWEEP_FILE, meta)
    table = out / f"{TABLE_STEM}.parquet"
    csv = out / f"{TABLE_STEM}.csv"
    by_index = {r.index: r for r in runs}

    def flush() -> None:
        write_table(sweep_rows(runs, outcomes, out, run_dirs), table, csv)

    bar = Progress(len(runs), len(outcomes), config.name, progress)
    interrupted = True
    try:
        flush()
        last = time.monotonic()
        for outcome in run_tasks(todo, ex):
            outcomes[outcome.index] = outcome
            store.write_record(outcome, by_index[outcome.index].overrides)
            bar.update(outcome)
            if time.monotonic() - last >= table_every_s:
                flush()
                last = time.monotonic()
        interrupted = False
    finally:
        bar.close()
        if own_executor:
            ex.close(cancel=interrupted)
        flush()
        meta.update(finished_at=None if interrupted else now_iso(), interrupted=interrupted,
                    complete=sum(o.status == "complete" for o in outcomes.values()),
                    failed=sum(o.status == "failed" for o in outcomes.values()))
        atomic_write_json(out / SWEEP_FILE, meta)
    return SweepResult(out, runs, outcomes, table, csv, time.perf_counter() - t_start, len(todo))


# ------------------------------------------------------------------------------------------ Pareto front


def pareto_mask(values: npt.ArrayLike, maximize: Sequence[bool]) -> npt.NDArray[np.bool_]:
    """Which rows are non-dominated (the Pareto front); rows with a NaN are never on it.

    Row a dominates row b when a is at least as good in every objective and strictly better in one.

    Args:
        values: shape (n_points, n_objectives).
        maximize: per objective, True when larger is better.

    >>> pareto_mask([[1.0, 1.0], [2.0, 0.5], [0.5, 0.5]], [True, True]).tolist()
    [True, True, False]
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != len(maximize):
        raise ValueError(f"values must have shape (n, {len(maximize)}), got {v.shape}")
    sign = np.where(np.asarray(maximize, dtype=bool), 1.0, -1.0)
    g = v * sign  # larger is better in every column
    ok: npt.NDArray[np.bool_] = np.asarray(~np.isnan(g).any(axis=1), dtype=bool)
    front = ok.copy()
    idx = np.flatnonzero(ok)
    for i in idx:
        others = g[idx]
        dominated = np.all(others >= g[i], axis=1) & np.any(others > g[i], axis=1)
        if dominated.any():
            front[i] = False
    return front


def dominated_by(point: npt.ArrayLike, values: npt.ArrayLike, maximize: Sequence[bool]) -> npt.NDArray[np.bool_]:
    """Which rows of `values` dominate `point` (same conventions as `pareto_mask`)."""
    sign = np.where(np.asarray(maximize, dtype=bool), 1.0, -1.0)
    p = np.asarray(point, dtype=np.float64) * sign
    g = np.asarray(values, dtype=np.float64).reshape(-1, len(maximize)) * sign
    return np.all(g >= p, axis=1) & np.any(g > p, axis=1)


# ------------------------------------------------------------------------------------------ report section


#: The paper's three indicators and their directions: the axes of the sweep Pareto plot.
INDICATORS = (("revenue_total", True), ("soh_median_end", True), ("grid_peak_kw", False))


@dataclass(frozen=True)
class _Front:
    names: list[str]
    maximize: list[bool]
    values: npt.NDArray[np.float64]
    front: npt.NDArray[np.bool_]
    labels: list[str]
    ref_values: npt.NDArray[np.float64]
    ref_labels: list[str]


def _front_from_rows(rows: Sequence[Mapping[str, Any]], names: Sequence[str], maximize: Sequence[bool]) -> _Front:
    pts, labels, refs, ref_labels = [], [], [], []
    for r in rows:
        if r.get("status") != "complete":
            continue
        vals = [_num(r.get(n)) for n in names]
        if r.get("role") == "reference":
            refs.append(vals)
            ref_labels.append(str(r.get("label") or r.get("run_id")))
        else:
            pts.append(vals)
            labels.append(str(r.get("run_id")))
    v = np.asarray(pts, dtype=np.float64).reshape(-1, len(names))
    rv = np.asarray(refs, dtype=np.float64).reshape(-1, len(names))
    front = pareto_mask(v, maximize) if len(v) else np.zeros(0, dtype=bool)
    return _Front(list(names), list(maximize), v, front, labels, rv, ref_labels)


def _num(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def _e(v: object) -> str:
    return html.escape(str(v), quote=True)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return ""
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:,.0f}"
    return str(v)


def sweep_report_section(sweep_dir: str | os.PathLike[str], *, max_rows: int = 500) -> str:
    """An HTML fragment for `evfleet report`: the sweep (or search) table and the Pareto plot.

    Works on a sweep directory (sweep.json) and a search directory (search.json). The fragment is a
    `<section>` with an `<h2>`, a table of runs (overrides, status, indicators; Pareto members marked)
    and the Pareto figure as an embedded PNG (`sweep_plots.plot_pareto`), so it needs no other files.

    Args:
        sweep_dir: the sweep or search directory.
        max_rows: at most this many rows are shown (the Parquet/CSV table has them all).

    Raises:
        DataError: not a sweep or search directory, or its table is unreadable.
    """
    root = Path(sweep_dir)
    if (root / "search.json").is_file():
        meta = json.loads((root / "search.json").read_text(encoding="utf-8"))
        rows = read_table(root / "trials.parquet")
        objectives = [(o["key"], o["direction"] == "maximize") for o in meta.get("objectives", [])]
        param_cols = list(meta.get("param_paths", []))
        kind = "search"
    elif (root / SWEEP_FILE).is_file():
        meta = json.loads((root / SWEEP_FILE).read_text(encoding="utf-8"))
        rows = read_table(root / f"{TABLE_STEM}.parquet")
        objectives = list(INDICATORS)
        cols = [p if p not in TABLE_COLUMNS else f"override:{p}" for p in meta.get("override_paths", [])]
        # Show the overrides that differ between runs; the common ones are in sweep.toml.
        param_cols = [c for c in cols if len({json.dumps(r.get(c), sort_keys=True) for r in rows}) > 1]
        kind = "sweep"
    else:
        raise DataError(f"{root}: neither {SWEEP_FILE} nor search.json found; not a sweep or search directory")
    names = [n for n, _ in objectives]
    maxi = [m for _, m in objectives]
    fr = _front_from_rows(rows, names, maxi)
    on_front = {lab for lab, f in zip(fr.labels, fr.front, strict=True) if f}
    n_ok = sum(r.get("status") == "complete" for r in rows)
    n_fail = sum(r.get("status") == "failed" for r in rows)
    title = f"{'Policy search' if kind == 'search' else 'Sweep'}: {meta.get('name', root.name)}"
    parts = [f'<section id="{kind}"><h2>{_e(title)}</h2>']
    parts.append(
        f'<p class="meta">{len(rows)} runs: {n_ok} complete, {n_fail} failed'
        f"{', ' + str(len(rows) - n_ok - n_fail) + ' pending' if len(rows) - n_ok - n_fail else ''}; "
        f"{int(fr.front.sum())} on the Pareto front of {', '.join(_e(n) for n in names)}. "
        f"Executor: {_e(meta.get('executor', '?'))}.</p>"
    )
    if len(fr.values) or len(fr.ref_values):
        try:
            from evfleet.experiments.sweep_plots import pareto_png

            png = pareto_png(fr.values, fr.names, fr.maximize, fr.front, fr.ref_values, fr.ref_labels)
        except ImportError as exc:
            parts.append(f'<p class="note">Pareto plot not drawn: {_e(exc)}</p>')
        else:
            b64 = base64.b64encode(png).decode()
            parts.append(
                f'<figure><img alt="Pareto front" src="data:image/png;base64,{b64}"><figcaption>'
                f"{'Trials' if kind == 'search' else 'Runs'} on {', '.join(_e(n) for n in names)}; the Pareto "
                "front (non-dominated runs) is outlined"
                f"{'; reference policies are starred' if len(fr.ref_values) else ''}.</figcaption></figure>"
            )
    head = ["run", *param_cols, "status", *names, "Pareto", "error"]
    if kind == "search":
        head = ["run", "role", *param_cols, "status", *names, "Pareto", "error"]
    body = []
    for r in rows[:max_rows]:
        rid = str(r.get("run_id"))
        label = str(r.get("label") or rid)
        cells = [f'<td class="text">{_e(label)}</td>']
        if kind == "search":
            cells.append(f'<td class="text">{_e(r.get("role", ""))}</td>')
        cells += [f"<td>{_e(_cell(r.get(c)))}</td>" for c in param_cols]
        cells.append(f'<td class="text">{_e(r.get("status"))}</td>')
        cells += [f"<td>{_e(_cell(r.get(n)))}</td>" for n in names]
        cells.append(f"<td>{'&#9733;' if rid in on_front and r.get('role') != 'reference' else ''}</td>")
        err = r.get("error") or ""
        cells.append(f'<td class="text">{_e(err[:200])}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    parts.append("<table><thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr></thead><tbody>"
                 + "".join(body) + "</tbody></table>")
    if len(rows) > max_rows:
        parts.append(f'<p class="meta">First {max_rows} of {len(rows)} rows; the full table is in '
                     f"{_e(kind)} Parquet/CSV files.</p>")
    parts.append("</section>")
    return "\n".join(parts)


def sweep_run_dirs(sweep_dir: str | os.PathLike[str], *, front_only: bool = False) -> list[Path]:
    """The finished run directories of a sweep or search, in table order (for `evfleet report`).

    Args:
        sweep_dir: the sweep or search directory.
        front_only: only the runs on the Pareto front of the three indicators (a search's own front,
            plus its reference policies).

    Raises:
        DataError: not a sweep or search directory.
    """
    root = Path(sweep_dir)
    if (root / "search.json").is_file():
        rows = read_table(root / "trials.parquet")
        keep = [r for r in rows if r.get("status") == "complete"
                and (not front_only or r.get("pareto") or r.get("role") == "reference")]
    elif (root / SWEEP_FILE).is_file():
        rows = [r for r in read_table(root / f"{TABLE_STEM}.parquet") if r.get("status") == "complete"]
        if front_only and rows:
            front = pareto_mask([[_num(r.get(n)) for n, _ in INDICATORS] for r in rows], [m for _, m in INDICATORS])
            rows = [r for r, f in zip(rows, front, strict=True) if f]
        keep = rows
    else:
        raise DataError(f"{root}: neither {SWEEP_FILE} nor search.json found; not a sweep or search directory")
    dirs = list(dict.fromkeys(root / str(r["run_dir"]) for r in keep if r.get("run_dir")))
    return [d for d in dirs if (d / _SUMMARY).is_file()]


def is_sweep_dir(path: str | os.PathLike[str]) -> bool:
    """Whether `path` is a sweep or search directory (for `evfleet report` to pick the section)."""
    p = Path(path)
    return (p / SWEEP_FILE).is_file() or (p / "search.json").is_file()


__all__ = [
    "CONTEXT_CACHE_SIZE", "INDICATORS", "RunOutcome", "RunStore", "RunTask", "SimulateFn", "SweepResult",
    "atomic_write_bytes", "atomic_write_json", "clear_context_cache", "context_key", "dominated_by",
    "execute_run", "is_sweep_dir", "now_iso", "pareto_mask", "read_table", "run_sweep", "run_tasks",
    "sweep_report_section", "sweep_rows", "sweep_run_dirs", "write_table",
]
