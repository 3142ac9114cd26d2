"""Action rescaling and observation encoders (pure functions over a SimView)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from evfleet.config import RLConfig
from evfleet.errors import ConfigError, SimulationError
from evfleet.rl.context import SimContext
from evfleet.rl.encoders import (
    GLOBAL_FEATURES,
    VEHICLE_FEATURES,
    FlatEncoder,
    PerVehicleEncoder,
    action_orders,
    decode_action,
    encode_charge_action,
    make_encoder,
    time_features,
)
from evfleet.rl.env import FleetChargingEnv
from evfleet.sim.api import OrderKind


def test_decode_lower_bound_is_no_charge_at_zero_rate() -> None:
    """An action of all -1 decodes to no charging and a 0 kW rate for every vehicle."""
    a = decode_action(-np.ones(6), 3, 60.0)
    assert a.charge.tolist() == [False, False, False]
    assert a.rate_kw.tolist() == [0.0, 0.0, 0.0]


def test_decode_upper_bound_is_charge_at_vehicle_maximum() -> None:
    """An action of all +1 decodes to charging at exactly the vehicle's maximum rate."""
    a = decode_action(np.ones(6), 3, 60.0)
    assert a.charge.all()
    assert a.rate_kw.tolist() == [60.0, 60.0, 60.0]


def test_decode_threshold_is_strictly_above_half() -> None:
    """A rescaled decision of exactly 0.5 (raw 0) does not charge; anything above does."""
    a = decode_action([0.0, 1e-6, -1e-6, 0.0, 0.0, 0.0], 3, 60.0)
    assert a.charge.tolist() == [False, True, False]
    assert a.rate_kw.tolist() == [30.0, 30.0, 30.0]


def test_decode_clips_out_of_range_actions() -> None:
    """Raw values beyond [-1, 1] are clipped, so rates stay within [0, max]."""
    a = decode_action([5.0, -5.0, 7.0, -7.0], 2, 50.0)
    assert a.charge.tolist() == [True, False]
    assert a.rate_kw.tolist() == [50.0, 0.0]


def test_decode_rejects_wrong_shape_and_nan() -> None:
    """A wrongly sized or non-finite action raises SimulationError naming the problem."""
    with pytest.raises(SimulationError, match="expected 2 x 3"):
        decode_action(np.zeros(5), 3, 60.0)
    with pytest.raises(SimulationError, match=r"action\[1\]"):
        decode_action([0.0, np.nan, 0.0, 0.0], 2, 60.0)


def test_encode_charge_action_inverts_decode() -> None:
    """encode_charge_action followed by decode_action returns the decisions and rates given."""
    charge = np.array([True, False, True])
    rate = np.array([60.0, 12.0, 33.0])
    a = decode_action(encode_charge_action(charge, rate, 60.0), 3, 60.0)
    assert a.charge.tolist() == charge.tolist()
    np.testing.assert_allclose(a.rate_kw, rate, rtol=1e-6)


def test_orders_charge_or_serve() -> None:
    """Charging vehicles get CHARGE orders at nearest stations until told; the others SERVE."""
    o = action_orders(decode_action([1.0, -1.0, 0.5, 0.5], 2, 40.0))
    assert o.kind.tolist() == [OrderKind.CHARGE, OrderKind.SERVE]
    assert o.station.tolist() == [-1, -1]
    assert np.isnan(o.target_soc).all()
    assert o.rate_kw.tolist() == [30.0, 30.0]


def test_time_features_midnight_monday() -> None:
    """At midnight of a Monday both sine features are 0 and both cosines 1."""
    np.testing.assert_allclose(time_features(0, 0), [0.0, 1.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(time_features(7 * 86_400, 0), [0.0, 1.0, 0.0, 1.0], atol=1e-12)


def test_flat_encoder_is_soh_then_soc(tiny_context: SimContext) -> None:
    """The paper's observation is the SoH of every vehicle followed by the SoC of every vehicle."""
    env = FleetChargingEnv(context=tiny_context)
    obs, _ = env.reset(seed=0, options={"soc": [0.1, 0.2, 0.3, 0.4], "soh": [0.9, 0.8, 0.85, 1.0]})
    assert obs.dtype == np.float32 and obs.shape == (8,)
    np.testing.assert_allclose(obs, [0.9, 0.8, 0.85, 1.0, 0.1, 0.2, 0.3, 0.4], rtol=1e-6)


def test_flat_encoder_flags_add_documented_blocks(tiny_context: SimContext) -> None:
    """Each obs_* flag adds its block (time 4, waiting 1, ports per station, headroom 1, status 8 per vehicle)."""
    rl = RLConfig(obs_time=True, obs_waiting_jobs=True, obs_free_ports=True, obs_grid_headroom=True, obs_status=True)
    env = FleetChargingEnv(context=tiny_context, rl=rl)
    n, m = 4, 1
    assert env.observation_space.shape == (2 * n + 4 + 1 + m + 1 + 8 * n,)
    obs, _ = env.reset(seed=1, options={"start_s": 6 * 3600})
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(obs[2 * n : 2 * n + 4], time_features(6 * 3600, 0), atol=1e-6)
    assert obs[2 * n + 4 + 1] == 1.0  # all ports free at the start
    assert obs[2 * n + 4 + 2] == 1.0  # nothing charging: full headroom
    status = obs[-8 * n :].reshape(n, 8)
    assert (status.sum(axis=1) == 1.0).all() and (status[:, 0] == 1.0).all()  # everyone IDLE


def test_per_vehicle_encoder_layout(tiny_context: SimContext) -> None:
    """The per-vehicle observation is n rows of vehicle features then the fleet context, within bounds."""
    env = FleetChargingEnv(context=tiny_context, encoder="per-vehicle")
    fv, g = len(VEHICLE_FEATURES), len(GLOBAL_FEATURES)
    assert env.observation_space.shape == (4 * fv + g,)
    obs, _ = env.reset(seed=2, options={"soc": 0.3})
    rows = obs[: 4 * fv].reshape(4, fv)
    np.testing.assert_allclose(rows[:, 1], 0.3, rtol=1e-6)
    env.step(np.ones(8, np.float32))
    obs2, *_ = env.step(np.ones(8, np.float32))
    assert env.observation_space.contains(obs2)
    rows = obs2[: 4 * fv].reshape(4, fv)
    charging = VEHICLE_FEATURES.index("status_charging")
    assert (rows[:, charging] == 1.0).all()
    assert obs2[4 * fv + GLOBAL_FEATURES.index("charging_frac")] == 1.0


def test_make_encoder_unknown_name() -> None:
    """An unknown encoder name raises ConfigError listing the choices."""
    with pytest.raises(ConfigError, match="per-vehicle"):
        make_encoder("graph", RLConfig())
    assert isinstance(make_encoder("per-vehicle", RLConfig()), PerVehicleEncoder)
    assert isinstance(make_encoder("flat", dataclasses.replace(RLConfig(), obs_time=True)), FlatEncoder)
