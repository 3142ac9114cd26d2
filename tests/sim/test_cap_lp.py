"""The forecast-driven fleet cap (cap-lp): hand-solved optima, and every tick under the cap it orders (hypothesis)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import TinyStationView, base_scenario
from evfleet.config.sim import CapLPConfig
from evfleet.fleet.status import VehicleStatus as VS
from evfleet.policies import CapLPPolicy, make_policy
from evfleet.policies.cap_lp import CapLP, CapPlan
from evfleet.sim.engine import Simulator

TOL = 1e-6


@pytest.mark.parametrize(("wait", "energy", "objective"), [(0.5, [50.0, 50.0], 75.0), (2.0, [100.0, 0.0], 100.0)])
def test_two_hours_equal_the_hand_solved_optimum(wait: float, energy: list[float], objective: float) -> None:
    """100 kWh requested now, 2 hours: spread it when waiting costs less than power, else draw it at once.

    With base and above costs 1 per kW(h) and no peak cost, drawing x now and 100 - x next hour costs
    max(x, 100 - x) (the base covers the lower hour, the rest is above it) plus wait x (100 - x): x = 50
    while wait < 1 (75 at wait 0.5), x = 100 beyond it (100).
    """
    lp = CapLP(2)
    x = lp.solve(np.array([100.0, 0.0]), np.full(2, wait), 1000.0, 1.0, 1.0, 0.0)
    assert x is not None
    np.testing.assert_allclose(x[:2], energy, atol=TOL)
    np.testing.assert_allclose(x[2:4], [100.0 - energy[0], 0.0], atol=TOL)  # b_0, b_1
    assert float(lp.h.getInfo().objective_function_value) == pytest.approx(objective, rel=1e-5)  # + the tie cost


def test_forecast_demand_is_met_by_the_end_and_the_base_is_the_plan_quantile() -> None:
    """4 hours, 30 kWh asked in each but 90 in hour 2: the base serves the 30s, only the burst runs above it."""
    lp = CapLP(4)
    # a kW of base costs 1 and saves 0.5 in each hour above it: worth it below 30 (4 hours above), not above 30
    # (only the burst); waiting costs 10 per kWh-hour, so every hour draws what it is asked for
    x = lp.solve(np.array([30.0, 30.0, 90.0, 30.0]), np.full(4, 10.0), 1000.0, 1.0, 0.5, 0.0)
    assert x is not None
    np.testing.assert_allclose(x[:4], [30.0, 30.0, 90.0, 30.0], atol=TOL)
    assert x[12] == pytest.approx(30.0, abs=TOL)


def test_more_than_the_horizon_can_deliver_lifts_the_cap() -> None:
    """No plan can deliver 100 kWh in 2 hours at 10 kW: no optimum, so the policy orders no cap of its own."""
    assert CapLP(2).solve(np.array([100.0, 0.0]), np.ones(2), 10.0, 1.0, 1.0, 0.0) is None


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(size=st.integers(1, 8), ports=st.integers(1, 3), port_kw=st.floats(10.0, 80.0), site_kw=st.floats(10.0, 150.0),
       limit=st.one_of(st.none(), st.floats(10.0, 120.0)), soc=st.floats(0.1, 0.9), seed=st.integers(0, 2**16),
       sharing=st.sampled_from(["fifo", "proportional"]))
def test_every_tick_stays_under_the_cap_it_ordered(
        make_sim: Callable[..., Simulator], size: int, ports: int, port_kw: float, site_kw: float,
        limit: float | None, soc: float, seed: int, sharing: str) -> None:
    """At every tick the fleet draws at most the cap of the last decision; every station and the grid keep theirs."""
    over: dict[str, Any] = {
        "fleet.size": size, "fleet.initial_soc": soc, "seed": seed, "clock.horizon_days": 0.5,
        "grid.sharing": sharing,
        "stations": [{"name": "a", "zone": 5, "ports": ports, "port_max_kw": port_kw, "max_kw": site_kw},
                     {"name": "b", "zone": 1, "ports": 1, "port_max_kw": 40.0, "max_kw": 40.0}],
        "policy.low_soc": 0.4, "policy.high_soc": 0.9, "policy.cap": {"horizon_h": 6, "min_cap_kw": 5.0},
    }
    if limit is not None:
        over["grid.limit_kw"] = limit
    sc = base_scenario(**over)
    sim = make_sim(sc)
    pol = CapLPPolicy.from_config(sc.policy)
    pol.reset(sim.view, 0)
    cap = np.inf
    while not sim.done:
        if sim.t_s % sim.decision_interval_s == 0:
            o = pol.decide(sim.view)
            cap = o.fleet_cap_kw
            assert cap >= 5.0 - TOL
            p = pol.plan_last
            if p is not None:  # the plan delivers what is requested, within the grid limit
                assert (p.energy_kwh >= -TOL).all() and (p.energy_kwh <= sim.grid_limit_kw + TOL).all()
                assert p.backlog_kwh[-1] <= TOL
                assert p.energy_kwh.sum() == pytest.approx(p.demand_kwh.sum(), rel=1e-6, abs=1e-6)
            sim.apply_orders(o)
        sim.advance_until(sim.t_s + sim.tick_s)
        assert (sim.S.power_kw <= sim.S.limit_kw + TOL).all()
        assert sim.S.power_kw.sum() <= min(cap, sim.grid_limit_kw) + TOL
    assert len(pol.solve_times_s) >= 1


def test_the_cap_is_rounded_up_to_whole_sessions() -> None:
    """A plan's 268-kW cap becomes 300 kW at 50-kW sessions (six whole ones); 250 stays; off, 268 stays 268."""
    view: Any = TinyStationView(19.0)
    plan = CapPlan(0, np.array([268.0]), np.zeros(1), 250.0, 268.0, np.array([268.0]))
    on = CapLPPolicy(0.3, 0.8, 50.0)
    assert on.cap_of(plan, view) == 300.0
    assert on.cap_of(plan._replace(energy_kwh=np.array([250.0])), view) == 250.0
    off = CapLPPolicy(0.3, 0.8, 50.0, cfg=CapLPConfig(whole_sessions=False))
    assert off.cap_of(plan, view) == 268.0


def test_registered_and_configured_by_name() -> None:
    """'cap-lp' resolves to the cap policy with the scenario's threshold rule and policy.cap settings."""
    sc = base_scenario(**{"policy.name": "cap-lp", "policy.low_soc": 0.3, "policy.rate_kw": 50.0,
                          "policy.cap": {"horizon_h": 12, "wait_cost": 3.0}})
    pol = make_policy(sc.policy, sc)
    assert isinstance(pol, CapLPPolicy) and pol.cfg == CapLPConfig(horizon_h=12, wait_cost=3.0)
    assert (pol.low_soc, pol.rate_kw) == (0.3, 50.0) and pol.native_spec() is None


def test_revenue_per_vehicle_counts_only_vehicles_in_service() -> None:
    """The revenue forecast is per vehicle in service: vehicles in maintenance or off shift do not dilute it."""
    view: Any = TinyStationView(31.0)
    view.status = np.array([VS.WITH_PASSENGER, VS.MAINTENANCE, VS.IDLE, VS.RETIRED], np.int64)
    pol = CapLPPolicy(0.2, 0.8)
    pol.reset(view, 0)
    pol._observe(view, 0.0)
    view.t_s, view.revenue = 3600, 60.0
    pol._observe(view, 0.0)
    assert pol.revenue.week[0, 0] == pytest.approx(30.0)  # 60 in the hour over the 2 in service
