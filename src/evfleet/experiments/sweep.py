"""What-if sweeps: expand a SWEEP.toml into runs, execute them on an executor, collect a sweep table.

A sweep directory holds::

    sweep.json          kind, name, definition, counts, executor, times (rewritten atomically as the sweep goes)
    sweep.toml          the sweep file as given (when read from a file)
    base.toml           the resolved base scenario
    runs/<run_id>/      one normal run directory per run (docs/run-directory.md); run_id = index-hash8
    records/<run_id>.json   the outcome of each finished run: status, error, timings, overrides, summary
    sweep.parquet, sweep.csv    the sweep table: one row per run (see `sweep_rows`)

Runs go through `evfleet.experiments.runstore` (task, worker cache, store), shared with searches and the
paper reproduction. The sweep holds its folder's lock while it runs; `--resume` checks that the folder
holds the same sweep (`sweep_definition`), finds the runs already complete by their scenario hash (a run
directory with summary.json, written last, and a manifest with that hash) and reruns only the missing or
failed ones; every file is written atomically, so an interrupted sweep never leaves a half-written table or
record. The Pareto maths is in `experiments.pareto`, the report section in `experiments.sweep_report`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evfleet import __version__
from evfleet.config.sweep import SweepConfig, SweepRun
from evfleet.experiments.executor import Executor, given_or_local
from evfleet.experiments.runstore import (
    RUNS_DIR,
    Progress,
    RunOutcome,
    RunStore,
    RunTask,
    SimulateFn,
    claimed_folder,
    run_tasks,
)
from evfleet.io import utc_now_iso, write_json, write_rows

SWEEP_FILE = "sweep.json"
TABLE_STEM = "sweep"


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
        out_dir: the sweep directory (created; must be new or empty unless `resume`; locked while the
            sweep runs, so a second sweep or a concurrent `--resume` into it is refused).
        executor: where runs execute; None = a local pool on all cores (closed at the end).
        resume: continue the sweep in `out_dir`: runs complete on disk (by scenario hash) are kept,
            missing and failed ones run again.
        data_dir: data root for every run (overrides config.data_dir).
        progress: show the progress bar on stderr.
        simulate: replace the engine (tests); see `SimulateFn`.
        source_text: the SWEEP.toml text, copied into the sweep directory.
        table_every_s: minimum seconds between rewrites of the table while runs finish.

    Raises:
        ConfigError: an invalid run (before anything runs), an `out_dir` that holds something else, another
            sweep's definition on `resume` (the message says what differs), or is in use.
    """
    t_start = time.perf_counter()
    runs = config.expand()
    files = {"sweep.toml": source_text, "base.toml": config.load_base().to_toml()}
    with claimed_folder(out_dir, SWEEP_FILE, "sweep", resume, sweep_definition(config, runs), files) as (out, store):
        ddir = str(data_dir) if data_dir is not None else config.data_dir
        outcomes, run_dirs, todo = _plan(runs, store, resume, ddir, simulate)
        table, csv = out / f"{TABLE_STEM}.parquet", out / f"{TABLE_STEM}.csv"

        def flush() -> None:
            write_rows(sweep_rows(runs, outcomes, out, run_dirs), table, csv, {"evfleet_version": __version__})

        with given_or_local(executor) as ex:
            meta = _sweep_meta(config, runs, ex, resume, len(outcomes))
            write_json(out / SWEEP_FILE, meta, sort_keys=False)
            interrupted = True
            try:
                _drive(runs, todo, ex, store, outcomes, flush,
                       Progress(len(runs), len(outcomes), config.name, progress), table_every_s)
                interrupted = False
            finally:
                flush()
                _finish_meta(out, meta, outcomes, interrupted)
    return SweepResult(out, runs, outcomes, table, csv, time.perf_counter() - t_start, len(todo))


def _sweep_meta(config: SweepConfig, runs: Sequence[SweepRun], ex: Executor, resume: bool,
                reused: int) -> dict[str, Any]:
    """The sweep.json content at the start of a sweep (`_finish_meta` completes it)."""
    return {
        "kind": "sweep", "name": config.name, "description": config.description,
        "definition": sweep_definition(config, runs), "evfleet_version": __version__, "n_runs": len(runs),
        "executor": ex.describe(), "started_at": utc_now_iso(), "finished_at": None, "resumed": resume,
        "reused": reused, "complete": None, "failed": None,
        "override_paths": list(dict.fromkeys(k for r in runs for k in r.overrides)),
    }


def _finish_meta(out: Path, meta: dict[str, Any], outcomes: Mapping[int, RunOutcome], interrupted: bool) -> None:
    """Rewrite sweep.json with the end time (None when interrupted) and the counts."""
    meta.update(finished_at=None if interrupted else utc_now_iso(), interrupted=interrupted,
                complete=sum(o.status == "complete" for o in outcomes.values()),
                failed=sum(o.status == "failed" for o in outcomes.values()))
    write_json(out / SWEEP_FILE, meta, sort_keys=False)


def sweep_definition(config: SweepConfig, runs: Sequence[SweepRun]) -> dict[str, Any]:
    """What identifies a sweep in its folder: its name, base scenario and every run (id -> scenario hash).

    Stored in sweep.json; `--resume` with a sweep file whose definition differs is refused.
    """
    return {
        "name": config.name,
        "base_scenario_hash": config.load_base().hash(),
        "runs": {r.run_id: r.scenario_hash for r in runs},
    }


def _plan(
    runs: Sequence[SweepRun], store: RunStore, resume: bool, data_dir: str | None, simulate: SimulateFn | None
) -> tuple[dict[int, RunOutcome], dict[int, Path], list[RunTask]]:
    """Outcomes of the runs already complete on disk (resume), every run's folder, and the tasks still to run."""
    outcomes: dict[int, RunOutcome] = {}
    run_dirs: dict[int, Path] = {}
    complete = store.complete_runs() if resume else {}
    todo: list[RunTask] = []
    for r in runs:
        if r.scenario_hash in complete:
            run_dirs[r.index] = complete[r.scenario_hash]
            outcomes[r.index] = store.reuse(complete[r.scenario_hash], r.index, r.run_id, r.scenario_hash)
            continue
        run_dirs[r.index] = store.run_dir(r.run_id)
        todo.append(store.task(r.index, r.run_id, r.scenario, r.scenario_hash, data_dir, simulate))
    return outcomes, run_dirs, todo


def _drive(
    runs: Sequence[SweepRun],
    todo: Sequence[RunTask],
    executor: Executor,
    store: RunStore,
    outcomes: dict[int, RunOutcome],
    flush: Callable[[], None],
    bar: Progress,
    table_every_s: float,
) -> None:
    """Execute the tasks, recording each outcome as it arrives and rewriting the table at most every few seconds."""
    by_index = {r.index: r for r in runs}
    try:
        flush()
        last = time.monotonic()
        for outcome in run_tasks(todo, executor):
            outcomes[outcome.index] = outcome
            store.write_record(outcome, by_index[outcome.index].overrides)
            bar.update(outcome)
            if time.monotonic() - last >= table_every_s:
                flush()
                last = time.monotonic()
    finally:
        bar.close()


__all__ = ["SWEEP_FILE", "TABLE_COLUMNS", "SweepResult", "run_sweep", "sweep_definition", "sweep_rows"]
