"""Constant-window lab cycling (spec battery-degradation.md 4.3): SoH after N cycles, cycles to stage ends."""

from __future__ import annotations

import pytest

from evfleet.battery import kernel as K
from evfleet.battery import make_params, new_state
from evfleet.config import BatteryConfig, VehicleConfig

Q_NOM = 71.7
CHECKPOINTS = (500, 1000, 2000, 3000, 5000)
BOUNDARIES = (0.933, 0.866, 0.80)


def cycle(
    lo: float, hi: float, c_charge: float, c_discharge: float, n_cycles: int
) -> tuple[dict[int, float], list[int]]:
    """Cycle a fresh pack between SoC lo and hi (of the current capacity), discharge first.

    C-rates are against the current capacity, as the spec's table computes them. Returns the SoH at the
    checkpoints and the first cycle count at or below each stage boundary.
    """
    p = make_params(BatteryConfig(), VehicleConfig())
    st = new_state(1, p, soc0=hi)
    at: dict[int, float] = {}
    crossed: list[int] = []
    for n in range(1, n_cycles + 1):
        for target, c in ((lo, c_discharge), (hi, c_charge)):
            q = st.capacity_kwh[0]
            de = target * q - st.energy_kwh[0]
            K.apply_segment(p, st, 0, de, abs(de) / (c * q), 25.0)
        soh = st.capacity_kwh[0] / Q_NOM
        while len(crossed) < len(BOUNDARIES) and soh <= BOUNDARIES[len(crossed)]:
            crossed.append(n)
        if n in CHECKPOINTS:
            at[n] = soh
    return at, crossed


@pytest.mark.parametrize(
    ("lo", "hi", "cc", "cd", "soh_at", "n_bounds"),
    [
        (0.0, 1.0, 0.5, 0.5, {500: 0.8051, 1000: 0.6101}, (172, 344, 513)),
        (0.2, 0.8, 0.5, 0.5, {500: 0.9815, 1000: 0.9629, 2000: 0.9221, 3000: 0.8653, 5000: 0.7550}, (1807, 2987, 4184)),
        (0.2, 0.8, 1.0, 1.0, {500: 0.9809, 1000: 0.9619, 2000: 0.9184, 3000: 0.8591, 5000: 0.7523}, (1756, 2857, 4110)),
        (0.2, 0.8, 0.7, 0.05, {500: 0.9813, 1000: 0.9627, 2000: 0.9213, 3000: 0.8639, 5000: 0.7541},
         (1795, 2954, 4165)),
        (0.1, 0.9, 1.0, 1.0, {500: 0.9272, 1000: 0.8409, 2000: 0.6794, 3000: 0.5154, 5000: 0.1827}, (467, 839, 1255)),
    ],
    ids=["0-100@0.5C", "20-80@0.5C", "20-80@1C", "20-80@0.7C/0.05C", "10-90@1C"],
)
def test_window_cycling_table(
    lo: float, hi: float, cc: float, cd: float, soh_at: dict[int, float], n_bounds: tuple[int, int, int]
) -> None:
    """Window cycling matches the 4.3 table to its printed 4 decimals and the stage boundaries to +-15 cycles."""
    at, crossed = cycle(lo, hi, cc, cd, max(soh_at))
    for n, expected in soh_at.items():
        assert at[n] == pytest.approx(expected, abs=1.5e-4), n
    for got, expected in zip(crossed, n_bounds, strict=True):
        assert abs(got - expected) <= 15
