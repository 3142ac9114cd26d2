"""The compiled per-vehicle policy sees the encoder's observation and gives its Python decide()'s orders and runs."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from conftest import base_scenario  # noqa: E402
from evfleet.fleet.status import VehicleStatus  # noqa: E402
from evfleet.rl.encoders import GLOBAL_FEATURES, VEHICLE_FEATURES, PerVehicleEncoder  # noqa: E402
from evfleet.rl.policy import PPOPolicy  # noqa: E402
from evfleet.sim import learned  # noqa: E402
from evfleet.sim import state as KS  # noqa: E402
from evfleet.sim.api import OrderKind  # noqa: E402
from evfleet.sim.engine import Simulator  # noqa: E402

MODEL = "paper-nyc-per-vehicle"


def _scenario(days: float = 2.0, **over: object):  # type: ignore[no-untyped-def]
    # low SoC and a busy city: the model sends vehicles to charge and to serve, queues form at the stations
    return base_scenario(**{"fleet.size": 12, "fleet.initial_soc": 0.3, "clock.horizon_days": days, **over})


def test_feature_counts_match_the_encoder_names() -> None:
    """The compiled observation has one value per named feature of the Python encoder."""
    assert learned.N_VEHICLE_FEATURES == len(VEHICLE_FEATURES) == PerVehicleEncoder.n_vehicle_features
    assert learned.N_GLOBAL_FEATURES == len(GLOBAL_FEATURES)


@pytest.mark.parametrize("over", [{}, {"policy.reposition": "demand-seeking"}], ids=["paper", "repositioning"])
def test_observation_and_orders_equal_python_at_every_decision(make_sim: Callable[..., Simulator],
                                                               over: dict[str, object]) -> None:
    """At every decision of a Python-driven run, `observe` equals the encoder and `network_decide` the orders."""
    policy = PPOPolicy(MODEL)
    spec = policy.native_spec()
    assert spec is not None and spec.kind == KS.POLICY_NETWORK
    sim = make_sim(_scenario(**over))
    policy.reset(sim.view, 0)
    enc = PerVehicleEncoder()
    scratch = KS.new_order_arrays(sim.n_vehicles)
    kinds: set[int] = set()
    statuses: set[int] = set()
    while not sim.done:
        obs = enc.encode(sim.view)
        veh, glob = learned.observe(sim.kernel_state, sim.t_s)
        np.testing.assert_allclose(np.concatenate([veh.ravel(), glob]), obs, rtol=0, atol=1e-6,
                                   err_msg=f"t = {sim.t_s}")
        py = policy.decide(sim.view)
        learned.network_decide(sim.kernel_state, sim.native_policy_array(spec), sim.t_s, scratch)
        ok, oj, os_, orate, otarget = scratch
        np.testing.assert_array_equal(ok, py.kind, err_msg=f"t = {sim.t_s}")
        np.testing.assert_array_equal(oj, py.job)
        np.testing.assert_array_equal(os_, py.station)
        np.testing.assert_allclose(orate, py.rate_kw, rtol=1e-12)
        assert np.isnan(otarget).all() and np.isnan(py.target_soc).all()
        kinds.update(int(k) for k in py.kind)
        statuses.update(int(s) for s in sim.view.status)
        sim.apply_orders(py)
        sim.advance_until(sim.next_decision_s)
    assert {int(OrderKind.CHARGE), int(OrderKind.SERVE)} <= kinds  # both orders were exercised
    assert len(statuses) >= 4  # and the features of several statuses
    if over:
        assert int(VehicleStatus.REPOSITIONING) in statuses  # encoded as IDLE by both


@pytest.mark.parametrize("chunk", ["decision", "day"])
def test_compiled_run_equals_python_run(make_sim: Callable[..., Simulator], chunk: str) -> None:
    """The compiled fast path of a per-vehicle model gives the Python loop's event log, states and totals."""
    sc = _scenario()
    slow, fast = make_sim(sc, keep_events=True), make_sim(sc, keep_events=True)
    policy = PPOPolicy(MODEL)
    policy.reset(slow.view, 0)
    while not slow.done:
        slow.apply_orders(policy.decide(slow.view))
        slow.advance_until(slow.next_decision_s)
    spec = policy.native_spec()
    assert spec is not None
    step = {"decision": sc.clock.decision_interval_s, "day": 86_400}[chunk]
    while not fast.done:
        fast.advance_until(min(fast.end_s, fast.t_s + step), native=spec)
    a, b = slow.recorder.event_rows(), fast.recorder.event_rows()
    assert a.shape == b.shape and a.shape[0] > 100
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(slow.F.soc, fast.F.soc)
    assert slow.totals() == fast.totals()
    assert fast.totals()["energy_charged_grid_kwh"] > 1.0


def test_pack_network_rejects_a_wrong_shape() -> None:
    """A weight of the wrong shape is named, not packed."""
    w = {f"{k}_{s}": np.zeros(1) for k in ("e0", "e1", "a0", "out") for s in ("w", "b")}
    with pytest.raises(ValueError, match="layer e0"):
        learned.pack_network(w, 2, 1, 4)
