"""Policy state: a policy restored from its `state_dict` (through a checkpoint's .npz) decides as the original."""

from __future__ import annotations

import io
from collections.abc import Callable

import numpy as np
import pytest

from conftest import base_scenario
from evfleet.policies import make_policy
from evfleet.sim.api import Orders, load_policy_state, policy_state
from evfleet.sim.engine import Simulator


def _same(a: Orders, b: Orders) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True)
               for f in ("kind", "job", "station", "rate_kw", "target_soc", "fleet_cap_kw"))


@pytest.mark.parametrize("name", ["cap-lp", "valley-lp", "rolling-lp", "eighty-twenty"])
def test_restored_policy_decides_as_the_original(name: str, make_sim: Callable[..., Simulator]) -> None:
    """After 30 hours, a fresh policy given the state_dict (saved to .npz without pickles) gives the same orders."""
    sc = base_scenario(**{"policy.name": name, "clock.horizon_days": 2.0, "fleet.initial_soc": 0.35})
    sim = make_sim(sc)
    pol = make_policy(sc.policy, sc)
    pol.reset(sim.view, sc.seed)
    twin = None
    n_same = 0
    while not sim.done:
        orders = pol.decide(sim.view)
        if twin is not None:
            assert _same(orders, twin.decide(sim.view)), f"{name}: orders differ at t = {sim.t_s} s"
            n_same += 1
        sim.apply_orders(orders)
        sim.advance_until(sim.next_decision_s)
        if twin is None and sim.t_s >= 30 * 3600:
            buf = io.BytesIO()
            np.savez(buf, **policy_state(pol))  # type: ignore[arg-type]
            buf.seek(0)
            with np.load(buf, allow_pickle=False) as z:
                saved = {k: z[k] for k in z.files}
            twin = make_policy(sc.policy, sc)
            twin.reset(sim.view, sc.seed)
            load_policy_state(twin, saved)
    assert n_same >= 10
    if name != "eighty-twenty":
        assert policy_state(pol), f"{name} keeps forecasts: its state is not empty"
