"""yuhas2025_reference under the authors' calling pattern reproduces the spec's emulation table (4.6)."""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt
import pytest

from evfleet.battery import BatteryParams, BatteryState, make_params, new_state
from evfleet.battery import kernel as K
from evfleet.config import BatteryConfig, VehicleConfig


@nb.njit(cache=True)
def authors_pattern(p: BatteryParams, st: BatteryState, legs: int, km: float, days: int) -> npt.NDArray[np.float64]:
    """1-h ticks: one discharge call per leg; below 20 % a 1-km leg to the charger and one +50 kWh tick.

    Returns:
        SoH at the end of each 365-day year.
    """
    out = np.empty(days // 365)
    for d in range(days):
        for _ in range(legs):
            K.apply_segment(p, st, 0, -K.drive_energy_kwh(p, km), 1.0, 25.0)
            if st.energy_kwh[0] < 0.2 * st.capacity_kwh[0]:
                K.apply_segment(p, st, 0, -K.drive_energy_kwh(p, 1.0), 1.0, 25.0)
                K.apply_segment(p, st, 0, 50.0, 1.0, 25.0)  # the code passes 50 kW as 50 kWh per 1-h tick
        if (d + 1) % 365 == 0:
            out[(d + 1) // 365 - 1] = st.capacity_kwh[0] / p.capacity_nom_kwh
    return out


@pytest.mark.parametrize(
    ("legs", "km", "yearly"),
    [
        (22, 5.0, (0.972, 0.942, 0.908, 0.870, 0.801)),
        (22, 10.0, (0.972, 0.940, 0.903, 0.857, 0.787)),
        (12, 5.0, (0.985, 0.970, 0.954, 0.936, 0.918)),
        (44, 2.5, (0.944, 0.878, 0.739, 0.587, 0.435)),
    ],
    ids=["22x5km", "22x10km", "12x5km", "44x2.5km"],
)
def test_reference_reproduces_paper_emulation(legs: int, km: float, yearly: tuple[float, ...]) -> None:
    """The reference port, called as the authors' simulator calls it, gives the 4.6 yearly SoH to +-0.002."""
    p = make_params(BatteryConfig(model="yuhas2025_reference"), VehicleConfig())
    st = new_state(1, p, soc0=1.0)
    got = authors_pattern(p, st, legs, km, 5 * 365)
    assert got == pytest.approx(np.array(yearly), abs=2e-3)


def test_reference_loss_scales_with_calls_not_energy() -> None:
    """Splitting the same 110 km/day into twice as many calls ages the reference far more (spec 4.6)."""
    p = make_params(BatteryConfig(model="yuhas2025_reference"), VehicleConfig())
    few = authors_pattern(p, new_state(1, p, soc0=1.0), 22, 5.0, 5 * 365)[-1]
    many = authors_pattern(p, new_state(1, p, soc0=1.0), 44, 2.5, 5 * 365)[-1]
    assert 1.0 - many > 2.5 * (1.0 - few)
