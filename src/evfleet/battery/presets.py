"""Cited parameter files of evfleet/battery/params/: degradation stage tables and vehicle presets.

Each file carries a `[meta]` citation, its units in comments and a `[validity]` range (spec
shared/specs/battery-degradation.md sections 3.3-3.6 and 6). Loaders return fresh objects, so callers may
not alter a shared copy.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

from evfleet.config.base import from_dict
from evfleet.config.fleet import VehicleConfig
from evfleet.errors import ConfigError

#: Folder (inside the package) holding the parameter files.
PARAMS_PACKAGE = "evfleet.battery"
PARAMS_DIR = "params"


@dataclass(frozen=True, kw_only=True)
class StageTable:
    """Per-stage exponents of the multi-stage Wan law (spec section 3.3).

    Attributes:
        name: parameter-set name (file stem).
        citation: where the numbers come from.
        soh_above: stage k applies while SoH > soh_above[k] (strict); shape (n_stages - 1,), fraction.
        alpha: DoD exponents alpha_k (F(d) = d^(1/alpha_k)), dimensionless.
        beta: C-rate exponents beta_k ((c/c_ref)^(1/beta_k)), dimensionless.
        psi: temperature coefficients psi_k of exp(-psi (1/T - 1/T_ref)), in the unit of T (deg C).
        reference_alpha: alpha_k as the authors' code has them (yuhas2025_reference), dimensionless.
        validity_temperature_c: (lo, hi) temperature range the fit covers, deg C.
        validity_soh: (lo, hi) SoH range the fit covers, fraction.
        defaults: the scalar constants the file documents (n_cref, l_eol, ...), for cross-checks.
    """

    name: str
    citation: str
    soh_above: tuple[float, ...]
    alpha: tuple[float, ...]
    beta: tuple[float, ...]
    psi: tuple[float, ...]
    reference_alpha: tuple[float, ...]
    validity_temperature_c: tuple[float, float]
    validity_soh: tuple[float, float]
    defaults: dict[str, Any]


def _read(name: str) -> dict[str, Any]:
    """Parse params/<name>.toml, raising ConfigError naming the file when it is missing or malformed."""
    folder = resources.files(PARAMS_PACKAGE) / PARAMS_DIR
    path = folder / f"{name}.toml"
    if not path.is_file():
        have = sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))
        raise ConfigError(f"battery parameter file {name!r} not found in evfleet/battery/params/; have {have}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"evfleet/battery/params/{name}.toml: {exc}") from None


def _floats(data: dict[str, Any], table: str, key: str, file: str, n: int | None = None) -> tuple[float, ...]:
    """Read data[table][key] as a tuple of floats of length n (any length when n is None)."""
    try:
        raw = data[table][key]
    except KeyError:
        raise ConfigError(f"evfleet/battery/params/{file}.toml: missing [{table}] {key}") from None
    if not isinstance(raw, list) or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in raw):
        raise ConfigError(f"evfleet/battery/params/{file}.toml: [{table}] {key} = {raw!r} must be a list of numbers")
    if n is not None and len(raw) != n:
        raise ConfigError(
            f"evfleet/battery/params/{file}.toml: [{table}] {key} has {len(raw)} values, expected {n}"
        )
    return tuple(float(x) for x in raw)


@lru_cache(maxsize=16)
def _stage_table(name: str) -> StageTable:
    data = _read(name)
    alpha = _floats(data, "stages", "alpha", name)
    n = len(alpha)
    if n < 1:
        raise ConfigError(f"evfleet/battery/params/{name}.toml: [stages] alpha must have at least one stage")
    soh_above = _floats(data, "stages", "soh_above", name, n - 1)
    if any(b >= a for a, b in zip(soh_above, soh_above[1:], strict=False)):
        raise ConfigError(f"evfleet/battery/params/{name}.toml: [stages] soh_above = {soh_above} must decrease")
    beta = _floats(data, "stages", "beta", name, n)
    if any(a <= 0.0 for a in alpha) or any(b == 0.0 for b in beta):
        raise ConfigError(
            f"evfleet/battery/params/{name}.toml: [stages] alpha must be > 0 and beta non-zero "
            f"(got alpha = {alpha}, beta = {beta})"
        )
    vt = _floats(data, "validity", "temperature_c", name, 2)
    vs = _floats(data, "validity", "soh", name, 2)
    return StageTable(
        name=name,
        citation=str(data.get("meta", {}).get("citation", "")),
        soh_above=soh_above,
        alpha=alpha,
        beta=beta,
        psi=_floats(data, "stages", "psi", name, n),
        reference_alpha=_floats(data, "reference", "alpha", name, n) if "reference" in data else alpha,
        validity_temperature_c=(vt[0], vt[1]),
        validity_soh=(vs[0], vs[1]),
        defaults=dict(data.get("defaults", {})) | {"calendar": dict(data.get("calendar", {}))},
    )


def load_stage_table(name: str = "wan2024") -> StageTable:
    """Load the stage-parameter file params/<name>.toml.

    Args:
        name: file stem, e.g. "wan2024".

    Returns:
        The stage table (frozen; the `defaults` dict is a fresh copy).

    >>> load_stage_table("wan2024").alpha
    (0.2171, 0.2652, 0.2611)
    """
    t = _stage_table(name)
    return StageTable(**{**t.__dict__, "defaults": dict(t.defaults)})


def load_vehicle_preset(name: str = "byd_e6") -> VehicleConfig:
    """Build a VehicleConfig from the vehicle preset file params/<name>.toml.

    Args:
        name: file stem, e.g. "byd_e6", "byd_e6_gen1_82kwh".

    Returns:
        A validated VehicleConfig with `preset` set to `name`.

    >>> load_vehicle_preset("byd_e6").capacity_kwh
    71.7
    """
    data = _read(name)
    if "vehicle" not in data:
        raise ConfigError(f"evfleet/battery/params/{name}.toml: no [vehicle] table (is it a vehicle preset?)")
    try:
        return from_dict(VehicleConfig, {"preset": name, **data["vehicle"]})
    except ConfigError as exc:
        raise ConfigError(f"evfleet/battery/params/{name}.toml: [vehicle] {exc}") from None
