"""Parity of the compiled kernel with the slow plain-Python twin on thousands of random segment sequences."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from battery_twin import TwinBattery

from evfleet.battery import apply_segments, idle_all, make_params, new_state
from evfleet.config import BatteryConfig, VehicleConfig

Q_NOM = 71.7
FloatArray = npt.NDArray[np.float64]


def random_sequences(
    rng: np.random.Generator, n_seq: int, length: int
) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    """Segments (de_kwh, dur_h, temp_c, is_idle) of shape (n_seq, length) and each row's family.

    Families: random signs and sizes (often clipping at empty/full), same-sign runs, converging
    oscillations (the rainflow residual grows past 32 points and freezes), and tiny steps.
    """
    de = np.empty((n_seq, length))
    family = rng.integers(0, 4, n_seq)
    for i in range(n_seq):
        if family[i] == 0:
            de[i] = rng.normal(0.0, 25.0, length)
        elif family[i] == 1:
            signs = np.repeat(rng.choice([-1.0, 1.0], length // 4 + 1), 4)[:length]
            de[i] = signs * rng.uniform(0.0, 8.0, length)
        elif family[i] == 2:  # strictly shrinking ranges: no 4-point closure ever fires
            amp = 20.0 * np.exp(-np.arange(length) / (3.0 * length)) * (1.0 + 1e-3 * rng.random(length))
            de[i] = amp * np.where(np.arange(length) % 2 == 0, -1.0, 1.0)
        else:
            de[i] = rng.normal(0.0, 0.05, length)
    dur = rng.uniform(0.01, 6.0, (n_seq, length))
    temp = rng.uniform(5.0, 45.0, (n_seq, length))
    is_idle = rng.random((n_seq, length)) < 0.1
    is_idle[family == 2] = False  # a skipped step would merge two same-sign steps and close cycles
    return de, dur, temp, is_idle, family


def check_parity(seed: int, n_seq: int, length: int, **battery: Any) -> npt.NDArray[np.int64]:
    """Run the sequences through the kernel (all vehicles interleaved) and the twin (one by one); compare."""
    cfg = BatteryConfig(**battery)
    p = make_params(cfg, VehicleConfig())
    rng = np.random.default_rng(seed)
    de, dur, temp, is_idle, family = random_sequences(rng, n_seq, length)
    soc0 = np.where(family == 2, rng.uniform(0.4, 1.0, n_seq), rng.uniform(0.0, 1.0, n_seq))
    soh0 = rng.choice([1.0, 0.95, 0.933, 0.9, 0.866, 0.82], n_seq)
    st = new_state(n_seq, p, soc0=soc0, soh0=soh0)
    loss = np.zeros((n_seq, length))
    idx = np.arange(n_seq)
    for j in range(length):  # column by column: each vehicle's segments stay in order
        act = idx[~is_idle[:, j]]
        rest = idx[is_idle[:, j]]
        loss[act, j] = apply_segments(p, st, act, de[act, j], dur[act, j], temp[act, j])
        loss[rest, j] = idle_all(p, st, rest, dur[rest, j], temp[rest, j])
    for i in range(n_seq):
        twin = TwinBattery(cfg, VehicleConfig(), soc0=float(soc0[i]), soh0=float(soh0[i]))
        for j in range(length):
            if is_idle[i, j]:
                got = twin.idle(float(dur[i, j]), float(temp[i, j]))
            else:
                got = twin.apply(float(de[i, j]), float(dur[i, j]), float(temp[i, j]))
            # losses are differences of ~70 kWh capacities: a few ulps (~1e-14 kWh) of noise are expected
            assert loss[i, j] == pytest.approx(got, rel=1e-9, abs=1e-12), (i, j)
        assert st.capacity_kwh[i] == pytest.approx(twin.capacity, rel=1e-12)
        assert st.q_cyc[i] == pytest.approx(twin.q_cyc, rel=1e-9, abs=1e-16)
        assert st.q_cal[i] == pytest.approx(twin.q_cal, rel=1e-9, abs=1e-16)
        assert st.energy_kwh[i] == pytest.approx(twin.energy, rel=1e-10, abs=1e-9)
        assert st.fec[i] == pytest.approx(twin.fec, rel=1e-12)
        if cfg.model == "wan_rainflow":
            assert st.rf[i, : st.rf_len[i]] == pytest.approx(np.array(twin.residual), rel=1e-12, abs=1e-12)
    return st.rf_len


def test_parity_wan_rainflow() -> None:
    """wan_rainflow kernel (incremental damage) equals the twin (full re-sum) on 2000 random sequences."""
    check_parity(1, 2000, 40)


def test_parity_wan_rainflow_long_residual() -> None:
    """Long sequences that overflow the 32-point residual freeze halves exactly as the twin does."""
    rf_len = check_parity(2, 200, 120, cycle_aging_scale=2.4)
    assert (rf_len == 32).sum() >= 10  # the freeze path was exercised


@pytest.mark.parametrize("var", ["soc", "dod_from_full"])
def test_parity_wan_kernel(var: str) -> None:
    """wan_kernel equals the twin on 500 random sequences for each kernel variable."""
    check_parity(3, 500, 40, model="wan_kernel", kernel_var=var)


def test_parity_reference() -> None:
    """yuhas2025_reference equals the twin's port of the authors' code on 500 random sequences."""
    check_parity(4, 500, 40, model="yuhas2025_reference")


@pytest.mark.parametrize("model", ["wan_rainflow", "yuhas2025_reference"])
def test_parity_with_calendar(model: str) -> None:
    """With calendar aging and kelvin temperatures the kernel still equals the twin (500 sequences)."""
    check_parity(5, 500, 40, model=model, calendar=True, temp_mode="kelvin")
