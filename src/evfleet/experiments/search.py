"""Policy search: tune scenario (policy) fields on the indicators with Optuna, run through the sweep executor.

`run_search` asks Optuna's multi-objective sampler (NSGA-II or TPE) for a batch of trials, turns each
into a scenario (the base, the fixed overrides, the sampled values), runs the batch on the executor with
`runstore.execute_run` (local pool or Ray, the same code path as a sweep), tells Optuna the indicators, and
repeats until `trials` runs were evaluated. Reference policies (80-20, and a learned PPO policy when
one is given or packaged) are run once on the same base and marked on the front. A search directory::

    search.json         kind, name, objectives, tuned paths, sampler, counts, executor
    search.toml         the search file as given
    base.toml           the base scenario with the fixed overrides
    study.journal       the Optuna study (journal storage; `--resume` continues it)
    runs/<run_id>/      one run directory per evaluated trial / reference
    records/<run_id>.json   the outcome of each run
    trials.parquet, trials.csv  one row per trial and reference (params, status, indicators, pareto)
    pareto.parquet, pareto.csv  the non-dominated trials, then the references
    pareto.png          the Pareto plot (revenue vs median SoH vs peak grid power)

A sampled point the scenario rejects (e.g. low_soc above high_soc) is told to Optuna as a failed trial
with the reason and does not count towards `trials`; a run that fails is recorded and does count.
Optuna is imported only in this module; a missing Optuna raises DependencyNotInstalled("optuna", "search").
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evfleet import __version__
from evfleet.config import Scenario
from evfleet.config.sweep import SearchConfig, apply_overrides
from evfleet.errors import ConfigError, DependencyNotInstalled
from evfleet.experiments.executor import Executor, given_or_local
from evfleet.experiments.pareto import dominated_by, pareto_mask
from evfleet.experiments.rundir import policy_label
from evfleet.experiments.runstore import (
    Progress,
    RunOutcome,
    RunStore,
    RunTask,
    SimulateFn,
    claimed_folder,
    run_tasks,
)
from evfleet.io import utc_now_iso, write_bytes, write_json, write_rows

SEARCH_FILE = "search.json"
JOURNAL_FILE = "study.journal"
WINDOW_FLAG = "window"

#: Trials asked for while at most this many in a row are rejected by the scenario, per wanted trial.
_MAX_INFEASIBLE_PER_TRIAL = 20

#: A search point's runs: the scenario once per seed (one item when the search has no seeds), each with its hash.
Variants = list[tuple[Scenario, str]]


def import_optuna() -> Any:
    """Import and return `optuna` (logging quietened), or raise DependencyNotInstalled with the pip command."""
    try:
        import optuna
    except ImportError:
        raise DependencyNotInstalled("optuna", "search") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def packaged_ppo_models() -> list[str]:
    """`ppo:` policy names of the model files shipped in evfleet/rl/models (none when absent)."""
    root = Path(__file__).resolve().parents[1] / "rl" / "models"
    return [f"ppo:{p}" for p in sorted(root.glob("*.zip"))] if root.is_dir() else []


def reference_policies(config: SearchConfig) -> list[str]:
    """The reference policies of a search: as configured, else 80-20 plus any packaged PPO model."""
    if config.references is not None:
        return list(config.references)
    return ["eighty-twenty", *packaged_ppo_models()]


def suggest(trial: Any, config: SearchConfig) -> dict[str, Any]:
    """Ask an Optuna trial for every tuned value; return {param name: value} (window flag included).

    Args:
        trial: an `optuna.Trial`.
        config: the search (its params and window).
    """
    params: dict[str, Any] = {}
    for p in config.params:
        if p.kind == "categorical":
            params[p.path] = trial.suggest_categorical(p.path, list(p.choices))
        elif p.kind == "int":
            assert p.low is not None and p.high is not None
            params[p.path] = trial.suggest_int(p.path, int(p.low), int(p.high), step=int(p.step or 1), log=p.log)
        else:
            assert p.low is not None and p.high is not None
            params[p.path] = trial.suggest_float(p.path, p.low, p.high, step=p.step, log=p.log)
    w = config.window
    if w is not None:
        use = trial.suggest_categorical(WINDOW_FLAG, [False, True]) if w.optional else True
        params[WINDOW_FLAG] = bool(use)
        if use:
            params["policy.window_start_h"] = trial.suggest_float("policy.window_start_h", *w.start_h, step=w.step_h)
            params["policy.window_end_h"] = trial.suggest_float("policy.window_end_h", *w.end_h, step=w.step_h)
    return params


def params_to_overrides(params: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario overrides of a trial's params (the window flag is not a scenario field)."""
    return {k: v for k, v in params.items() if k != WINDOW_FLAG}


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-")[:40] or "ref"


@dataclass(frozen=True)
class SearchResult:
    """A finished search.

    Attributes:
        out_dir: the search directory.
        rows: one dict per trial and reference (the trials table).
        front: the rows of the non-dominated trials.
        references: the rows of the reference policies.
        n_complete, n_failed, n_infeasible: trial counts (references not counted).
        wall_time_s: wall time of this invocation, s.
    """

    out_dir: Path
    rows: tuple[dict[str, Any], ...]
    front: tuple[dict[str, Any], ...]
    references: tuple[dict[str, Any], ...]
    n_complete: int
    n_failed: int
    n_infeasible: int
    wall_time_s: float


def _make_sampler(optuna: Any, config: SearchConfig) -> Any:
    if config.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=config.sampler_seed)
    pop = config.population_size or max(2, min(50, config.trials))
    return optuna.samplers.NSGAIISampler(population_size=pop, seed=config.sampler_seed)


def _objective_values(summary: Mapping[str, Any] | None, config: SearchConfig) -> list[float] | None:
    if summary is None:
        return None
    out = []
    for o in config.objectives:
        v = summary.get(o.key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
            return None
        out.append(float(v))
    return out


def run_search(
    config: SearchConfig,
    out_dir: str | os.PathLike[str],
    *,
    executor: Executor | None = None,
    resume: bool = False,
    data_dir: str | os.PathLike[str] | None = None,
    progress: bool = True,
    simulate: SimulateFn | None = None,
    source_text: str | None = None,
) -> SearchResult:
    """Run a policy search into `out_dir` (see the module doc for what it writes).

    Args:
        config: the search.
        out_dir: the search directory (new or empty unless `resume`).
        executor: where runs execute; None = a local pool on all cores (closed at the end).
        resume: continue the study in `out_dir` up to `config.trials` evaluated trials; runs complete
            on disk are reused by scenario hash.
        data_dir: data root for every run (overrides config.data_dir).
        progress: show the progress bar on stderr.
        simulate: replace the engine (toy objectives in tests); see `sweep.SimulateFn`.
        source_text: the SEARCH.toml text, copied into the directory.

    Raises:
        ConfigError: a tuned path or value the base scenario rejects (before anything runs), an `out_dir`
            that holds something else, or a search space the scenario rejects almost everywhere.
        DependencyNotInstalled: Optuna is missing.
    """
    t_start = time.perf_counter()
    optuna = import_optuna()
    base = config.validate()
    files = {"search.toml": source_text, "base.toml": base.to_toml()}
    with claimed_folder(out_dir, SEARCH_FILE, "search", resume, search_definition(config, base), files) as (out, store):
        study = _open_study(optuna, config, out)
        with given_or_local(executor) as ex:
            known: dict[str, tuple[RunOutcome, Path]] = {}  # scenario hash -> outcome and run dir
            for h, d in store.complete_runs().items():
                known[h] = (store.reuse(d, -1, d.name, h), d)
            ref_runs = _reference_runs(config, base)
            meta = _search_meta(config, base, [name for name, _ in ref_runs], ex)
            write_json(out / SEARCH_FILE, meta, sort_keys=False)
            loop = _SearchLoop(study, config, base, store, ex, known, str(data_dir) if data_dir is not None
                               else config.data_dir, simulate)
            loop.run(ref_runs, progress)
        return _finish(study, config, known, ref_runs, out, meta, time.perf_counter() - t_start)


def _reference_runs(config: SearchConfig, base: Scenario) -> list[tuple[str, Variants]]:
    """Each reference policy on the search's base scenario, once per seed."""
    ref_runs: list[tuple[str, Variants]] = []
    for name in reference_policies(config):
        sc = apply_overrides(base, {"policy.name": name}, f"{config.source}: reference {name!r}")
        ref_runs.append((name, seeded(sc, config.seeds)))
    return ref_runs


def _search_meta(config: SearchConfig, base: Scenario, refs: list[str], ex: Executor) -> dict[str, Any]:
    """The search.json content at the start of a search (`_finish` adds the counts)."""
    return {
        "kind": "search", "name": config.name, "description": config.description,
        "definition": search_definition(config, base), "evfleet_version": __version__,
        "objectives": [{"key": o.key, "direction": o.direction} for o in config.objectives],
        "param_paths": _param_paths(config), "sampler": config.sampler, "sampler_seed": config.sampler_seed,
        "trials": config.trials, "references": refs, "seeds": list(config.seeds), "executor": ex.describe(),
        "started_at": utc_now_iso(), "finished_at": None,
    }


def search_definition(config: SearchConfig, base: Scenario) -> dict[str, Any]:
    """What identifies a search in its folder (the trial budget may grow on `--resume`, nothing else)."""
    return {
        "name": config.name, "base_scenario_hash": base.hash(),
        "objectives": [f"{o.direction} {o.key}" for o in config.objectives], "params": _param_paths(config),
        "sampler": f"{config.sampler} seed {config.sampler_seed}", "seeds": list(config.seeds),
    }


def _param_paths(config: SearchConfig) -> list[str]:
    window = [WINDOW_FLAG, "policy.window_start_h", "policy.window_end_h"] if config.window else []
    return [p.path for p in config.params] + window


def _open_study(optuna: Any, config: SearchConfig, out: Path) -> Any:
    """The Optuna study journalled in `out` (created or continued); trials left running are asked again."""
    directions = [o.direction for o in config.objectives]
    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(out / JOURNAL_FILE))
    )
    try:
        study = optuna.create_study(study_name=config.name, storage=storage, directions=directions,
                                    sampler=_make_sampler(optuna, config), load_if_exists=True)
    except ValueError as exc:
        raise ConfigError(f"{out / JOURNAL_FILE}: cannot continue the stored study: {exc}") from None
    if list(study.directions) != [optuna.study.StudyDirection.MAXIMIZE if d == "maximize" else
                                  optuna.study.StudyDirection.MINIMIZE for d in directions]:
        raise ConfigError(f"{out / JOURNAL_FILE}: the stored study has other objectives than {config.source}")
    state = optuna.trial.TrialState
    if not study.get_trials(deepcopy=False):
        for point in config.initial:
            study.enqueue_trial(dict(point))
    # Trials left running by an interrupted search: fail them and ask for the same point again.
    for t in study.get_trials(deepcopy=False, states=(state.RUNNING,)):
        study.tell(t.number, state=state.FAIL, skip_if_finished=True)
        study.enqueue_trial(t.params, skip_if_exists=False)
    return study


@dataclass
class _SearchLoop:
    """Ask a batch of trials, run them (and the references) on the executor, tell the results; repeat.

    Every trial and reference runs once per seed of the search (`seeded`) and is scored by the mean over them.
    """

    study: Any
    config: SearchConfig
    base: Scenario
    store: RunStore
    executor: Executor
    known: dict[str, tuple[RunOutcome, Path]]
    data_dir: str | None
    simulate: SimulateFn | None
    infeasible_streak: int = 0

    def run(self, ref_runs: Sequence[tuple[str, Variants]], progress: bool) -> None:
        config, state = self.config, self._state
        n_done = sum(t.state == state.COMPLETE or (t.state == state.FAIL and t.user_attrs.get("outcome") == "failed")
                     for t in self.study.get_trials(deepcopy=False))
        ref_done = sum(all(h in self.known for _, h in v) for _, v in ref_runs)
        bar = Progress(config.trials + len(ref_runs), min(n_done, config.trials) + ref_done, config.name, progress)
        batch = config.batch_size or self.executor.n_workers
        try:
            # References first (they share the executor with the first batch of trials).
            pending_refs = [(n, sc, h) for n, v in ref_runs for sc, h in v if h not in self.known]
            while n_done < config.trials or pending_refs:
                asked = self._ask(max(0, min(batch, config.trials - n_done)))
                self._execute(pending_refs, asked, bar)
                pending_refs = []
                self._tell(asked, bar)
                n_done += len(asked)
        finally:
            bar.close()

    @property
    def _state(self) -> Any:
        return import_optuna().trial.TrialState

    def _ask(self, want: int) -> list[tuple[Any, dict[str, Any], Variants]]:
        """`want` trials whose points the scenario accepts (rejected points are told as infeasible)."""
        asked: list[tuple[Any, dict[str, Any], Variants]] = []
        while len(asked) < want:
            t = self.study.ask()
            params = suggest(t, self.config)
            try:
                sc = apply_overrides(self.base, params_to_overrides(params), f"trial {t.number}")
            except ConfigError as exc:
                t.set_user_attr("outcome", "infeasible")
                t.set_user_attr("error", str(exc))
                self.study.tell(t, state=self._state.FAIL)
                self.infeasible_streak += 1
                if self.infeasible_streak > _MAX_INFEASIBLE_PER_TRIAL * max(want, 1):
                    raise ConfigError(
                        f"{self.config.source}: {self.infeasible_streak} sampled points in a row were rejected by "
                        f"the scenario (last: {exc}); narrow the [[param]] ranges so they fit together"
                    ) from None
                continue
            self.infeasible_streak = 0
            asked.append((t, params, seeded(sc, self.config.seeds)))
        return asked

    def _execute(self, pending_refs: Sequence[tuple[str, Scenario, str]],
                 asked: Sequence[tuple[Any, dict[str, Any], Variants]], bar: Progress) -> None:
        """Run the references and the asked trials' seeds not already known (by scenario hash); record each."""
        store, config = self.store, self.config
        tasks: list[RunTask] = []
        planned: set[str] = set()
        for name, sc, h in pending_refs:
            rid = f"ref-{_slug(policy_label(name))}{_seed_tag(sc, config)}-{h[:8]}"
            tasks.append(store.task(-1, rid, sc, h, self.data_dir, self.simulate))
            planned.add(h)
        overrides: dict[str, dict[str, Any]] = {}
        for t, p, variants in asked:
            for sc, h in variants:
                overrides[h] = {**params_to_overrides(p), **({"seed": sc.seed} if config.seeds else {})}
                if h in self.known or h in planned:
                    continue
                rid = f"trial-{t.number:04d}{_seed_tag(sc, config)}-{h[:8]}"
                tasks.append(store.task(t.number, rid, sc, h, self.data_dir, self.simulate))
                planned.add(h)
        by_hash = {task.scenario_hash: task for task in tasks}
        for outcome in run_tasks(tasks, self.executor):
            task = by_hash[outcome.scenario_hash]
            self.known[outcome.scenario_hash] = (outcome, Path(task.run_dir))
            if task.index < 0:
                store.write_record(outcome, {"policy.name": task.scenario.policy.name,
                                             **({"seed": task.scenario.seed} if config.seeds else {})})
                bar.update(outcome)
            else:
                store.write_record(outcome, overrides[outcome.scenario_hash])

    def _tell(self, asked: Sequence[tuple[Any, dict[str, Any], Variants]], bar: Progress) -> None:
        """Tell in trial order, so a seeded sampler gives the same study whatever the completion order."""
        for t, _, variants in asked:
            runs = [self.known[h] for _, h in variants]
            outcome, run_dir = runs[0]
            values = _objective_values(mean_summary([o.summary for o, _ in runs]), self.config)
            t.set_user_attr("run_id", run_dir.name)
            t.set_user_attr("scenario_hash", variants[0][1])
            t.set_user_attr("scenario_hashes", [h for _, h in variants])
            ok = all(o.status == "complete" for o, _ in runs) and values is not None
            if ok:
                self.study.tell(t, values)
            else:
                keys = ", ".join(o.key for o in self.config.objectives)
                err = next((o.error for o, _ in runs if o.error), None)
                t.set_user_attr("outcome", "failed")
                t.set_user_attr("error", err or f"summary lacks a finite value of {keys}")
                self.study.tell(t, state=self._state.FAIL)
            bar.update(RunOutcome(t.number, run_dir.name, variants[0][1], "complete" if ok else "failed"))


def _finish(study: Any, config: SearchConfig, known: Mapping[str, tuple[RunOutcome, Path]],
            ref_runs: Sequence[tuple[str, Variants]], out: Path, meta: dict[str, Any],
            wall_s: float) -> SearchResult:
    """Write the trials and Pareto tables, the plot and the final search.json; return the result."""
    rows = _trial_rows(study, config, known, ref_runs, out)
    front = tuple(r for r in rows if r.get("pareto"))
    references = tuple(r for r in rows if r["role"] == "reference")
    version = {"evfleet_version": __version__}
    write_rows(rows, out / "trials.parquet", out / "trials.csv", version)
    write_rows([*front, *references], out / "pareto.parquet", out / "pareto.csv", version)
    _write_plot(rows, config, out / "pareto.png")
    trial_rows = [r for r in rows if r["role"] == "trial"]
    n_complete = sum(r["status"] == "complete" for r in trial_rows)
    n_failed = sum(r["status"] == "failed" for r in trial_rows)
    n_infeasible = sum(r["status"] == "infeasible" for r in trial_rows)
    meta.update(finished_at=utc_now_iso(), complete=n_complete, failed=n_failed, infeasible=n_infeasible,
                pareto=len(front))
    write_json(out / SEARCH_FILE, meta, sort_keys=False)
    return SearchResult(out, tuple(rows), front, references, n_complete, n_failed, n_infeasible, wall_s)


def seeded(scenario: Scenario, seeds: Sequence[int]) -> Variants:
    """The scenario once per seed (or as it is when `seeds` is empty), each with its hash."""
    variants = [scenario.with_overrides({"seed": s}) for s in seeds] if seeds else [scenario]
    return [(sc, sc.hash()) for sc in variants]


def _seed_tag(scenario: Scenario, config: SearchConfig) -> str:
    return f"-s{scenario.seed}" if config.seeds else ""


def mean_summary(summaries: Sequence[Mapping[str, Any] | None]) -> dict[str, Any] | None:
    """Per key, the mean over runs of the numeric summary values (other values from the first run).

    None if any run has no summary. Used to score a search point over its seeds.

    >>> mean_summary([{"revenue_total": 1.0, "policy": "x"}, {"revenue_total": 3.0, "policy": "x"}])
    {'revenue_total': 2.0, 'policy': 'x'}
    """
    if not summaries or any(s is None for s in summaries):
        return None
    first = dict(summaries[0])  # type: ignore[arg-type]
    if len(summaries) == 1:
        return first
    out: dict[str, Any] = {}
    for k, v in first.items():
        vals = [s.get(k) for s in summaries]  # type: ignore[union-attr]
        numeric = all(isinstance(x, int | float) and not isinstance(x, bool) for x in vals)
        out[k] = float(np.mean([float(x) for x in vals])) if numeric else v  # type: ignore[arg-type]
    return out


def _trial_rows(
    study: Any,
    config: SearchConfig,
    known: Mapping[str, tuple[RunOutcome, Path]],
    refs: Sequence[tuple[str, Variants]],
    out: Path,
) -> list[dict[str, Any]]:
    """The trials table: one row per trial (all states), then one per reference policy."""
    import optuna

    state = optuna.trial.TrialState
    rows: list[dict[str, Any]] = []
    names = [o.key for o in config.objectives]
    param_cols = [p.path for p in config.params] + (
        [WINDOW_FLAG, "policy.window_start_h", "policy.window_end_h"] if config.window else [])
    for t in study.get_trials(deepcopy=False):
        if t.state in (state.RUNNING, state.WAITING):
            continue
        h = t.user_attrs.get("scenario_hash")
        run = known.get(h) if isinstance(h, str) else None
        hs = t.user_attrs.get("scenario_hashes") or ([h] if isinstance(h, str) else [])
        summary = mean_summary([known[x][0].summary if x in known else None for x in hs])
        status = ("complete" if t.state == state.COMPLETE else
                  "infeasible" if t.user_attrs.get("outcome") == "infeasible" else "failed")
        row: dict[str, Any] = {
            "trial": t.number, "role": "trial", "label": f"trial {t.number}",
            "run_id": t.user_attrs.get("run_id"), "status": status, "error": t.user_attrs.get("error"),
            "run_dir": os.path.relpath(run[1], out) if run else None,
        }
        row.update(dict.fromkeys(param_cols))
        row.update({k: v for k, v in t.params.items()})
        values = list(t.values) if t.state == state.COMPLETE and t.values is not None else [math.nan] * len(names)
        row.update(dict(zip(names, values, strict=True)))
        row["pareto"] = False
        if summary:
            row.update({k: v for k, v in summary.items() if k not in row})
        rows.append(row)
    for name, variants in refs:
        run = known.get(variants[0][1])
        o = run[0] if run else None
        summary = mean_summary([known[h][0].summary if h in known else None for _, h in variants])
        vals = _objective_values(summary, config)
        row = {
            "trial": -1, "role": "reference", "label": policy_label(name), "run_id": run[1].name if run else None,
            "status": "complete" if o and summary is not None else "failed", "error": o.error if o else "not run",
            "run_dir": os.path.relpath(run[1], out) if run else None, "policy.name": name,
        }
        row.update(dict(zip(names, vals if vals is not None else [math.nan] * len(names), strict=True)))
        row["pareto"] = False
        if summary:
            row.update({k: v for k, v in summary.items() if k not in row})
        rows.append(row)
    maxi = [o.direction == "maximize" for o in config.objectives]
    trial_idx = [i for i, r in enumerate(rows) if r["role"] == "trial" and r["status"] == "complete"]
    if trial_idx:
        trial_vals = np.array([[float(rows[i][n]) for n in names] for i in trial_idx])
        mask = pareto_mask(trial_vals, maxi)
        for i, m in zip(trial_idx, mask, strict=True):
            rows[i]["pareto"] = bool(m)
        for r in rows:
            if r["role"] == "reference" and r["status"] == "complete":
                r["dominated_by_trials"] = int(dominated_by([float(r[n]) for n in names], trial_vals, maxi).sum())
    return rows


def _write_plot(rows: Sequence[Mapping[str, Any]], config: SearchConfig, path: Path) -> None:
    try:
        from evfleet.experiments.sweep_plots import plot_pareto, png_bytes
    except ImportError:  # pragma: no cover - matplotlib is an optional extra
        return
    names = [o.key for o in config.objectives]
    maxi = [o.direction == "maximize" for o in config.objectives]
    ok = [r for r in rows if r["status"] == "complete"]
    trials = [r for r in ok if r["role"] == "trial"]
    refs = [r for r in ok if r["role"] == "reference"]
    v = np.array([[float(r[n]) for n in names] for r in trials]).reshape(-1, len(names))
    rv = np.array([[float(r[n]) for n in names] for r in refs]).reshape(-1, len(names))
    front = np.array([bool(r["pareto"]) for r in trials], dtype=bool)
    try:
        title = f"{config.name}: {len(trials)} trials, {int(front.sum())} on the Pareto front"
        png = png_bytes(plot_pareto(v, names, maxi, front, rv, [str(r["label"]) for r in refs], title=title))
    except DependencyNotInstalled:
        return
    write_bytes(path, png)


__all__ = [
    "SEARCH_FILE", "SearchResult", "import_optuna", "mean_summary", "packaged_ppo_models", "params_to_overrides",
    "reference_policies", "run_search", "seeded", "suggest",
]
