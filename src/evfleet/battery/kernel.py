"""Compiled per-vehicle battery kernel: degradation segments, idle, CC-CV taper, charging, temperature.

Every public function is `@numba.njit` and works on one vehicle index `v` of a BatteryState (struct of
arrays, mutated in place) under a BatteryParams; both NamedTuples pass straight into numba. The formulas
are those of shared/specs/battery-degradation.md (sections cited per function).

Calling contract (spec 3.2): a tick may hold several charge/discharge segments; call `apply_segment`
once per constant-sign segment, in chronological order, with the time the energy actually flowed, and
`idle` for the rest of the tick. Never net a charge against a discharge. With that, `wan_rainflow` and
`wan_kernel` do not depend on the tick length. `yuhas2025_reference` is the authors' per-call formula:
valid only with 1-h ticks, one discharge call per trip leg and one call per charging tick, with
`dur_h` = the tick length (1 h), as their simulator does.

Performance notes: the state-mutating entry points (`apply_segment`, `idle`, `charge_for`) are compiled
with `_nrt=False`: they never allocate, and without it numba wraps every read of an array field of the
state in reference-count updates it often cannot prune (across branches and loops), which cost several
times the arithmetic (~0.5-1 us per segment before, measured with benchmarks/bench_battery.py).
BatteryParams holds no arrays (its 3-stage tables are tuples read at constant indices), the helpers are
inlined (`inline="always"`), the kernel does not raise (division by zero follows numpy semantics,
error_model="numpy", and the guards keep it unreachable), and `rf_tail` caches the last rainflow range's
power so that extending a half-cycle, the common case, costs one power instead of two. numba's on-disk
cache does not notice edits to functions called from another module: clear __pycache__ after editing.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from evfleet import units
from evfleet.arrays import F64, I64
from evfleet.battery.state import (
    CH_CHG_C,
    CH_DIR,
    CH_DIS_C,
    CH_DODMAX,
    CH_DODMIN,
    CH_EFC,
    CH_H,
    CH_KCAL,
    CH_KTEMP,
    CH_MOVED,
    CH_SMAX,
    CH_SMIN,
    CH_TMAX,
    CH_TMIN,
    KELVIN_OFFSET,
    RF_MAX,
    BatteryParams,
    BatteryState,
)
from evfleet.jit import njit

# Plain ints: numba freezes module-level globals as compile-time constants.
WAN_RAINFLOW = 0
WAN_KERNEL = 1
YUHAS2025_REFERENCE = 2
NREL_LFP_250AH = 3
TEMP_CELSIUS = 0
TEMP_KELVIN = 1
KERNEL_SOC = 0
# Float copies of the evfleet.units constants (exact), so the kernel's arithmetic stays in float64.
HOURS_PER_YEAR = float(units.HOURS_PER_YEAR)
HOURS_PER_DAY = float(units.HOURS_PER_DAY)
DAYS_PER_YEAR = float(units.DAYS_PER_YEAR)
SECONDS_PER_DAY = float(units.SECONDS_PER_DAY)
#: The reference code treats |I| <= 1e-5 kW as idle (no aging, no state change).
REFERENCE_IDLE_KW = 1e-5
DAYS_PER_MONTH = DAYS_PER_YEAR / 12.0
#: Battery-time slack (h) under which a chunk counts as full: sums of tick pieces miss 24 h by rounding.
CHUNK_EPS_H = 1e-9


def anode_potential_v(soc: F64) -> F64:
    """Graphite anode potential vs Li/Li+ at SoC, V (Safari & Delacourt 2011, as BLAST-Lite evaluates it).

    The anode lithiation is Xa = 0.0085 + SoC (0.78 - 0.0085), the stoichiometry BLAST-Lite assumes
    for every cell (after Schimpe et al. 2017).

    >>> [round(float(u), 4) for u in anode_potential_v(np.array([0.0, 0.5, 1.0]))]
    [0.6844, 0.1233, 0.0864]
    """
    xa = 8.5e-3 + soc * (0.78 - 8.5e-3)
    return np.asarray(
        0.6379
        + 0.5416 * np.exp(-305.5309 * xa)
        + 0.044 * np.tanh(-(xa - 0.1958) / 0.1088)
        - 0.1978 * np.tanh((xa - 1.0571) / 0.0854)
        - 0.6875 * np.tanh((xa + 0.0117) / 0.0529)
        - 0.0175 * np.tanh((xa - 0.5692) / 0.0875),
        dtype=np.float64,
    )


#: Ua tabulated on a uniform SoC grid; the kernel takes Ua piecewise linear between the nodes, which makes
#: the time integral of the calendar rate over a linear SoC ramp exact and additive (tick-independent).
#: A module-level array: numba freezes it into the compiled code as a constant.
UA_CELLS = 1000
UA_TABLE = anode_potential_v(np.linspace(0.0, 1.0, UA_CELLS + 1))
#: Ua's rise across each cell, UA_TABLE[i + 1] - UA_TABLE[i], V.
UA_STEP = np.diff(UA_TABLE)

#: Options of the state-mutating entry points. `_nrt=False` is numba's switch (leading underscore, but a
#: long-standing CPU target option) to compile without its reference-counting runtime; see the notes above.
_STATEFUL_OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy", "_nrt": False}
_stateful = nb.njit(**_STATEFUL_OPTIONS)


@njit(cache=True, error_model="numpy", _nrt=False)
def stage_of(p: BatteryParams, soh: float) -> int:
    """Stage index k (0-based): 0 if SoH > soh_above[0], 1 if SoH > soh_above[1], else 2 (spec 3.3)."""
    if soh > p.soh_above[0]:
        return 0
    if soh > p.soh_above[1]:
        return 1
    return 2


@njit(cache=True, error_model="numpy", _nrt=False)
def stage_value(table: tuple[float, ...], k: int) -> float:
    """table[k] of a 3-stage tuple, read at constant indices (a runtime tuple index compiles to a switch)."""
    if k == 0:
        return table[0]
    if k == 1:
        return table[1]
    return table[2]


@njit(cache=True, error_model="numpy", _nrt=False)
def c_rate_factor(p: BatteryParams, k: int, c_per_h: float) -> float:
    """C-rate stress factor f_C = (clip(c, c_lo, c_hi) / c_ref)^(1/beta_k) (spec 3.4).

    Args:
        p: battery parameters.
        k: stage index.
        c_per_h: mean C-rate |dE| / (dur_h Q_nom) of the segment, 1/h.
    """
    c = min(max(c_per_h, p.c_lo_per_h), p.c_hi_per_h)
    if c == p.c_ref_per_h:
        return 1.0
    return (c / p.c_ref_per_h) ** stage_value(p.inv_beta, k)


@njit(cache=True, error_model="numpy", _nrt=False)
def temperature_factor(p: BatteryParams, k: int, temp_c: float) -> float:
    """Temperature stress factor f_T = exp(-psi_k (1/T~ - 1/T_ref)), T~ clamped (spec 3.4).

    temp_mode celsius: T in deg C (as the authors coded); kelvin: T + 273.15; off: 1.
    """
    if p.temp_mode == TEMP_CELSIUS:
        t = min(max(temp_c, p.t_lo_c), p.t_hi_c)
        if t == p.t_ref_c:
            return 1.0
        return math.exp(-stage_value(p.psi, k) * (1.0 / t - 1.0 / p.t_ref_c))
    if p.temp_mode == TEMP_KELVIN:
        t = min(max(temp_c, p.t_lo_c), p.t_hi_c) + KELVIN_OFFSET
        return math.exp(-stage_value(p.psi, k) * (1.0 / t - 1.0 / (p.t_ref_c + KELVIN_OFFSET)))
    return 1.0


@njit(cache=True, error_model="numpy", _nrt=False)
def _rainflow_push(rf: F64, rf_len: I64, rf_tail: F64, v: int, x: float, ia: float) -> float:
    """Push signal value x onto row v of the rainflow residual; return the damage increment (spec 3.4).

    The increment is closed + D(R_after) - D(R_before) in reference-cycle units (multiply by L_EoL/N_cref)
    with D(R) = sum of half-cycles 0.5 d^ia over the residual, ia = 1/alpha_k. It is computed from the
    few terms each rule changes instead of re-summing R (the slow twin in tests/ re-sums): extending the
    last range, appending a range, freezing the oldest half (net zero: it moves from the residual to
    `closed`), and closing an inner 4-point cycle. rf_tail[v] caches (d^ia of the last range, ia), so
    the common case, extending the current half-cycle, costs one power instead of two.
    """
    n = rf_len[v]
    dd = 0.0
    last = rf[v, n - 1]
    tail = 0.0  # d^ia of the last range R[n-2] -> R[n-1]
    if n >= 2:
        tail = rf_tail[v, 0] if rf_tail[v, 1] == ia else abs(last - rf[v, n - 2]) ** ia
    if n == 1:
        if x != last:
            rf[v, 1] = x
            n = 2
            tail = abs(x - last) ** ia
            dd += 0.5 * tail
    else:
        prev = rf[v, n - 2]
        if (x - last) * (last - prev) > 0.0:
            grown = abs(x - prev) ** ia
            dd += 0.5 * (grown - tail)
            tail = grown
            rf[v, n - 1] = x
        elif x != last:
            rf[v, n] = x
            n += 1
            tail = abs(x - last) ** ia
            dd += 0.5 * tail
    while n > RF_MAX:
        for i in range(n - 1):
            rf[v, i] = rf[v, i + 1]
        n -= 1
    closing = True
    while closing and n >= 4:
        a = rf[v, n - 4]
        b = rf[v, n - 3]
        c = rf[v, n - 2]
        d = rf[v, n - 1]
        bc = abs(b - c)
        ab = abs(a - b)
        if bc <= ab and bc <= abs(c - d):
            spans = abs(a - d) ** ia  # the new last range A -> D
            dd += 0.5 * (spans - ab**ia + bc**ia - tail)  # tail = |C - D|^ia
            tail = spans
            rf[v, n - 3] = d
            n -= 2
        else:
            closing = False
    rf_len[v] = n
    rf_tail[v, 0] = tail
    rf_tail[v, 1] = ia
    return dd


@njit(cache=True, error_model="numpy", _nrt=False)
def calendar_loss(p: BatteryParams, q_cal: float, soc: float, temp_c: float, dur_h: float) -> float:
    """Calendar-loss increment over dur_h at mean SoC and temperature, sqrt-time law (spec 3.6).

    k_cal = k_ref (1 + a_soc (SoC - 0.5)) exp(-(Ea/R)(1/T_K - 1/T_ref,K)); t_eq = (q_cal/k_cal)^2;
    dq = k_cal (sqrt(t_eq + tau) - sqrt(t_eq)), written as k_cal tau / (sqrt(t_eq + tau) + sqrt(t_eq))
    to avoid cancellation at short steps. Returns 0 when the calendar term is off.
    """
    if not p.calendar or dur_h <= 0.0:
        return 0.0
    t_k = temp_c + KELVIN_OFFSET
    k_cal = (
        p.cal_k_ref_per_sqrt_yr
        * (1.0 + p.cal_a_soc * (soc - 0.5))
        * math.exp(-p.cal_ea_over_r_k * (1.0 / t_k - 1.0 / (p.t_ref_c + KELVIN_OFFSET)))
    )
    if k_cal <= 0.0:
        return 0.0
    t_eq = (q_cal / k_cal) ** 2
    tau = dur_h / HOURS_PER_YEAR
    return k_cal * tau / (math.sqrt(t_eq + tau) + math.sqrt(t_eq))


@njit(cache=True, error_model="numpy", _nrt=False)
def _wan_cycle_loss(p: BatteryParams, q: float, e0: float, rf: F64, rf_len: I64, rf_tail: F64,
                    v: int, de: float, dur_h: float, temp_c: float) -> float:
    """Cycle loss (fraction of Q_nom) of one clipped segment under wan_rainflow or wan_kernel (3.4, 3.5)."""
    k = stage_of(p, q / p.capacity_nom_kwh)
    ia = stage_value(p.inv_alpha, k)
    if p.model_id == WAN_RAINFLOW:
        dd = _rainflow_push(rf, rf_len, rf_tail, v, rf[v, rf_len[v] - 1] + de / q, ia)
    else:
        x0 = min(max(e0 / q, 0.0), 1.0)
        x1 = min(max((e0 + de) / q, 0.0), 1.0)
        if p.kernel_var != KERNEL_SOC:
            x0 = 1.0 - x0
            x1 = 1.0 - x1
        dd = 0.5 * abs(x1**ia - x0**ia)
    if dd <= 0.0:  # rounding only: the increment is >= 0 by majorisation (spec 3.4)
        return 0.0
    c = abs(de) / (dur_h * p.capacity_nom_kwh)
    return p.kappa * dd * p.damage_per_cycle * c_rate_factor(p, k, c) * temperature_factor(p, k, temp_c)


@njit(cache=True, error_model="numpy", _nrt=False)
def _ua_at(i: int, x: float) -> float:
    """Ua at SoC x inside table cell i (linear between the nodes), V."""
    return UA_TABLE[i] + (UA_TABLE[i + 1] - UA_TABLE[i]) * (x * UA_CELLS - i)


#: Below SERIES_Z, expm1(z) / z is its Taylor series to z^5, below SERIES_Z_WIDE to z^11 (truncation
#: error < z^6 / 5040 resp. z^12 / 13! < 2.2e-16 relative either way); expm1 beyond (the steepest cells,
#: SoC < ~0.01 at 25 C).
SERIES_Z = 1e-2
SERIES_Z_WIDE = 0.25


@njit(cache=True, error_model="numpy", _nrt=False)
def expm1_over_z(z: float) -> float:
    """expm1(z) / z, 1 at z = 0, to full precision (the series near 0 avoids cancellation and the division)."""
    a = abs(z)
    if a < SERIES_Z:
        return 1.0 + z * (1.0 / 2.0 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z * (1.0 / 120.0 + z * (1.0 / 720.0)))))
    if a < SERIES_Z_WIDE:
        t = 1.0 / 5040.0 + z * (1.0 / 40320.0 + z * (1.0 / 362880.0 + z * (
            1.0 / 3628800.0 + z * (1.0 / 39916800.0 + z * (1.0 / 479001600.0)))))
        return 1.0 + z * (1.0 / 2.0 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z * (1.0 / 120.0 + z * (
            1.0 / 720.0 + z * t)))))
    return math.expm1(z) / z


@njit(cache=True, error_model="numpy", _nrt=False)
def mean_exp_ua(lam: float, sa: float, sb: float) -> float:
    """Mean of exp(lam Ua(s)) over s between sa and sb (a point value when they are equal).

    Ua is piecewise linear on the UA_TABLE grid, so each cell integrates in closed form: over a piece of
    width w where lam Ua rises by z from lam u0, int exp(lam Ua) ds = w exp(lam u0) g(z), g = expm1(z)/z,
    and exp(lam Ua) at the piece's end is exp(lam u0) (1 + z g(z)). One exp at the low end, then one g per cell
    (a short series in most cells, |z| < SERIES_Z): a ramp across many cells costs a few flops per cell.
    Carrying exp(lam Ua) from node to node by that product adds about one rounding per cell
    (relative < 1e-13 across the whole table).
    """
    lo = min(max(min(sa, sb), 0.0), 1.0)
    hi = min(max(max(sa, sb), 0.0), 1.0)
    i = min(int(lo * UA_CELLS), UA_CELLS - 1)
    u_lo = _ua_at(i, lo)
    e = math.exp(lam * u_lo)
    if hi - lo <= 1e-12:
        return e
    last = min(int(hi * UA_CELLS), UA_CELLS - 1)
    if last <= i:  # one cell
        return e * expm1_over_z(lam * (_ua_at(i, hi) - u_lo))
    # lo up to node i + 1
    z = lam * (UA_TABLE[i + 1] - u_lo)
    eg = e * expm1_over_z(z)
    total = ((i + 1) / UA_CELLS - lo) * eg
    e += eg * z
    # whole cells i + 1 .. last - 1: integral e g / UA_CELLS, then exp(lam Ua) at the next node e + e g z
    inner = 0.0
    for j in range(i + 1, last):
        z = lam * UA_STEP[j]
        eg = e * expm1_over_z(z)
        inner += eg
        e += eg * z
    total += inner / UA_CELLS
    # node `last` up to hi
    total += (hi - last / UA_CELLS) * e * expm1_over_z(lam * (_ua_at(last, hi) - UA_TABLE[last]))
    return total / (hi - lo)


@njit(cache=True, error_model="numpy", _nrt=False)
def _lfp_temperature_terms(p: BatteryParams, temp_c: float) -> tuple[float, float, float]:
    """(exp(p2/T), p3/T, exp(p7/T) + exp(-p8/T)) at temp_c; precomputed in p at its constant temperature.

    make_params evaluates the same expressions (state.py), so taking the shortcut changes no result.
    """
    if temp_c == p.lfp_temp_c:
        return p.lfp_exp_cal, p.lfp_lam, p.lfp_exp_cyc
    c = p.lfp
    t_k = temp_c + KELVIN_OFFSET
    return math.exp(c[1] / t_k), c[2] / t_k, math.exp(c[7] / t_k) + math.exp(-c[8] / t_k)


@njit(cache=True, error_model="numpy", _nrt=False)
def power_state_step(y0: float, dx: float, k: float, p: float) -> float:
    """Increment of a state on the trajectory y = k x^p over dx (BLAST-Lite's power-law state equation).

    dy = k p (y0 / k)^((p - 1) / p) dx, and y = k dx^p for the first step from y0 = 0.
    """
    if dx <= 0.0 or k <= 0.0:
        return 0.0
    if y0 <= 0.0:
        return k * dx**p
    return k * p * (y0 / k) ** ((p - 1.0) / p) * dx


@njit(cache=True, error_model="numpy", _nrt=False)
def _lfp_accumulate(p: BatteryParams, ch: F64, v: int, sa: float, sb: float, h: float,
                    temp_c: float) -> None:
    """Add a linear SoC ramp sa -> sb over h hours at temp_c to vehicle v's open chunk."""
    if h <= 0.0:
        return
    exp_cal, lam, exp_cyc = _lfp_temperature_terms(p, temp_c)
    d = abs(sb - sa)
    ch[v, CH_H] += h
    ch[v, CH_EFC] += 0.5 * d
    ch[v, CH_SMIN] = min(ch[v, CH_SMIN], sb)
    ch[v, CH_SMAX] = max(ch[v, CH_SMAX], sb)
    if d >= p.lfp_rest_c_per_h * h:
        ch[v, CH_MOVED] += d
    ch[v, CH_KCAL] += h * abs(p.lfp[0]) * exp_cal * mean_exp_ua(lam, sa, sb)
    ch[v, CH_KTEMP] += h * exp_cyc


@njit(cache=True, error_model="numpy", _nrt=False)
def _lfp_close(p: BatteryParams, ch: F64, v: int, q_init: float, q_cal: float, q_cyc: float,
               q_kwh: float, e_kwh: float) -> tuple[float, float]:
    """Close vehicle v's chunk: one state update of both losses from its mean rates; open the next chunk.

    EFC and C-rate count charge against the nameplate (SoC moved x Q_bar / Q_nom), DoD is the SoC range
    against the current capacity Q_bar (q_kwh, constant within a chunk), as in BLAST-Lite 1.1.

    Returns:
        (q_cal, q_cyc) after the update, fractions of nameplate.
    """
    c = p.lfp
    h = ch[v, CH_H]
    if h > 0.0:
        q_cal += power_state_step(q_cal, h / HOURS_PER_DAY, ch[v, CH_KCAL] / h, c[3])
        qr = q_kwh / p.capacity_nom_kwh
        efc = ch[v, CH_EFC] * qr
        if efc > 0.0:
            dod = ch[v, CH_SMAX] - ch[v, CH_SMIN]
            k_cyc = (c[4] + c[5] * dod + c[6] * qr * ch[v, CH_MOVED] / h) * ch[v, CH_KTEMP] / h
            q_cyc += p.kappa * power_state_step(q_cyc, efc, k_cyc, c[9])
            ch[v, CH_DODMIN] = min(ch[v, CH_DODMIN], dod)
            ch[v, CH_DODMAX] = max(ch[v, CH_DODMAX], dod)
    ch[v, CH_H] = 0.0
    ch[v, CH_EFC] = 0.0
    ch[v, CH_KCAL] = 0.0
    ch[v, CH_KTEMP] = 0.0
    ch[v, CH_MOVED] = 0.0
    q = max(p.capacity_nom_kwh * (1.0 - q_init - q_cyc - q_cal), 0.0)
    soc = min(e_kwh, q) / q if q > 0.0 else 0.0
    ch[v, CH_SMIN] = soc
    ch[v, CH_SMAX] = soc
    return q_cal, q_cyc


@njit(cache=True, error_model="numpy", _nrt=False)
def _lfp_advance(p: BatteryParams, st: BatteryState, v: int, de: float, dur_h: float, temp_c: float) -> None:
    """nrel_lfp_250ah: run a clipped constant-power segment (or rest, de = 0) through the chunks.

    Chunks are battery time: one closes when it reaches lfp_chunk_h (the segment is split there, at
    constant power) or, holding more than lfp_chunk_efc EFC, at a SoC reversal; each close is one state
    update. Splitting a segment into tick pieces changes nothing, so the model is tick-independent.
    Capacity (and so SoC = E / Q_bar) changes only at a close.
    """
    ch = st.chunk
    q_nom = p.capacity_nom_kwh
    q0i = st.q_init[v]
    q_cal = st.q_cal[v]
    q_cyc = st.q_cyc[v]
    q = st.capacity_kwh[v]
    e = st.energy_kwh[v]
    if de != 0.0:
        direction = 1.0 if de > 0.0 else -1.0
        if ch[v, CH_DIR] != direction and ch[v, CH_DIR] != 0.0 and ch[v, CH_EFC] > p.lfp_chunk_efc:
            q_cal, q_cyc = _lfp_close(p, ch, v, q0i, q_cal, q_cyc, q, e)
            q = max(q_nom * (1.0 - q0i - q_cyc - q_cal), 0.0)
            e = min(e, q)
        ch[v, CH_DIR] = direction
        c_rate = abs(de) / (dur_h * q_nom)
        if de > 0.0:
            ch[v, CH_CHG_C] = max(ch[v, CH_CHG_C], c_rate)
        else:
            ch[v, CH_DIS_C] = max(ch[v, CH_DIS_C], c_rate)
        ch[v, CH_TMIN] = min(ch[v, CH_TMIN], temp_c)
        ch[v, CH_TMAX] = max(ch[v, CH_TMAX], temp_c)
    rest_h = dur_h
    while q > 0.0:
        room = p.lfp_chunk_h - ch[v, CH_H]
        last = rest_h <= room + CHUNK_EPS_H
        h = rest_h if last else room
        part = de if last else de * (room / rest_h)
        part = min(max(part, -e), q - e)
        _lfp_accumulate(p, ch, v, e / q, (e + part) / q, h, temp_c)
        e += part
        de -= part
        rest_h -= h
        if ch[v, CH_H] >= p.lfp_chunk_h - CHUNK_EPS_H:
            q_cal, q_cyc = _lfp_close(p, ch, v, q0i, q_cal, q_cyc, q, e)
            q = max(q_nom * (1.0 - q0i - q_cyc - q_cal), 0.0)
            e = min(e, q)
        if last:
            break
    st.q_cal[v] = q_cal
    st.q_cyc[v] = q_cyc
    st.capacity_kwh[v] = q
    st.energy_kwh[v] = e


@njit(cache=True, error_model="numpy", _nrt=False)
def _reference_loss(
    p: BatteryParams, q: float, e: float, dw: float, dur_h: float, temp_c: float
) -> tuple[float, float]:
    """The authors' MultiStageBattery.recalculate_capacity, ported as is (spec 2.1), kappa-scaled.

    Returns:
        (loss_kwh, soc_after); loss_kwh < 0 flags the code's idle return (no state change at all).
    """
    soc = e / q
    k = stage_of(p, q / p.capacity_nom_kwh)
    x = (e + dw) / q
    if x <= 0.0:
        x = 0.0
        dw = q  # sic: the reference code sets dW = Q_bar here; harmless since x = 0 gives theta = 0
    if x >= 1.0:
        x = 1.0
        dw = (1.0 - soc) * q
    current_kw = dw / dur_h
    if abs(current_kw) <= REFERENCE_IDLE_KW:
        return -1.0, soc
    i_ref_kw = p.c_ref_per_h * p.capacity_nom_kwh
    # abs() of the complex power the code takes for negative currents equals |I/I_ref|^(1/beta).
    theta = abs(
        x ** stage_value(p.inv_alpha, k)
        * abs(current_kw / i_ref_kw) ** stage_value(p.inv_beta, k)
        * math.exp(-stage_value(p.psi, k) * (1.0 / temp_c - 1.0 / p.t_ref_c))
    )
    return p.kappa * theta / p.n_cref, x


@_stateful
def apply_segment(p: BatteryParams, st: BatteryState, v: int, de_kwh: float, dur_h: float, temp_c: float) -> float:
    """Apply one constant-sign charge (+) or discharge (-) segment to vehicle v (spec 3.2, 3.4).

    dE is clipped to [-E, Q_bar - E]; the cycle loss follows the configured model; with the calendar
    term on, calendar aging over dur_h at the segment's mean SoC is added. Updates E, q_cyc, q_cal,
    Q_bar = max(0, Q_nom (1 - q_init - q_cyc - q_cal)), E <= Q_bar, FEC and the rainflow residual.

    Args:
        p: battery parameters.
        st: battery state (mutated).
        v: vehicle index.
        de_kwh: battery-side energy of the segment, kWh (+ charge, - discharge).
        dur_h: time during which the energy flowed, h (> 0 whenever de_kwh != 0). A segment given
            with dur_h <= 0 is taken as flowing at the top of the fitted range, c_hi x Q_nom (the
            numpy wrapper `apply_segments` rejects it instead).
        temp_c: battery temperature during the segment, deg C.

    Returns:
        Capacity lost by this segment, kWh (>= 0).
    """
    # Load, compute on scalars, store back (see the module's performance notes).
    cap, energy, q_init, q_cyc, q_cal = st.capacity_kwh, st.energy_kwh, st.q_init, st.q_cyc, st.q_cal
    fec, rf, rf_len, rf_tail = st.fec, st.rf, st.rf_len, st.rf_tail
    q_nom = p.capacity_nom_kwh
    if dur_h <= 0.0:  # no raise in the kernel (performance notes): energy without time flows at c_hi
        dur_h = abs(de_kwh) / (p.c_hi_per_h * q_nom)
    q0 = cap[v]
    e = energy[v]
    qc = q_cyc[v]
    qk = q_cal[v]
    fe = fec[v]
    keep_soc = -1.0  # >= 0: the reference variant keeps this SoC fraction instead of the kWh
    soc_mean = 0.0
    if p.model_id == NREL_LFP_250AH:
        de = min(max(de_kwh, -e), q0 - e) if q0 > 0.0 else 0.0
        if dur_h > 0.0:
            _lfp_advance(p, st, v, de, dur_h, temp_c)
            fec[v] = fe + abs(de) / (2.0 * q_nom)
        return q0 - cap[v]
    if dur_h > 0.0 and q0 > 0.0:
        if p.model_id == YUHAS2025_REFERENCE:
            loss_kwh, x = _reference_loss(p, q0, e, de_kwh, dur_h, temp_c)
            soc_mean = x
            if loss_kwh >= 0.0:
                fe += abs(x * q0 - e) / (2.0 * q_nom)
                qc += loss_kwh / q_nom
                keep_soc = x
        else:
            de = min(max(de_kwh, -e), q0 - e)
            if p.calendar:
                soc_mean = (e + 0.5 * de) / q0
            if de != 0.0:
                qc += _wan_cycle_loss(p, q0, e, rf, rf_len, rf_tail, v, de, dur_h, temp_c)
                e += de
                fe += abs(de) / (2.0 * q_nom)
        if keep_soc >= 0.0:  # the reference keeps the SoC fraction of the capacity left by its loss
            e = keep_soc * max(q_nom * (1.0 - q_init[v] - qc - qk), 0.0)
        if p.calendar:
            qk += calendar_loss(p, qk, soc_mean, temp_c, dur_h)
    q = max(q_nom * (1.0 - q_init[v] - qc - qk), 0.0)
    q_cyc[v] = qc
    q_cal[v] = qk
    fec[v] = fe
    cap[v] = q
    energy[v] = min(e, q)
    return q0 - q


@_stateful
def idle(p: BatteryParams, st: BatteryState, v: int, dur_h: float, temp_c: float) -> float:
    """Let vehicle v rest for dur_h with no current: calendar aging only (spec 3.2, 3.6).

    Returns:
        Capacity lost, kWh; exactly 0.0 (and no state change) when the calendar term is off.
    """
    cap, energy, q_init, q_cyc, q_cal = st.capacity_kwh, st.energy_kwh, st.q_init, st.q_cyc, st.q_cal
    q0 = cap[v]
    if p.model_id == NREL_LFP_250AH:
        if dur_h > 0.0:
            _lfp_advance(p, st, v, 0.0, dur_h, temp_c)
        return q0 - cap[v]
    e = energy[v]
    qk = q_cal[v]
    q = q0
    if p.calendar and dur_h > 0.0:
        qk += calendar_loss(p, qk, e / q0 if q0 > 0.0 else 0.0, temp_c, dur_h)
        q = max(p.capacity_nom_kwh * (1.0 - q_init[v] - q_cyc[v] - qk), 0.0)
        e = min(e, q)
    q_cal[v] = qk
    cap[v] = q
    energy[v] = e
    return q0 - q


@njit(cache=True, error_model="numpy", _nrt=False)
def max_charge_kw(p: BatteryParams, soc: float) -> float:
    """Vehicle (battery-side) charging limit at SoC under the CC-CV taper, kW (spec section 6).

    Full power up to the knee SoC, then linear down to taper_end_kw (taper_end_c_rate x Q_nom) at SoC 1.
    """
    if soc <= p.taper_knee_soc:
        return p.max_charge_kw
    if soc >= 1.0:
        return p.taper_end_kw
    frac = (soc - p.taper_knee_soc) / (1.0 - p.taper_knee_soc)
    return p.max_charge_kw + (p.taper_end_kw - p.max_charge_kw) * frac


@nb.njit(cache=True, error_model="numpy")
def charge_power_kw(p: BatteryParams, port_kw: float, efficiency: float, soc: float) -> float:
    """Battery-side charging power from a port: min(efficiency x P_port, P_vehicle_max(SoC)) (spec 3.1).

    Args:
        p: battery parameters.
        port_kw: grid-side power the port offers, kW.
        efficiency: grid-to-battery efficiency in (0, 1]; the grid energy is battery energy / efficiency.
        soc: current SoC, fraction.
    """
    return min(efficiency * port_kw, max_charge_kw(p, soc))


@njit(cache=True, error_model="numpy", _nrt=False)
def charge_energy(p: BatteryParams, capacity_kwh: float, energy_kwh: float, p_batt_kw: float, dur_h: float,
                  target_soc: float) -> tuple[float, float]:
    """Energy a battery takes in dur_h at offered power p_batt_kw under the CC-CV taper (no state change).

    Solves dE/dt = min(p_batt_kw, max_charge_kw(E/Q)) exactly: constant power until the taper binds,
    then an exponential approach (the taper is linear in SoC), stopping at target_soc or after dur_h.

    Args:
        p: battery parameters.
        capacity_kwh: current capacity Q_bar (held fixed over the step), kWh.
        energy_kwh: stored energy at the start, kWh.
        p_batt_kw: battery-side power available, kW.
        dur_h: time available, h.
        target_soc: stop when SoC reaches this (capped at 1), fraction.

    Returns:
        (energy_kwh, time_used_h): battery-side energy taken and time spent charging (<= dur_h).
    """
    q = capacity_kwh
    target = min(target_soc, 1.0)
    if q <= 0.0 or dur_h <= 0.0 or p_batt_kw <= 0.0 or energy_kwh >= target * q:
        return 0.0, 0.0
    s0 = energy_kwh / q
    pf = p.max_charge_kw
    pe = p.taper_end_kw
    knee = p.taper_knee_soc
    preq = min(p_batt_kw, pf)
    s_bind = 1.0  # SoC where the taper falls below the offered power
    if preq > pe and knee < 1.0:
        s_bind = knee + (pf - preq) / (pf - pe) * (1.0 - knee)
    s = s0
    t = 0.0
    if s < s_bind:
        s_end = min(s_bind, target)
        t1 = (s_end - s) * q / preq
        if t1 >= dur_h:
            return preq * dur_h, dur_h
        t = t1
        s = s_end
    if s < target:
        g = (pf - pe) / (1.0 - knee)  # > 0 here: the taper binds only when pf > pe and knee < 1
        u1 = max_charge_kw(p, s)
        ut = max_charge_kw(p, target)
        left = dur_h - t
        if ut > 0.0 and q / g * math.log(u1 / ut) <= left:
            t += q / g * math.log(u1 / ut)
            s = target
        else:
            u = u1 * math.exp(-g * left / q)
            s = knee + (pf - u) / g
            t = dur_h
    return (min(s, target) - s0) * q, t


@_stateful
def charge_for(p: BatteryParams, st: BatteryState, v: int, p_batt_kw: float, dur_h: float, target_soc: float,
               temp_c: float) -> tuple[float, float]:
    """Charge vehicle v for up to dur_h at battery-side power p_batt_kw under the taper; age it.

    The engine calls this each tick for a plugged vehicle (then `idle` for any time left); the grid
    energy is energy / station efficiency, which the engine applies.

    Args:
        p: battery parameters.
        st: battery state (mutated: one `apply_segment` of the charged energy).
        v: vehicle index.
        p_batt_kw: battery-side power offered (after efficiency and site allocation), kW.
        dur_h: time available in this tick, h.
        target_soc: stop at this SoC (fraction of current capacity).
        temp_c: battery temperature, deg C.

    Returns:
        (energy_kwh, time_used_h): battery-side energy stored and the time it took (<= dur_h).
    """
    e, t = charge_energy(p, st.capacity_kwh[v], st.energy_kwh[v], p_batt_kw, dur_h, target_soc)
    apply_segment(p, st, v, e, t, temp_c)  # unconditional (single exit); e = 0 leaves the state as is
    return e, t


@nb.njit(cache=True, error_model="numpy")
def drive_energy_kwh(p: BatteryParams, distance_km: float) -> float:
    """Battery-side energy to drive distance_km, kWh (spec 3.1: e_km x d, battery side)."""
    return p.consumption_kwh_per_km * distance_km


@nb.njit(cache=True, error_model="numpy")
def temperature_c(p: BatteryParams, t_s: float) -> float:
    """Battery temperature at t_s seconds from scenario start, deg C.

    Without a climate: mean + daily and seasonal cosines. With one: the monthly normal mean and daily
    range, linear between mid-month points (months of 365/12 days, periodic), by calendar day
    start_day_of_year + t_s / 1 day, and a daily cosine between min and max peaking at temp_daily_peak_h.
    """
    day = t_s / SECONDS_PER_DAY
    if p.climate:
        x = ((p.start_day_of_year + day) % DAYS_PER_YEAR) / DAYS_PER_MONTH - 0.5
        k = int(math.floor(x))
        f = x - k
        k0 = k % 12
        k1 = (k + 1) % 12
        mean = p.climate_mean_c[k0] * (1.0 - f) + p.climate_mean_c[k1] * f
        swing = p.climate_range_c[k0] * (1.0 - f) + p.climate_range_c[k1] * f
        return mean + 0.5 * swing * math.cos(2.0 * math.pi * (day - p.temp_daily_peak_h / HOURS_PER_DAY))
    out = p.temp_mean_c
    if p.temp_daily_amp_c != 0.0:
        out += p.temp_daily_amp_c * math.cos(2.0 * math.pi * (day - p.temp_daily_peak_h / HOURS_PER_DAY))
    if p.temp_seasonal_amp_c != 0.0:
        out += p.temp_seasonal_amp_c * math.cos(2.0 * math.pi * (day - p.temp_seasonal_peak_day) / DAYS_PER_YEAR)
    return out
