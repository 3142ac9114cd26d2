"""Vehicle-to-grid example: the 80-20 rule, plus discharging idle vehicles at the evening price peak.

Use with `policy.name = "evfleet.policies.v2g:EveningPeakV2GPolicy"` in a scenario with an [economics]
tariff and bidirectional stations (`stations[i].discharge_max_kw`). Prices come from
`SimView.energy_price_per_kwh`; the peak is the part of the next 24 h whose price ranks at or above
`peak_rank` (0 = the cheapest hour, 1 = the dearest).
"""

from __future__ import annotations

import numpy as np

from evfleet.config.sim import PolicyConfig
from evfleet.fleet.status import VehicleStatus
from evfleet.policies.baseline import ThresholdPolicy
from evfleet.policies.pricing import day_price_rank
from evfleet.sim.api import NativePolicySpec, OrderKind, Orders, SimView


class EveningPeakV2GPolicy(ThresholdPolicy):
    """80-20 charging; in the price peak, IDLE vehicles above `discharge_above` discharge down to `floor_soc`.

    A discharge goes to the nearest bidirectional station at `discharge_kw` (grid side). Vehicles
    discharging when the peak is over are sent back to serve.

    Args:
        discharge_above: an IDLE vehicle with more SoC than this discharges in the peak.
        floor_soc: the discharge stops at this SoC.
        discharge_kw: requested export power, kW (grid side).
        peak_rank: price rank at or above which an hour is the peak.
    """

    def __init__(self, discharge_above: float = 0.7, floor_soc: float = 0.5, discharge_kw: float = 20.0,
                 peak_rank: float = 0.8, name: str = "v2g-evening-peak") -> None:
        super().__init__(0.2, 0.8, None, None, None, name)
        self.discharge_above, self.floor_soc = float(discharge_above), float(floor_soc)
        self.discharge_kw, self.peak_rank = float(discharge_kw), float(peak_rank)

    @classmethod
    def from_config(cls, cfg: PolicyConfig, scenario: object = None) -> EveningPeakV2GPolicy:
        """Defaults (the 80-20 thresholds are fixed; the discharge settings are the constructor's)."""
        return cls()

    def decide(self, view: SimView) -> Orders:
        """80-20 orders, then DISCHARGE in the peak and SERVE for discharging vehicles after it."""
        orders = super().decide(view)
        bidi = np.flatnonzero(view.station_discharge_max_kw > 0.0)
        if bidi.size == 0:
            return orders
        peak = day_price_rank(view)[bidi] >= self.peak_rank  # per bidirectional station
        st = view.status
        if peak.any():
            exp = view.expected_duration_s()
            near = bidi[peak][np.argmin(exp[:, view.station_zone[bidi[peak]]], axis=1)]  # per zone
            go = (st == VehicleStatus.IDLE) & ~view.held & (view.soc > self.discharge_above) & (orders.kind == 0)
            orders.kind[go] = OrderKind.DISCHARGE
            orders.station[go] = near[view.zone[go]]
            orders.rate_kw[go] = self.discharge_kw
            orders.target_soc[go] = self.floor_soc
        here = np.where(view.station >= 0, view.station, 0)
        in_peak = np.zeros(view.n_stations, dtype=np.bool_)
        in_peak[bidi[peak]] = True
        stop = view.discharging & (view.station >= 0) & ~in_peak[here] & (st != VehicleStatus.TO_PICKUP)
        orders.kind[stop & (orders.kind == 0)] = OrderKind.SERVE
        return orders

    def native_spec(self) -> NativePolicySpec | None:
        """The compiled fast path of these rules (kind 2); None for subclasses that change them."""
        if type(self).decide is not EveningPeakV2GPolicy.decide or self.window_start_h is not None:
            return None
        return NativePolicySpec(2, self.low_soc, self.high_soc, self.rate_kw, 0.0, np.nan, np.nan, False,
                                dear_rank=self.peak_rank, discharge_above=self.discharge_above,
                                floor_soc=self.floor_soc, discharge_kw=self.discharge_kw)
