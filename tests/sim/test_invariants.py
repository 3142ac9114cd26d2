"""Invariants checked on every tick of randomised scenarios (hypothesis)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import base_scenario
from evfleet.demand.jobs import JobState
from evfleet.fleet.status import VehicleStatus as VS
from evfleet.policies import ThresholdPolicy, UncontrolledPolicy
from evfleet.sim import kernel as K
from evfleet.sim.api import OrderKind, Orders
from evfleet.sim.engine import Simulator

TOL = 1e-6

scenarios = st.fixed_dictionaries({
    "fleet.size": st.integers(1, 9),
    "fleet.initial_soc": st.floats(0.02, 1.0),
    "fleet.recovery_s": st.sampled_from([0, 1800, 7200]),
    "clock.tick_s": st.sampled_from([30, 60, 120]),
    "stations": st.lists(
        st.fixed_dictionaries({
            "zone": st.integers(1, 9), "ports": st.integers(1, 3), "port_max_kw": st.floats(5.0, 120.0),
            "max_kw": st.floats(5.0, 200.0), "efficiency": st.floats(0.7, 1.0),
        }), min_size=1, max_size=3),
    "grid.sharing": st.sampled_from(["proportional", "fifo"]),
    "policy.dispatch": st.sampled_from(["nearest-vehicle", "batch"]),
    "policy.max_pickup_s": st.sampled_from([600.0, 3600.0]),
})


def check_tick(sim: Simulator, soh_prev: np.ndarray[Any, Any]) -> None:
    """Assert every invariant of the engine state at a tick boundary."""
    F, S = sim.F, sim.S
    states = sim.recorder.jobs()["state"]  # every released job, also those that left the job arrays
    tot = sim.totals()
    pending = int(np.isin(states, [JobState.ARRIVED, JobState.ASSIGNED, JobState.IN_PROGRESS]).sum())
    assert tot["jobs_released"] == tot["jobs_completed"] + tot["jobs_rejected"] + tot["jobs_failed"] + pending
    assert tot["jobs_completed"] == int((states == JobState.COMPLETE).sum())
    # ports: each holds at most one vehicle, every charging vehicle holds exactly its port
    pv = sim.station_blocks.port
    occupied = pv[pv >= 0]
    assert occupied.size == np.unique(occupied).size, "a port holds two vehicles / a vehicle holds two ports"
    charging = np.flatnonzero(F.status == VS.CHARGING)
    assert set(occupied.tolist()) == set(charging.tolist())
    for v in charging:
        assert pv[F.station[v], F.port[v]] == v
    np.testing.assert_array_equal(S.busy, (pv >= 0).sum(axis=1))
    # queues hold exactly the waiting vehicles
    qv = [int(x) for s in range(len(S.zone)) for x in sim.station_blocks.queue[s, : S.queue_len[s]]]
    assert sorted(qv) == np.flatnonzero(F.status == VS.WAITING).tolist()
    # limits, at the tick start and at every instant inside the ticks so far
    assert (S.power_kw <= S.limit_kw + TOL).all()
    assert S.power_kw.sum() <= sim.grid_limit_kw + TOL
    assert tot["max_station_excess_kw"] <= TOL and tot["max_grid_excess_kw"] <= TOL
    # battery
    assert (F.soc >= -1e-12).all() and (F.soc <= 1.0 + 1e-12).all()
    assert (sim.bs.energy_kwh <= sim.bs.capacity_kwh + 1e-9).all()
    assert (F.soh <= soh_prev + 1e-15).all(), "SoH rose"
    # a vehicle with a passenger is never assigned to a charger
    wp = F.status == VS.WITH_PASSENGER
    assert (F.station[wp] == -1).all()
    # one vehicle per job
    busy = F.job[F.job >= 0]
    assert busy.size == np.unique(busy).size
    for v in np.flatnonzero(F.job >= 0):
        assert sim.ji[K.JI_VEHICLE, F.job[v] - sim.job_base] == v
        assert F.status[v] in (VS.TO_PICKUP, VS.WITH_PASSENGER)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(over=scenarios, low=st.floats(0.0, 0.6), uncontrolled=st.booleans(), limit=st.one_of(st.none(),
       st.floats(5.0, 150.0)), chaos=st.booleans(), seed=st.integers(0, 2**16))
def test_invariants_every_tick(make_sim: Callable[..., Simulator], over: dict[str, Any], low: float,
                               uncontrolled: bool, limit: float | None, chaos: bool, seed: int) -> None:
    """Accounting, ports, queues, limits, SoC range, monotone SoH, no charging with a passenger: every tick."""
    for i, s in enumerate(over["stations"]):
        s["name"] = f"s{i}"
    over = dict(over, **{"clock.horizon_days": 0.25, "seed": seed})
    if limit is not None:
        over["grid.limit_kw"] = limit
    sc = base_scenario(**over)
    sim = make_sim(sc, keep_events=True)
    pol = UncontrolledPolicy(0.9, low) if uncontrolled else ThresholdPolicy(low, min(1.0, low + 0.4))
    rng = np.random.default_rng(seed)
    soh = sim.F.soh.copy()
    check_tick(sim, soh)
    while not sim.done:
        if sim.t_s % sim.decision_interval_s == 0:
            orders = pol.decide(sim.view)
            if chaos:
                n = sim.n_vehicles
                pick = rng.random(n) < 0.3
                orders.kind[pick] = rng.choice([OrderKind.SERVE, OrderKind.CHARGE, OrderKind.HOLD], pick.sum())
                orders.station[pick] = rng.integers(-1, len(sc.stations), pick.sum())
                orders.rate_kw[pick] = rng.choice([np.inf, 7.0, 0.0], pick.sum())
                orders.target_soc[pick] = rng.choice([np.nan, 0.6, 1.0], pick.sum())
            sim.apply_orders(orders)
        sim.advance_until(sim.t_s + sim.tick_s)
        check_tick(sim, soh)
        soh = sim.F.soh.copy()
    t = sim.recorder.event_rows()[:, 0]
    assert (np.diff(t) >= 0).all(), "event times decrease"
    assert isinstance(Orders.keep(1), Orders)
