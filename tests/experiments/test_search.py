"""Policy search: known optima of toy objectives, a non-dominated front, infeasible points, resume, config errors."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from evfleet.config import Scenario
from evfleet.config.sweep import ObjectiveSpec, ParamSpec, SearchConfig, WindowSpec, load_search
from evfleet.errors import ConfigError, DependencyNotInstalled
from evfleet.experiments.executor import LocalPoolExecutor, SerialExecutor
from evfleet.experiments.search import import_optuna, run_search
from evfleet.experiments.sweep_report import sweep_report_section
from evfleet.io import read_rows

pytest.importorskip("optuna")

REPO = Path(__file__).resolve().parents[2]
THRESHOLD = (("policy.name", "threshold"),)
LOW = ParamSpec(path="policy.low_soc", low=0.0, high=0.5)
RATE = ParamSpec(path="policy.rate_kw", low=10.0, high=100.0)


def toy_three(scenario: Scenario, run_dir: Path, data_dir: str | None) -> dict[str, Any]:
    """Toy indicators: revenue peaks at low_soc = 0.2 and grows with rate; SoH and peak power prefer low rate."""
    x = scenario.policy.low_soc
    r = scenario.policy.rate_kw if scenario.policy.rate_kw is not None else 50.0
    return {"revenue_total": r - 100.0 * (x - 0.2) ** 2, "soh_median_end": 1.0 - 0.001 * r, "grid_peak_kw": r}


def toy_bowl(scenario: Scenario, run_dir: Path, data_dir: str | None) -> dict[str, Any]:
    """Toy single objective with its maximum 0 at low_soc = 0.3, rate_kw = 40."""
    x = scenario.policy.low_soc
    r = scenario.policy.rate_kw or 0.0
    return {"revenue_total": -((x - 0.3) ** 2) - ((r - 40.0) / 100.0) ** 2}


def toy_window(scenario: Scenario, run_dir: Path, data_dir: str | None) -> dict[str, Any]:
    """Toy objective rewarding a charging window that starts at 2 h (and penalising no window)."""
    start = scenario.policy.window_start_h
    return {"revenue_total": -10.0 if start is None else -abs(start - 2.0)}


def _trials(res: Any) -> list[dict[str, Any]]:
    return [r for r in res.rows if r["role"] == "trial" and r["status"] == "complete"]


def test_three_indicator_search_finds_optimum_and_front_is_non_dominated(tmp_path: Path) -> None:
    """On a toy with known optimum (low_soc 0.2, rate 100) the best trial is near it, and the front is exact."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW, RATE), trials=40, sampler="tpe",
                       references=("eighty-twenty",))
    res = run_search(cfg, tmp_path / "s", executor=SerialExecutor(), simulate=toy_three, progress=False)
    assert res.n_complete == 40 and res.n_failed == 0
    trials = _trials(res)
    best = max(trials, key=lambda r: r["revenue_total"])
    assert best["revenue_total"] > 95.0
    assert abs(best["policy.low_soc"] - 0.2) < 0.1 and best["policy.rate_kw"] > 95.0
    names = ["revenue_total", "soh_median_end", "grid_peak_kw"]
    g = np.array([[r[n] for n in names] for r in trials]) * np.array([1.0, 1.0, -1.0])
    on_front = np.array([r["pareto"] for r in trials])

    def dominated(i: int) -> bool:
        return bool(np.any(np.all(g >= g[i], axis=1) & np.any(g > g[i], axis=1)))

    assert on_front.any()
    assert all(on_front[i] == (not dominated(i)) for i in range(len(trials)))
    assert best["pareto"]
    ref = res.references[0]
    assert ref["label"] == "80-20" and ref["status"] == "complete"
    assert ref["revenue_total"] == pytest.approx(50.0 - 100.0 * (0.2 - 0.2) ** 2)
    out = tmp_path / "s"
    front_rows = read_rows(out / "pareto.parquet")
    assert [r["role"] for r in front_rows].count("reference") == 1
    assert sum(r["role"] == "trial" for r in front_rows) == int(on_front.sum())
    assert (out / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len((out / "trials.csv").read_text().splitlines()) == 1 + 40 + 1


def test_single_objective_search_finds_the_maximum(tmp_path: Path) -> None:
    """With one objective the search converges near the toy's known maximum (0.3, 40 kW)."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW, RATE), trials=40, sampler="tpe",
                       objectives=(ObjectiveSpec(key="revenue_total", direction="maximize"),), references=())
    res = run_search(cfg, tmp_path / "s", executor=SerialExecutor(), simulate=toy_bowl, progress=False)
    best = max(_trials(res), key=lambda r: r["revenue_total"])
    assert abs(best["policy.low_soc"] - 0.3) < 0.06 and abs(best["policy.rate_kw"] - 40.0) < 12.0
    assert [r["pareto"] for r in _trials(res)].count(True) == 1


def test_window_is_tuned(tmp_path: Path) -> None:
    """The optional charging window is sampled (with and without) and the best start is the toy's 2 h."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, window=WindowSpec(start_h=(0.0, 12.0), end_h=(12.0, 24.0)),
                       trials=30, sampler="tpe", references=(),
                       objectives=(ObjectiveSpec(key="revenue_total", direction="maximize"),))
    res = run_search(cfg, tmp_path / "s", executor=SerialExecutor(), simulate=toy_window, progress=False)
    trials = _trials(res)
    assert {r["window"] for r in trials} == {False, True}
    best = max(trials, key=lambda r: r["revenue_total"])
    assert best["window"] and best["policy.window_start_h"] == 2.0


def test_infeasible_points_do_not_count(tmp_path: Path) -> None:
    """Points the scenario rejects (low_soc above high_soc) are recorded as infeasible and replaced."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, params=(
        ParamSpec(path="policy.low_soc", low=0.3, high=0.7), ParamSpec(path="policy.high_soc", low=0.4, high=0.8)),
        trials=12, sampler="nsga2", references=(),
        objectives=(ObjectiveSpec(key="revenue_total", direction="maximize"),))
    res = run_search(cfg, tmp_path / "s", executor=SerialExecutor(), simulate=toy_bowl, progress=False)
    assert res.n_complete == 12 and res.n_infeasible > 0
    bad = [r for r in res.rows if r["status"] == "infeasible"]
    assert all("policy.high_soc" in r["error"] and r["policy.low_soc"] > r["policy.high_soc"] for r in bad)


def test_resume_continues_the_study(tmp_path: Path) -> None:
    """A resumed search keeps the earlier trials and adds trials up to the new budget."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW, RATE), trials=6, sampler="nsga2",
                       population_size=4, references=())
    first = run_search(cfg, tmp_path / "s", executor=SerialExecutor(), simulate=toy_three, progress=False)
    more = SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW, RATE), trials=10, sampler="nsga2",
                        population_size=4, references=())
    with pytest.raises(ConfigError, match="already holds a search"):
        run_search(more, tmp_path / "s", executor=SerialExecutor(), simulate=toy_three, progress=False)
    second = run_search(more, tmp_path / "s", executor=SerialExecutor(), simulate=toy_three, progress=False,
                        resume=True)
    assert second.n_complete == 10
    keep = {r["trial"]: r["policy.low_soc"] for r in _trials(first)}
    assert {r["trial"]: r["policy.low_soc"] for r in _trials(second) if r["trial"] in keep} == keep


@pytest.fixture(scope="module")
def pool() -> Iterator[LocalPoolExecutor]:
    """A 2-worker pool whose spawned workers can import this module (for the toy objective)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(REPO))
        with LocalPoolExecutor(2) as ex:
            yield ex


def test_pool_and_serial_give_the_same_study(tmp_path: Path, pool: LocalPoolExecutor) -> None:
    """Trials run in batches on a 2-worker pool give the same seeded study as running them serially."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW, RATE), trials=8, sampler="nsga2",
                       population_size=4, batch_size=2, references=("eighty-twenty",))
    a = run_search(cfg, tmp_path / "a", executor=SerialExecutor(), simulate=toy_three, progress=False)
    b = run_search(cfg, tmp_path / "b", executor=pool, simulate=toy_three, progress=False)
    keys = ("trial", "policy.low_soc", "policy.rate_kw", "revenue_total", "pareto")
    assert [[r[k] for k in keys] for r in _trials(a)] == [[r[k] for k in keys] for r in _trials(b)]
    assert a.references[0]["revenue_total"] == b.references[0]["revenue_total"]
    frag = sweep_report_section(tmp_path / "b")
    assert frag.startswith('<section id="search">') and "80-20" in frag and "data:image/png" in frag


def test_search_file_errors_name_the_field(tmp_path: Path) -> None:
    """SEARCH.toml mistakes are rejected before anything runs, naming the parameter or key."""
    p = tmp_path / "search.toml"
    p.write_text('base = "demo"\n[[param]]\npath = "policy.low_socc"\nlow = 0.1\nhigh = 0.3\n')
    with pytest.raises(ConfigError, match="unknown key policy.low_socc"):
        load_search(p).validate()
    p.write_text('base = "demo"\n[[param]]\npath = "policy.low_soc"\nlow = 0.4\nhigh = 0.3\n')
    with pytest.raises(ConfigError, match=r"policy.low_soc.high = 0.3 is out of range"):
        load_search(p)
    p.write_text('base = "demo"\n[[param]]\npath = "policy.low_soc"\nlow = 0.1\nhigh = 0.3\n'
                 '[[objective]]\nkey = "happiness"\ndirection = "maximize"\n')
    with pytest.raises(ConfigError, match="objective key = 'happiness' is not a numeric summary key"):
        load_search(p)
    p.write_text('base = "demo"\n')
    with pytest.raises(ConfigError, match="nothing to tune"):
        load_search(p)
    p.write_text('base = "demo"\nsampler = "grid"\n[[param]]\npath = "seed"\nkind = "int"\nlow = 0\nhigh = 9\n')
    with pytest.raises(ConfigError, match="sampler = 'grid' is not allowed"):
        load_search(p)


def test_search_file_round_trip(tmp_path: Path) -> None:
    """A SEARCH.toml with params, a window and objectives loads into the matching typed config."""
    p = tmp_path / "search.toml"
    p.write_text("""
name = "tune"
base = "demo"
trials = 5
sampler = "tpe"
references = ["eighty-twenty"]
[overrides]
"policy.name" = "threshold"
[[param]]
path = "policy.rate_kw"
low = 10.0
high = 50.0
log = true
[window]
start_h = [0.0, 6.0]
end_h = [6.0, 12.0]
optional = false
[[objective]]
key = "grid_peak_kw"
direction = "minimize"
""")
    cfg = load_search(p)
    assert cfg.name == "tune" and cfg.trials == 5 and cfg.sampler == "tpe"
    assert cfg.params == (ParamSpec(path="policy.rate_kw", low=10.0, high=50.0, log=True),)
    assert cfg.window == WindowSpec(start_h=(0.0, 6.0), end_h=(6.0, 12.0), optional=False)
    assert cfg.objectives == (ObjectiveSpec(key="grid_peak_kw", direction="minimize"),)
    assert cfg.validate().policy.name == "threshold"


def test_missing_optuna_gives_the_install_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without Optuna the search says exactly which pip command installs it."""
    monkeypatch.setitem(sys.modules, "optuna", None)
    with pytest.raises(DependencyNotInstalled, match=r'pip install "evfleet\[search\]"'):
        import_optuna()


def toy_seeded(scenario: Scenario, run_dir: Path, data_dir: str | None) -> dict[str, Any]:
    """Toy indicator that depends on the seed only: revenue = seed."""
    return {"revenue_total": float(scenario.seed)}


def test_seeds_score_each_point_by_the_mean_over_its_seeds(tmp_path: Path) -> None:
    """With seeds = (1, 2, 6), each trial and reference runs three times and scores the mean (3.0)."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW,), trials=2, sampler="tpe",
                       references=("eighty-twenty",), seeds=(1, 2, 6),
                       objectives=(ObjectiveSpec(key="revenue_total", direction="maximize"),))
    res = run_search(cfg, tmp_path / "s", executor=SerialExecutor(), simulate=toy_seeded, progress=False)
    assert res.n_complete == 2
    assert [r["revenue_total"] for r in res.rows] == [3.0, 3.0, 3.0]


def test_seeds_must_not_also_be_tuned() -> None:
    """A search that lists seeds and also fixes `seed` is refused, naming both."""
    with pytest.raises(ConfigError, match="seed is both"):
        SearchConfig(base="demo", overrides=(("seed", 3),), params=(LOW,), seeds=(0, 1))


def test_initial_points_are_evaluated_first(tmp_path: Path) -> None:
    """[[initial]] points are the first trials, with exactly their values."""
    cfg = SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW,), trials=3, sampler="tpe",
                       references=(), initial=((("policy.low_soc", 0.123),), (("policy.low_soc", 0.321),)),
                       objectives=(ObjectiveSpec(key="revenue_total", direction="maximize"),))
    res = run_search(cfg, tmp_path / "s", executor=SerialExecutor(), simulate=toy_bowl, progress=False)
    lows = [r["policy.low_soc"] for r in sorted(_trials(res), key=lambda r: r["trial"])]
    assert lows[:2] == [0.123, 0.321] and len(lows) == 3


def test_resume_with_other_seeds_is_refused(tmp_path: Path) -> None:
    """The seeds are part of a search's identity: resuming with others would mix their means, so it is refused."""
    def cfg(seeds: tuple[int, ...]) -> SearchConfig:
        return SearchConfig(base="demo", overrides=THRESHOLD, params=(LOW,), trials=1, sampler="tpe",
                            references=(), seeds=seeds,
                            objectives=(ObjectiveSpec(key="revenue_total", direction="maximize"),))

    run_search(cfg((1, 2)), tmp_path / "s", executor=SerialExecutor(), simulate=toy_seeded, progress=False)
    with pytest.raises(ConfigError, match="seeds"):
        run_search(cfg((1, 3)), tmp_path / "s", executor=SerialExecutor(), simulate=toy_seeded, progress=False,
                   resume=True)
    again = run_search(cfg((1, 2)), tmp_path / "s", executor=SerialExecutor(), simulate=toy_seeded, progress=False,
                       resume=True)
    assert again.n_complete == 1 and len(list((tmp_path / "s" / "records").glob("*.json"))) == 2
