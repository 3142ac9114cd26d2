"""Vehicle maintenance downtime (periodic, odometer, random) and port outages: rules, outputs and parity."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_parity import assert_same, run_both

from conftest import base_scenario
from evfleet.config.grid_events import read_outages
from evfleet.errors import ConfigError
from evfleet.fleet.status import VehicleStatus
from evfleet.policies import EightyTwentyPolicy, ThresholdPolicy
from evfleet.sim.engine import Simulator
from evfleet.sim.events import EventKind as E

MAINT, MAINT_END = int(E.MAINTENANCE), int(E.MAINTENANCE_END)


def run(sim: Simulator, policy: Any, check: Callable[[Simulator], None] | None = None) -> Simulator:
    """Run a simulator to its end under a policy, calling `check` at every decision time."""
    policy.reset(sim.view, 0)
    while not sim.done:
        if check is not None:
            check(sim)
        sim.apply_orders(policy.decide(sim.view))
        sim.advance_until(sim.next_decision_s)
    return sim


def by_vehicle(ev: np.ndarray[Any, Any], v: int) -> np.ndarray[Any, Any]:
    return ev[ev[:, 1] == v]


def test_periodic_maintenance_lasts_its_duration_and_serves_nothing(make_sim: Callable[..., Simulator]) -> None:
    """A periodic maintenance takes the vehicle out of service for exactly its duration, after its job, serving none."""
    sc = base_scenario(**{"downtime.vehicle_every_days": 0.5, "downtime.vehicle_service_h": 2.0})
    sim = run(make_sim(sc, keep_events=True), EightyTwentyPolicy())
    ev = sim.recorder.event_rows()
    starts = ev[ev[:, 2] == MAINT]
    assert len(starts) >= sc.fleet.size  # every vehicle came due at least once in the day
    assert np.all(starts[:, 3] == 0)  # reason: periodic
    for v in range(sc.fleet.size):
        rows = by_vehicle(ev, v)
        on_job = False
        for i, (t, _, kind, _, _) in enumerate(rows):
            if kind == int(E.DISPATCH):
                on_job = True
            elif kind in (int(E.DROPOFF), int(E.STRAND)):
                on_job = False
            elif kind == MAINT:
                assert not on_job, f"vehicle {v} left a passenger for maintenance at {t}"
                nxt = rows[i + 1] if i + 1 < len(rows) else None
                if nxt is not None:  # nothing happens to it until it is back, exactly 2 h later
                    assert nxt[2] == MAINT_END and nxt[0] == t + 7200.0
                else:
                    assert t + 7200.0 >= sim.t_s and sim.F.status[v] == VehicleStatus.MAINTENANCE
    tot = sim.downtime_totals()
    assert tot["vehicle_maintenances"] == len(starts)
    assert tot["vehicle_downtime_h"] == pytest.approx(sim.maintenance_s().sum() / 3600.0)
    ended = ev[ev[:, 2] == MAINT_END]
    assert sim.maintenance_s().sum() >= 7200.0 * len(ended)
    daily = sim.recorder.daily()
    assert float(np.sum(daily["downtime_h"])) == pytest.approx(tot["vehicle_downtime_h"])


def test_odometer_rule_fires_at_its_km(make_sim: Callable[..., Simulator]) -> None:
    """A vehicle is never free past its next odometer threshold, and enters maintenance only once past it."""
    km = 40.0
    sc = base_scenario(**{"downtime.vehicle_every_km": km, "downtime.vehicle_service_h": 1.0,
                          "clock.decision_interval_s": 60})
    prev: dict[str, np.ndarray[Any, Any]] = {}

    def check(sim: Simulator) -> None:
        F = sim.F
        idle = F.status == VehicleStatus.IDLE
        assert np.all(F.odometer_km[idle] < F.maint_next_km[idle])
        if prev:
            new = (F.status == VehicleStatus.MAINTENANCE) & (prev["status"] != VehicleStatus.MAINTENANCE)
            assert np.all(F.odometer_km[new] >= prev["next_km"][new] - 1e-9)
            assert np.all(F.maint_next_km[new] > F.odometer_km[new])
        prev["status"] = F.status.copy()
        prev["next_km"] = F.maint_next_km.copy()

    sim = run(make_sim(sc, keep_events=True), EightyTwentyPolicy(), check)
    ev = sim.recorder.event_rows()
    starts = ev[ev[:, 2] == MAINT]
    assert len(starts) >= 3 and np.all(starts[:, 3] == 1)  # reason: odometer
    for v in range(sc.fleet.size):
        n = int(np.sum(starts[:, 1] == v))
        crossed = int(sim.F.odometer_km[v] // km)
        assert crossed - 1 <= n <= crossed  # one per threshold (the last may still be due at the end)


def test_random_vehicle_downtime_is_deterministic_for_a_seed(make_sim: Callable[..., Simulator]) -> None:
    """Random breakdowns come from their own seeded stream: the same seed gives the same run, another seed not."""
    over = {"downtime.vehicle_mtbf_days": 0.5, "downtime.vehicle_mttr_h": 1.5}
    a = run(make_sim(base_scenario(**over), keep_events=True), EightyTwentyPolicy())
    b = run(make_sim(base_scenario(**over), keep_events=True), EightyTwentyPolicy())
    c = make_sim(base_scenario(**over, seed=4))
    assert a.vehicle_downtime.t_s.size >= 5 and np.all(a.vehicle_downtime.reason == 2)
    np.testing.assert_array_equal(a.vehicle_downtime.t_s, b.vehicle_downtime.t_s)
    np.testing.assert_array_equal(a.vehicle_downtime.dur_s, b.vehicle_downtime.dur_s)
    np.testing.assert_array_equal(a.recorder.event_rows(), b.recorder.event_rows())
    assert a.state_hash() == b.state_hash()
    assert not np.array_equal(a.vehicle_downtime.t_s, c.vehicle_downtime.t_s[: a.vehicle_downtime.t_s.size])
    ev = a.recorder.event_rows()
    assert np.sum(ev[:, 2] == MAINT) >= 3
    # the breakdowns do not disturb the other streams: demand and traffic draws as without them
    plain, fresh = make_sim(base_scenario()), make_sim(base_scenario(**over))
    n = plain.jobs_loaded
    assert n == fresh.jobs_loaded and n > 0
    np.testing.assert_array_equal(plain.ji[:, :n], fresh.ji[:, :n])
    np.testing.assert_array_equal(plain.rng, fresh.rng)


def test_port_outage_reduces_ports_and_moves_the_vehicle_on_it(make_sim: Callable[..., Simulator]) -> None:
    """While one of a station's two ports is down at most one vehicle charges there; the one on it is moved."""
    sc = base_scenario(**{"fleet.size": 10, "fleet.initial_soc": 0.2,
                          "downtime.outages": [{"station": "a", "start_s": 7200, "end_s": 8 * 3600, "ports": 1}]})
    busy: list[tuple[int, int]] = []
    sim = run(make_sim(sc, keep_events=True), ThresholdPolicy(0.5, 0.9),
              lambda s: busy.append((s.t_s, int(s.S.busy[0]))))
    during = [b for t, b in busy if 7200 < t < 8 * 3600]  # at 7200 itself the move is still to come
    assert during and max(during) <= 1 and max(b for t, b in busy if t < 7200) == 2
    ev = sim.recorder.event_rows()
    at = ev[ev[:, 0] == 7200.0]
    unplugged = at[(at[:, 2] == int(E.UNPLUG)) & (at[:, 3] == 0)]
    assert len(unplugged) >= 1
    v = unplugged[0, 1]
    queued = at[(at[:, 1] == v) & (at[:, 2] == int(E.QUEUE)) & (at[:, 3] == 0)]
    assert len(queued) == 1  # it queues first at the same station (the other port is taken)
    assert sim.downtime_totals()["port_moves"] >= 1
    sessions = sim.recorder.sessions()
    st_a = (sessions["station"] == 0) & (sessions["start_s"] >= 7200) & (sessions["start_s"] < 8 * 3600)
    assert st_a.sum() >= 1  # the working port keeps serving


def test_downtime_config_is_validated_naming_the_field(tmp_path: Path) -> None:
    """Bad downtime values are errors naming the field; a port outage cannot take more ports than the station has."""
    f = tmp_path / "out.csv"
    f.write_text("station,start_s,end_s,ports\na,60,120,\nb,120,180,1\n")
    assert [o.ports for o in read_outages(str(f))] == [None, 1]
    f.write_text("station,start_s,end_s,ports\na,60,120,1.5\n")
    with pytest.raises(ConfigError, match=r"row 2: ports = '1.5' must be a whole number"):
        read_outages(str(f))
    with pytest.raises(ConfigError, match=r"downtime\.vehicle_every_km = -5\.0 is out of range"):
        base_scenario(**{"downtime.vehicle_every_km": -5.0})
    with pytest.raises(ConfigError, match=r"downtime\.vehicle_service_h = 0\.0 is out of range"):
        base_scenario(**{"downtime.vehicle_service_h": 0.0})
    with pytest.raises(ConfigError, match=r"ports = 3 is more than station 'a' has \(2\)"):
        base_scenario(**{"downtime.outages": [{"station": "a", "start_s": 0, "end_s": 60, "ports": 3}]})
    with pytest.raises(ConfigError, match="ports = 0 is out of range"):
        base_scenario(**{"downtime.outages": [{"station": "a", "start_s": 0, "end_s": 60, "ports": 0}]})


@pytest.mark.parametrize("seed", [3, 11, 29])
def test_parity_with_downtime(make_sim: Callable[..., Simulator], seed: int) -> None:
    """Periodic, odometer and random maintenance with port and station outages: both engines agree event for event."""
    sc = base_scenario(**{
        "seed": seed, "fleet.size": 10, "fleet.initial_soc": 0.35, "clock.horizon_days": 1.5,
        "downtime.vehicle_every_days": 0.7, "downtime.vehicle_service_h": 1.5, "downtime.vehicle_every_km": 60.0,
        "downtime.vehicle_mtbf_days": 0.8, "downtime.vehicle_mttr_h": 2.0,
        "downtime.port_mtbf_days": 0.3, "downtime.port_mttr_h": 3.0,
        "downtime.station_mtbf_days": 1.0, "downtime.station_mttr_h": 2.0,
        "downtime.outages": [{"station": "a", "start_s": 3 * 3600, "end_s": 7 * 3600, "ports": 1}],
    })
    sim, ref = run_both(make_sim, sc, EightyTwentyPolicy())
    assert sim.downtime_totals()["vehicle_maintenances"] == ref.maints >= 5
    assert sim.downtime_totals()["port_moves"] == ref.port_moves
    assert sim.totals()["station_reroutes"] == ref.reroutes
    assert_same(sim, ref)
    np.testing.assert_array_equal(sim.F.maint_s, [v.maint_s for v in ref.v])


def test_parity_downtime_with_operations(make_sim: Callable[..., Simulator]) -> None:
    """Maintenance composes with repositioning, event decisions and held vehicles in both engines."""
    sc = base_scenario(**{
        "fleet.size": 10, "fleet.initial_soc": 0.3, "clock.horizon_days": 1.5, "policy.reposition": "return-to-stand",
        "downtime.vehicle_every_days": 0.4, "downtime.vehicle_service_h": 1.0, "downtime.vehicle_every_km": 45.0,
        "downtime.port_mtbf_days": 0.5, "downtime.port_mttr_h": 2.0,
    })
    policy = EightyTwentyPolicy(at_events=True)
    sim, ref = run_both(make_sim, sc, policy, events=policy.native_spec())
    assert sim.downtime_totals()["vehicle_maintenances"] == ref.maints > 0
    assert_same(sim, ref)
