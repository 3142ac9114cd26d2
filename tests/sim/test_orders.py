"""The scheduler API: order validation errors name the vehicle and the rule; deferral; overrides; the view."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from conftest import base_scenario
from evfleet.errors import SimulationError
from evfleet.fleet.status import VehicleStatus as VS
from evfleet.sim import kernel as K
from evfleet.sim import state as KS
from evfleet.sim.api import OrderKind, Orders
from evfleet.sim.engine import Simulator


def _charge(n: int, v: int, **kw: float) -> Orders:
    o = Orders.keep(n)
    o.kind[v] = OrderKind.CHARGE
    for k, x in kw.items():
        getattr(o, k)[v] = x
    return o


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("kind", 7, "vehicle 2: order kind 7 is not an OrderKind"),
        ("station", 5, "vehicle 2: charge order names station 5"),
        ("rate_kw", -1.0, "vehicle 2: charge rate_kw = -1.0 must be >= 0"),
        ("rate_kw", np.nan, "vehicle 2: charge rate_kw = nan must be >= 0"),
        ("target_soc", 1.5, "vehicle 2: charge target_soc = 1.5 must be in [0, 1]"),
    ],
)
def test_invalid_orders_name_vehicle_and_rule(make_sim: Callable[..., Simulator], field: str, value: float,
                                             message: str) -> None:
    """A malformed charge order raises SimulationError naming the vehicle and the broken rule, changing nothing."""
    sim = make_sim(base_scenario())
    o = _charge(sim.n_vehicles, 2)
    getattr(o, field)[2] = value
    h = sim.state_hash()
    with pytest.raises(SimulationError, match=message.replace("[", r"\[").replace("]", r"\]")):
        sim.apply_orders(o)
    assert sim.state_hash() == h


def test_wrong_shape_and_duplicate_job_are_refused(make_sim: Callable[..., Simulator]) -> None:
    """Orders of the wrong length, or two vehicles sent to one job, are refused with a clear message."""
    sim = make_sim(base_scenario())
    with pytest.raises(SimulationError, match=r"orders.kind must be an array of shape \(8,\)"):
        sim.apply_orders(Orders.keep(3))
    sim.advance_until(3600 * 7)
    jobs = sim.view.waiting_jobs().job
    o = Orders.keep(sim.n_vehicles)
    o.kind[[0, 1]] = OrderKind.SERVE
    o.job[[0, 1]] = jobs[0] if jobs.size else 0
    with pytest.raises(SimulationError, match="no two vehicles chase one job"):
        sim.apply_orders(o)


def test_serve_rules(make_sim: Callable[..., Simulator]) -> None:
    """Serving an unknown or already assigned job, or from a vehicle on a job, is refused naming the rule."""
    sim = make_sim(base_scenario(**{"fleet.size": 3, "demand.patience_s": 36_000}))
    sim.advance_until(3600 * 8)
    o = Orders.keep(3)
    o.kind[0] = OrderKind.SERVE
    o.job[0] = 10**9
    with pytest.raises(SimulationError, match="vehicle 0: serve job 1000000000: no such released job"):
        sim.apply_orders(o)
    live = sim.recorder.live_jobs()  # released jobs still in the job arrays
    assigned = int(live["job"][live["state"].tolist().index(3)])  # a COMPLETE job
    o.job[0] = assigned
    with pytest.raises(SimulationError, match=f"vehicle 0: serve job {assigned}: the job is COMPLETE"):
        sim.apply_orders(o)
    busy = int(np.flatnonzero(np.isin(sim.F.status, [VS.TO_PICKUP, VS.WITH_PASSENGER]))[0])
    waiting = sim.view.waiting_jobs().job
    assert waiting.size, "the test needs a waiting job"
    o = Orders.keep(3)
    o.kind[busy] = OrderKind.SERVE
    o.job[busy] = waiting[0]
    rule = f"vehicle {busy}: serve job .* the vehicle is (TO_PICKUP|WITH_PASSENGER)"
    with pytest.raises(SimulationError, match=rule):
        sim.apply_orders(o)


def test_charge_order_with_passenger_is_deferred_until_dropoff(make_sim: Callable[..., Simulator]) -> None:
    """A charge order to a vehicle with a passenger never detours: it drives to the charger right at drop-off."""
    sim = make_sim(base_scenario(**{"fleet.size": 4}), keep_events=True)
    for _ in range(600):
        sim.advance_until(sim.t_s + sim.tick_s)
        if (sim.F.status == VS.WITH_PASSENGER).any():
            break
    v = int(np.flatnonzero(sim.F.status == VS.WITH_PASSENGER)[0])
    job = int(sim.F.job[v])
    sim.apply_orders(_charge(4, v, target_soc=0.95))
    assert sim.F.status[v] == VS.WITH_PASSENGER and sim.view.charge_pending[v] and sim.F.station[v] == -1
    sim.advance_until(sim.t_s + 4 * 3600)
    ev = sim.recorder.event_rows()
    mine = ev[(ev[:, 1] == v) & (ev[:, 0] >= 0)]
    k_drop = int(np.flatnonzero((mine[:, 2] == K.EV_DROPOFF) & (mine[:, 3] == job))[0])
    nxt = mine[k_drop + 1]
    assert nxt[2] == K.EV_TO_CHARGER and nxt[0] == mine[k_drop, 0], "goes to the charger at the drop-off instant"


def test_later_orders_override_and_hold(make_sim: Callable[..., Simulator]) -> None:
    """SERVE unplugs a charging vehicle and makes it available; HOLD keeps it out of dispatch until told."""
    sc = base_scenario(**{"fleet.size": 2, "fleet.initial_soc": 0.2, "fleet.depot_zones": [5]})
    sim = make_sim(sc)
    o = Orders.keep(2)
    o.kind[:] = OrderKind.CHARGE
    o.station[:] = 0
    sim.apply_orders(o)
    sim.advance_until(1800)
    assert (sim.F.status == VS.CHARGING).all()
    o = Orders.keep(2)
    o.kind[0] = OrderKind.SERVE
    o.kind[1] = OrderKind.HOLD
    sim.apply_orders(o)
    assert sim.F.status.tolist() == [VS.IDLE, VS.IDLE] and sim.view.held.tolist() == [False, True]
    assert sim.S.busy[0] == 0
    sim.advance_until(6 * 3600)
    assert sim.F.status[1] == VS.IDLE and sim.F.trips[1] == 0, "a held vehicle takes no job"
    assert sim.F.trips[0] > 0


def test_view_is_read_only_and_live(make_sim: Callable[..., Simulator]) -> None:
    """SimView arrays cannot be written and always show the current state."""
    sim = make_sim(base_scenario())
    view = sim.view
    with pytest.raises(ValueError):
        view.soc[0] = 1.0
    with pytest.raises(AttributeError):
        view.t_s = 5  # type: ignore[misc]
    sim.advance_until(7200)
    assert view.t_s == 7200 and view.soc is view.soc and np.array_equal(view.soc, sim.F.soc)
    assert view.n_vehicles == 8 and view.n_stations == 2 and view.zone_ids.tolist() == list(range(1, 10))
    w = view.waiting_jobs()
    assert (w.expires_s - w.release_s == 1800).all() and w.job.size == view.n_waiting
    assert view.expected_duration_s().shape == (9, 9)
    assert view.nearest_station().shape == (8,)


def test_small_buffers_flush_and_grow_without_changing_results(make_sim: Callable[..., Simulator]) -> None:
    """Tiny recorder buffers are drained or enlarged between ticks; the run and its records are unchanged."""
    sc = base_scenario(**{"fleet.size": 2, "clock.tick_s": 3600, "clock.horizon_days": 1.0})
    ref = make_sim(sc, keep_events=True)
    ref.advance_until(ref.end_s)
    sim = make_sim(sc, keep_events=True)
    sim.replace_records(
        ev=np.zeros((8, KS.EV_COLS)),  # smaller than one tick's rejections
        se=np.zeros((KS.SE_ROOM_PER_VEHICLE * 2 + KS.SE_ROOM_SLACK + 1, KS.SE_COLS)),
        ts=np.zeros((KS.TS_ROOM, sim.records.ts.shape[1])),
    )
    sim.advance_until(sim.end_s)
    assert sim.records.ev.shape[0] > 8
    assert sim.state_hash() == ref.state_hash()
    np.testing.assert_array_equal(sim.recorder.event_rows(), ref.recorder.event_rows())
    assert sim.recorder.timeseries()["grid_kw"].tolist() == ref.recorder.timeseries()["grid_kw"].tolist()
    assert sim.totals()["jobs_rejected"] > 10


def test_batch_assignment_matches_scipy_exactly() -> None:
    """The compiled min-cost assignment returns scipy's assignment, ties included, on random rectangular costs."""
    import scipy.optimize

    from evfleet.sim.dispatch import linear_sum_assignment

    rng = np.random.default_rng(11)
    for _ in range(300):
        nr, nc = (int(x) for x in rng.integers(1, 12, 2))
        c = np.round(rng.random((nr, nc)) * rng.choice([3, 1000]))  # many ties when coarse
        mine = linear_sum_assignment(c)
        rows, cols = scipy.optimize.linear_sum_assignment(c)
        theirs = np.full(nr, -1)
        theirs[rows] = cols
        np.testing.assert_array_equal(mine, theirs)


def test_restored_state_keeps_the_fleet_cap_a_policy_ordered(make_sim: Callable[..., Simulator]) -> None:
    """The fleet cap of an earlier order is run state: a simulator restored from `state_arrays` keeps it."""
    sc = base_scenario()
    sim = make_sim(sc)
    o = Orders.keep(sim.n_vehicles)
    o.fleet_cap_kw = 30.0
    sim.apply_orders(o)
    sim.advance_until(sim.t_s + 3600)
    sim.apply_orders(Orders.keep(sim.n_vehicles))  # NaN: the cap stays
    back = make_sim(sc)
    back.load_state_arrays(sim.state_arrays())
    assert back.view.grid_limit_now_kw == sim.view.grid_limit_now_kw == 30.0
    assert back.state_hash() == sim.state_hash()
