"""Every numeric scenario field declares its range in one place, and no field takes NaN, infinity or a non-date."""

from __future__ import annotations

import dataclasses
import math
import typing
from typing import Any

import pytest

from evfleet.config import builtin_names, load_builtin
from evfleet.config.scenario import Scenario
from evfleet.errors import ConfigError


def _members(tp: Any) -> list[Any]:
    """The plain types inside an annotation (`float | None` -> [float, None]; `tuple[int, ...]` -> [int])."""
    out: list[Any] = []
    for a in typing.get_args(tp) or (tp,):
        out += [x for x in typing.get_args(a) if x is not Ellipsis] or [a]
    return out


def _sections(cls: type = Scenario, seen: dict[type, None] | None = None) -> list[type]:
    """Every config dataclass reachable from `cls` through its fields."""
    seen = {} if seen is None else seen
    seen[cls] = None
    for tp in typing.get_type_hints(cls).values():
        for a in _members(tp):
            if dataclasses.is_dataclass(a) and isinstance(a, type) and a not in seen:
                _sections(a, seen)
    return list(seen)


def _numeric_fields(cls: type) -> list[str]:
    hints = typing.get_type_hints(cls)
    return [f.name for f in dataclasses.fields(cls) if {int, float} & set(_members(hints[f.name]))]


def _instances(obj: Any, out: dict[type, Any]) -> None:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out.setdefault(type(obj), obj)
        for f in dataclasses.fields(obj):
            _instances(getattr(obj, f.name), out)
    elif isinstance(obj, tuple):
        for x in obj:
            _instances(x, out)


def test_every_numeric_field_declares_its_range() -> None:
    """Each int or float field (or tuple of them) of every scenario section is declared with `bounded`."""
    undeclared = [f"{cls.__name__}.{f.name}" for cls in _sections() for f in dataclasses.fields(cls)
                  if f.name in _numeric_fields(cls) and "range" not in f.metadata]
    assert undeclared == []


def _examples() -> dict[type, Any]:
    """One instance of every section: the built-in scenarios, plus the optional sections none of them sets."""
    out: dict[type, Any] = {}
    for name in builtin_names():
        _instances(load_builtin(name), out)
    demo = load_builtin("demo")
    station = demo.station_names[0]
    extra = {"downtime.station_mttr_h": 2.0, "economics.pack_cost_per_kwh": 150.0,
             "shifts.schedule": [{"start_h": 6, "length_h": 12}],
             "demand_response.events": [{"start_s": 3600, "end_s": 7200, "station": station, "cap_kw": 10.0}],
             "downtime.outages": [{"station": station, "start_s": 0, "end_s": 60}]}
    _instances(demo.with_overrides(extra), out)
    return out


def test_nan_and_inf_are_refused_in_every_numeric_field() -> None:
    """Setting any numeric field of any section to NaN or +-inf raises ConfigError naming that field."""
    examples = _examples()
    assert [c.__name__ for c in _sections() if c not in examples and _numeric_fields(c)] == []
    accepted = []
    for cls, obj in examples.items():
        for name in _numeric_fields(cls):
            for bad in (math.nan, math.inf, -math.inf):
                old = getattr(obj, name)
                value: Any = (bad,) * max(1, len(old)) if isinstance(old, tuple) else bad
                try:
                    dataclasses.replace(obj, **{name: value})
                except ConfigError as exc:
                    if name not in str(exc):
                        accepted.append(f"{cls.__name__}.{name} = {bad}: {exc}")
                else:
                    accepted.append(f"{cls.__name__}.{name} = {bad}")
    assert accepted == []


@pytest.mark.parametrize(("path", "value"), [("demand.synthetic.base_fare", -1.0),
                                             ("demand.synthetic.fare_per_km", math.nan),
                                             ("demand.synthetic.fare_per_min", math.inf)])
def test_fares_are_checked(path: str, value: float) -> None:
    """A negative, NaN or infinite fare of the synthetic city is refused, naming the fare."""
    with pytest.raises(ConfigError, match=path.rsplit(".", 1)[1]):
        load_builtin("demo").with_overrides({path: value})


def test_start_date_must_be_a_real_date() -> None:
    """A start date that is not on the calendar (30 February) is refused as a config error naming start_date."""
    with pytest.raises(ConfigError, match=r"demand\.synthetic\.start_date = '2024-02-30'"):
        load_builtin("demo").with_overrides({"demand.synthetic.start_date": "2024-02-30"})


def test_horizon_must_be_whole_ticks() -> None:
    """A horizon of 1.5 days with a one-day tick is refused (the engine would simulate 1 day), naming both."""
    day = 86_400
    over = {"clock.tick_s": day, "clock.decision_interval_s": day, "output.timeseries_interval_s": day}
    load_builtin("demo").with_overrides({**over, "clock.horizon_days": 2.0})
    with pytest.raises(ConfigError, match=r"clock\.horizon_days = 1\.5 .*tick_s = 86400"):
        load_builtin("demo").with_overrides({**over, "clock.horizon_days": 1.5})
