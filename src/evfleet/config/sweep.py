"""Typed SWEEP.toml and SEARCH.toml: a base scenario plus overrides, expanded into validated runs.

A sweep file names a base scenario and the overrides that make its runs, each addressed by the dotted
path of a scenario field (`stations[0].ports`, `grid.limit_kw`, `policy.name`, `seed`)::

    name = "ports-and-limit"
    base = "demo"                       # built-in name, or a scenario file relative to this file

    [overrides]                         # applied to every run
    "clock.horizon_days" = 2.0

    [grid]                              # cartesian product: 3 x 2 = 6 combinations
    "stations[0].ports" = [2, 4, 6]
    "grid.limit_kw" = [300.0, 400.0]

    [zip]                               # lists of one length, taken element by element
    "policy.name" = ["eighty-twenty", "threshold"]
    "policy.low_soc" = [0.2, 0.3]

    [[runs]]                            # explicit override sets (optional)
    "fleet.size" = 20

The runs are every combination of one `[[runs]]` entry (or none), one `[zip]` position and one
`[grid]` point, in that nesting order (the last `[grid]` key varies fastest). A path may appear in only
one of `[overrides]`, `[grid]`, `[zip]` and `[[runs]]`. Nested tables are read as dotted paths too
(`[grid.policy] low_soc = [...]` is `"policy.low_soc"`). Every run is resolved and validated when the
sweep is expanded, so a bad path or value fails, naming the run and the field, before anything runs.

A search file names a base scenario, fixed overrides, the parameters to tune and the objectives; see
`SearchConfig`.
"""

from __future__ import annotations

import itertools
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Literal

from evfleet.config.base import check_range, from_dict, set_path, split_path, to_dict
from evfleet.config.scenario import Scenario, load_scenario, scenario_from_dict
from evfleet.errors import ConfigError
from evfleet.io import SUMMARY_KEYS, read_text

#: Upper bound on the number of runs one sweep may expand to (a typo in a grid should not make 10^9 runs).
MAX_RUNS = 100_000

#: Cost and profit keys of summary.json, present when the scenario has an [economics] section.
ECONOMICS_SUMMARY_KEYS = (
    "energy_cost", "export_credit", "demand_charges", "fixed_fees", "electricity_cost", "battery_cost",
    "vehicle_day_costs", "operating_cost", "profit", "npv",
)

#: Numeric keys of a run's summary.json (docs/run-directory.md) that a search may optimise.
SUMMARY_NUMERIC_KEYS = (
    *(k for k, t in SUMMARY_KEYS.items() if t in ("int", "float")),
    *ECONOMICS_SUMMARY_KEYS,
)

Overrides = dict[str, Any]


def apply_overrides(scenario: Scenario, overrides: Mapping[str, Any], where: str = "") -> Scenario:
    """Return `scenario` with every dotted-path override set at once, then validated once.

    Unlike applying `replace_path` one path at a time, intermediate states are never validated, so
    `{"policy.low_soc": 0.85, "policy.high_soc": 0.95}` works on a base whose high_soc is 0.8.

    Args:
        scenario: the base scenario.
        overrides: dotted path -> new value (TOML-like data: numbers, strings, bools, lists, tables).
        where: prefix of error messages (e.g. "sweep.toml: run 3").

    Raises:
        ConfigError: a path that does not exist or a value the field rejects, with the field named.

    >>> from evfleet.config import load_builtin
    >>> s = apply_overrides(load_builtin("demo"), {"policy.low_soc": 0.85, "policy.high_soc": 0.95})
    >>> (s.policy.low_soc, s.policy.high_soc)
    (0.85, 0.95)
    """
    data = to_dict(scenario)
    for path, value in overrides.items():
        try:
            set_path(data, path, value)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}" if where else str(exc)) from None
    if not where:
        return from_dict(Scenario, data)
    return scenario_from_dict(data, where)


def flatten_table(table: Mapping[str, Any], *, section: str, lists: bool, prefix: str = "") -> Overrides:
    """Turn a TOML table into {dotted path: value}; nested tables become dotted paths.

    Args:
        table: the parsed TOML table.
        section: its name, for error messages.
        lists: True when every leaf must be a non-empty list of values (`[grid]`, `[zip]`).
        prefix: path prefix of this table.

    >>> flatten_table({"policy": {"low_soc": [0.1, 0.2]}, "seed": [1]}, section="grid", lists=True)
    {'policy.low_soc': [0.1, 0.2], 'seed': [1]}
    """
    out: Overrides = {}
    for key, value in table.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            out.update(flatten_table(value, section=section, lists=lists, prefix=path))
            continue
        if lists:
            if not isinstance(value, list):
                raise ConfigError(f"{section}.{_quote(path)} = {value!r} must be a list of values")
            if not value:
                raise ConfigError(f"{section}.{_quote(path)} is an empty list: give at least one value")
        out[path] = value
    return out


def _quote(path: str) -> str:
    return path if path.replace("_", "").isalnum() else f'"{path}"'


def _check_keys(data: Mapping[str, Any], allowed: Sequence[str], source: str) -> None:
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ConfigError(f"{source}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                          f"allowed keys: {', '.join(sorted(allowed))}")


def _opt_str(data: Mapping[str, Any], key: str, source: str, default: str | None = None) -> str | None:
    v = data.get(key, default)
    if v is not None and not isinstance(v, str):
        raise ConfigError(f"{source}: {key} = {v!r} must be a string")
    return v


def _table(data: Mapping[str, Any], key: str, source: str) -> dict[str, Any]:
    v = data.get(key, {})
    if not isinstance(v, dict):
        raise ConfigError(f"{source}: {key} must be a table, got {v!r}")
    return v


def _read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: file not found")
    try:
        return tomllib.loads(read_text(p))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}") from None


def _load_base(base: str, base_dir: str | None) -> Scenario:
    if base_dir is not None:
        cand = Path(base_dir) / base
        if cand.is_file():
            return load_scenario(cand)
    return load_scenario(base)


@dataclass(frozen=True, kw_only=True)
class SweepRun:
    """One expanded run of a sweep.

    Attributes:
        index: position in the sweep (0-based, expansion order).
        overrides: every override applied to the base for this run (common ones included), by dotted path.
        scenario: the resolved, validated scenario.
        scenario_hash: `scenario.hash()`.
        run_id: directory name of the run inside the sweep: zero-padded index + short hash.
    """

    index: int
    overrides: Overrides
    scenario: Scenario
    scenario_hash: str
    run_id: str


def run_id_for(index: int, scenario_hash: str, n_runs: int) -> str:
    """Directory name of run `index` of `n_runs`: zero-padded index, a dash and 8 hash digits.

    >>> run_id_for(3, "ab" * 32, 12)
    '0003-abababab'
    """
    width = max(4, len(str(max(n_runs - 1, 0))))
    return f"{index:0{width}d}-{scenario_hash[:8]}"


@dataclass(frozen=True, kw_only=True)
class StudyFields:
    """The fields a SWEEP.toml and a SEARCH.toml share (read by `_common_fields`).

    Attributes:
        name: sweep or search label used in outputs.
        description: free text.
        base: built-in scenario name or scenario file (relative to `base_dir` when found there).
        base_dir: folder of the sweep or search file; None when built in code.
        data_dir: data root passed to every run (overrides the scenario's); None = the usual lookup.
        overrides: (path, value) applied to every run.
    """

    name: str
    description: str = ""
    base: str
    base_dir: str | None = None
    data_dir: str | None = None
    overrides: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True, kw_only=True)
class SweepConfig(StudyFields):
    """A SWEEP.toml: the base scenario and the override sets that make the runs (see the module doc).

    Attributes:
        name, description, base, base_dir, data_dir, overrides: see `StudyFields`.
        grid: (path, values) crossed as a cartesian product.
        zip: (path, values) of equal length, taken position by position.
        runs: explicit override sets, each a tuple of (path, value).
        source: where the config came from, for error messages.
    """

    name: str = "sweep"
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    zip: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    runs: tuple[tuple[tuple[str, Any], ...], ...] = ()
    source: str = "<sweep>"

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError(f"{self.source}: name must not be empty")
        seen: dict[str, str] = {}

        def claim(path: str, section: str) -> None:
            split_path(path)
            if path in seen and seen[path] != section:
                raise ConfigError(
                    f"{self.source}: {_quote(path)} appears in both [{seen[path]}] and [{section}]; "
                    "a path may be set in only one section"
                )
            seen[path] = section

        for p, _ in self.overrides:
            claim(p, "overrides")
        for p, values in self.grid:
            claim(p, "grid")
            if not values:
                raise ConfigError(f"{self.source}: grid.{_quote(p)} is an empty list: give at least one value")
        lengths = {p: len(v) for p, v in self.zip}
        for p, _ in self.zip:
            claim(p, "zip")
        if len(set(lengths.values())) > 1:
            desc = ", ".join(f"{_quote(p)} has {n}" for p, n in lengths.items())
            raise ConfigError(f"{self.source}: [zip] lists must have the same length: {desc}")
        for r in self.runs:
            for p, _ in r:
                claim(p, "runs")
        if self.n_runs > MAX_RUNS:
            raise ConfigError(f"{self.source}: the sweep expands to {self.n_runs} runs, more than {MAX_RUNS}")

    @property
    def n_runs(self) -> int:
        """How many runs the sweep expands to."""
        n_zip = len(self.zip[0][1]) if self.zip else 1
        n_grid = math.prod(len(v) for _, v in self.grid)
        return max(len(self.runs), 1) * n_zip * n_grid

    def load_base(self) -> Scenario:
        """Load the base scenario (file relative to `base_dir`, else any path or built-in name)."""
        return _load_base(self.base, self.base_dir)

    def override_sets(self) -> list[Overrides]:
        """The override dict of every run, in expansion order (common overrides included)."""
        common = dict(self.overrides)
        explicit = [dict(r) for r in self.runs] or [{}]
        if self.zip:
            n = len(self.zip[0][1])
            zipped = [{p: v[i] for p, v in self.zip} for i in range(n)]
        else:
            zipped = [{}]
        paths = [p for p, _ in self.grid]
        points = [dict(zip(paths, combo, strict=True)) for combo in itertools.product(*(v for _, v in self.grid))]
        return [{**common, **r, **z, **g} for r in explicit for z in zipped for g in points]

    def expand(self, base: Scenario | None = None) -> tuple[SweepRun, ...]:
        """Resolve and validate every run; errors name the run, its overrides and the field.

        Args:
            base: the base scenario; None = `load_base()`.

        Raises:
            ConfigError: a run whose overrides are invalid, or two runs that resolve to the same scenario.
        """
        base = self.load_base() if base is None else base
        sets = self.override_sets()
        runs: list[SweepRun] = []
        by_hash: dict[str, int] = {}
        for i, ov in enumerate(sets):
            sc = apply_overrides(base, ov, f"{self.source}: run {i} {_fmt_overrides(ov)}")
            h = sc.hash()
            if h in by_hash:
                j = by_hash[h]
                raise ConfigError(
                    f"{self.source}: runs {j} {_fmt_overrides(sets[j])} and {i} {_fmt_overrides(ov)} resolve "
                    f"to the same scenario (hash {h[:12]}); vary another field (e.g. seed) to repeat a run"
                )
            by_hash[h] = i
            runs.append(SweepRun(index=i, overrides=ov, scenario=sc, scenario_hash=h,
                                 run_id=run_id_for(i, h, len(sets))))
        return tuple(runs)


def _common_fields(data: Mapping[str, Any], source: str, base_dir: str | None, kind: str) -> dict[str, Any]:
    """The fields a sweep and a search file share: name, description, base (required), data_dir, overrides."""
    base = _opt_str(data, "base", source)
    if not base:
        raise ConfigError(f"{source}: base is required (a built-in scenario name or a scenario file)")
    return {
        "name": _opt_str(data, "name", source, kind) or "",
        "description": _opt_str(data, "description", source, "") or "",
        "base": base,
        "base_dir": base_dir,
        "data_dir": _opt_str(data, "data_dir", source),
        "overrides": tuple(flatten_table(_table(data, "overrides", source), section="overrides", lists=False).items()),
    }


def _fmt_overrides(ov: Mapping[str, Any]) -> str:
    return "{" + ", ".join(f"{k}={v!r}" for k, v in ov.items()) + "}"


def sweep_from_dict(data: Mapping[str, Any], source: str = "<sweep>", base_dir: str | None = None) -> SweepConfig:
    """Build a SweepConfig from a parsed SWEEP.toml mapping (see the module doc for the layout)."""
    _check_keys(data, ("name", "description", "base", "data_dir", "overrides", "grid", "zip", "runs"), source)
    common = _common_fields(data, source, base_dir, "sweep")
    runs_raw = data.get("runs", [])
    if not isinstance(runs_raw, list) or not all(isinstance(r, dict) for r in runs_raw):
        raise ConfigError(f"{source}: runs must be an array of tables ([[runs]])")
    return SweepConfig(
        **common,
        grid=tuple((p, tuple(v)) for p, v in
                   flatten_table(_table(data, "grid", source), section="grid", lists=True).items()),
        zip=tuple((p, tuple(v)) for p, v in
                  flatten_table(_table(data, "zip", source), section="zip", lists=True).items()),
        runs=tuple(tuple(flatten_table(r, section=f"runs[{i}]", lists=False).items()) for i, r in enumerate(runs_raw)),
        source=source,
    )


def _load_file(path: str | os.PathLike[str], parse: Any) -> Any:
    """Read a TOML file and parse it with `parse(data, source, base_dir)`; errors are prefixed with the path."""
    p = Path(path)
    try:
        return parse(_read_toml(p), str(p), str(p.resolve().parent))
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(str(p)) else f"{p}: {msg}") from None


def load_sweep(path: str | os.PathLike[str]) -> SweepConfig:
    """Read and check a SWEEP.toml (the runs are validated by `SweepConfig.expand`)."""
    result: SweepConfig = _load_file(path, sweep_from_dict)
    return result


# --------------------------------------------------------------------------------------------- search


@dataclass(frozen=True, kw_only=True)
class ParamSpec:
    """One tuned scenario field.

    Attributes:
        path: dotted path of the field (e.g. "policy.low_soc").
        kind: "float", "int" or "categorical".
        low, high: inclusive bounds (float and int kinds).
        step: grid step of the values (None = continuous for floats, 1 for ints).
        log: sample on a log scale (float and int kinds, low > 0).
        choices: the values of a categorical parameter.
    """

    path: str
    kind: Literal["float", "int", "categorical"] = "float"
    low: float | None = None
    high: float | None = None
    step: float | None = None
    log: bool = False
    choices: tuple[str | float | int | bool, ...] = ()

    def __post_init__(self) -> None:
        split_path(self.path)
        if self.kind == "categorical":
            if not self.choices:
                raise ConfigError(f"{self.path}: a categorical parameter needs choices")
            return
        if self.low is None or self.high is None:
            raise ConfigError(f"{self.path}: low and high are required for a {self.kind} parameter")
        check_range(f"{self.path}.high", self.high, self.low, None)
        check_range(f"{self.path}.step", self.step, 0.0, None, lo_open=True)
        if self.log and self.low <= 0:
            raise ConfigError(f"{self.path}: log = true needs low > 0, got low = {self.low}")
        if self.log and self.step is not None:
            raise ConfigError(f"{self.path}: log and step cannot be combined")
        if self.kind == "int" and not (float(self.low).is_integer() and float(self.high).is_integer()):
            raise ConfigError(f"{self.path}: an int parameter needs integer low and high")

    def midpoint(self) -> Any:
        """A representative value (used to check that the path exists and accepts this kind)."""
        if self.kind == "categorical":
            return self.choices[0]
        assert self.low is not None and self.high is not None
        mid = (self.low + self.high) / 2
        return int(round(mid)) if self.kind == "int" else float(mid)


@dataclass(frozen=True, kw_only=True)
class WindowSpec:
    """An optional daily charging window (policy.window_start_h / policy.window_end_h) to tune.

    Attributes:
        start_h: (low, high) bounds of the window start, hours of day.
        end_h: (low, high) bounds of the window end, hours of day.
        step_h: grid step, h (None = continuous).
        optional: also try "no window" (a categorical choice the sampler makes first).
    """

    start_h: tuple[float, float] = (0.0, 23.0)
    end_h: tuple[float, float] = (0.0, 24.0)
    step_h: float | None = 1.0
    optional: bool = True

    def __post_init__(self) -> None:
        for name, (lo, hi) in (("start_h", self.start_h), ("end_h", self.end_h)):
            check_range(f"window.{name}[0]", lo, 0.0, 24.0)
            check_range(f"window.{name}[1]", hi, lo, 24.0)
        check_range("window.step_h", self.step_h, 0.0, 24.0, lo_open=True)


@dataclass(frozen=True, kw_only=True)
class ObjectiveSpec:
    """One indicator the search optimises.

    Attributes:
        key: a numeric key of summary.json (docs/run-directory.md).
        direction: "maximize" or "minimize".
    """

    key: str
    direction: Literal["maximize", "minimize"]

    def __post_init__(self) -> None:
        if self.key not in SUMMARY_NUMERIC_KEYS:
            raise ConfigError(
                f"objective key = {self.key!r} is not a numeric summary key; choose one of "
                f"{', '.join(SUMMARY_NUMERIC_KEYS)}"
            )


#: The paper's three indicators: fleet revenue, median state of health at the horizon, peak grid power.
DEFAULT_OBJECTIVES = (
    ObjectiveSpec(key="revenue_total", direction="maximize"),
    ObjectiveSpec(key="soh_median_end", direction="maximize"),
    ObjectiveSpec(key="grid_peak_kw", direction="minimize"),
)


@dataclass(frozen=True, kw_only=True)
class SearchSettings:
    """The scalar settings of a SEARCH.toml (read by `from_dict`; see `SearchConfig` for each one)."""

    trials: int = 32
    sampler: Literal["nsga2", "tpe"] = "nsga2"
    sampler_seed: int = 0
    population_size: int | None = None
    batch_size: int | None = None
    references: tuple[str, ...] | None = None
    seeds: tuple[int, ...] = ()


@dataclass(frozen=True, kw_only=True)
class SearchConfig(SearchSettings, StudyFields):
    """A SEARCH.toml: tune scenario (policy) fields on the indicators with a multi-objective sampler.

    Layout::

        name = "threshold-tuning"
        base = "demo"
        trials = 24                     # evaluated trials (runs), references not counted
        sampler = "nsga2"               # or "tpe"
        sampler_seed = 0

        [overrides]                     # fixed for every trial
        "policy.name" = "threshold"

        [[param]]
        path = "policy.low_soc"
        low = 0.05
        high = 0.45

        [window]                        # optional: tune a daily charging window as well
        start_h = [0.0, 23.0]
        end_h = [0.0, 24.0]

        [[objective]]                   # optional: default = revenue, median SoH, peak grid power
        key = "revenue_total"
        direction = "maximize"

    Attributes:
        name, description, base, base_dir, data_dir, overrides: see `StudyFields`.
        source: where the config came from, for error messages.
        params: the tuned fields.
        window: optional charging window to tune.
        objectives: what to optimise (1 to 3 indicators).
        trials: number of evaluated trials.
        sampler: "nsga2" (Optuna NSGAIISampler) or "tpe" (Optuna TPESampler, multi-objective).
        sampler_seed: seed of the sampler.
        population_size: NSGA-II population; None = Optuna's default (50) capped at `trials`.
        batch_size: trials asked and run in parallel per round; None = the executor's worker count.
        references: policy names evaluated once on the base (+ overrides) and marked on the front
            (e.g. "eighty-twenty", "ppo:models/fleet.zip"); None = 80-20 plus any packaged ppo model.
        seeds: run every trial and reference once per seed (the scenario's `seed`) and score it by the
            mean of each indicator over them; () = one run at the base's seed.
        initial: points evaluated first, before the sampler proposes any ([[initial]] tables of
            {param path: value}; "window" = true/false with the window paths), e.g. a hand-picked rule.
    """

    name: str = "search"
    params: tuple[ParamSpec, ...] = ()
    window: WindowSpec | None = None
    objectives: tuple[ObjectiveSpec, ...] = DEFAULT_OBJECTIVES
    initial: tuple[tuple[tuple[str, Any], ...], ...] = ()
    source: str = "<search>"

    def __post_init__(self) -> None:
        if not self.params and self.window is None:
            raise ConfigError(f"{self.source}: nothing to tune: give at least one [[param]] or a [window]")
        paths = [p.path for p in self.params]
        dup = sorted({p for p in paths if paths.count(p) > 1})
        if dup:
            raise ConfigError(f"{self.source}: parameter {', '.join(dup)} is given more than once")
        fixed = {p for p, _ in self.overrides}
        tuned = set(paths) | ({"policy.window_start_h", "policy.window_end_h"} if self.window else set())
        both = sorted(fixed & tuned)
        if both:
            raise ConfigError(f"{self.source}: {', '.join(both)} is both fixed in [overrides] and tuned")
        if self.window and set(paths) & {"policy.window_start_h", "policy.window_end_h"}:
            raise ConfigError(f"{self.source}: tune the window with [window], not [[param]] policy.window_*")
        if not 1 <= len(self.objectives) <= 3:
            raise ConfigError(f"{self.source}: give 1 to 3 objectives, got {len(self.objectives)}")
        keys = [o.key for o in self.objectives]
        if len(set(keys)) != len(keys):
            raise ConfigError(f"{self.source}: objective keys must be unique, got {keys}")
        check_range("trials", self.trials, 1, 100_000)
        check_range("population_size", self.population_size, 2, None)
        check_range("batch_size", self.batch_size, 1, None)
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"{self.source}: seeds must be distinct, got {list(self.seeds)}")
        if self.seeds and "seed" in fixed | tuned:
            raise ConfigError(f"{self.source}: seed is both in seeds and in [overrides] or [[param]]")
        for s in self.seeds:
            check_range("seeds[]", s, 0, 2**63 - 1)

    def load_base(self) -> Scenario:
        """Load the base scenario with the fixed overrides applied (validated)."""
        base = _load_base(self.base, self.base_dir)
        return apply_overrides(base, dict(self.overrides), f"{self.source}: [overrides]")

    def validate(self, base: Scenario | None = None) -> Scenario:
        """Check that every tuned path exists and accepts its kind of value; return the base (+ overrides).

        Raises:
            ConfigError: naming the parameter and the field.
        """
        fixed = self.load_base() if base is None else base
        costed = [o.key for o in self.objectives if o.key in ECONOMICS_SUMMARY_KEYS]
        if costed and fixed.economics is None:
            raise ConfigError(
                f"{self.source}: objective {', '.join(costed)} needs an [economics] section in the base scenario "
                "(or economics.* in [overrides]), e.g. economics.tariff = \"example-pge-bev\""
            )
        for p in self.params:
            apply_overrides(fixed, {p.path: p.midpoint()}, f"{self.source}: [[param]] {p.path}")
        if self.window is not None:
            # The two window fields must be set together (PolicyConfig), so they are probed as a pair.
            pair = {"policy.window_start_h": self.window.start_h[0], "policy.window_end_h": self.window.end_h[1]}
            apply_overrides(fixed, pair, f"{self.source}: [window]")
        return fixed


def search_from_dict(data: Mapping[str, Any], source: str = "<search>", base_dir: str | None = None) -> SearchConfig:
    """Build a SearchConfig from a parsed SEARCH.toml mapping (see `SearchConfig` for the layout)."""
    settings = [f.name for f in fields(SearchSettings)]
    _check_keys(data, ("name", "description", "base", "data_dir", "overrides", "param", "window", "objective",
                       *settings, "initial"), source)
    common = _common_fields(data, source, base_dir, "search")
    raw_params = data.get("param", [])
    if not isinstance(raw_params, list):
        raise ConfigError(f"{source}: param must be an array of tables ([[param]])")
    params = tuple(from_dict(ParamSpec, p, f"param[{i}]") if isinstance(p, dict) else _not_table(source, f"param[{i}]")
                   for i, p in enumerate(raw_params))
    window = from_dict(WindowSpec, _table(data, "window", source), "window") if "window" in data else None
    raw_initial = data.get("initial", [])
    if not isinstance(raw_initial, list) or not all(isinstance(p, dict) for p in raw_initial):
        raise ConfigError(f"{source}: initial must be an array of tables ([[initial]])")
    initial = tuple(tuple(flatten_table(p, section=f"initial[{i}]", lists=False).items())
                    for i, p in enumerate(raw_initial))
    raw_obj = data.get("objective")
    objectives: tuple[ObjectiveSpec, ...]
    if raw_obj is None:
        objectives = DEFAULT_OBJECTIVES
    else:
        if not isinstance(raw_obj, list):
            raise ConfigError(f"{source}: objective must be an array of tables ([[objective]])")
        objectives = tuple(from_dict(ObjectiveSpec, o, f"objective[{i}]") if isinstance(o, dict)
                           else _not_table(source, f"objective[{i}]") for i, o in enumerate(raw_obj))
    typed = from_dict(SearchSettings, {k: data[k] for k in settings if k in data})
    return SearchConfig(
        **common, params=params, window=window, objectives=objectives, initial=initial, source=source,
        **{k: getattr(typed, k) for k in settings},
    )


def _not_table(source: str, what: str) -> Any:
    raise ConfigError(f"{source}: {what} must be a table")


def load_search(path: str | os.PathLike[str]) -> SearchConfig:
    """Read and check a SEARCH.toml (tuned paths are checked against the base by `SearchConfig.validate`)."""
    result: SearchConfig = _load_file(path, search_from_dict)
    return result


__all__ = [
    "DEFAULT_OBJECTIVES", "MAX_RUNS", "SUMMARY_NUMERIC_KEYS", "ObjectiveSpec", "ParamSpec", "SearchConfig",
    "SearchSettings", "StudyFields", "SweepConfig", "SweepRun", "WindowSpec", "apply_overrides", "flatten_table",
    "load_search", "load_sweep", "run_id_for", "search_from_dict", "sweep_from_dict",
]
