"""Demand-response caps and station outages: enforced as limits, visible to policies, rerouted, in parity."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_parity import assert_same, run_both

from conftest import base_scenario
from evfleet.config.grid_events import read_demand_response, read_outages
from evfleet.errors import ConfigError
from evfleet.policies import EightyTwentyPolicy, ThresholdPolicy
from evfleet.sim.api import Orders, SimView
from evfleet.sim.engine import Simulator

CAP_A = {"start_s": 3 * 3600, "end_s": 9 * 3600, "station": "a", "cap_kw": 25.0, "notice_s": 2 * 3600}
FLEET_CUT = {"start_s": 12 * 3600, "end_s": 15 * 3600, "station": "fleet", "reduction": 0.5, "notice_s": 0}


def dr_scenario(**over: Any) -> Any:
    return base_scenario(**{
        "fleet.size": 10, "fleet.initial_soc": 0.25, "grid.limit_kw": 100.0, "output.timeseries_interval_s": 60,
        "demand_response.events": [CAP_A, FLEET_CUT], **over,
    })


def test_demand_response_caps_hold_and_policies_see_them_first(make_sim: Callable[..., Simulator]) -> None:
    """Station power stays under an event's cap while it is in force, and a policy sees the event from its notice."""
    sc = dr_scenario()
    sim = make_sim(sc)
    seen: list[tuple[int, list[int], float]] = []

    class Watcher(ThresholdPolicy):
        def decide(self, view: SimView) -> Orders:
            ev = view.demand_response()
            seen.append((view.t_s, ev.start_s.tolist(), float(view.station_limit_kw[0])))
            return super().decide(view)

    pol = Watcher(0.5, 0.9)
    pol.reset(sim.view, 0)
    while not sim.done:
        sim.apply_orders(pol.decide(sim.view))
        sim.advance_until(sim.next_decision_s)
    by_t = {t: (starts, lim) for t, starts, lim in seen}
    assert 3 * 3600 not in by_t[0][0] and 3 * 3600 in by_t[3600][0]  # announced 2 h ahead, not earlier
    assert by_t[4 * 3600][1] == 25.0 and by_t[10 * 3600][1] == 80.0
    assert 12 * 3600 in by_t[12 * 3600][0] and 12 * 3600 not in by_t[11 * 3600][0]  # no notice
    ts = sim.recorder.timeseries()
    during = (ts["time_s"] >= 3 * 3600) & (ts["time_s"] < 9 * 3600)
    assert ts["station_0_kw"][during].max() <= 25.0 + 1e-6
    assert ts["station_0_kw"][during].max() > 20.0  # the cap binds (vehicles want more)
    cut = (ts["time_s"] >= 12 * 3600) & (ts["time_s"] < 15 * 3600)
    assert ts["grid_kw"][cut].max() <= 50.0 + 1e-6
    assert sim.totals()["max_station_excess_kw"] <= 1e-6 and sim.totals()["max_grid_excess_kw"] <= 1e-6


def test_outage_reroutes_vehicles(make_sim: Callable[..., Simulator]) -> None:
    """When a station goes down, vehicles charging or queued there leave for the other one and none plugs in there."""
    sc = base_scenario(**{"fleet.size": 10, "fleet.initial_soc": 0.2,
                          "downtime.outages": [{"station": "a", "start_s": 2 * 3600, "end_s": 8 * 3600}]})
    sim = make_sim(sc, keep_events=True)
    pol = ThresholdPolicy(0.5, 0.9)
    pol.reset(sim.view, 0)
    while not sim.done:
        sim.apply_orders(pol.decide(sim.view))
        sim.advance_until(sim.next_decision_s)
    ev = sim.recorder.event_rows()
    plugs_a = ev[(ev[:, 2] == 6) & (ev[:, 3] == 0)]
    assert not ((plugs_a[:, 0] >= 2 * 3600) & (plugs_a[:, 0] < 8 * 3600)).any()
    assert sim.totals()["station_reroutes"] >= 1
    to_b = ev[(ev[:, 2] == 4) & (ev[:, 3] == 1) & (ev[:, 0] == 2 * 3600)]
    assert len(to_b) >= 1  # evicted at the outage start, sent to station b
    ts = sim.recorder.timeseries()
    down = (ts["time_s"] >= 2 * 3600) & (ts["time_s"] < 8 * 3600)
    assert np.all(ts["station_0_kw"][down] == 0.0)


def test_parity_demand_response_and_outages(make_sim: Callable[..., Simulator]) -> None:
    """Caps, a fleet cut, a scheduled outage and random failures give the same event log in both engines."""
    sc = dr_scenario(**{"downtime.outages": [{"station": "b", "start_s": 6 * 3600, "end_s": 10 * 3600}],
                        "downtime.station_mtbf_days": 0.3, "downtime.station_mttr_h": 2.0})
    sim, ref = run_both(make_sim, sc, EightyTwentyPolicy())
    assert len(sim.outages) >= 2 and sim.totals()["station_reroutes"] == ref.reroutes
    assert_same(sim, ref)


def test_event_files_are_read_and_bad_rows_named(tmp_path: Path, make_sim: Callable[..., Simulator]) -> None:
    """Event files load row by row; a bad value names the file, the row and the field."""
    f = tmp_path / "dr.csv"
    f.write_text("start_s,end_s,station,cap_kw,reduction,notice_s\n# a comment\n3600,7200,a,30,,600\n"
                 "7200,10800,fleet,,0.25,0\n")
    ev = read_demand_response(str(f))
    assert [e.station for e in ev] == ["a", "fleet"] and ev[1].cap_of(200.0) == 150.0
    bad = tmp_path / "bad.csv"
    bad.write_text("start_s,end_s,station,cap_kw\n3600,x,a,30\n")
    with pytest.raises(ConfigError, match=r"bad\.csv: row 2: end_s = 'x'"):
        read_demand_response(str(bad))
    o = tmp_path / "out.csv"
    o.write_text("station,start_s,end_s\nb,60,120\n")
    assert read_outages(str(o))[0].end_s == 120
    sc = base_scenario(**{"demand_response.path": str(f)})
    assert make_sim(sc).view.demand_response().start_s.size == 0  # announced later
    with pytest.raises(ConfigError, match="station 'zz' is unknown"):
        base_scenario(**{"downtime.outages": [{"station": "zz", "start_s": 0, "end_s": 60}]})
    with pytest.raises(ConfigError, match="multiples of clock.tick_s"):
        base_scenario(**{"demand_response.events": [CAP_A | {"start_s": 30}]})


def test_parity_operations_with_outages(make_sim: Callable[..., Simulator]) -> None:
    """Repositioning, event decisions and the quantile range check compose with outages and caps (both engines)."""
    sc = dr_scenario(**{"downtime.outages": [{"station": "a", "start_s": 4 * 3600, "end_s": 14 * 3600}],
                        "downtime.station_mtbf_days": 0.5, "downtime.station_mttr_h": 2.0,
                        "policy.reposition": "demand-seeking", "policy.range_quantile": 0.95,
                        "policy.max_pickup_s": 900.0, "clock.horizon_days": 2.0})
    policy = EightyTwentyPolicy(at_events=True)
    sim, ref = run_both(make_sim, sc, policy, events=policy.native_spec())
    tot = sim.totals()
    assert tot["reposition_km"] > 0 and tot["station_reroutes"] >= 1 and tot["station_reroutes"] == ref.reroutes
    assert_same(sim, ref)
