"""The fleet valley-filling LP policy: plans and every tick within the limits (hypothesis), a hand-solved optimum."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import TinyStationView, base_scenario
from evfleet.config.sim import ValleyLPConfig
from evfleet.policies import ValleyLPPolicy, make_policy
from evfleet.policies.valley_lp import ValleyPlan
from evfleet.sim.api import OrderKind, Orders, SimView
from evfleet.sim.engine import Simulator

TOL = 1e-6


class CheckedValley(ValleyLPPolicy):
    """The valley LP policy, asserting after every solve that its plan keeps the station, port and grid limits."""

    def plan(self, view: SimView) -> ValleyPlan:
        """The parent's plan, after checking it."""
        p = super().plan(view)
        ports_up = np.maximum(view.station_ports - view.station_ports_down, 0) * (1 - view.station_down)
        site = float(np.minimum(view.station_limit_kw, ports_up * view.station_port_max_kw).sum())
        assert (p.power_kw >= 0).all()
        assert (p.power_kw <= site + TOL).all(), "fleet power above what the stations can pass"
        assert (p.power_kw <= view.grid_limit_kw + TOL).all(), "fleet power above the grid limit"
        assert p.power_kw.max() <= p.peak_kw + TOL
        return p


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(size=st.integers(1, 8), ports=st.integers(1, 3), port_kw=st.floats(10.0, 80.0), site_kw=st.floats(10.0, 150.0),
       limit=st.one_of(st.none(), st.floats(10.0, 120.0)), soc=st.floats(0.1, 0.9), seed=st.integers(0, 2**16))
def test_plans_and_every_tick_respect_ports_station_and_grid_limits(
        make_sim: Callable[..., Simulator], size: int, ports: int, port_kw: float, site_kw: float,
        limit: float | None, soc: float, seed: int) -> None:
    """Every valley plan keeps station, port and grid limits, and so does the simulated power at every tick."""
    over: dict[str, Any] = {
        "fleet.size": size, "fleet.initial_soc": soc, "seed": seed, "clock.horizon_days": 0.5,
        "stations": [{"name": "a", "zone": 5, "ports": ports, "port_max_kw": port_kw, "max_kw": site_kw},
                     {"name": "b", "zone": 1, "ports": 1, "port_max_kw": 40.0, "max_kw": 40.0}],
        "policy.valley": {"horizon_h": 6},
    }
    if limit is not None:
        over["grid.limit_kw"] = limit
    sc = base_scenario(**over)
    sim = make_sim(sc)
    pol = CheckedValley(sc.policy.valley)
    pol.reset(sim.view, 0)
    while not sim.done:
        if sim.t_s % sim.decision_interval_s == 0:
            o = pol.decide(sim.view)
            assert (o.rate_kw[o.kind == OrderKind.CHARGE] >= 0).all()
            sim.apply_orders(o)
        sim.advance_until(sim.t_s + sim.tick_s)
        assert (sim.S.power_kw <= sim.S.limit_kw + TOL).all()
        assert sim.S.power_kw.sum() <= sim.grid_limit_kw + TOL
    assert len(pol.solve_times_s) >= 1


def test_tiny_case_equals_the_hand_solved_optimum() -> None:
    """Two plugged vehicles 4 kWh above the floor, 4 kWh/h each, floor 1 h early: 8 then 16 kWh, flat 8.89 kW."""
    cfg = ValleyLPConfig(horizon_h=2)
    pol = ValleyLPPolicy(cfg)
    view: Any = TinyStationView(19.0)  # floor 0.3 = 15 kWh: 4 kWh above it
    pol.reset(view, 0)
    p = pol.plan(view)
    # nothing seen yet: 4 kWh per vehicle-hour, no vehicle free; the floor binds one decision (4 kWh) early, so
    # e = 19 - 4 (t + 1) - 4 must stay >= 15: 8 kWh (battery) by the end of hour 1, 16 by the end of hour 2;
    # the cheapest schedule is flat (the peak is priced): 8 / 0.9 kW in each hour, within the 10-kW station
    np.testing.assert_allclose(p.power_kw, [8.0 / 0.9] * 2, atol=1e-6)
    assert p.peak_kw == pytest.approx(8.0 / 0.9, abs=1e-6)
    o = pol._orders(view, p, Orders.keep(2))
    assert (o.kind == OrderKind.CHARGE).all() and o.rate_kw.sum() <= 100.0 + TOL


def test_registered_and_configured_by_name() -> None:
    """'valley-lp' resolves to the valley LP policy with the scenario's policy.valley settings and its battery's law."""
    sc = base_scenario(**{"policy.name": "valley-lp", "policy.valley": {"horizon_h": 8, "soc_floor": 0.25}})
    pol = make_policy(sc.policy, sc)
    assert isinstance(pol, ValleyLPPolicy) and pol.cfg.horizon_h == 8 and pol.cfg.soc_floor == 0.25
    assert pol.law.inv_alpha[0] == pytest.approx(1.0 / 0.2171, rel=1e-3)


def test_a_hot_started_plan_equals_a_fresh_solve() -> None:
    """The kept HiGHS model, changed in place for a new state, plans what a new model plans for that state."""
    cfg = ValleyLPConfig(horizon_h=4)
    kept, fresh = ValleyLPPolicy(cfg), ValleyLPPolicy(cfg)
    kept.reset(TinyStationView(19.0), 0)
    kept.plan(TinyStationView(19.0))  # the kept model's first plan, then a state it has not seen
    view: Any = TinyStationView(16.5)
    fresh.reset(view, 0)
    np.testing.assert_allclose(kept.plan(view).power_kw, fresh.plan(view).power_kw, atol=1e-6)
