"""nrel_lfp_250ah chunk rules, its validity warnings, and the city-climate temperature profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evfleet.battery import (
    apply_segments,
    idle_all,
    kernel,
    load_climate,
    load_lfp_table,
    make_params,
    new_state,
    soh,
    temperature_c_array,
    validity_warnings,
)
from evfleet.config import BatteryConfig, VehicleConfig
from evfleet.errors import ConfigError

LFP = BatteryConfig(model="nrel_lfp_250ah")


def test_capacity_changes_only_when_a_day_chunk_closes() -> None:
    """A resting pack keeps its capacity through 23 h and loses calendar capacity at the 24-h close."""
    p = make_params(LFP, VehicleConfig())
    st = new_state(1, p, soc0=0.5)
    idle_all(p, st, [0] * 23, 1.0)
    assert soh(p, st)[0] == 1.0
    idle_all(p, st, [0], 1.0)
    assert 0.998 < soh(p, st)[0] < 1.0


def test_calendar_fade_grows_with_soc_and_temperature() -> None:
    """One year of storage loses more at higher SoC (lower anode potential) and at higher temperature."""
    p = make_params(LFP, VehicleConfig())
    st = new_state(4, p, soc0=[0.2, 0.9, 0.2, 0.9])
    idle_all(p, st, np.repeat(np.arange(4), 365), 24.0, np.repeat([25.0, 25.0, 40.0, 40.0], 365))
    lost = 1.0 - soh(p, st)
    assert lost[0] < lost[1] and lost[2] < lost[3] and lost[0] < lost[2]


def test_validity_warnings_name_the_excursions() -> None:
    """A 1 C charge and 0-20 % cycling at 5 C are reported against the fitted range; a gentle pack is not."""
    p = make_params(LFP, VehicleConfig())
    st = new_state(2, p, soc0=0.9)
    apply_segments(p, st, [0, 0, 1, 1], [-50.0, 50.0, -10.0, 10.0], [10.0, 1.0, 10.0, 10.0], [5.0, 5.0, 25.0, 25.0])
    idle_all(p, st, [0, 1], 24.0)
    both = validity_warnings(p, st)
    assert any("charging at up to 0.70 C" in w for w in both)
    assert any("cycling at 5.0..25.0 C" in w for w in both)
    assert any("depth of discharge" in w for w in both)
    assert validity_warnings(make_params(BatteryConfig(), VehicleConfig()), st) == []


def test_climate_profile_follows_the_monthly_normals() -> None:
    """On 15 January the NYC profile peaks at 15:00 at January's normal maximum and bottoms at 03:00 at its minimum."""
    p = make_params(BatteryConfig(model="nrel_lfp_250ah", climate="nyc"), VehicleConfig())
    jan = load_climate("nyc")
    day15 = 15.0 * 86_400.0  # mid-month is day 15.2 (months of 365/12 days): 0.1 C of drift at most
    t_s = day15 + np.arange(0.0, 86_400.0, 60.0)
    t = temperature_c_array(p, t_s)
    assert t.max() == pytest.approx(jan.mean_c[0] + jan.range_c[0] / 2, abs=0.1)
    assert t.min() == pytest.approx(jan.mean_c[0] - jan.range_c[0] / 2, abs=0.1)
    assert (t_s[np.argmax(t)] % 86_400.0) / 3600.0 == pytest.approx(15.0, abs=0.05)
    assert (t_s[np.argmin(t)] % 86_400.0) / 3600.0 == pytest.approx(3.0, abs=0.05)
    july = make_params(BatteryConfig(model="nrel_lfp_250ah", climate="nyc"), VehicleConfig(), start_day_of_year=181.0)
    assert temperature_c_array(july, [day15])[0] > 20.0


def test_paper_default_keeps_25c() -> None:
    """Without a climate the profile is the constant 25 C of the paper scenarios."""
    p = make_params(BatteryConfig(), VehicleConfig())
    assert np.all(temperature_c_array(p, np.linspace(0.0, 3e7, 50)) == 25.0)


def test_climate_and_explicit_profile_conflict() -> None:
    """Setting a climate together with a cosine amplitude is refused, naming both fields."""
    with pytest.raises(ConfigError, match="temperature_daily_amplitude_c"):
        BatteryConfig(climate="chicago", temperature_daily_amplitude_c=5.0)


def _mean_exp_ua_cellwise(lam: float, sa: float, sb: float) -> float:
    """Plain-Python reference: each cell's closed form w exp(lam u0) expm1(z) / z, one cell at a time."""
    ua, n = kernel.UA_TABLE, kernel.UA_CELLS
    lo, hi = sorted((min(max(sa, 0.0), 1.0), min(max(sb, 0.0), 1.0)))
    i = min(int(lo * n), n - 1)
    x, total = lo, 0.0
    u0 = ua[i] + (ua[i + 1] - ua[i]) * (x * n - i)
    while x < hi and i < n:
        x1 = min(hi, (i + 1) / n)
        u1 = ua[i] + (ua[i + 1] - ua[i]) * (x1 * n - i)
        z = lam * (u1 - u0)
        total += (x1 - x) * math.exp(lam * u0) * (math.expm1(z) / z if z != 0.0 else 1.0)
        x, u0, i = x1, u1, i + 1
    return total / (hi - lo)


def test_mean_exp_ua_matches_the_cellwise_closed_form() -> None:
    """mean_exp_ua equals the per-cell expm1 closed form to rounding (1e-13 relative), at -30..60 C.

    Ramps inside one cell, across the steep low-SoC cells and across the whole table.
    """
    rng = np.random.default_rng(3)
    c = load_lfp_table().coef
    worst = 0.0
    for temp in (-30.0, 10.0, 25.0, 60.0):
        lam = c[2] / (temp + 273.15)
        ramps = [(0.0, 1.0), (1.0, 0.0), (0.0, 0.004), (0.3004, 0.3007), (0.2, 0.3)]
        ramps += [tuple(rng.uniform(0.0, 1.0, 2)) for _ in range(200)]
        ramps += [(a, a + rng.uniform(0.0, 0.02)) for a in rng.uniform(0.0, 0.15, 100)]
        for sa, sb in ramps:
            ours = kernel.mean_exp_ua(lam, sa, sb)
            worst = max(worst, abs(ours / _mean_exp_ua_cellwise(lam, sa, sb) - 1.0))
    assert worst < 1e-13


def test_constant_temperature_shortcut_changes_nothing() -> None:
    """The temperature terms make_params precomputes at temperature_c give bit-identical results."""
    rng = np.random.default_rng(4)
    m = 5000
    idx = rng.integers(0, 5, m)
    de = rng.normal(0.0, 5.0, m)
    dur = rng.uniform(0.01, 1.0, m)
    p = make_params(LFP, VehicleConfig())
    plain = p._replace(lfp_temp_c=float("nan"))  # never equal: every segment computes its own terms
    out = []
    for q in (p, plain):
        st = new_state(5, q, soc0=0.8)
        loss = apply_segments(q, st, idx, de, dur, 25.0)
        out.append((loss, st.q_cal.copy(), st.q_cyc.copy(), st.chunk.copy()))
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)
