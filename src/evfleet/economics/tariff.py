"""Tariffs as lookup tables and the electricity bill of a metered power series (pure array functions).

A `TariffTable` holds a tariff's prices on a (month 0-11, weekday 0-6, hour 0-23) grid. `bill` turns a
meter's power series (mean grid kW per interval, negative = export) into monthly bill lines:

- energy: per interval, imported kWh x the import price of the interval's hour, exported kWh x the
  export price (a credit); intervals must not straddle an hour (interval divides 3600 s);
- demand: per billing month and charge, price x the highest average power over `demand_interval_s`
  blocks (aligned on multiples of it) whose start lies in the charge's window; exports count as 0 kW;
- fixed: the monthly fee x the simulated share of the month.

Calendar: sim time t maps to `start_epoch_s + t` (naive local time, seconds since 1970-01-01).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evfleet.arrays import B8, F64, I64
from evfleet.config.economics import TariffConfig, builtin_tariff_names, load_tariff
from evfleet.config.scenario import Scenario
from evfleet.errors import ConfigError
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR


class TariffTable(NamedTuple):
    """A tariff on the (month, weekday, hour) grid.

    Attributes:
        import_per_kwh: shape (12, 7, 24).
        export_per_kwh: shape (12, 7, 24).
        demand_mask: whether each demand charge applies, shape (n_charges, 12, 7, 24).
        demand_per_kw: price of each demand charge, shape (n_charges,).
        demand_interval_s: averaging interval of the demand charges, s.
        fixed_monthly: fee per billing month.
    """

    import_per_kwh: F64
    export_per_kwh: F64
    demand_mask: B8
    demand_per_kw: F64
    demand_interval_s: int
    fixed_monthly: float


def _window(months: tuple[int, ...], weekdays: tuple[int, ...], hours: tuple[int, ...]) -> B8:
    m = np.zeros(12, np.bool_)
    m[[x - 1 for x in months] if months else slice(None)] = True
    d = np.zeros(7, np.bool_)
    d[list(weekdays) if weekdays else slice(None)] = True
    h = np.zeros(24, np.bool_)
    if not hours:
        h[:] = True
    elif hours[0] < hours[1]:
        h[hours[0]: hours[1]] = True
    else:
        h[hours[0]:] = True
        h[: hours[1]] = True
    return m[:, None, None] & d[None, :, None] & h[None, None, :]


def tariff_table(t: TariffConfig) -> TariffTable:
    """Compile a tariff into its lookup grid (later energy periods override earlier ones).

    >>> from evfleet.config.economics import EnergyPeriod, TariffConfig
    >>> tab = tariff_table(TariffConfig(energy_per_kwh=0.1, energy=(EnergyPeriod(hours=(17, 21), price_per_kwh=0.3),)))
    >>> tab.import_per_kwh[0, 0, 16], tab.import_per_kwh[0, 0, 17]
    (np.float64(0.1), np.float64(0.3))
    """
    imp = np.full((12, 7, 24), t.energy_per_kwh)
    exp = np.full((12, 7, 24), t.export_per_kwh)
    for p in t.energy:
        w = _window(p.months, p.weekdays, p.hours)
        imp[w] = p.price_per_kwh
        if p.export_per_kwh is not None:
            exp[w] = p.export_per_kwh
    mask = np.zeros((len(t.demand), 12, 7, 24), np.bool_)
    for i, c in enumerate(t.demand):
        mask[i] = _window(c.months, c.weekdays, c.hours)
    price = np.array([c.price_per_kw for c in t.demand], dtype=np.float64)
    return TariffTable(imp, exp, mask, price, int(t.demand_interval_s), float(t.fixed_monthly))


class Calendar(NamedTuple):
    """Calendar fields of sim times.

    Attributes:
        month: 0-11. weekday: 0 = Monday. hour: 0-23. period: billing month as months since 1970-01.
    """

    month: I64
    weekday: I64
    hour: I64
    period: I64


def calendar(time_s: npt.ArrayLike, start_epoch_s: int) -> Calendar:
    """Month, weekday, hour and billing month of sim times `time_s` (naive local calendar).

    >>> c = calendar([0, 86_400 * 31 + 3600 * 17], 0)   # 1970-01-01 (a Thursday) and 1970-02-01 17:00
    >>> c.month.tolist(), c.weekday.tolist(), c.hour.tolist(), c.period.tolist()
    ([0, 1], [3, 6], [0, 17], [0, 1])
    """
    sec = np.asarray(time_s, dtype=np.int64) + int(start_epoch_s)
    ts = sec.astype("datetime64[s]")
    period = ts.astype("datetime64[M]").astype(np.int64)
    days = ts.astype("datetime64[D]").astype(np.int64)
    return Calendar(
        month=period % 12, weekday=(days + 3) % 7, hour=(sec % SECONDS_PER_DAY) // SECONDS_PER_HOUR, period=period,
    )


class Bill(NamedTuple):
    """Monthly bill lines of one meter (one row per billing month touched), all in the tariff's currency.

    Attributes:
        period: billing month, months since 1970-01 (`period_label` formats it).
        import_kwh, export_kwh: energy drawn and fed back, kWh.
        energy_cost: import energy charge.
        export_credit: export payment (a credit).
        demand_kw: peak of each demand charge, shape (n_periods, n_charges), kW.
        demand_cost: demand charges.
        fixed_cost: prorated fixed fees.
        first_s: sim time of the period's first interval, s.
        last_s: sim time of the end of its last interval, s.
    """

    period: I64
    import_kwh: F64
    export_kwh: F64
    energy_cost: F64
    export_credit: F64
    demand_kw: F64
    demand_cost: F64
    fixed_cost: F64
    first_s: I64
    last_s: I64

    @property
    def total(self) -> F64:
        """Amount due per period: energy + demand + fixed - export credit."""
        return self.energy_cost + self.demand_cost + self.fixed_cost - self.export_credit


def period_label(period: npt.ArrayLike) -> list[str]:
    """'YYYY-MM' of billing months (months since 1970-01).

    >>> period_label([0, 653])
    ['1970-01', '2024-06']
    """
    return [str(np.datetime64(int(p), "M")) for p in np.asarray(period, dtype=np.int64)]


def _sum_by(group: npt.NDArray[np.intp], x: F64, k: int) -> F64:
    return np.bincount(group, x, k).astype(np.float64)


def bill(tab: TariffTable, time_s: npt.ArrayLike, power_kw: npt.ArrayLike, interval_s: int,
         start_epoch_s: int) -> Bill:
    """The bill of a meter's power series (see the module docstring for the rules).

    Args:
        tab: the tariff.
        time_s: start of each interval, sim s, increasing and contiguous (step interval_s), shape (n,).
        power_kw: mean grid power of each interval, kW (negative = export), shape (n,).
        interval_s: interval length, s; must divide 3600 and the tariff's demand interval.
        start_epoch_s: calendar time of sim t = 0, s since 1970-01-01 (naive local).

    >>> from evfleet.config.economics import DemandCharge, TariffConfig
    >>> tab = tariff_table(TariffConfig(energy_per_kwh=0.2, demand=(DemandCharge(price_per_kw=10.0),)))
    >>> b = bill(tab, [0, 900, 1800, 2700], [40.0, 0.0, 0.0, 0.0], 900, 0)
    >>> float(b.import_kwh[0]), float(b.energy_cost[0]), float(b.demand_kw[0, 0]), float(b.demand_cost[0])
    (10.0, 2.0, 40.0, 400.0)
    """
    t = np.asarray(time_s, dtype=np.int64)
    p = np.asarray(power_kw, dtype=np.float64)
    d = tab.demand_interval_s
    if SECONDS_PER_HOUR % interval_s or d % interval_s:
        raise ConfigError(
            f"the power series interval ({interval_s} s) must divide 3600 s and the tariff's demand interval "
            f"({d} s): set output.timeseries_interval_s to a divisor of both (e.g. {min(900, d)})"
        )
    if t.size and np.any(np.diff(t) != interval_s):
        raise ConfigError(f"the power series must be contiguous with step {interval_s} s")
    nc = tab.demand_per_kw.shape[0]
    if t.size == 0:
        z = np.zeros(0)
        return Bill(np.zeros(0, np.int64), z, z, z, z, np.zeros((0, nc)), z, z, np.zeros(0, np.int64),
                    np.zeros(0, np.int64))
    cal = calendar(t, start_epoch_s)
    h = interval_s / SECONDS_PER_HOUR
    imp = np.maximum(p, 0.0) * h
    exp = np.maximum(-p, 0.0) * h
    periods, inv = np.unique(cal.period, return_inverse=True)
    k = periods.shape[0]
    imp_kwh = _sum_by(inv, imp, k)
    exp_kwh = _sum_by(inv, exp, k)
    e_cost = _sum_by(inv, imp * tab.import_per_kwh[cal.month, cal.weekday, cal.hour], k)
    x_credit = _sum_by(inv, exp * tab.export_per_kwh[cal.month, cal.weekday, cal.hour], k)
    # demand: average over blocks of d seconds aligned on multiples of d (a block's calendar = its start)
    blk = (t + int(start_epoch_s)) // d
    ub, binv = np.unique(blk, return_inverse=True)
    dur = np.bincount(binv, minlength=ub.shape[0]) * interval_s
    avg = _sum_by(binv, np.maximum(p, 0.0) * interval_s, ub.shape[0]) / d  # missing parts count as 0 kW
    bt = ub * d - int(start_epoch_s)
    bcal = calendar(bt, start_epoch_s)
    bper = np.searchsorted(periods, bcal.period)
    dem_kw = np.zeros((k, nc))
    for c in range(nc):
        on = tab.demand_mask[c, bcal.month, bcal.weekday, bcal.hour] & (dur > 0)
        np.maximum.at(dem_kw[:, c], bper[on], avg[on])
    dem_cost = dem_kw @ tab.demand_per_kw if nc else np.zeros(k)
    # fixed fee prorated by the simulated share of each month
    first = np.full(k, np.iinfo(np.int64).max)
    np.minimum.at(first, inv, t)
    last = np.zeros(k, np.int64)
    np.maximum.at(last, inv, t + interval_s)
    covered = np.bincount(inv, minlength=k) * interval_s
    month_s = ((periods + 1).astype("datetime64[M]").astype("datetime64[s]").astype(np.int64)
               - periods.astype("datetime64[M]").astype("datetime64[s]").astype(np.int64))
    fixed = tab.fixed_monthly * covered / month_s
    return Bill(periods, imp_kwh, exp_kwh, e_cost, x_credit, dem_kw, dem_cost, fixed, first, last)


def price_at(tab: TariffTable, time_s: npt.ArrayLike, start_epoch_s: int) -> tuple[F64, F64]:
    """(import, export) price per kWh at sim times `time_s`.

    >>> from evfleet.config.economics import EnergyPeriod, TariffConfig
    >>> tab = tariff_table(TariffConfig(energy_per_kwh=0.1, energy=(EnergyPeriod(hours=(17, 21), price_per_kwh=0.3),)))
    >>> price_at(tab, [17 * 3600], 0)[0].tolist()
    [0.3]
    """
    c = calendar(time_s, start_epoch_s)
    return tab.import_per_kwh[c.month, c.weekday, c.hour], tab.export_per_kwh[c.month, c.weekday, c.hour]


def station_tariff_tables(scenario: Scenario) -> list[TariffTable] | None:
    """The tariff of every station (None when the scenario has no [economics] section).

    Raises:
        ConfigError: a tariff is missing or invalid, or the time series interval cannot bill it.
    """
    if scenario.economics is None:
        return None
    refs = scenario.station_tariffs
    names = scenario.station_names
    missing = [n for n, r in zip(names, refs, strict=True) if r is None]
    if missing:
        raise ConfigError(
            f"economics: stations {missing} have no tariff; set economics.tariff or stations[i].tariff "
            f"(built-in: {', '.join(builtin_tariff_names())})"
        )
    cache: dict[str, TariffTable] = {}
    out = []
    ts = scenario.output.timeseries_interval_s
    for name, ref in zip(names, refs, strict=True):
        assert ref is not None
        if ref not in cache:
            cfg = load_tariff(ref)
            if SECONDS_PER_HOUR % ts or cfg.demand_interval_s % ts:
                raise ConfigError(
                    f"stations {name!r}: tariff {ref!r} bills demand on {cfg.demand_interval_s}-s averages, but "
                    f"output.timeseries_interval_s = {ts}; set it to a divisor of 3600 and {cfg.demand_interval_s} "
                    f"(e.g. {min(900, cfg.demand_interval_s)})"
                )
            cache[ref] = tariff_table(cfg)
        out.append(cache[ref])
    return out
