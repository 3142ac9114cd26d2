"""Generic machinery for typed, frozen config: dict <-> dataclass conversion, TOML dump, validation.

Every section of a scenario is a frozen, keyword-only dataclass. `from_dict` builds one from a parsed
TOML table, rejecting unknown keys and wrong types with the dotted path of the field. A field's own range
is declared with its default (`bounded`) and checked by `check_bounds` at the start of `__post_init__`;
ranges that depend on other fields, and other rules, are checked there with `check_range` / `check_choice`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import types
from collections.abc import Mapping, Sequence
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

from evfleet.errors import ConfigError

T = TypeVar("T")


def check_range(
    field: str,
    value: float | int | None,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> None:
    """Raise ConfigError naming `field` unless `lo <= value <= hi` (open ends when asked).

    >>> check_range("fleet.size", 3, 1, None)
    >>> check_range("demand.share", 0.0, 0.0, 1.0, lo_open=True)
    Traceback (most recent call last):
    ...
    evfleet.errors.ConfigError: demand.share = 0.0 is out of range: allowed (0.0, 1.0]
    """
    if value is None:
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{field} = {value} must be a finite number")
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and (value >= hi if hi_open else value > hi)
    if bad_lo or bad_hi:
        left = "(" if lo_open or lo is None else "["
        right = ")" if hi_open or hi is None else "]"  # infinity is never allowed
        lo_s = "-inf" if lo is None else repr(lo)
        hi_s = "inf" if hi is None else repr(hi)
        raise ConfigError(f"{field} = {value!r} is out of range: allowed {left}{lo_s}, {hi_s}{right}")


def bounded(
    default: Any = dataclasses.MISSING, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
    hi_open: bool = False,
) -> Any:
    """A dataclass field with its default and the range `check_bounds` enforces (the arguments of `check_range`).

    Every numeric field of a config section is declared this way (a test walks the Scenario to hold it), so a
    field's range is written once, beside its default. For a tuple field the range holds for each item. Leave
    `default` out for a required field. A range that depends on another field is checked again in
    `__post_init__` with `check_range`.

    >>> @dataclasses.dataclass(frozen=True)
    ... class Demo:
    ...     share: float = bounded(0.5, 0.0, 1.0, lo_open=True)
    ...     def __post_init__(self) -> None:
    ...         check_bounds(self)
    >>> Demo(share=0.0)
    Traceback (most recent call last):
    ...
    evfleet.errors.ConfigError: share = 0.0 is out of range: allowed (0.0, 1.0]
    """
    return dataclasses.field(default=default, metadata={"range": (lo, hi, lo_open, hi_open)})


def check_bounds(config: Any) -> None:
    """`check_range` on every field of a config dataclass declared with `bounded`, in field order.

    Fields declared otherwise are still refused when they hold NaN or infinity (a float, or a float item of a
    tuple): no setting of evfleet means anything as NaN, and "no limit" is spelt None, never inf.
    """
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        items = list(enumerate(value)) if isinstance(value, tuple) else [(None, value)]
        for i, v in items:
            name = f.name if i is None else f"{f.name}[{i}]"
            if isinstance(v, bool) or not isinstance(v, int | float):
                continue
            if "range" in f.metadata:
                lo, hi, lo_open, hi_open = f.metadata["range"]
                check_range(name, v, lo, hi, lo_open=lo_open, hi_open=hi_open)
            else:
                check_range(name, v)


def check_choice(field: str, value: str, choices: Sequence[str]) -> None:
    """Raise ConfigError naming `field` unless `value` is one of `choices`."""
    if value not in choices:
        raise ConfigError(f"{field} = {value!r} is not allowed: choose one of {', '.join(map(repr, choices))}")


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, path: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        members = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            return None
        errors = []
        for a in members:
            try:
                return _convert(value, a, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{path} = {value!r}: " + "; ".join(errors))
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{path} = {value!r} is not allowed: choose one of {', '.join(map(repr, allowed))}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path} = {value!r} must be a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{path} = {value!r} must have exactly {len(args)} items")
        return tuple(_convert(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path} must be a table, got {value!r}")
        return from_dict(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} = {value!r} must be true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{path} = {value!r} must be an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path} = {value!r} must be a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} = {value!r} must be a string")
        return value
    raise ConfigError(f"{path}: unsupported config type {_type_name(tp)}")


def from_dict(cls: type[T], data: Mapping[str, Any], path: str = "") -> T:
    """Build dataclass `cls` from a mapping; unknown keys and wrong types raise ConfigError.

    Args:
        cls: a frozen config dataclass.
        data: parsed TOML table.
        path: dotted prefix used in error messages (e.g. "stations[0]").
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls} is not a dataclass")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{path}." if path else ""
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(prefix + k for k in unknown)}; "
            f"allowed keys{' in ' + path if path else ''}: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(value, hints[name], prefix + name)
    missing = [
        n for n, f in fields.items()
        if n not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        plural = "s" if len(missing) > 1 else ""
        raise ConfigError(f"missing required key{plural}: {', '.join(prefix + m for m in missing)}")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        msg = str(exc)
        if prefix and not msg.startswith(prefix):
            msg = prefix + msg
        raise ConfigError(msg) from None


def to_dict(obj: Any) -> Any:
    """Convert a config dataclass to plain TOML-able data (None fields are left out)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if v is None:
                continue
            out[f.name] = to_dict(v)
        return out
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    return obj


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} to TOML")


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def _is_table_list(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dump_toml(data: Mapping[str, Any], _prefix: str = "") -> str:
    """Write nested dicts/lists as TOML text (tables, arrays of tables, scalars, arrays).

    >>> print(dump_toml({"a": 1, "b": {"c": "x"}}), end="")
    a = 1
    <BLANKLINE>
    [b]
    c = "x"
    """
    lines: list[str] = []
    scalars = {k: v for k, v in data.items() if not isinstance(v, dict) and not _is_table_list(v)}
    for k, v in scalars.items():
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in data.items():
        name = f"{_prefix}{_toml_key(k)}"
        if isinstance(v, dict):
            lines.append("")
            lines.append(f"[{name}]")
            body = dump_toml(v, name + ".")
            if body.strip():
                lines.append(body.rstrip("\n"))
        elif _is_table_list(v):
            for item in v:
                lines.append("")
                lines.append(f"[[{name}]]")
                body = dump_toml(item, name + ".")
                if body.strip():
                    lines.append(body.rstrip("\n"))
    return "\n".join(lines).lstrip("\n") + "\n"


def stable_hash(obj: Any) -> str:
    """Return a sha256 hex digest of a config object, stable across runs and Python versions."""
    text = json.dumps(to_dict(obj), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def set_path(data: dict[str, Any], dotted: str, value: Any) -> None:
    """Set the field at `dotted` (e.g. "stations[0].ports") inside plain config data, in place.

    Missing intermediate tables are created; a bad index or a non-table step raises ConfigError.
    Nothing is validated here: build the config with `from_dict` afterwards.
    """
    parts = split_path(dotted)
    node: Any = data
    for part in parts[:-1]:
        node = _step(node, part, dotted)
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or not -len(node) <= last < len(node):
            raise ConfigError(f"{dotted}: index {last} out of range")
    elif not isinstance(node, dict):
        raise ConfigError(f"{dotted}: {last!r} is not a table key")
    node[last] = value


def replace_paths(obj: T, overrides: Mapping[str, Any]) -> T:
    """Return a copy of config `obj` with every dotted-path override set at once, then validated once.

    Intermediate states are never validated, so {"policy.low_soc": 0.85, "policy.high_soc": 0.95}
    works on a base whose high_soc is 0.8. Values are converted and checked like TOML input; a bad
    path or value raises ConfigError naming the field.
    """
    data = to_dict(obj)
    for dotted, value in overrides.items():
        set_path(data, dotted, value)
    return from_dict(type(obj), data)


def replace_path(obj: T, dotted: str, value: Any) -> T:
    """Return a copy of config `obj` with the field at `dotted` (e.g. "stations[0].ports") replaced."""
    return replace_paths(obj, {dotted: value})


def split_path(dotted: str) -> list[str | int]:
    """Split a dotted config path into keys and list indices.

    >>> split_path("stations[1].ports")
    ['stations', 1, 'ports']
    """
    parts: list[str | int] = []
    for piece in dotted.split("."):
        if not piece:
            raise ConfigError(f"bad config path {dotted!r}")
        name, _, rest = piece.partition("[")
        if name:
            parts.append(name)
        while rest:
            idx, _, rest = rest.partition("]")
            if not idx.strip().isdigit():  # a negative index would silently count from the end
                raise ConfigError(f"bad index {idx!r} in config path {dotted!r}: use 0, 1, ... counted from the first")
            parts.append(int(idx))
            rest = rest.lstrip("[")
    return parts


def _step(node: Any, part: str | int, dotted: str) -> Any:
    if isinstance(part, int):
        if not isinstance(node, list) or not -len(node) <= part < len(node):
            raise ConfigError(f"{dotted}: index {part} out of range")
        return node[part]
    if not isinstance(node, dict):
        raise ConfigError(f"{dotted}: {part!r} is not a table key")
    if part not in node:
        node[part] = {}
    return node[part]


__all__ = [
    "check_choice", "check_range", "dump_toml", "from_dict", "replace_path", "replace_paths", "set_path",
    "split_path", "stable_hash", "to_dict",
]
