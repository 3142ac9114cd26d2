"""Battery API: numba-passable NamedTuples, parameter files, taper and charging oracles, calendar, temperature."""

from __future__ import annotations

import math
import warnings
from importlib import resources

import numba as nb
import numpy as np
import pytest

from evfleet.battery import (
    BatteryParams,
    BatteryState,
    apply_segments,
    charge_all,
    idle_all,
    load_stage_table,
    load_vehicle_preset,
    make_params,
    max_charge_kw_array,
    new_state,
    soc,
    soh,
    temperature_c_array,
)
from evfleet.battery import kernel as K
from evfleet.config import BatteryConfig, VehicleConfig
from evfleet.errors import ConfigError, SimulationError

P = make_params(BatteryConfig(), VehicleConfig())


@nb.njit(cache=True)
def _fleet_step(p: BatteryParams, st: BatteryState, de: float) -> float:
    total = 0.0
    for v in range(st.capacity_kwh.shape[0]):
        total += K.apply_segment(p, st, v, de, 1.0, K.temperature_c(p, 3600.0 * v))
        total += K.idle(p, st, v, 0.5, 25.0)
        e, _ = K.charge_for(p, st, v, K.charge_power_kw(p, 50.0, 0.9, st.energy_kwh[v] / st.capacity_kwh[v]),
                            1.0, 0.8, 25.0)
        total += e * 0.0 + K.max_charge_kw(p, 0.5) * 0.0
    return total


def test_namedtuples_pass_into_njit() -> None:
    """BatteryParams and BatteryState pass into a user's @njit function that calls the kernel and mutates state."""
    st = new_state(4, P, soc0=0.5)
    loss = _fleet_step(P, st, -10.0)
    assert loss > 0.0
    assert np.all(st.q_cyc > 0.0)
    assert np.all(soc(st) > 0.5)  # charged back above the start after the 10 kWh leg


def test_make_params_resolves_config() -> None:
    """make_params carries the config knobs, 1/alpha of the chosen model and the taper end power."""
    p = make_params(BatteryConfig(cycle_aging_scale=2.4, n_cref=600.0), VehicleConfig(capacity_kwh=82.0))
    assert p.kappa == 2.4
    assert p.damage_per_cycle == pytest.approx(0.2 / 600.0)
    assert p.inv_alpha[0] == pytest.approx(1 / 0.2171)
    assert make_params(BatteryConfig(model="yuhas2025_reference"), VehicleConfig()).inv_alpha[0] == pytest.approx(
        1 / 0.2172
    )
    assert p.taper_end_kw == pytest.approx(8.2)
    assert p.capacity_nom_kwh == 82.0


def test_parameter_file_matches_config_defaults() -> None:
    """The wan2024 file documents the same constants as BatteryConfig's defaults (no silent drift)."""
    t = load_stage_table("wan2024")
    c = BatteryConfig()
    d = t.defaults
    assert (d["n_cref"], d["l_eol"], d["c_ref_per_h"], d["t_ref_c"]) == (c.n_cref, c.l_eol, c.c_ref_per_h, c.t_ref_c)
    assert tuple(d["c_clamp_per_h"]) == (c.c_clamp_lo_per_h, c.c_clamp_hi_per_h)
    assert tuple(d["t_clamp_c"]) == (c.t_clamp_lo_c, c.t_clamp_hi_c)
    cal = d["calendar"]
    assert (cal["k_ref_per_sqrt_yr"], cal["a_soc"], cal["ea_over_r_k"]) == (
        c.calendar_k_ref_per_sqrt_yr, c.calendar_a_soc, c.calendar_ea_over_r_k,
    )
    assert t.citation and t.soh_above == (0.933, 0.866)


def test_byd_e6_preset_is_the_default_vehicle() -> None:
    """The byd_e6 preset file gives exactly VehicleConfig's defaults (71.7 kWh, 0.171 kWh/km)."""
    assert load_vehicle_preset("byd_e6") == VehicleConfig()


def test_every_vehicle_preset_loads_with_citation() -> None:
    """Every vehicle preset file loads into a valid VehicleConfig and carries a citation."""
    folder = resources.files("evfleet.battery") / "params"
    names = [f.name[:-5] for f in folder.iterdir() if f.name.endswith(".toml")]
    vehicles = [n for n in names if n.startswith("byd_")]
    assert len(vehicles) >= 3
    for name in vehicles:
        v = load_vehicle_preset(name)
        assert v.preset == name and v.capacity_kwh > 0
        assert "citation" in (folder / f"{name}.toml").read_text()


def test_missing_parameter_file_names_it() -> None:
    """An unknown parameter set raises a ConfigError naming the file and the available ones."""
    with pytest.raises(ConfigError, match=r"'nosuch' not found.*wan2024"):
        make_params(BatteryConfig(parameter_set="nosuch"), VehicleConfig())


def test_new_state_rejects_bad_soc_with_index() -> None:
    """new_state names the offending vehicle index and value of an out-of-range initial SoC."""
    with pytest.raises(ConfigError, match=r"soc0\[1\] = 1.5"):
        new_state(3, P, soc0=[0.2, 1.5, 0.3])


def test_wrapper_rejects_bad_vehicle_index() -> None:
    """apply_segments refuses a vehicle index outside the state, naming it."""
    with pytest.raises(SimulationError, match=r"idx\[1\] = 5"):
        apply_segments(P, new_state(2, P), [0, 5], -1.0, 1.0)


def test_stage_selection_is_strict() -> None:
    """SoH exactly 0.933 is stage 2 and exactly 0.866 stage 3 (strict '>' as the reference code)."""
    assert [K.stage_of(P, s) for s in (1.0, 0.9331, 0.933, 0.8661, 0.866, 0.5)] == [0, 0, 1, 1, 2, 2]


def test_segment_clips_at_empty_and_full() -> None:
    """A discharge beyond the stored energy empties the pack; a charge beyond capacity fills it."""
    st = new_state(2, P, soc0=[0.1, 0.9])
    apply_segments(P, st, [0, 1], [-50.0, 50.0], 1.0)
    assert st.energy_kwh[0] == 0.0
    assert st.energy_kwh[1] == st.capacity_kwh[1]
    assert st.fec[0] == pytest.approx(0.1 / 2)


def test_taper_shape() -> None:
    """max_charge_kw is flat to the knee, linear to taper_end_c_rate x Q_nom at SoC 1; array form agrees."""
    socs = np.linspace(0.0, 1.0, 101)
    got = np.array([K.max_charge_kw(P, s) for s in socs])
    assert np.all(got[socs <= 0.8] == 60.0)
    assert got[-1] == pytest.approx(0.1 * 71.7)
    assert K.max_charge_kw(P, 0.9) == pytest.approx((60.0 + 7.17) / 2)
    assert max_charge_kw_array(P, socs) == pytest.approx(got)


def test_constant_power_charge_oracle() -> None:
    """Below the knee, charging is constant power: delta SoC = P t / capacity (and stops at the target)."""
    e, t = K.charge_energy(P, 71.7, 0.2 * 71.7, 45.0, 0.5, 0.8)
    assert (e, t) == (pytest.approx(22.5), 0.5)
    e, t = K.charge_energy(P, 71.7, 0.2 * 71.7, 45.0, 5.0, 0.8)
    assert e == pytest.approx(0.6 * 71.7) and t == pytest.approx(0.6 * 71.7 / 45.0)


@pytest.mark.parametrize(("p_kw", "dur_h", "target"), [(60.0, 3.0, 1.0), (30.0, 0.4, 0.97), (200.0, 0.2, 0.9)])
def test_taper_charge_matches_numerical_integration(p_kw: float, dur_h: float, target: float) -> None:
    """The closed-form taper charge equals a fine Euler integration of dE/dt = min(P, P_max(SoC))."""
    q = 65.0
    e0 = 0.7 * q
    e, t = K.charge_energy(P, q, e0, p_kw, dur_h, target)

    def p_max(s: float) -> float:  # spec section 6 taper for the BYD e6 preset, written out
        return 60.0 if s <= 0.8 else 60.0 + (7.17 - 60.0) * (s - 0.8) / 0.2

    steps = 200_000
    h = dur_h / steps
    x, used = e0, 0.0
    for _ in range(steps):
        if x >= target * q:
            break
        x = min(x + h * min(p_kw, p_max(x / q)), target * q)
        used += h
    assert e == pytest.approx(x - e0, rel=1e-4)
    assert t == pytest.approx(used, rel=1e-3, abs=2 * h)


def test_charge_for_ages_like_apply_segment() -> None:
    """charge_for stores its energy through one apply_segment, so aging equals that segment's."""
    a = new_state(1, P, soc0=0.2)
    b = new_state(1, P, soc0=0.2)
    e, t = charge_all(P, a, [0], 45.0, 2.0, 0.8)
    apply_segments(P, b, [0], e, t)
    assert a.capacity_kwh[0] == b.capacity_kwh[0] and a.energy_kwh[0] == b.energy_kwh[0]
    assert soc(a)[0] == pytest.approx(0.8, abs=1e-4)


@pytest.mark.parametrize(
    ("soc0", "temp_c", "years", "loss"),
    [(0.5, 25.0, 1, 0.0115), (0.8, 25.0, 1, 0.0163), (0.5, 35.0, 1, 0.0214), (0.5, 25.0, 5, 0.0257)],
)
def test_calendar_law(soc0: float, temp_c: float, years: int, loss: float) -> None:
    """Idle calendar loss follows spec table 3.6 (1.15 %/yr at SoC 0.5, 25 C; sqrt-time to 5 yr)."""
    p = make_params(BatteryConfig(calendar=True), VehicleConfig())
    st = new_state(1, p, soc0=soc0)
    idle_all(p, st, [0], years * 8760.0, temp_c)
    assert 1.0 - soh(p, st)[0] == pytest.approx(loss, abs=1.5e-4)


def test_calendar_is_step_independent() -> None:
    """At constant conditions one year of idle in 1 call equals 8760 hourly calls (equivalent-time update).

    a_soc = 0 keeps the rate constant: otherwise SoC = E / Q_bar rises as Q_bar fades, a true path effect.
    """
    p = make_params(BatteryConfig(calendar=True, calendar_a_soc=0.0), VehicleConfig())
    one = new_state(1, p, soc0=0.6)
    idle_all(p, one, [0], 8760.0)
    many = new_state(1, p, soc0=0.6)
    idle_all(p, many, np.zeros(8760, dtype=np.int64), 1.0)
    assert many.q_cal[0] == pytest.approx(one.q_cal[0], rel=1e-9)


def test_temperature_profile() -> None:
    """temperature_c is constant by default and follows the daily/seasonal cosines when configured."""
    assert K.temperature_c(P, 12345.0) == 25.0
    cfg = BatteryConfig(temperature_c=15.0, temperature_daily_amplitude_c=5.0, temperature_daily_peak_h=15.0,
                        temperature_seasonal_amplitude_c=10.0, temperature_seasonal_peak_day=196.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        p = make_params(cfg, VehicleConfig())
    peak_s = 196 * 86_400.0 + 15 * 3600.0
    assert K.temperature_c(p, peak_s) == pytest.approx(30.0, abs=1e-3)
    assert K.temperature_c(p, peak_s + 12 * 3600.0) == pytest.approx(20.0, abs=0.01)
    t = np.linspace(0.0, 3e7, 50)
    assert temperature_c_array(p, t) == pytest.approx([K.temperature_c(p, x) for x in t])
    assert math.isclose(min(temperature_c_array(p, np.arange(0.0, 3.2e7, 3600.0))), 0.0, abs_tol=0.05)


def test_out_of_validity_temperature_warns() -> None:
    """A temperature range beyond the parameter set's 15-35 C validity warns that the factor is clamped."""
    with pytest.warns(UserWarning, match="validity range 15..35 C"):
        make_params(BatteryConfig(temperature_c=5.0), VehicleConfig())


def test_reference_refuses_freezing_temperatures() -> None:
    """yuhas2025_reference with temperatures down to 0 C is refused (its deg C factor is singular there)."""
    with pytest.raises(ConfigError, match="singular at 0 C"):
        make_params(
            BatteryConfig(model="yuhas2025_reference", temperature_c=5.0, temperature_seasonal_amplitude_c=10.0),
            VehicleConfig(),
        )


def test_celsius_clamp_must_stay_above_zero() -> None:
    """A celsius-mode clamp reaching 0 C is a config error naming the field."""
    with pytest.raises(ConfigError, match="t_clamp_lo_c = 0.0"):
        BatteryConfig(t_clamp_lo_c=0.0)


def test_model_names_and_kernel_ids_are_in_step() -> None:
    """Every battery.model name but the refused paper_printed maps to one kernel model id, and every id has a name."""
    import typing

    from evfleet.battery.state import MODEL_IDS, ModelId
    from evfleet.config.battery import DegradationName

    assert set(typing.get_args(DegradationName)) - {"paper_printed"} == set(MODEL_IDS)
    assert sorted(MODEL_IDS.values()) == sorted(ModelId)
