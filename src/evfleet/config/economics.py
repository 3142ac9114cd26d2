"""What the operator pays: electricity tariffs (TOML files) and the cost and profit settings of a scenario.

A tariff file describes one meter (a station, or a site of stations): time-of-use energy prices by
month, weekday and hour, an export price, demand charges on the billing period's peak power averaged
over `demand_interval_s`, and a fixed monthly fee. Example::

    name = "my-tariff"
    source = "Utility X, Schedule Y (https://...)"
    source_date = "2024-06-01"
    currency = "USD"
    demand_interval_s = 900          # 15-min averaging of the demand charge
    fixed_monthly = 150.0
    energy_per_kwh = 0.12            # price where no [[energy]] period applies
    export_per_kwh = 0.03

    [[energy]]                       # later periods override earlier ones where they overlap
    name = "summer on-peak"
    months = [6, 7, 8, 9]            # 1-12; empty = every month
    weekdays = [0, 1, 2, 3, 4]       # 0 = Monday; empty = every day
    hours = [16, 21]                 # [start, end) in whole hours; start > end wraps past midnight
    price_per_kwh = 0.35
    export_per_kwh = 0.10            # optional; default = the tariff's export_per_kwh

    [[demand]]                       # each charge: price x the billing month's peak over its hours
    name = "facility"
    price_per_kw = 15.0

Billing periods are calendar months of the simulated calendar (t = 0 is midnight of the demand data's
first day); public holidays are not modelled. Built-in example tariffs ship in `evfleet/config/tariffs/`
(`evfleet.config.economics.builtin_tariff_names()`); each names its source and date and is marked as an
example, not a current price sheet.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

from evfleet.config.base import bounded, check_bounds, check_range, from_dict
from evfleet.errors import ConfigError
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_MINUTE


def _check_window(where: str, months: tuple[int, ...], weekdays: tuple[int, ...], hours: tuple[int, ...]) -> None:
    for i, m in enumerate(months):
        check_range(f"{where}.months[{i}]", m, 1, 12)
    for i, d in enumerate(weekdays):
        check_range(f"{where}.weekdays[{i}]", d, 0, 6)
    if hours:
        if len(hours) != 2:
            raise ConfigError(f"{where}.hours = {list(hours)} must be [start, end] (whole hours)")
        check_range(f"{where}.hours[0]", hours[0], 0, 23)
        check_range(f"{where}.hours[1]", hours[1], 1, 24)
        if hours[0] == hours[1]:
            raise ConfigError(f"{where}.hours = {list(hours)} is empty (start = end)")


@dataclass(frozen=True, kw_only=True)
class EnergyPeriod:
    """A time-of-use energy price window.

    Attributes:
        name: label (bill lines).
        months: months 1-12 it applies in; empty = all.
        weekdays: weekdays 0 (Monday) - 6 it applies on; empty = all.
        hours: [start, end) hours; empty = all day; start > end wraps past midnight.
        price_per_kwh: import price, currency per kWh.
        export_per_kwh: export (V2G) price, currency per kWh; None = the tariff's export_per_kwh.
    """

    name: str = ""
    months: tuple[int, ...] = ()
    weekdays: tuple[int, ...] = ()
    hours: tuple[int, ...] = ()
    price_per_kwh: float
    export_per_kwh: float | None = bounded(None, -10.0, 10.0)

    def __post_init__(self) -> None:
        check_bounds(self)
        _check_window("energy", self.months, self.weekdays, self.hours)
        check_range("price_per_kwh", self.price_per_kwh, -10.0, 10.0)


@dataclass(frozen=True, kw_only=True)
class DemandCharge:
    """A demand charge: price x the highest `demand_interval_s`-average power of the billing month in its window.

    Attributes:
        name: label (bill lines).
        months, weekdays, hours: the window, as in `EnergyPeriod` (empty = always).
        price_per_kw: currency per kW of the period's peak.
    """

    name: str = ""
    months: tuple[int, ...] = ()
    weekdays: tuple[int, ...] = ()
    hours: tuple[int, ...] = ()
    price_per_kw: float

    def __post_init__(self) -> None:
        _check_window("demand", self.months, self.weekdays, self.hours)
        check_range("price_per_kw", self.price_per_kw, 0.0, 10_000.0)


@dataclass(frozen=True, kw_only=True)
class TariffConfig:
    """One electricity tariff (see the module docstring for the file format).

    Attributes:
        name: short identifier.
        description: free text.
        source: where the structure and values come from (utility, schedule, URL).
        source_date: date of that source (ISO).
        example: the values are examples shaped like the source, not a current price sheet.
        currency: currency of every price.
        demand_interval_s: averaging interval of the demand charges, s (e.g. 900 = 15 min).
        fixed_monthly: fixed fee per billing month (prorated for partly simulated months).
        energy_per_kwh: import price where no energy period applies, per kWh.
        export_per_kwh: export price where no energy period sets one, per kWh.
        energy: time-of-use periods (later ones override earlier ones).
        demand: demand charges (each billed on its own window's peak).
    """

    name: str = "tariff"
    description: str = ""
    source: str = ""
    source_date: str = ""
    example: bool = False
    currency: str = "USD"
    demand_interval_s: int = bounded(900, SECONDS_PER_MINUTE, SECONDS_PER_DAY)
    fixed_monthly: float = bounded(0.0, 0.0, None)
    energy_per_kwh: float = bounded(0.0, -10.0, 10.0)
    export_per_kwh: float = bounded(0.0, -10.0, 10.0)
    energy: tuple[EnergyPeriod, ...] = ()
    demand: tuple[DemandCharge, ...] = ()

    def __post_init__(self) -> None:
        check_bounds(self)
        if SECONDS_PER_DAY % self.demand_interval_s:
            raise ConfigError(f"demand_interval_s = {self.demand_interval_s} must divide a day ({SECONDS_PER_DAY} s)")


@dataclass(frozen=True, kw_only=True)
class EconomicsConfig:
    """Costs and profit of a run ([economics]; absent = no cost accounting, the paper's revenue only).

    Attributes:
        tariff: tariff of every station without its own `stations[i].tariff`: a built-in name
            (`evfleet.config.builtin_tariff_names()`) or a TOML file path. Each station is billed as its own meter.
        pack_cost_per_kwh: battery pack price, currency per kWh of nameplate capacity.
        battery_cost: "replacement": each vehicle retired below `battery.retire_below_soh` costs a new
            pack at its retirement time; "residual": the value the packs lost, pack price x nameplate x
            (v(SoH at start) - v(SoH at the horizon), discounted), v(soh) = (soh - eol) / (1 - eol) clipped
            to [0, 1].
        end_of_life_soh: the eol of the residual value (None: `battery.retire_below_soh`, else 0.7).
        vehicle_day_cost: fixed cost per vehicle in service per day (drivers, insurance, parking).
        discount_rate: yearly discount rate of the net present value (0 = NPV equals profit).
    """

    tariff: str | None = None
    pack_cost_per_kwh: float = bounded(0.0, 0.0, None)
    battery_cost: Literal["replacement", "residual"] = "residual"
    end_of_life_soh: float | None = bounded(None, 0.0, 1.0, hi_open=True)
    vehicle_day_cost: float = bounded(0.0, 0.0, None)
    discount_rate: float = bounded(0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        check_bounds(self)


def builtin_tariff_names() -> list[str]:
    """Names of the example tariffs shipped inside the package."""
    root = resources.files("evfleet.config") / "tariffs"
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def load_tariff(ref: str) -> TariffConfig:
    """A tariff by built-in name or TOML path; errors name the file and the field.

    Raises:
        ConfigError: no such file or name, invalid TOML, or an invalid field.
    """
    p = Path(ref).expanduser()
    if p.is_file():
        text, source = p.read_text(encoding="utf-8"), str(p)
    else:
        f = resources.files("evfleet.config") / "tariffs" / f"{ref}.toml"
        if not f.is_file():
            raise ConfigError(
                f"tariff {ref!r}: no such file and no built-in tariff of that name; built-in: "
                f"{', '.join(builtin_tariff_names())}"
            )
        text, source = f.read_text(encoding="utf-8"), f"built-in tariff {ref!r}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML: {exc}") from None
    try:
        return from_dict(TariffConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
