"""Hypothesis properties of the battery kernel: bounds, monotone fade, free idle, energy conservation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from evfleet.battery import BatteryParams, make_params, new_state, soc
from evfleet.battery import kernel as K
from evfleet.config import BatteryConfig, VehicleConfig

MODELS = ("wan_rainflow", "wan_kernel", "yuhas2025_reference")
PARAMS = {
    (m, cal): make_params(BatteryConfig(model=m, calendar=cal), VehicleConfig())  # type: ignore[arg-type]
    for m in MODELS
    for cal in (False, True)
}

segment = hs.tuples(
    hs.floats(-120.0, 120.0, allow_nan=False),  # de_kwh, often beyond the pack: exercises clipping
    hs.floats(1e-4, 10.0, allow_nan=False),  # dur_h
    hs.floats(5.0, 45.0, allow_nan=False),  # temp_c
    hs.booleans(),  # idle instead of a segment
)
SETTINGS = settings(max_examples=150, deadline=None)


def pick(model_i: int, calendar: bool) -> BatteryParams:
    return PARAMS[(MODELS[model_i], calendar)]


@SETTINGS
@given(
    hs.integers(0, 2), hs.booleans(), hs.floats(0.0, 1.0), hs.floats(0.5, 1.0),
    hs.lists(segment, min_size=1, max_size=60),
)
def test_soc_bounded_and_capacity_monotone(
    model_i: int, calendar: bool, soc0: float, soh0: float, segs: list[tuple[float, float, float, bool]]
) -> None:
    """For every model, 0 <= SoC <= 1 and 0 <= E <= Q_bar always, and Q_bar never increases."""
    p = pick(model_i, calendar)
    st = new_state(1, p, soc0=soc0, soh0=soh0)
    for de, dur, temp, rest in segs:
        q0 = st.capacity_kwh[0]
        loss = K.idle(p, st, 0, dur, temp) if rest else K.apply_segment(p, st, 0, de, dur, temp)
        assert loss >= 0.0
        assert st.capacity_kwh[0] <= q0
        assert 0.0 <= st.energy_kwh[0] <= st.capacity_kwh[0]
        assert 0.0 <= soc(st)[0] <= 1.0


@SETTINGS
@given(hs.integers(0, 2), hs.floats(0.0, 1.0), hs.lists(segment, max_size=30), hs.floats(0.0, 1e5))
def test_idle_never_ages_without_calendar(
    model_i: int, soc0: float, segs: list[tuple[float, float, float, bool]], idle_h: float
) -> None:
    """With calendar off, idle of any length after any history changes nothing and returns exactly 0."""
    p = pick(model_i, False)
    st = new_state(1, p, soc0=soc0)
    for de, dur, temp, _ in segs:
        K.apply_segment(p, st, 0, de, dur, temp)
    before = [a.copy() for a in st]
    assert K.idle(p, st, 0, idle_h, 25.0) == 0.0
    for a, b in zip(before, st, strict=True):
        assert np.array_equal(a, b)


@SETTINGS
@given(hs.integers(0, 1), hs.booleans(), hs.floats(0.0, 1.0), hs.lists(segment, min_size=1, max_size=60))
def test_wan_energy_moves_exactly_by_clipped_de(
    model_i: int, calendar: bool, soc0: float, segs: list[tuple[float, float, float, bool]]
) -> None:
    """Under the Wan models E moves by exactly clip(dE, -E, Q - E), less what a fading Q_bar cuts off at full."""
    p = pick(model_i, calendar)
    st = new_state(1, p, soc0=soc0)
    for de, dur, temp, _ in segs:
        e0, q0 = st.energy_kwh[0], st.capacity_kwh[0]
        clipped = min(max(de, -e0), q0 - e0)
        K.apply_segment(p, st, 0, de, dur, temp)
        assert st.energy_kwh[0] == pytest.approx(min(e0 + clipped, st.capacity_kwh[0]), rel=1e-12, abs=1e-12)


@SETTINGS
@given(
    hs.floats(0.0, 1.0),
    hs.lists(
        hs.tuples(
            hs.floats(0.0, 300.0),  # km driven
            hs.floats(1.0, 400.0),  # port grid-side kW
            hs.floats(0.5, 1.0),  # station efficiency
            hs.floats(0.01, 3.0),  # plugged hours
            hs.floats(0.1, 1.0),  # target SoC
        ),
        min_size=1,
        max_size=25,
    ),
)
def test_energy_conserved_through_drive_and_charge(
    soc0: float, steps: list[tuple[float, float, float, float, float]]
) -> None:
    """E_end = E_start + stored - driven - cut, stored <= efficiency x port energy, cut only from fade at full."""
    p = pick(0, False)
    st = new_state(1, p, soc0=soc0)
    e_start = st.energy_kwh[0]
    stored_kwh = driven_kwh = cut_kwh = 0.0
    for km, port_kw, eff, hours, target in steps:
        e0 = st.energy_kwh[0]
        need = K.drive_energy_kwh(p, km)
        assert need == pytest.approx(km * 0.171)
        K.apply_segment(p, st, 0, -need, max(km / 20.0, 1e-3), 25.0)
        driven = e0 - st.energy_kwh[0]
        assert driven == pytest.approx(min(need, e0), rel=1e-12, abs=1e-12)  # stranded: only what was there
        driven_kwh += driven
        p_batt = K.charge_power_kw(p, port_kw, eff, soc(st)[0])
        assert p_batt == pytest.approx(min(eff * port_kw, K.max_charge_kw(p, soc(st)[0])))
        e1, q1 = st.energy_kwh[0], st.capacity_kwh[0]
        stored, used_h = K.charge_for(p, st, 0, p_batt, hours, target, 25.0)
        assert 0.0 <= used_h <= hours
        assert stored <= eff * port_kw * used_h * (1.0 + 1e-12) + 1e-12  # grid energy = stored / eff
        assert e1 + stored <= max(e1, target * q1) + 1e-9  # stops at the target SoC
        cut = e1 + stored - st.energy_kwh[0]
        assert cut >= -1e-9
        stored_kwh += stored
        cut_kwh += cut
    assert cut_kwh <= p.capacity_nom_kwh - st.capacity_kwh[0] + 1e-9
    assert st.energy_kwh[0] == pytest.approx(e_start + stored_kwh - driven_kwh - cut_kwh, abs=1e-9)
