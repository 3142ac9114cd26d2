"""Numba-friendly battery parameters and per-vehicle battery state (spec battery-degradation.md 3.1).

`BatteryParams` is a NamedTuple of ints, floats, bools and small tuples of floats (the stage tables; no
arrays, so numba passes it without reference counting), ready for `@numba.njit` functions (see
evfleet.battery.kernel). `BatteryState` is a struct of
per-vehicle arrays, mutated in place by the kernel.
"""

from __future__ import annotations

import math
import warnings
from enum import IntEnum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evfleet.arrays import F64, I64
from evfleet.battery.presets import load_climate, load_lfp_table, load_stage_table
from evfleet.config.battery import BatteryConfig, DegradationName
from evfleet.config.fleet import VehicleConfig
from evfleet.errors import ConfigError

#: Rainflow residual capacity per vehicle: at most 32 turning points survive a push (spec 3.4), plus one
#: slot for the point being pushed.
RF_MAX = 32
RF_SIZE = RF_MAX + 1

#: Columns of BatteryState.chunk: the open chunk of nrel_lfp_250ah (battery hours, EFC, SoC range,
#: time integrals of the calendar rate and of the cycle temperature factor, SoC moved above the rest
#: C-rate, direction of the last segment), then the run's extremes checked against the validity range
#: (largest charge / discharge C-rate, coldest / hottest cycling temperature, smallest / largest
#: chunk DoD). The kernel (evfleet.battery.kernel) indexes it with the same numbers.
CH_H, CH_EFC, CH_SMIN, CH_SMAX, CH_KCAL, CH_KTEMP, CH_MOVED, CH_DIR = range(8)
CH_CHG_C, CH_DIS_C, CH_TMIN, CH_TMAX, CH_DODMIN, CH_DODMAX = range(8, 14)
CH_SIZE = 14

#: deg C to K.
KELVIN_OFFSET = 273.15


class ModelId(IntEnum):
    """Degradation model ids as the compiled kernel sees them (spec section 3.5)."""

    WAN_RAINFLOW = 0
    WAN_KERNEL = 1
    YUHAS2025_REFERENCE = 2
    NREL_LFP_250AH = 3


class TempMode(IntEnum):
    """How the temperature stress factor reads T (spec section 3.4)."""

    CELSIUS = 0
    KELVIN = 1
    OFF = 2


class KernelVar(IntEnum):
    """The SoC variable of `wan_kernel`: SoC (as coded) or 1 - SoC (as printed)."""

    SOC = 0
    DOD_FROM_FULL = 1


#: Typed registry from the config's model name to the kernel's id; "paper_printed" is refused upstream.
MODEL_IDS: dict[DegradationName, ModelId] = {
    "wan_rainflow": ModelId.WAN_RAINFLOW,
    "wan_kernel": ModelId.WAN_KERNEL,
    "yuhas2025_reference": ModelId.YUHAS2025_REFERENCE,
    "nrel_lfp_250ah": ModelId.NREL_LFP_250AH,
}
TEMP_MODES = {"celsius": TempMode.CELSIUS, "kelvin": TempMode.KELVIN, "off": TempMode.OFF}
KERNEL_VARS = {"soc": KernelVar.SOC, "dod_from_full": KernelVar.DOD_FROM_FULL}


class BatteryParams(NamedTuple):
    """Every constant the battery kernel needs, resolved from BatteryConfig + VehicleConfig.

    Attributes:
        model_id: ModelId of the degradation model.
        kernel_var: KernelVar of wan_kernel.
        soh_above: (s1, s2): stage 1 while SoH > s1, stage 2 while SoH > s2, else stage 3; fraction.
        inv_alpha: 1/alpha_k of the 3 stages (the reference variant's alphas for yuhas2025_reference).
        inv_beta: 1/beta_k of the 3 stages.
        psi: psi_k of the 3 stages, in the unit of T (deg C).
        damage_per_cycle: l_eol / n_cref, fraction of nameplate lost per reference full cycle.
        n_cref: reference cycles to end of life (the reference variant's kWh divisor), cycles.
        kappa: cycle_aging_scale multiplier, dimensionless.
        c_lo_per_h, c_hi_per_h: C-rate clamp of the stress factor, 1/h.
        c_ref_per_h: reference C-rate, 1/h.
        temp_mode: TempMode.
        t_lo_c, t_hi_c: temperature clamp of the stress factor, deg C.
        t_ref_c: reference temperature, deg C.
        calendar: whether the sqrt-time calendar term is on.
        cal_k_ref_per_sqrt_yr: calendar rate at SoC 0.5 and T_ref, 1/sqrt(yr).
        cal_a_soc: SoC sensitivity of the calendar rate, dimensionless.
        cal_ea_over_r_k: activation energy over R, K.
        temp_mean_c: mean temperature of the profile, deg C.
        temp_daily_amp_c: daily cosine amplitude, deg C.
        temp_daily_peak_h: hour (from scenario start) of the daily maximum, h.
        temp_seasonal_amp_c: yearly cosine amplitude, deg C.
        temp_seasonal_peak_day: day (from scenario start) of the seasonal maximum, days.
        climate: whether the city-climate profile replaces the constant + cosine profile.
        climate_mean_c: monthly normal daily mean, Jan..Dec, deg C (zeros without a climate).
        climate_range_c: monthly normal daily range max - min, Jan..Dec, deg C.
        start_day_of_year: calendar day (0 = 1 January) of scenario time 0, days.
        lfp: p1, p2, p3, pcal, p4, p5, p6, p7, p8, pcyc of nrel_lfp_250ah (units in its file).
        lfp_chunk_h: longest chunk of battery time between nrel_lfp_250ah state updates, h.
        lfp_chunk_efc: EFC after which a chunk closes at the next SoC reversal.
        lfp_rest_c_per_h: |dSoC/dt| below this is rest in the chunk's mean C-rate, 1/h.
        lfp_temp_c: the temperature for which the next three are precomputed: temp_mean_c (the constant
            temperature of a run without climate or cosines), deg C.
        lfp_exp_cal: exp(p2/T) at lfp_temp_c (T in K), dimensionless.
        lfp_lam: p3/T at lfp_temp_c, 1/V.
        lfp_exp_cyc: exp(p7/T) + exp(-p8/T) at lfp_temp_c, dimensionless.
        capacity_nom_kwh: nameplate capacity Q_nom, kWh.
        consumption_kwh_per_km: battery-side driving consumption, kWh/km.
        max_charge_kw: vehicle (battery-side) charging limit below the taper knee, kW.
        taper_knee_soc: CC-CV knee, fraction.
        taper_end_kw: charging limit at SoC 1, kW (taper_end_c_rate x Q_nom, at most max_charge_kw).
    """

    model_id: int
    kernel_var: int
    soh_above: tuple[float, ...]
    inv_alpha: tuple[float, ...]
    inv_beta: tuple[float, ...]
    psi: tuple[float, ...]
    damage_per_cycle: float
    n_cref: float
    kappa: float
    c_lo_per_h: float
    c_hi_per_h: float
    c_ref_per_h: float
    temp_mode: int
    t_lo_c: float
    t_hi_c: float
    t_ref_c: float
    calendar: bool
    cal_k_ref_per_sqrt_yr: float
    cal_a_soc: float
    cal_ea_over_r_k: float
    temp_mean_c: float
    temp_daily_amp_c: float
    temp_daily_peak_h: float
    temp_seasonal_amp_c: float
    temp_seasonal_peak_day: float
    climate: bool
    climate_mean_c: tuple[float, ...]
    climate_range_c: tuple[float, ...]
    start_day_of_year: float
    lfp: tuple[float, ...]
    lfp_chunk_h: float
    lfp_chunk_efc: float
    lfp_rest_c_per_h: float
    lfp_temp_c: float
    lfp_exp_cal: float
    lfp_lam: float
    lfp_exp_cyc: float
    capacity_nom_kwh: float
    consumption_kwh_per_km: float
    max_charge_kw: float
    taper_knee_soc: float
    taper_end_kw: float


class BatteryState(NamedTuple):
    """Per-vehicle battery state (struct of arrays, indexed by vehicle), mutated in place by the kernel.

    Invariants: capacity_kwh = Q_nom (1 - q_init - q_cyc - q_cal) floored at 0; 0 <= energy_kwh <=
    capacity_kwh; rf[v, rf_len[v] - 1] is the rainflow signal s (spec 3.1), which starts at the initial
    SoC and moves only with energy flow.

    Attributes:
        capacity_kwh: current capacity Q_bar, shape (n,), kWh.
        energy_kwh: stored energy E, shape (n,), kWh.
        q_init: capacity already lost at creation (1 - soh0), shape (n,), fraction of Q_nom.
        q_cyc: accumulated cycle loss, shape (n,), fraction of Q_nom.
        q_cal: accumulated calendar loss, shape (n,), fraction of Q_nom.
        fec: full equivalent cycles sum |dE| / (2 Q_nom), shape (n,).
        rf: rainflow residual (turning points of s), shape (n, RF_SIZE), SoC units.
        rf_len: number of valid entries of each rf row (>= 1), shape (n,).
        rf_tail: cache of the last residual range's d^(1/alpha) and the 1/alpha it used, shape (n, 2);
            a speed-up only (a stale or zero entry is recomputed).
        chunk: open nrel_lfp_250ah chunk and the run's validity extremes, shape (n, CH_SIZE) (columns
            CH_*; unused by the other models).
    """

    capacity_kwh: F64
    energy_kwh: F64
    q_init: F64
    q_cyc: F64
    q_cal: F64
    fec: F64
    rf: F64
    rf_len: I64
    rf_tail: F64
    chunk: F64


#: BatteryParams fields that make_params copies unchanged from BatteryConfig: (field, config field).
_FROM_BATTERY: tuple[tuple[str, str], ...] = (
    ("n_cref", "n_cref"), ("kappa", "cycle_aging_scale"), ("c_lo_per_h", "c_clamp_lo_per_h"),
    ("c_hi_per_h", "c_clamp_hi_per_h"), ("c_ref_per_h", "c_ref_per_h"), ("t_lo_c", "t_clamp_lo_c"),
    ("t_hi_c", "t_clamp_hi_c"), ("t_ref_c", "t_ref_c"), ("calendar", "calendar"),
    ("cal_k_ref_per_sqrt_yr", "calendar_k_ref_per_sqrt_yr"), ("cal_a_soc", "calendar_a_soc"),
    ("cal_ea_over_r_k", "calendar_ea_over_r_k"), ("temp_mean_c", "temperature_c"),
    ("temp_daily_amp_c", "temperature_daily_amplitude_c"), ("temp_daily_peak_h", "temperature_daily_peak_h"),
    ("temp_seasonal_amp_c", "temperature_seasonal_amplitude_c"),
    ("temp_seasonal_peak_day", "temperature_seasonal_peak_day"), ("lfp_temp_c", "temperature_c"),
)
#: ... and from VehicleConfig.
_FROM_VEHICLE: tuple[tuple[str, str], ...] = (
    ("capacity_nom_kwh", "capacity_kwh"), ("consumption_kwh_per_km", "consumption_kwh_per_km"),
    ("max_charge_kw", "max_charge_kw"), ("taper_knee_soc", "taper_knee_soc"),
)


def make_params(battery: BatteryConfig, vehicle: VehicleConfig, start_day_of_year: float = 0.0) -> BatteryParams:
    """Resolve the kernel constants from the battery and vehicle configs and the stage-parameter file.

    Warns (UserWarning) when the configured temperature range leaves the parameter set's validity range
    (the stress factor is clamped there, so results are extrapolations).

    Args:
        battery: degradation model and constants.
        vehicle: pack size, consumption, charging limit and taper.
        start_day_of_year: calendar day (0 = 1 January) of scenario time 0, for the climate profile.

    Returns:
        A fresh BatteryParams (immutable: scalars and tuples).

    Raises:
        ConfigError: the parameter file is missing or malformed, or the reference variant is asked to
            evaluate its deg C temperature factor at or below 0 C.

    >>> p = make_params(BatteryConfig(), VehicleConfig())
    >>> p.capacity_nom_kwh, round(p.damage_per_cycle, 10), round(p.taper_end_kw, 2)
    (71.7, 0.0003898635, 7.17)
    """
    table = load_stage_table(battery.parameter_set)
    if len(table.alpha) != 3:
        raise ConfigError(
            f"battery.parameter_set = {battery.parameter_set!r} has {len(table.alpha)} stages; the kernel "
            "implements the three-stage law of spec section 3.3 (stage thresholds soh_above = [a, b])"
        )
    model_id = MODEL_IDS[battery.model]
    alpha = table.reference_alpha if model_id == ModelId.YUHAS2025_REFERENCE else table.alpha
    climate = load_climate(battery.climate) if battery.climate != "none" else None
    if climate is None:
        swing = battery.temperature_daily_amplitude_c + battery.temperature_seasonal_amplitude_c
        t_lo, t_hi = battery.temperature_c - swing, battery.temperature_c + swing
    else:
        t_lo = min(m - 0.5 * r for m, r in zip(climate.mean_c, climate.range_c, strict=True))
        t_hi = max(m + 0.5 * r for m, r in zip(climate.mean_c, climate.range_c, strict=True))
    if model_id == ModelId.YUHAS2025_REFERENCE and t_lo <= 0.0:
        raise ConfigError(
            f"battery.model = 'yuhas2025_reference' with temperatures down to {t_lo:g} C: the authors' "
            "factor exp(-psi (1/T - 1/25)) takes T in deg C unclamped and is singular at 0 C "
            "(spec section 2.2); use wan_rainflow (clamped) or keep temperatures above 0 C"
        )
    lfp = load_lfp_table()
    # nrel_lfp_250ah's temperature terms at the constant temperature, as the kernel computes them (its
    # _lfp_temperature_terms; same expressions, so the kernel's results do not depend on the shortcut)
    t_k = battery.temperature_c + KELVIN_OFFSET
    v_lo, v_hi = table.validity_temperature_c
    # nrel_lfp_250ah checks its own validity range over the run (arrays.validity_warnings)
    if model_id != ModelId.NREL_LFP_250AH and battery.temp_mode != "off" and (t_lo < v_lo or t_hi > v_hi):
        warnings.warn(
            f"battery temperatures {t_lo:g}..{t_hi:g} C leave the validity range {v_lo:g}..{v_hi:g} C of "
            f"parameter set {table.name!r}; the stress factor is clamped to "
            f"[{battery.t_clamp_lo_c:g}, {battery.t_clamp_hi_c:g}] C",
            UserWarning,
            stacklevel=2,
        )
    return BatteryParams(
        **{f: getattr(battery, c) for f, c in _FROM_BATTERY},
        **{f: getattr(vehicle, c) for f, c in _FROM_VEHICLE},
        model_id=int(model_id),
        kernel_var=int(KERNEL_VARS[battery.kernel_var]),
        soh_above=tuple(table.soh_above),
        inv_alpha=tuple(1.0 / a for a in alpha),
        inv_beta=tuple(1.0 / b for b in table.beta),
        psi=tuple(table.psi),
        damage_per_cycle=battery.l_eol / battery.n_cref,
        temp_mode=int(TEMP_MODES[battery.temp_mode]),
        climate=climate is not None,
        climate_mean_c=climate.mean_c if climate else (0.0,) * 12,
        climate_range_c=climate.range_c if climate else (0.0,) * 12,
        start_day_of_year=float(start_day_of_year),
        lfp=lfp.coef,
        lfp_chunk_h=lfp.chunk_max_h,
        lfp_chunk_efc=lfp.chunk_max_efc,
        lfp_rest_c_per_h=lfp.rest_c_rate_per_h,
        lfp_exp_cal=math.exp(lfp.coef[1] / t_k),
        lfp_lam=lfp.coef[2] / t_k,
        lfp_exp_cyc=math.exp(lfp.coef[7] / t_k) + math.exp(-lfp.coef[8] / t_k),
        taper_end_kw=min(vehicle.taper_end_c_rate_per_h * vehicle.capacity_kwh, vehicle.max_charge_kw),
    )


def _per_vehicle(
    name: str, value: float | npt.ArrayLike, n: int, lo: float, hi: float, lo_open: bool
) -> F64:
    arr = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)), dtype=np.float64)
    bad = ~np.isfinite(arr) | (arr <= lo if lo_open else arr < lo) | (arr > hi)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        left = "(" if lo_open else "["
        raise ConfigError(f"new_state: {name}[{i}] = {float(arr[i])!r} is out of range: allowed {left}{lo}, {hi}]")
    return arr


def new_state(
    n: int, params: BatteryParams, soc0: float | npt.ArrayLike = 1.0, soh0: float | npt.ArrayLike = 1.0
) -> BatteryState:
    """Allocate the battery state of `n` vehicles.

    Args:
        n: number of vehicles.
        params: resolved battery parameters (for Q_nom).
        soc0: initial SoC, scalar or shape (n,), fraction of the initial capacity in [0, 1].
        soh0: initial SoH, scalar or shape (n,), fraction of Q_nom in (0, 1]; the missing part is recorded
            in q_init, so the stage selection starts from it.

    Returns:
        A fresh BatteryState; the rainflow signal starts at soc0.

    Raises:
        ConfigError: n < 0 or soc0/soh0 out of range (the message names the index).

    >>> st = new_state(2, make_params(BatteryConfig(), VehicleConfig()), soc0=0.5, soh0=[1.0, 0.9])
    >>> st.energy_kwh.round(3).tolist(), st.rf_len.tolist()
    ([35.85, 32.265], [1, 1])
    """
    if n < 0:
        raise ConfigError(f"new_state: n = {n} must be >= 0")
    soc = _per_vehicle("soc0", soc0, n, 0.0, 1.0, lo_open=False)
    sohv = _per_vehicle("soh0", soh0, n, 0.0, 1.0, lo_open=True)
    q_init = 1.0 - sohv
    capacity = params.capacity_nom_kwh * (1.0 - q_init)  # the kernel's formula, bit for bit
    rf = np.zeros((n, RF_SIZE), dtype=np.float64)
    rf[:, 0] = soc
    chunk = np.zeros((n, CH_SIZE), dtype=np.float64)
    chunk[:, CH_SMIN] = soc
    chunk[:, CH_SMAX] = soc
    chunk[:, [CH_TMIN, CH_DODMIN]] = np.inf
    chunk[:, [CH_TMAX, CH_DODMAX]] = -np.inf
    return BatteryState(
        capacity_kwh=capacity,
        energy_kwh=soc * capacity,
        q_init=q_init,
        q_cyc=np.zeros(n),
        q_cal=np.zeros(n),
        fec=np.zeros(n),
        rf=rf,
        rf_len=np.ones(n, dtype=np.int64),
        rf_tail=np.zeros((n, 2)),
        chunk=chunk,
    )


def copy_state(st: BatteryState) -> BatteryState:
    """Deep copy of a BatteryState (every array copied)."""
    return BatteryState(
        capacity_kwh=st.capacity_kwh.copy(),
        energy_kwh=st.energy_kwh.copy(),
        q_init=st.q_init.copy(),
        q_cyc=st.q_cyc.copy(),
        q_cal=st.q_cal.copy(),
        fec=st.fec.copy(),
        rf=st.rf.copy(),
        rf_len=st.rf_len.copy(),
        rf_tail=st.rf_tail.copy(),
        chunk=st.chunk.copy(),
    )

