"""The compiled price rules (the V2G example and the price-aware rule) give their Python policies' orders."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_v2g import BIDI

from conftest import base_scenario
from evfleet.policies.pricing import PriceAwarePolicy
from evfleet.policies.v2g import EveningPeakV2GPolicy
from evfleet.sim import kernel as K
from evfleet.sim import state as KS
from evfleet.sim.api import NativePolicySpec, OrderKind
from evfleet.sim.engine import Simulator

# a cheap night, an expensive evening peak (16-21 h), and a second station billed flat
TOU = "energy_per_kwh = 0.20\n[[energy]]\nhours = [0, 6]\nprice_per_kwh = 0.08\n" \
      "[[energy]]\nhours = [16, 21]\nprice_per_kwh = 0.55\n"


def _scenario(tmp_path: Path, soc: float, size: int) -> Any:
    tariff = tmp_path / "tou.toml"
    tariff.write_text(TOU)
    flat = tmp_path / "flat.toml"
    flat.write_text("energy_per_kwh = 0.15\n")
    stations = [dict(BIDI[0], tariff=str(tariff)), dict(BIDI[1], tariff=str(flat))]
    return base_scenario(**{"fleet.initial_soc": soc, "fleet.size": size, "stations": stations,
                            "clock.horizon_days": 3.0, "economics.tariff": str(tariff),
                            "output.timeseries_interval_s": 900})


# (policy, initial SoC, fleet size): 20 vehicles leave some IDLE at the start of the evening peak
POLICIES = {
    "v2g": (lambda: EveningPeakV2GPolicy(discharge_above=0.6, floor_soc=0.4), 0.9, 20),
    "price-aware": (lambda: PriceAwarePolicy(low_soc=0.35, high_soc=0.9, critical_soc=0.15), 0.5, 8),
}


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_native_orders_equal_python_at_every_decision(make_sim: Callable[..., Simulator], tmp_path: Path,
                                                      name: str) -> None:
    """At every decision of a Python-driven run, the compiled rule writes exactly the Python decide() orders."""
    make, soc, size = POLICIES[name]
    policy = make()
    spec = policy.native_spec()
    assert spec is not None and spec.kind in (KS.POLICY_V2G, KS.POLICY_PRICE_AWARE)
    sim = make_sim(_scenario(tmp_path, soc, size))
    policy.reset(sim.view, 0)
    scratch = KS.new_order_arrays(sim.n_vehicles)
    seen: set[int] = set()
    while not sim.done:
        py = policy.decide(sim.view)
        pol = sim.native_policy_array(spec, sim.end_s)
        K._native_decide(sim.state.fleet, pol, sim.t_s, scratch)
        ok, oj, os_, orate, otarget = scratch
        np.testing.assert_array_equal(ok, py.kind, err_msg=f"t = {sim.t_s}")
        np.testing.assert_array_equal(oj, py.job)
        np.testing.assert_array_equal(os_, py.station)
        np.testing.assert_array_equal(orate, py.rate_kw)
        np.testing.assert_array_equal(otarget, py.target_soc)  # NaN where Python has NaN
        seen.update(int(k) for k in py.kind)
        sim.apply_orders(py)
        sim.advance_until(sim.next_decision_s)
    want = {OrderKind.DISCHARGE, OrderKind.SERVE} if name == "v2g" else {OrderKind.CHARGE, OrderKind.SERVE}
    assert {int(k) for k in want} <= seen  # the rule's every branch was exercised


@pytest.mark.parametrize("name", sorted(POLICIES))
@pytest.mark.parametrize("chunk", ["decision", "day", "horizon"])
def test_native_run_equals_python_run(make_sim: Callable[..., Simulator], tmp_path: Path, name: str,
                                      chunk: str) -> None:
    """The compiled fast path gives the Python loop's event log, vehicle states and totals, however it is called."""
    make, soc, size = POLICIES[name]
    sc = _scenario(tmp_path, soc, size)
    slow, fast = make_sim(sc, keep_events=True), make_sim(sc, keep_events=True)
    policy = make()
    policy.reset(slow.view, 0)
    while not slow.done:
        slow.apply_orders(policy.decide(slow.view))
        slow.advance_until(slow.next_decision_s)
    spec = policy.native_spec()
    assert isinstance(spec, NativePolicySpec)
    step = {"decision": sc.clock.decision_interval_s, "day": 86_400, "horizon": fast.end_s}[chunk]
    while not fast.done:
        fast.advance_until(min(fast.end_s, fast.t_s + step), native=spec)
    a, b = slow.recorder.event_rows(), fast.recorder.event_rows()
    assert a.shape == b.shape
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(slow.F.soc, fast.F.soc)
    np.testing.assert_array_equal(slow.F.soh, fast.F.soh)
    assert slow.totals() == fast.totals()
    if name == "v2g":
        assert fast.totals()["energy_discharged_grid_kwh"] > 1.0


def test_v2g_without_bidirectional_stations_is_its_80_20_rule(make_sim: Callable[..., Simulator],
                                                              tmp_path: Path) -> None:
    """With no bidirectional station the native V2G policy runs as the threshold kind (as its Python decide)."""
    sc = base_scenario(**{"fleet.initial_soc": 0.9})
    sim = make_sim(sc)
    spec = EveningPeakV2GPolicy().native_spec()
    assert spec is not None
    assert sim.native_policy_array(spec)[KS.POL_KIND] == KS.POLICY_THRESHOLD
    assert EveningPeakV2GPolicy(floor_soc=0.3).native_spec() is not None

    class Tweaked(EveningPeakV2GPolicy):
        def decide(self, view: Any) -> Any:
            return super().decide(view)

    assert Tweaked().native_spec() is None
