"""Numpy-level wrappers of the battery kernel for callers that are not compiled (tests, notebooks).

Each wrapper validates and broadcasts its inputs, then runs one compiled loop over the entries in order.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
import numpy.typing as npt

from evfleet.arrays import F64, I64
from evfleet.battery import kernel
from evfleet.battery.presets import load_lfp_table
from evfleet.battery.state import (
    CH_CHG_C,
    CH_DIS_C,
    CH_DODMAX,
    CH_DODMIN,
    CH_TMAX,
    CH_TMIN,
    BatteryParams,
    BatteryState,
    ModelId,
)
from evfleet.errors import SimulationError

#: kernel.apply_segment inlined into the loop below: a compiled call passes BatteryParams and BatteryState
#: (~170 words) on every segment, ~80 ns, as much as the segment's own work (benchmarks/bench_battery.py).
#: Same function and options (the loop is compiled without NRT too), so the same results; numba inlines
#: its IR, so this dispatcher is never compiled (or cached) on its own. (Options as dicts: numba's type
#: stubs do not list _nrt, see kernel.py.)
_INLINE_OPTIONS: dict[str, Any] = {**kernel._STATEFUL_OPTIONS, "cache": False, "inline": "always"}
_LOOP_OPTIONS: dict[str, Any] = {"cache": True, "_nrt": False}
_apply_segment_inline = nb.njit(**_INLINE_OPTIONS)(kernel.apply_segment.py_func)


@nb.njit(**_LOOP_OPTIONS)
def _apply_many(p: BatteryParams, st: BatteryState, idx: I64, de: F64, dur: F64,
                temp: F64, out: F64) -> None:
    for i in range(idx.shape[0]):
        out[i] = _apply_segment_inline(p, st, idx[i], de[i], dur[i], temp[i])


@nb.njit(cache=True)
def _idle_many(p: BatteryParams, st: BatteryState, idx: I64, dur: F64, temp: F64,
               out: F64) -> None:
    for i in range(idx.shape[0]):
        out[i] = kernel.idle(p, st, idx[i], dur[i], temp[i])


@nb.njit(cache=True)
def _charge_many(p: BatteryParams, st: BatteryState, idx: I64, p_kw: F64, dur: F64,
                 target: F64, temp: F64, e_out: F64, t_out: F64) -> None:
    for i in range(idx.shape[0]):
        e_out[i], t_out[i] = kernel.charge_for(p, st, idx[i], p_kw[i], dur[i], target[i], temp[i])


def _index(st: BatteryState, idx: npt.ArrayLike) -> I64:
    out = np.ascontiguousarray(np.atleast_1d(np.asarray(idx)), dtype=np.int64)
    n = st.capacity_kwh.shape[0]
    bad = (out < 0) | (out >= n)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SimulationError(f"battery: vehicle index idx[{i}] = {out[i]} is outside 0..{n - 1}")
    return out


def _column(name: str, value: float | npt.ArrayLike, m: int) -> F64:
    arr = np.asarray(value, dtype=np.float64)
    try:
        return np.ascontiguousarray(np.broadcast_to(arr, (m,)), dtype=np.float64)
    except ValueError:
        raise SimulationError(f"battery: {name} has shape {arr.shape}, expected a scalar or ({m},)") from None


def apply_segments(
    p: BatteryParams,
    st: BatteryState,
    idx: npt.ArrayLike,
    de_kwh: float | npt.ArrayLike,
    dur_h: float | npt.ArrayLike,
    temp_c: float | npt.ArrayLike = 25.0,
) -> F64:
    """Apply segments (vehicle idx[i], energy de_kwh[i] over dur_h[i]) in the given order.

    Args:
        p: battery parameters.
        st: battery state (mutated in place).
        idx: vehicle index per segment, shape (m,); repeats are applied in order (chronological).
        de_kwh: battery-side energy per segment, kWh (+ charge, - discharge), scalar or (m,).
        dur_h: active duration per segment, h, scalar or (m,).
        temp_c: temperature per segment, deg C, scalar or (m,).

    Returns:
        Capacity lost per segment, kWh, shape (m,).

    Raises:
        SimulationError: an index is outside the state, or a segment moves energy in no (or a
            non-finite) time.

    >>> from evfleet.battery import make_params, new_state
    >>> from evfleet.config import BatteryConfig, VehicleConfig
    >>> p = make_params(BatteryConfig(), VehicleConfig())
    >>> st = new_state(1, p, soc0=1.0)
    >>> loss = apply_segments(p, st, [0, 0], [-71.7, 71.7], [2.0, 2.0])
    >>> round(float(loss.sum() / 71.7), 10)  # one reference cycle = L_EoL / N_cref
    0.0003898635
    """
    i = _index(st, idx)
    m = i.shape[0]
    de = _column("de_kwh", de_kwh, m)
    dur = _column("dur_h", dur_h, m)
    bad = ~np.isfinite(de) | ~np.isfinite(dur) | ((dur <= 0.0) & (de != 0.0))
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise SimulationError(
            f"battery: segment {j} (vehicle {i[j]}) has de_kwh = {float(de[j])!r} over dur_h = {float(dur[j])!r}; "
            "energy needs a finite, positive duration (its C-rate is |dE| / dur_h)"
        )
    out = np.zeros(m)
    _apply_many(p, st, i, de, dur, _column("temp_c", temp_c, m), out)
    return out


def idle_all(
    p: BatteryParams,
    st: BatteryState,
    idx: npt.ArrayLike,
    dur_h: float | npt.ArrayLike,
    temp_c: float | npt.ArrayLike = 25.0,
) -> F64:
    """Rest vehicles idx for dur_h (calendar aging only); returns capacity lost per entry, kWh."""
    i = _index(st, idx)
    m = i.shape[0]
    out = np.zeros(m)
    _idle_many(p, st, i, _column("dur_h", dur_h, m), _column("temp_c", temp_c, m), out)
    return out


def charge_all(
    p: BatteryParams,
    st: BatteryState,
    idx: npt.ArrayLike,
    p_batt_kw: float | npt.ArrayLike,
    dur_h: float | npt.ArrayLike,
    target_soc: float | npt.ArrayLike = 1.0,
    temp_c: float | npt.ArrayLike = 25.0,
) -> tuple[F64, F64]:
    """Charge vehicles idx under the taper (kernel.charge_for per entry, in order).

    Returns:
        (energy_kwh, time_used_h) per entry: battery-side energy stored and charging time.
    """
    i = _index(st, idx)
    m = i.shape[0]
    e = np.zeros(m)
    t = np.zeros(m)
    _charge_many(
        p, st, i, _column("p_batt_kw", p_batt_kw, m), _column("dur_h", dur_h, m),
        _column("target_soc", target_soc, m), _column("temp_c", temp_c, m), e, t,
    )
    return e, t


def soh(p: BatteryParams, st: BatteryState) -> F64:
    """State of health Q_bar / Q_nom per vehicle, fraction."""
    return st.capacity_kwh / p.capacity_nom_kwh


def soc(st: BatteryState) -> F64:
    """State of charge E / Q_bar per vehicle, fraction (0 where the capacity is 0)."""
    q = st.capacity_kwh
    return np.divide(st.energy_kwh, q, out=np.zeros_like(q), where=q > 0.0)


def max_charge_kw_array(p: BatteryParams, soc: npt.ArrayLike) -> F64:
    """Vectorised kernel.max_charge_kw: CC-CV taper limit per SoC, battery side, kW."""
    s = np.asarray(soc, dtype=np.float64)
    if p.taper_knee_soc >= 1.0:
        return np.full(s.shape, p.max_charge_kw)
    frac = np.clip((s - p.taper_knee_soc) / (1.0 - p.taper_knee_soc), 0.0, 1.0)
    return np.asarray(p.max_charge_kw + (p.taper_end_kw - p.max_charge_kw) * frac, dtype=np.float64)


def drive_energy_kwh(p: BatteryParams, distance_km: float | npt.ArrayLike) -> F64:
    """Battery-side energy to drive distance_km, kWh (consumption_kwh_per_km x distance)."""
    return np.asarray(distance_km, dtype=np.float64) * p.consumption_kwh_per_km


@nb.njit(cache=True)
def _temperatures(p: BatteryParams, t_s: F64, out: F64) -> None:
    for i in range(t_s.shape[0]):
        out[i] = kernel.temperature_c(p, t_s[i])


def temperature_c_array(p: BatteryParams, t_s: npt.ArrayLike) -> F64:
    """Vectorised kernel.temperature_c: profile temperature at times t_s (s from start), deg C."""
    t = np.asarray(t_s, dtype=np.float64)
    flat = np.ascontiguousarray(t.ravel())
    out = np.empty_like(flat)
    _temperatures(p, flat, out)
    return out.reshape(t.shape)


def validity_warnings(p: BatteryParams, st: BatteryState) -> list[str]:
    """Ways in which a run under nrel_lfp_250ah left the model's experimental range, one line each.

    Compares the extremes the kernel recorded per vehicle (largest charge and discharge C-rate,
    cycling temperatures, chunk depth of discharge) with the [validity] table of
    params/nrel_lfp_250ah.toml. Empty for the other models and for runs inside the range.
    """
    if p.model_id != ModelId.NREL_LFP_250AH or st.chunk.shape[0] == 0:
        return []
    v = load_lfp_table().validity
    ch = st.chunk
    out: list[str] = []
    name = "nrel_lfp_250ah (BLAST-Lite Lfp_Gr_250AhPrismatic)"
    chg, dis = float(ch[:, CH_CHG_C].max()), float(ch[:, CH_DIS_C].max())
    if chg > v["max_charge_c_rate_per_h"]:
        n = int((ch[:, CH_CHG_C] > v["max_charge_c_rate_per_h"]).sum())
        out.append(f"{name}: charging at up to {chg:.2f} C (on {n} vehicles) exceeds the fitted "
                   f"{v['max_charge_c_rate_per_h']:g} C")
    if dis > v["max_discharge_c_rate_per_h"]:
        out.append(f"{name}: discharging at up to {dis:.2f} C exceeds the fitted {v['max_discharge_c_rate_per_h']:g} C")
    t_lo, t_hi = v["cycling_temperature_c"]
    tmin, tmax = float(ch[:, CH_TMIN].min()), float(ch[:, CH_TMAX].max())
    if np.isfinite(tmin) and (tmin < t_lo or tmax > t_hi):
        out.append(f"{name}: cycling at {tmin:.1f}..{tmax:.1f} C leaves the tested {t_lo:g}..{t_hi:g} C "
                   "(its cycle term extrapolates poorly there)")
    d_lo, d_hi = v["dod"]
    dmin, dmax = float(ch[:, CH_DODMIN].min()), float(ch[:, CH_DODMAX].max())
    if np.isfinite(dmin) and (dmin < d_lo or dmax > d_hi):
        out.append(f"{name}: daily depth of discharge {dmin:.2f}..{dmax:.2f} leaves the tested {d_lo:g}..{d_hi:g}")
    return out
