"""Sweeps: expansion into the exact set of resolved scenarios, validation, executors, fault tolerance, resume."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evfleet.config import Scenario, load_builtin
from evfleet.config.sweep import SweepConfig, apply_overrides, load_sweep, sweep_from_dict
from evfleet.errors import ConfigError
from evfleet.experiments.executor import LocalPoolExecutor, SerialExecutor, given_or_local, make_executor
from evfleet.experiments.pareto import pareto_mask
from evfleet.experiments.runstore import RunTask, clear_context_cache, context_key, execute_run
from evfleet.experiments.sweep import run_sweep
from evfleet.experiments.sweep_report import sweep_report_section, sweep_run_dirs
from evfleet.io import read_rows

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def pool() -> Iterator[LocalPoolExecutor]:
    """A 2-worker pool shared by this module's tests, whose spawned workers can import this module.

    pytest's importlib mode does not put the repository on sys.path, so it is added for the workers.
    """
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(REPO))
        with LocalPoolExecutor(2) as ex:
            yield ex


def _sweep(text: str, tmp_path: Path) -> SweepConfig:
    p = tmp_path / "sweep.toml"
    p.write_text(text, encoding="utf-8")
    return load_sweep(p)


# ------------------------------------------------------------------------------------------ expansion


def test_grid_expands_to_cartesian_product(tmp_path: Path) -> None:
    """A [grid] gives one run per combination, last key fastest, each resolved with exactly its overrides."""
    cfg = _sweep(
        'base = "demo"\n[grid]\n"stations[0].ports" = [2, 4, 6]\n"grid.limit_kw" = [300.0, 400.0]\n', tmp_path
    )
    runs = cfg.expand()
    assert cfg.n_runs == len(runs) == 6
    got = [(r.scenario.stations[0].ports, r.scenario.grid.limit_kw) for r in runs]
    assert got == [(2, 300.0), (2, 400.0), (4, 300.0), (4, 400.0), (6, 300.0), (6, 400.0)]
    base = load_builtin("demo")
    for r in runs:
        assert r.scenario == base.with_overrides(r.overrides)
        assert r.scenario_hash == r.scenario.hash()
        assert r.run_id == f"{r.index:04d}-{r.scenario_hash[:8]}"
    assert len({r.scenario_hash for r in runs}) == 6


def test_zip_runs_and_grid_nest_in_order(tmp_path: Path) -> None:
    """Runs are [[runs]] x [zip] x [grid] in that nesting order, with [overrides] applied to all."""
    cfg = _sweep(
        """
base = "demo"
[overrides]
"clock.horizon_days" = 2.0
[zip]
"policy.name" = ["eighty-twenty", "threshold"]
"policy.low_soc" = [0.2, 0.3]
[grid]
seed = [1, 2]
[[runs]]
"fleet.size" = 10
[[runs]]
"fleet.size" = 20
""",
        tmp_path,
    )
    runs = cfg.expand()
    got = [(r.scenario.fleet.size, r.scenario.policy.name, r.scenario.policy.low_soc, r.scenario.seed) for r in runs]
    expected = [
        (size, name, low, seed)
        for size in (10, 20)
        for name, low in (("eighty-twenty", 0.2), ("threshold", 0.3))
        for seed in (1, 2)
    ]
    assert got == expected
    assert all(r.scenario.clock.horizon_days == 2.0 for r in runs)
    assert runs[0].overrides == {"clock.horizon_days": 2.0, "fleet.size": 10, "policy.name": "eighty-twenty",
                                 "policy.low_soc": 0.2, "seed": 1}


def test_nested_tables_are_dotted_paths(tmp_path: Path) -> None:
    """`[grid.policy] low_soc = [...]` means the path policy.low_soc."""
    cfg = _sweep('base = "demo"\n[grid.policy]\nlow_soc = [0.1, 0.15]\n', tmp_path)
    assert [r.scenario.policy.low_soc for r in cfg.expand()] == [0.1, 0.15]


def test_no_overrides_is_one_run_of_the_base(tmp_path: Path) -> None:
    """A sweep with no grid, zip or runs is the base scenario alone."""
    runs = _sweep('base = "demo"\n', tmp_path).expand()
    assert len(runs) == 1 and runs[0].scenario == load_builtin("demo")


def test_base_file_relative_to_sweep_file(tmp_path: Path) -> None:
    """`base` may name a scenario file next to the sweep file."""
    (tmp_path / "city.toml").write_text(load_builtin("demo").with_overrides({"fleet.size": 7}).to_toml())
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    cwd = os.getcwd()
    try:
        os.chdir(sub)
        runs = _sweep('base = "city.toml"\n[grid]\nseed = [1, 2]\n', tmp_path).expand()
    finally:
        os.chdir(cwd)
    assert [r.scenario.fleet.size for r in runs] == [7, 7]


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('[grid]\n"grid.limt_kw" = [100.0]\n', r"run 0 .*unknown key grid\.limt_kw"),
        ('[grid]\n"stations[5].ports" = [1]\n', r"stations\[5\]\.ports: index 5 out of range"),
        ('[grid]\n"fleet.size" = [10, 0]\n', r"run 1 \{fleet\.size=0\}.*fleet\.size = 0 is out of range"),
        ('[grid]\n"policy.name" = [3]\n', r"policy\.name = 3 must be a string"),
        ('[zip]\nseed = [1, 2]\n"fleet.size" = [5]\n', r"\[zip\] lists must have the same length"),
        ('[grid]\nseed = []\n', r"grid\.seed is an empty list"),
        ('[grid]\nseed = 3\n', r"grid\.seed = 3 must be a list"),
        ('[overrides]\nseed = 1\n[grid]\nseed = [2, 3]\n', r"seed appears in both \[overrides\] and \[grid\]"),
        ('[grid]\nseed = [4, 4]\n', r"runs 0 \{seed=4\} and 1 \{seed=4\} resolve to the same scenario"),
        ('colour = "red"\n', r"unknown key colour"),
        ('[grid]\n"a..b" = [1]\n', r"bad config path"),
    ],
)
def test_invalid_sweeps_name_the_field(tmp_path: Path, body: str, message: str) -> None:
    """A bad path, value, list or section is rejected at expansion, naming the run and the field."""
    with pytest.raises(ConfigError, match=message):
        _sweep('base = "demo"\n' + body, tmp_path).expand()


def test_invalid_run_fails_before_anything_runs(tmp_path: Path) -> None:
    """One invalid run in a sweep stops the whole sweep before any run starts or any file is written."""
    cfg = _sweep('base = "demo"\n[grid]\n"fleet.size" = [5, -1]\n', tmp_path)
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match="fleet.size = -1"):
        run_sweep(cfg, out, executor=SerialExecutor(), simulate=toy_simulate, progress=False)
    assert not out.exists()


def test_overrides_are_validated_together() -> None:
    """Overrides are set together and validated once, so their order cannot make a valid run invalid."""
    s = apply_overrides(load_builtin("demo"), {"policy.low_soc": 0.85, "policy.high_soc": 0.95})
    assert (s.policy.low_soc, s.policy.high_soc) == (0.85, 0.95)
    with pytest.raises(ConfigError, match="policy.high_soc = 0.5 is out of range"):
        apply_overrides(load_builtin("demo"), {"policy.high_soc": 0.5, "policy.low_soc": 0.6})


def test_sweep_from_dict_requires_base() -> None:
    """A sweep without a base scenario is rejected with the key named."""
    with pytest.raises(ConfigError, match="base is required"):
        sweep_from_dict({"grid": {"seed": [1]}})


# ------------------------------------------------------------------------------------------ executors

def double(x: int) -> int:
    """Toy task: twice the input, slowly enough that two workers overlap."""
    time.sleep(0.05)
    return 2 * x


def explode_on_three(x: int) -> int:
    """Toy task that raises for 3."""
    if x == 3:
        raise ValueError("three is not allowed")
    return x


def die_on_two(x: int) -> int:
    """Toy task whose worker process dies (no Python exception) for 2."""
    if x == 2:
        os._exit(13)
    return x


def test_executors_return_every_result_once(pool: LocalPoolExecutor) -> None:
    """Serial and pool executors yield one result per item, tagged with its position, with equal values."""
    items = list(range(12))
    serial = {c.position: c.value for c in SerialExecutor().map_unordered(double, items)}
    assert pool.n_workers == 2
    got = list(pool.map_unordered(double, items))
    assert sorted(c.position for c in got) == items
    assert {c.position: c.value for c in got} == serial == {i: 2 * i for i in items}
    assert all(c.error is None for c in got)


def test_task_exception_is_reported_not_raised(pool: LocalPoolExecutor) -> None:
    """A task that raises yields an error with the traceback; the other tasks complete."""
    for ex in (SerialExecutor(), pool):
        got = {c.position: c for c in ex.map_unordered(explode_on_three, list(range(6)))}
        assert got[3].value is None and "three is not allowed" in (got[3].error or "")
        assert {i: got[i].value for i in range(6) if i != 3} == {0: 0, 1: 1, 2: 2, 4: 4, 5: 5}


def test_dead_worker_is_reported_and_pool_recovers(pool: LocalPoolExecutor) -> None:
    """A worker process that dies fails its task with a clear error; the pool recovers for later tasks."""
    got = {c.position: c for c in pool.map_unordered(die_on_two, list(range(8)))}
    assert sorted(got) == list(range(8))
    assert "worker process died" in (got[2].error or "")
    assert all(c.value == i for i, c in got.items() if c.error is None)
    again = list(pool.map_unordered(double, [1, 2, 3]))
    assert sorted(c.value for c in again if c.value is not None) == [2, 4, 6]


def test_make_executor_choices() -> None:
    """--workers 0 runs in-process; a number gives a local pool of that size."""
    assert isinstance(make_executor(0), SerialExecutor)
    pool = make_executor(3)
    assert isinstance(pool, LocalPoolExecutor) and pool.n_workers == 3
    with pytest.raises(ConfigError, match="workers = -2"):
        LocalPoolExecutor(-2)


def test_given_or_local_closes_only_the_pool_it_made(monkeypatch: pytest.MonkeyPatch) -> None:
    """A given executor comes back as it is, left open; None gives a new local pool that the block closes."""
    closed: list[bool] = []  # the `cancel` of each close
    monkeypatch.setattr(LocalPoolExecutor, "close", lambda self, *, cancel=False: closed.append(cancel))
    given = LocalPoolExecutor(1)
    with given_or_local(given) as ex:
        assert ex is given
    assert closed == []
    with given_or_local(None) as ex:
        assert isinstance(ex, LocalPoolExecutor) and ex is not given and ex.n_workers >= 1
    with pytest.raises(KeyboardInterrupt), given_or_local(None):
        raise KeyboardInterrupt  # an interrupted sweep or search: running tasks are cancelled
    assert closed == [False, True]


# ------------------------------------------------------------------------------------------ sweep driver (toy)


def toy_simulate(scenario: Scenario, run_dir: Path, data_dir: str | None) -> dict[str, Any]:
    """Toy stand-in for the engine: indicators from the scenario, fails when the fleet has 13 vehicles."""
    if scenario.fleet.size == 13:
        raise RuntimeError("unlucky fleet size")
    run_dir.mkdir(parents=True, exist_ok=True)
    summary = {"revenue_total": 10.0 * scenario.fleet.size, "soh_median_end": 1.0 - 0.001 * scenario.seed,
               "grid_peak_kw": 5.0 * scenario.stations[0].ports, "soh_yearly": [{"year": 1, "median": 0.9}]}
    (run_dir / "summary.json").write_text(json.dumps(summary))
    return summary


def test_execute_run_never_raises(tmp_path: Path) -> None:
    """A run that raises comes back as a failed outcome with the error type and message."""
    sc = load_builtin("demo").with_overrides({"fleet.size": 13})
    out = execute_run(RunTask(0, "0000-x", sc, sc.hash(), str(tmp_path / "r"), None, toy_simulate))
    assert out.status == "failed" and out.summary is None
    assert out.error == "RuntimeError: unlucky fleet size" and "Traceback" in (out.traceback or "")


def test_toy_sweep_table_records_and_failures(tmp_path: Path) -> None:
    """A failing run is recorded with its error; the others complete; the table has one row per run."""
    cfg = _sweep('base = "demo"\n[grid]\n"fleet.size" = [12, 13, 14]\nseed = [1, 2]\n', tmp_path)
    res = run_sweep(cfg, tmp_path / "out", executor=SerialExecutor(), simulate=toy_simulate, progress=False)
    assert (res.n_complete, res.n_failed, res.n_missing) == (4, 2, 0)
    rows = read_rows(tmp_path / "out" / "sweep.parquet")
    assert [r["index"] for r in rows] == list(range(6))
    by_size = {(r["fleet.size"], r["seed"]): r for r in rows}
    assert by_size[(13, 1)]["status"] == "failed" and by_size[(13, 1)]["error"] == "RuntimeError: unlucky fleet size"
    assert by_size[(14, 2)]["status"] == "complete" and by_size[(14, 2)]["revenue_total"] == 140.0
    assert json.loads(by_size[(14, 2)]["soh_yearly"]) == [{"year": 1, "median": 0.9}]
    csv_lines = (tmp_path / "out" / "sweep.csv").read_text().splitlines()
    assert len(csv_lines) == 7 and csv_lines[0].startswith('"index","run_id","status","error"')
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["failed"] == 2
    rec = json.loads((tmp_path / "out" / "records" / f"{res.runs[2].run_id}.json").read_text())
    assert rec["status"] == "failed" and rec["overrides"] == {"fleet.size": 13, "seed": 1}
    assert not list((tmp_path / "out").rglob("*.tmp"))


def test_out_dir_holding_a_sweep_needs_resume(tmp_path: Path) -> None:
    """Running a sweep into a directory that already holds one is refused unless resuming."""
    cfg = _sweep('base = "demo"\n[grid]\nseed = [1]\n', tmp_path)
    run_sweep(cfg, tmp_path / "out", executor=SerialExecutor(), simulate=toy_simulate, progress=False)
    with pytest.raises(ConfigError, match="already holds a sweep; pass --resume"):
        run_sweep(cfg, tmp_path / "out", executor=SerialExecutor(), simulate=toy_simulate, progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("x")
    with pytest.raises(ConfigError, match="is not empty"):
        run_sweep(cfg, tmp_path / "other", executor=SerialExecutor(), simulate=toy_simulate, progress=False)


# ------------------------------------------------------------------------------------------ Pareto + report


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*(st.integers(0, 6) for _ in range(3))), min_size=1, max_size=25),
       st.tuples(st.booleans(), st.booleans(), st.booleans()))
def test_pareto_mask_is_exactly_the_non_dominated_set(points: list[tuple[int, int, int]],
                                                      maximize: tuple[bool, bool, bool]) -> None:
    """No front member is dominated by any point, and every other point is dominated by some point."""
    v = np.array(points, dtype=float)
    mask = pareto_mask(v, maximize)
    sign = np.where(maximize, 1.0, -1.0)
    g = v * sign

    def dominates(a: np.ndarray, b: np.ndarray) -> bool:
        return bool(np.all(a >= b) and np.any(a > b))

    for i in range(len(v)):
        dominated = any(dominates(g[j], g[i]) for j in range(len(v)))
        assert mask[i] == (not dominated)
    assert mask.any()


def test_pareto_mask_ignores_nan() -> None:
    """A point with a missing indicator is never on the front and dominates nothing."""
    assert pareto_mask([[1.0, np.nan], [0.5, 0.5]], [True, True]).tolist() == [False, True]


def test_report_section_has_table_and_plot(tmp_path: Path) -> None:
    """The report fragment lists every run with its status and embeds the Pareto plot as a PNG."""
    cfg = _sweep('base = "demo"\n[grid]\n"fleet.size" = [12, 13, 14]\n', tmp_path)
    run_sweep(cfg, tmp_path / "out", executor=SerialExecutor(), simulate=toy_simulate, progress=False)
    frag = sweep_report_section(tmp_path / "out")
    assert frag.startswith('<section id="sweep">') and frag.endswith("</section>")
    assert frag.count("<tr>") == 1 + 3
    assert "RuntimeError: unlucky fleet size" in frag and "data:image/png;base64," in frag
    assert "<th>fleet.size</th>" in frag


# ------------------------------------------------------------------------------------------ sweeps on the engine

#: A one-day demo city with a small fleet: the cheapest real run (well under a second).
_TINY = '''
base = "demo"
[overrides]
"clock.horizon_days" = 1.0
"fleet.size" = 10
"output.vehicle_daily" = false
'''


def _no_timing(summary: dict[str, Any] | None) -> dict[str, Any]:
    return {k: v for k, v in (summary or {}).items() if k != "wall_time_s"}


def test_context_key_follows_what_prepare_loads() -> None:
    """Runs share a context unless demand source, synthetic seed or traffic differ; replay settings do not count."""
    base = load_builtin("demo")
    key = context_key(base)
    assert context_key(base.with_overrides({"stations[0].ports": 2, "fleet.size": 5, "policy.name": "threshold",
                                            "demand.share": 0.5, "grid.limit_kw": 100.0})) == key
    assert context_key(base.with_overrides({"seed": 1})) != key
    assert context_key(base.with_overrides({"traffic.min_trips_per_pair": 5})) != key
    assert context_key(base.with_overrides({"demand.synthetic.trips_per_day": 900.0})) != key
    nyc = apply_overrides(base, {"demand.source": "file", "demand.city": "nyc", "demand.path": "trips.parquet"})
    assert context_key(nyc) == context_key(nyc.with_overrides({"seed": 9}))
    assert context_key(nyc, "/data/a") != context_key(nyc, "/data/b")


def test_worker_reuses_the_loaded_context(tmp_path: Path) -> None:
    """Within one worker, runs that differ only in stations reuse the prepared demand and travel model."""
    clear_context_cache()
    cfg = _sweep(_TINY + '[grid]\nseed = [5, 6]\n"stations[0].ports" = [2, 3, 4]\n', tmp_path)
    res = run_sweep(cfg, tmp_path / "out", executor=SerialExecutor(), progress=False)
    assert res.n_complete == 6
    reused = {(o.index // 3, o.context_reused) for o in res.outcomes.values()}
    assert [res.outcomes[i].context_reused for i in range(6)] == [False, True, True, False, True, True], reused
    assert all(res.outcomes[i].prepare_s == 0.0 for i in (1, 2, 4, 5))


def test_crashing_run_is_recorded_and_resume_reruns_only_missing_or_failed(tmp_path: Path) -> None:
    """A run failing at run time is recorded and the others complete; --resume reruns only failed or missing runs."""
    text = _TINY + '[grid]\n"policy.name" = ["eighty-twenty", "no-such-policy", "threshold"]\nseed = [1, 2]\n'
    cfg = _sweep(text, tmp_path)
    out = tmp_path / "out"
    first = run_sweep(cfg, out, executor=SerialExecutor(), progress=False)
    assert (first.n_complete, first.n_failed) == (4, 2)
    failed = sorted(o.index for o in first.outcomes.values() if o.status == "failed")
    assert failed == [2, 3]
    assert "policy.name = 'no-such-policy' is unknown" in (first.outcomes[2].error or "")
    rows = {r["index"]: r for r in read_rows(out / "sweep.parquet")}
    assert rows[2]["status"] == "failed" and "no-such-policy" in rows[2]["error"]
    assert rows[0]["status"] == "complete" and rows[0]["revenue_total"] == first.outcomes[0].summary["revenue_total"]
    # Interrupt-like damage: one finished run loses its summary.json (written last, so "not finished").
    (out / "runs" / first.runs[5].run_id / "summary.json").unlink()
    second = run_sweep(cfg, out, executor=SerialExecutor(), progress=False, resume=True)
    executed = sorted(o.index for o in second.outcomes.values() if not o.reused)
    assert executed == [2, 3, 5] and second.executed == 3
    assert (second.n_complete, second.n_failed) == (4, 2)
    assert _no_timing(second.outcomes[5].summary) == _no_timing(first.outcomes[5].summary)
    assert _no_timing(second.outcomes[0].summary) == _no_timing(first.outcomes[0].summary)
    # A sweep extended by one value runs only the new runs.
    cfg3 = _sweep(text.replace("seed = [1, 2]", "seed = [1, 2, 3]"), tmp_path)
    third = run_sweep(cfg3, out, executor=SerialExecutor(), progress=False, resume=True)
    ran = sorted((third.runs[o.index].scenario.policy.name, third.runs[o.index].scenario.seed)
                 for o in third.outcomes.values() if not o.reused)
    assert ran == [("eighty-twenty", 3), ("no-such-policy", 1), ("no-such-policy", 2), ("no-such-policy", 3),
                   ("threshold", 3)]


def test_pool_results_equal_serial_results(tmp_path: Path, pool: LocalPoolExecutor) -> None:
    """The same sweep on a 2-worker pool and in-process gives equal summaries, run by run."""
    cfg = _sweep(_TINY + '[grid]\nseed = [3, 4]\n"stations[0].ports" = [2, 4]\n', tmp_path)
    serial = run_sweep(cfg, tmp_path / "a", executor=SerialExecutor(), progress=False)
    pooled = run_sweep(cfg, tmp_path / "b", executor=pool, progress=False)
    assert pooled.n_complete == 4
    assert {i: _no_timing(o.summary) for i, o in pooled.outcomes.items()} == \
        {i: _no_timing(o.summary) for i, o in serial.outcomes.items()}
    assert len({o.worker for o in pooled.outcomes.values()}) <= 2
    dirs = sweep_run_dirs(tmp_path / "b")
    assert [d.name for d in dirs] == [r.run_id for r in pooled.runs]
    assert set(sweep_run_dirs(tmp_path / "b", front_only=True)) <= set(dirs)


def test_cli_sweep_reports_failures_and_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet sweep` exits 1 naming the failed run and the resume command; --resume keeps complete runs."""
    from evfleet.cli import main

    p = tmp_path / "sweep.toml"
    p.write_text(_TINY + '[grid]\n"policy.name" = ["eighty-twenty", "no-such-policy"]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out), "--workers", "0", "--quiet"]) == 1
    cap = capsys.readouterr()
    assert "2 runs, 1 complete, 1 failed" in cap.out
    assert "failed 0001-" in cap.err and "--resume" in cap.err
    assert main(["sweep", str(p), "--out", str(out), "--workers", "0", "--quiet"]) == 1
    assert "already holds a sweep" in capsys.readouterr().err
    assert main(["sweep", str(p), "--out", str(out), "--workers", "0", "--quiet", "--resume"]) == 1
    assert "1 complete (1 reused), 1 failed" in capsys.readouterr().out
    assert main(["sweep", str(p), "--out", str(out), "--dry-run"]) == 0
    assert capsys.readouterr().out.count("policy.name=") == 2


def test_cli_sweep_set_changes_common_overrides(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet sweep --set` adds or replaces a common override of every run and refuses a varied path."""
    from evfleet.cli import main

    p = tmp_path / "sweep.toml"
    p.write_text(_TINY + '[grid]\n"policy.low_soc" = [0.2, 0.3]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out), "--dry-run", "--set", "clock.horizon_days=0.5",
                 "--set", "grid.limit_kw=300"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("clock.horizon_days=0.5") == 2 and printed.count("grid.limit_kw=300") == 2
    assert "horizon_days=1.0" not in printed
    assert main(["sweep", str(p), "--out", str(out), "--dry-run", "--set", "policy.low_soc=0.5"]) != 0
    assert "--set policy.low_soc: " in capsys.readouterr().err
