"""Costs, profit and net present value of a run (pure functions over its recorded series).

Cash flows, each at the time it falls due (the end of the interval it belongs to):

- revenue: fares of completed jobs (the time series' cumulative revenue, differenced);
- electricity: every station's monthly bill (`evfleet.economics.tariff.bill`): energy and export per
  interval, demand charges and fixed fees at the end of the billing month (or of the run);
- batteries (`EconomicsConfig.battery_cost`): "replacement" = one new pack (pack price x nameplate kWh)
  per retirement, when it happens; "residual" = the pack value at the start (t = 0) minus the residual
  value at the horizon (discounted);
- vehicle-days: a fixed cost per vehicle in service per day.

profit = revenue - (electricity + batteries + vehicle-days); npv = the same flows discounted at
(1 + discount_rate) ** -(t / 365 days).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from evfleet.arrays import F64, I64
from evfleet.config.economics import EconomicsConfig
from evfleet.economics.tariff import Bill, TariffTable, bill, period_label, price_at
from evfleet.units import SECONDS_PER_DAY, SECONDS_PER_HOUR, SECONDS_PER_YEAR

YEAR_S = SECONDS_PER_YEAR


def discount_factor(t_s: npt.ArrayLike, rate: float) -> F64:
    """(1 + rate) ** -(t / 365 days).

    >>> discount_factor([0, 365 * 86_400], 0.1).round(6).tolist()
    [1.0, 0.909091]
    """
    return np.power(1.0 + rate, -np.asarray(t_s, dtype=np.float64) / YEAR_S)


def pack_value_fraction(soh: npt.ArrayLike, eol_soh: float) -> F64:
    """Remaining value of a pack as a fraction of a new one: (soh - eol) / (1 - eol), clipped to [0, 1].

    >>> pack_value_fraction([1.0, 0.85, 0.6], 0.7).round(6).tolist()
    [1.0, 0.5, 0.0]
    """
    return np.clip((np.asarray(soh, dtype=np.float64) - eol_soh) / (1.0 - eol_soh), 0.0, 1.0)


class RunSeries(NamedTuple):
    """What the cost model reads of a run.

    Attributes:
        time_s: start of each time-series interval, s, shape (n,).
        interval_s: interval length, s.
        station_kw: mean grid power of each station per interval, kW, shape (n, m).
        revenue_cum: cumulative revenue at each interval's end, shape (n,).
        n_retired: retired vehicles at each interval's end, shape (n,).
        n_vehicles: fleet size.
        capacity_nominal_kwh: nameplate capacity of one pack, kWh.
        soh_start, soh_end: SoH of each vehicle at t = 0 and at the horizon, shape (n_vehicles,).
        start_epoch_s: calendar time of t = 0 (naive local), s since 1970-01-01.
    """

    time_s: I64
    interval_s: int
    station_kw: F64
    revenue_cum: F64
    n_retired: I64
    n_vehicles: int
    capacity_nominal_kwh: float
    soh_start: F64
    soh_end: F64
    start_epoch_s: int


class Costs(NamedTuple):
    """Cost and profit totals (`summary_items`) and the bills behind them (`bill_table`)."""

    summary: dict[str, float]
    bills: list[Bill]


def run_costs(cfg: EconomicsConfig, tariffs: Sequence[TariffTable], series: RunSeries,
              eol_soh: float) -> Costs:
    """Costs, profit and NPV of a run (see the module docstring).

    Args:
        cfg: the [economics] settings.
        tariffs: one tariff per station.
        series: the run's recorded series.
        eol_soh: SoH at which a pack is worth nothing (residual value).
    """
    t = series.time_s
    end = t + series.interval_s
    r = cfg.discount_rate
    df_end = discount_factor(end, r)
    bills = [bill(tab, t, series.station_kw[:, s], series.interval_s, series.start_epoch_s)
             for s, tab in enumerate(tariffs)]
    energy = demand = fixed = export = elec_npv = 0.0
    for s, b in enumerate(bills):
        tab = tariffs[s]
        energy += float(b.energy_cost.sum())
        export += float(b.export_credit.sum())
        demand += float(b.demand_cost.sum())
        fixed += float(b.fixed_cost.sum())
        # energy and export per interval; demand and fixed at the end of each billing month
        p = series.station_kw[:, s] * (series.interval_s / SECONDS_PER_HOUR)
        pi, pe = price_at(tab, t, series.start_epoch_s)
        flow = np.where(p > 0.0, p * pi, p * pe)
        elec_npv += float(flow @ df_end) + float((b.demand_cost + b.fixed_cost) @ discount_factor(b.last_s, r))
    rev = np.diff(series.revenue_cum, prepend=0.0)
    revenue = float(series.revenue_cum[-1]) if t.size else 0.0
    in_service = series.n_vehicles - series.n_retired.astype(np.float64)
    vd = cfg.vehicle_day_cost * in_service * (series.interval_s / SECONDS_PER_DAY)
    pack = cfg.pack_cost_per_kwh * series.capacity_nominal_kwh
    if cfg.battery_cost == "replacement":
        new = np.diff(series.n_retired.astype(np.float64), prepend=0.0)
        batt = pack * float(new.sum())
        batt_npv = pack * float(new @ df_end)
    else:
        v0 = pack_value_fraction(series.soh_start, eol_soh).sum()
        v1 = pack_value_fraction(series.soh_end, eol_soh).sum()
        t_end = int(end[-1]) if t.size else 0
        batt = pack * float(v0 - v1)
        batt_npv = pack * float(v0 - v1 * discount_factor([t_end], r)[0])
    electricity = energy + demand + fixed - export
    operating = electricity + batt + float(vd.sum())
    npv = float(rev @ df_end) - elec_npv - batt_npv - float(vd @ df_end)
    summary = {
        "energy_cost": energy,
        "export_credit": export,
        "demand_charges": demand,
        "fixed_fees": fixed,
        "electricity_cost": electricity,
        "battery_cost": batt,
        "vehicle_day_costs": float(vd.sum()),
        "operating_cost": operating,
        "profit": revenue - operating,
        "npv": npv,
        "discount_rate": r,
    }
    return Costs(summary, bills)


def bill_table(bills: Sequence[Bill], station_names: Sequence[str]) -> dict[str, Any]:
    """The bills as columns (bill.parquet): one row per station and billing month."""
    cols: dict[str, list[Any]] = {k: [] for k in (
        "station", "period", "import_kwh", "export_kwh", "energy_cost", "export_credit", "demand_kw_peak",
        "demand_cost", "fixed_cost", "total")}
    for name, b in zip(station_names, bills, strict=True):
        k = b.period.shape[0]
        cols["station"] += [name] * k
        cols["period"] += period_label(b.period)
        cols["import_kwh"] += b.import_kwh.tolist()
        cols["export_kwh"] += b.export_kwh.tolist()
        cols["energy_cost"] += b.energy_cost.tolist()
        cols["export_credit"] += b.export_credit.tolist()
        peak = b.demand_kw.max(axis=1) if b.demand_kw.shape[1] else np.zeros(k)
        cols["demand_kw_peak"] += peak.tolist()
        cols["demand_cost"] += b.demand_cost.tolist()
        cols["fixed_cost"] += b.fixed_cost.tolist()
        cols["total"] += b.total.tolist()
    return {k: np.asarray(v) for k, v in cols.items()}
