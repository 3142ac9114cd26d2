"""The rolling-horizon LP policy: every plan and every tick within the limits (hypothesis), a hand-solved optimum."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import TinyStationView, base_scenario
from evfleet.config.sim import LPConfig
from evfleet.fleet.status import VehicleStatus as VS
from evfleet.policies import RollingHorizonLPPolicy, make_policy
from evfleet.policies.horizon_lp import Plan, station_of
from evfleet.sim.api import SimView
from evfleet.sim.engine import Simulator

TOL = 1e-6


class CheckedLP(RollingHorizonLPPolicy):
    """The LP policy, asserting after every solve that its plan keeps every limit in every step."""

    def plan(self, view: SimView) -> Plan:
        """The parent's plan, after checking it."""
        p = super().plan(view)
        x = p.x_kwh  # per hour: kWh = mean kW
        st = station_of(view)
        eta = view.station_efficiency[st]
        port = np.minimum(view.station_port_max_kw[st], view.vehicle_max_charge_kw / eta)
        assert (x >= 0).all()
        assert (x <= port[:, None] + TOL).all(), "a vehicle planned above its port / battery power"
        out = np.isin(view.status, (VS.RECOVERY, VS.RETIRED))
        assert (x[out] == 0).all(), "energy planned for a vehicle out of service"
        for s in range(view.n_stations):
            m = st == s
            assert (x[m].sum(axis=0) <= view.station_limit_kw[s] + TOL).all(), "station power above its limit"
            assert ((x[m] / port[m, None]).sum(axis=0) <= view.station_ports[s] + TOL).all(), "more plugged than ports"
        assert (x.sum(axis=0) <= view.grid_limit_kw + TOL).all(), "fleet power above the grid limit"
        assert p.peak_kw <= view.grid_limit_kw + TOL
        return p


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(size=st.integers(1, 8), ports=st.integers(1, 3), port_kw=st.floats(10.0, 80.0), site_kw=st.floats(10.0, 150.0),
       limit=st.one_of(st.none(), st.floats(10.0, 120.0)), step=st.sampled_from([1, 2]), soc=st.floats(0.1, 0.9),
       seed=st.integers(0, 2**16))
def test_plans_and_every_tick_respect_ports_station_and_grid_limits(
        make_sim: Callable[..., Simulator], size: int, ports: int, port_kw: float, site_kw: float,
        limit: float | None, step: int, soc: float, seed: int) -> None:
    """Every LP plan keeps port, station, port-count and grid limits, and so does the simulated power at every tick."""
    over: dict[str, Any] = {
        "fleet.size": size, "fleet.initial_soc": soc, "seed": seed, "clock.horizon_days": 0.5,
        "stations": [{"name": "a", "zone": 5, "ports": ports, "port_max_kw": port_kw, "max_kw": site_kw},
                     {"name": "b", "zone": 1, "ports": 1, "port_max_kw": 40.0, "max_kw": 40.0}],
        "policy.lp": {"horizon_h": 6, "step_h": step, "replan_every_h": step},
    }
    if limit is not None:
        over["grid.limit_kw"] = limit
    sc = base_scenario(**over)
    sim = make_sim(sc)
    pol = CheckedLP(sc.policy.lp)
    pol.reset(sim.view, 0)
    n_solved = 0
    while not sim.done:
        if sim.t_s % sim.decision_interval_s == 0:
            sim.apply_orders(pol.decide(sim.view))
            n_solved = len(pol.solve_times_s)
        sim.advance_until(sim.t_s + sim.tick_s)
        assert (sim.S.power_kw <= sim.S.limit_kw + TOL).all()
        assert sim.S.power_kw.sum() <= sim.grid_limit_kw + TOL
    assert n_solved >= 1


def test_tiny_case_equals_the_hand_solved_optimum() -> None:
    """Two plugged vehicles 9 kWh short behind a 10-kW station, 2 h: 10 kWh per hour, 10 kWh grid each, peak 10."""
    lp = LPConfig(horizon_h=2, step_h=1, peak_free_kw=0.0, soc_reserve=0.2, degradation_cost_vehicle_h=1e7,
                  peak_cost_vehicle_h_per_kw=0.01)
    pol = RollingHorizonLPPolicy(lp)
    view: Any = TinyStationView(31.0)  # 9 kWh below soc_high = 0.8
    pol.reset(view, 0)
    p = pol.plan(view)
    # reaching soc_high needs 2 x 9 / 0.9 = 20 kWh from the grid; the station passes 10 kWh per hour
    np.testing.assert_allclose(p.x_kwh.sum(axis=0), [10.0, 10.0], atol=1e-6)
    np.testing.assert_allclose(p.x_kwh.sum(axis=1), [10.0, 10.0], atol=1e-6)
    assert p.peak_kw == pytest.approx(10.0, abs=1e-6)


def test_registered_and_configured_by_name() -> None:
    """'rolling-lp' resolves to the LP policy with the scenario's policy.lp settings and its battery's damage law."""
    sc = base_scenario(**{"policy.name": "rolling-lp", "policy.lp": {"horizon_h": 8}})
    pol = make_policy(sc.policy, sc)
    assert isinstance(pol, RollingHorizonLPPolicy) and pol.lp.horizon_h == 8
    assert pol.law.inv_alpha[0] == pytest.approx(1.0 / 0.2171, rel=1e-3)
