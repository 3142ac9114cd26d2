"""Spec test vectors (battery-degradation.md 4.1, 4.2): factors, TV1-TV10, TVK1-TVK2, TVR1-TVR4."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from evfleet.battery import BatteryParams, BatteryState, apply_segments, idle_all, make_params, new_state, soc
from evfleet.battery import kernel as K
from evfleet.config import BatteryConfig, VehicleConfig
from evfleet.errors import ConfigError, SimulationError

Q_NOM = 71.7
REF_CYCLE = 0.2 / 513  # L_EoL / N_cref


def params(**battery: Any) -> BatteryParams:
    return make_params(BatteryConfig(**battery), VehicleConfig())


def to_soc(p: BatteryParams, st: BatteryState, target: float, c_per_h: float, temp_c: float = 25.0) -> float:
    """Move vehicle 0 to SoC `target` at c x (current capacity) kW; return the SoH lost.

    The spec's vectors state C-rates against the current capacity (TV10: "2 C" at SoH 0.85 is
    1.7 / h against Q_nom, which is what the stress factor sees).
    """
    de = target * st.capacity_kwh[0] - st.energy_kwh[0]
    dur_h = abs(de) / (c_per_h * st.capacity_kwh[0])
    return float(apply_segments(p, st, [0], [de], [dur_h], temp_c)[0]) / Q_NOM


@pytest.mark.parametrize(
    ("k", "c", "expected"),
    [(0, 0.7, 1.01397), (1, 0.7, 1.03434), (2, 0.7, 0.97810), (0, 2.0, 1.05882), (1, 3.0, 1.19698),
     (2, 3.0, 0.88878), (2, 7.0, 0.88878), (0, 0.05, 1.0), (2, 0.05, 1.0)],
)
def test_c_rate_factor_table(k: int, c: float, expected: float) -> None:
    """f_C matches spec table 4.1, clamped to [0.5, 3] 1/h."""
    assert K.c_rate_factor(params(), k, c) == pytest.approx(expected, rel=2e-5)


@pytest.mark.parametrize(
    ("k", "t", "mode", "expected"),
    [(0, 15.0, "celsius", 1.37732), (1, 15.0, "celsius", 2.16726), (2, 15.0, "celsius", 1.82332),
     (0, 35.0, "celsius", 0.87179), (1, 40.0, "celsius", 0.71786), (2, 35.0, "celsius", 0.77304),
     (0, 35.0, "kelvin", 0.998694), (1, 35.0, "kelvin", 0.996848), (2, 35.0, "kelvin", 0.997551),
     (1, 5.0, "off", 1.0)],
)
def test_temperature_factor_table(k: int, t: float, mode: str, expected: float) -> None:
    """f_T matches spec table 4.1 in each temperature mode, clamped to [15, 35] C."""
    assert K.temperature_factor(params(temp_mode=mode), k, t) == pytest.approx(expected, rel=2e-5)


def test_tv1_reference_cycle() -> None:
    """TV1: a full 0.5 C cycle from 100 % costs half of 0.2/513 per half, exactly 0.2/513 in total."""
    p = params()
    st = new_state(1, p, soc0=1.0)
    first = to_soc(p, st, 0.0, 0.5)
    second = to_soc(p, st, 1.0, 0.5)
    assert first == pytest.approx(1.9493177e-4, rel=1e-7)
    assert first + second == pytest.approx(3.8986355e-4, rel=1e-7)
    assert first + second == pytest.approx(REF_CYCLE, rel=1e-12)


def test_tv2_half_cycle_clamped_c_rate() -> None:
    """TV2: 0.8 -> 0.2 at 0.05 C (clamped to 0.5 C) costs 0.5 * 0.6^4.60617 * 0.2/513."""
    p = params()
    st = new_state(1, p, soc0=0.8)
    assert to_soc(p, st, 0.2, 0.05) == pytest.approx(1.8535704e-5, rel=1e-7)


def test_tv3_half_cycle_then_charge() -> None:
    """TV3: TV2 then 0.2 -> 0.8 at 0.7 C adds 1.87941e-5 (total 3.73298e-5)."""
    p = params()
    st = new_state(1, p, soc0=0.8)
    a = to_soc(p, st, 0.2, 0.05)
    b = to_soc(p, st, 0.8, 0.7)
    assert b == pytest.approx(1.87941e-5, rel=1e-5)
    assert a + b == pytest.approx(3.73298e-5, rel=1e-5)


def test_tv4_rainflow_not_reversal_halves() -> None:
    """TV4: 0.8 -> 0.5 -> 0.6 -> 0.2 -> 0.8 counts (0.1^k + 0.6^k) L/N by rainflow, not 2.2165e-5."""
    p = params()
    st = new_state(1, p, soc0=0.8)
    total = sum(to_soc(p, st, s, 0.5) for s in (0.5, 0.6, 0.2, 0.8))
    assert total == pytest.approx(3.7081e-5, rel=1e-4)
    assert abs(total - 2.2165e-5) > 1e-5


def test_tv5_idle_is_free_without_calendar() -> None:
    """TV5: idle time of any length causes exactly zero loss and no state change when calendar is off."""
    p = params()
    st = new_state(3, p, soc0=[0.0, 0.5, 1.0])
    before = [a.copy() for a in st]
    loss = idle_all(p, st, [0, 1, 2], [1e-3, 24.0, 5 * 8760.0], [25.0, -10.0, 50.0])
    assert np.all(loss == 0.0)
    for a, b in zip(before, st, strict=True):
        assert np.array_equal(a, b)


def test_tv6_subdivision_invariance() -> None:
    """TV6: TV2 as one 12-h segment equals 720 one-minute segments to rtol 1e-4."""
    p = params()
    one = new_state(1, p, soc0=0.8)
    loss_one = to_soc(p, one, 0.2, 0.05)
    many = new_state(1, p, soc0=0.8)
    de = -0.6 * Q_NOM / 720
    loss_many = apply_segments(p, many, np.zeros(720, dtype=np.int64), de, 1.0 / 60.0).sum() / Q_NOM
    assert loss_many == pytest.approx(loss_one, rel=1e-4)
    assert soc(many)[0] == pytest.approx(0.2, abs=1e-4)


@pytest.mark.parametrize(
    ("temp_c", "mode", "expected"),
    [(15.0, "celsius", 2.55295e-5), (35.0, "celsius", 1.61593e-5), (45.0, "celsius", 1.61593e-5),
     (35.0, "kelvin", 1.85115e-5), (35.0, "off", 1.85357e-5)],
)
def test_tv7_temperature(temp_c: float, mode: str, expected: float) -> None:
    """TV7: TV2 at 15/35/45 C (clamped), 35 C in kelvin mode and with the factor off."""
    p = params(temp_mode=mode)
    st = new_state(1, p, soc0=0.8)
    assert to_soc(p, st, 0.2, 0.05, temp_c) == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize(
    ("c", "expected"), [(0.7, 1.87946e-5), (1.0, 1.90731e-5), (2.0, 1.96260e-5), (3.0, 1.99569e-5), (5.0, 1.99569e-5)]
)
def test_tv8_c_rate(c: float, expected: float) -> None:
    """TV8: 0.8 -> 0.2 at 0.7/1/2/3/5 C (5 C clamped to 3 C)."""
    p = params()
    st = new_state(1, p, soc0=0.8)
    assert to_soc(p, st, 0.2, c) == pytest.approx(expected, rel=1e-5)


def test_tv9_stage_two() -> None:
    """TV9: a pack preset to SoH 0.90 uses stage 2: 0.8 -> 0.2 at 0.5 C costs 2.84020e-5."""
    p = params()
    st = new_state(1, p, soc0=0.8, soh0=0.90)
    assert to_soc(p, st, 0.2, 0.5) == pytest.approx(2.84020e-5, rel=1e-5)


@pytest.mark.parametrize(("c", "expected"), [(2.0, 2.54237e-5), (0.05, 2.75558e-5)])
def test_tv10_stage_three(c: float, expected: float) -> None:
    """TV10: a pack at SoH 0.85 uses stage 3 (beta < 0): 0.8 -> 0.2 at 2 C / 0.05 C."""
    p = params()
    st = new_state(1, p, soc0=0.8, soh0=0.85)
    assert to_soc(p, st, 0.2, c) == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("var", ["soc", "dod_from_full"])
def test_tvk1_kernel_half_cycle(var: str) -> None:
    """TVK1: wan_kernel 0.8 -> 0.2 costs 0.5 (0.8^k - 0.2^k) L/N for either kernel variable."""
    p = params(model="wan_kernel", kernel_var=var)
    st = new_state(1, p, soc0=0.8)
    assert to_soc(p, st, 0.2, 0.5) == pytest.approx(6.96251e-5, rel=1e-5)


@pytest.mark.parametrize("var", ["soc", "dod_from_full"])
def test_tvk2_kernel_full_cycle(var: str) -> None:
    """TVK2: wan_kernel over a full reference cycle costs 0.2/513, like the rainflow model."""
    p = params(model="wan_kernel", kernel_var=var)
    st = new_state(1, p, soc0=1.0)
    total = to_soc(p, st, 0.0, 0.5) + to_soc(p, st, 1.0, 0.5)
    assert total == pytest.approx(3.8986355e-4, rel=1e-7)


@pytest.mark.parametrize(
    ("soc0", "dw", "dt_s", "loss_kwh", "soc_after"),
    [(0.5, -0.855, 3600.0, 6.148391e-5, 0.48808), (0.2, 50.0, 3600.0, 1.200256e-3, 0.89735),
     (0.9, -0.855, 3600.0, 9.674852e-4, None), (0.5, -0.855, 60.0, 7.279084e-5, None)],
    ids=["TVR1", "TVR2", "TVR3", "TVR4"],
)
def test_tvr_reference_port(soc0: float, dw: float, dt_s: float, loss_kwh: float, soc_after: float | None) -> None:
    """TVR1-TVR4: yuhas2025_reference loses theta/513 kWh per call and depends on the call's dt."""
    p = params(model="yuhas2025_reference")
    st = new_state(1, p, soc0=soc0)
    loss = apply_segments(p, st, [0], [dw], [dt_s / 3600.0])[0]
    assert loss == pytest.approx(loss_kwh, rel=1e-6)
    if soc_after is not None:
        assert soc(st)[0] == pytest.approx(soc_after, abs=5e-6)


def test_reference_ignores_tiny_current() -> None:
    """The reference port treats |I| <= 1e-5 kW as idle: no loss and no state change."""
    p = params(model="yuhas2025_reference")
    st = new_state(1, p, soc0=0.5)
    assert apply_segments(p, st, [0], [-5e-6], [1.0])[0] == 0.0
    assert st.energy_kwh[0] == 0.5 * Q_NOM


def test_paper_printed_is_refused() -> None:
    """Asking for model = 'paper_printed' raises a ConfigError that explains the divergence (spec 2.3)."""
    with pytest.raises(ConfigError, match=r"paper_printed.*diverges.*section 2\.3"):
        BatteryConfig(model="paper_printed")


def test_zero_duration_with_energy_is_an_error() -> None:
    """The numpy wrapper rejects a segment that moves energy in zero time, naming it: its C-rate is undefined."""
    p = params()
    st = new_state(1, p, soc0=0.5)
    with pytest.raises(SimulationError, match=r"segment 1 \(vehicle 0\) has de_kwh = -1.0 over dur_h = 0.0"):
        apply_segments(p, st, [0, 0], [-1.0, -1.0], [1.0, 0.0])


def test_kernel_takes_zero_duration_at_top_c_rate() -> None:
    """The compiled kernel (which cannot raise cheaply) applies a zero-duration segment at c_hi = 3 C."""
    p = params()
    a = new_state(1, p, soc0=0.8)
    b = new_state(1, p, soc0=0.8)
    de = -0.6 * Q_NOM
    assert K.apply_segment(p, a, 0, de, 0.0, 25.0) == K.apply_segment(p, b, 0, de, abs(de) / (3.0 * Q_NOM), 25.0)
    assert a.energy_kwh[0] == pytest.approx(0.2 * Q_NOM)
