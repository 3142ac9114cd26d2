"""Reward terms computed by hand on tiny hand-built scenarios; info terms sum to the reward."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from evfleet.config import RLConfig
from evfleet.errors import ConfigError
from evfleet.rl.context import SimContext
from evfleet.rl.env import FleetChargingEnv
from evfleet.rl.reward import DualAscent, RewardTerms, reward_terms

CHARGE_ALL = np.ones(8, np.float32)  # 4 vehicles: charge, at the maximum rate
SERVE_ALL = -np.ones(8, np.float32)  # 4 vehicles: do not charge
LATE_TRIP = [(5 * 86_400, 3, 4, 600.0, 2.0, 7.0)]  # one trip on day 5, far from the tested hours


def test_reward_terms_formula() -> None:
    """The reward is jobs - lambda x capacity loss - mu x excess energy, each term signed, summing to the total."""
    t = reward_terms(7, 0.02, 12.5, 100.0, 2.0)
    assert t == RewardTerms(7.0, -2.0, -25.0)
    assert t.total == 7.0 - 2.0 - 25.0


def test_grid_term_by_hand(hand_context: Callable[..., SimContext]) -> None:
    """Four vehicles plugged for a whole hour at 50 kW ports: excess (200 - 150) kW x 1 h, reward -mu x 50."""
    env = FleetChargingEnv(context=hand_context(LATE_TRIP))
    env.reset(seed=0, options={"start_s": 0, "soc": 0.2, "soh": 1.0})
    env.step(CHARGE_ALL)  # drive to the station in the depot zone and plug in
    soc0 = env.view.soc.copy()
    _, r, terminated, truncated, info = env.step(CHARGE_ALL)
    assert info["grid_excess_kwh"] == pytest.approx(50.0, rel=1e-9)
    assert info["energy_grid_kwh"] == pytest.approx(200.0, rel=1e-9)
    assert info["reward_grid"] == pytest.approx(-2.0 * 50.0, rel=1e-9)
    assert info["reward_jobs"] == 0.0 and info["reward_degradation"] == 0.0  # all charging; aging off
    assert r == pytest.approx(-100.0, rel=1e-9)
    # constant power: dSoC = P x eta x t / capacity = 50 x 0.9 x 1 / 300 for every vehicle
    np.testing.assert_allclose(env.view.soc - soc0, 0.15, rtol=1e-9)
    assert not terminated and not truncated


def test_grid_term_uses_mu_and_delta_from_rl(hand_context: Callable[..., SimContext]) -> None:
    """With delta 100 kW and mu 0.5 the same hour gives -0.5 x (200 - 100) = -50."""
    ctx = hand_context(LATE_TRIP)
    rl = dataclasses.replace(ctx.scenario.rl, reward_delta_kw=100.0, reward_mu=0.5)
    env = FleetChargingEnv(context=ctx, rl=rl)
    env.reset(seed=0, options={"start_s": 0, "soc": 0.2})
    env.step(CHARGE_ALL)
    _, r, *_ = env.step(CHARGE_ALL)
    assert r == pytest.approx(-50.0, rel=1e-9)


def test_half_rate_stays_below_delta(hand_context: Callable[..., SimContext]) -> None:
    """Rate 0 (raw action -1) keeps vehicles plugged in drawing nothing: no excess, no reward."""
    env = FleetChargingEnv(context=hand_context(LATE_TRIP))
    env.reset(seed=0, options={"start_s": 0, "soc": 0.2})
    act = np.concatenate([np.ones(4), -np.ones(4)]).astype(np.float32)
    env.step(act)
    _, r, _, _, info = env.step(act)
    assert info["energy_grid_kwh"] == 0.0 and info["grid_excess_kwh"] == 0.0
    assert (env.view.status == 5).all()  # CHARGING (plugged in)
    assert r == 0.0


def test_jobs_term_by_hand(hand_context: Callable[..., SimContext]) -> None:
    """Three trips released 10 min into the hour, 15-min rides: three jobs complete, reward 3."""
    trips = [(600, 1, 2, 900.0, 3.0, 10.0)] * 3 + LATE_TRIP
    env = FleetChargingEnv(context=hand_context(trips))
    env.reset(seed=0, options={"start_s": 0, "soc": 0.9})
    _, r, _, _, info = env.step(SERVE_ALL)
    assert info["jobs_completed"] == 3
    assert info["revenue"] == pytest.approx(30.0)
    assert info["reward_jobs"] == 3.0
    assert r == 3.0  # no aging, nothing charging
    _, r2, _, _, info2 = env.step(SERVE_ALL)
    assert info2["jobs_completed"] == 0 and r2 == 0.0  # per step, not cumulative (reference bug B10)


def test_degradation_term_is_lambda_times_state_capacity_loss(hand_context: Callable[..., SimContext]) -> None:
    """With aging on, reward_degradation = -lambda x the drop of the fleet's capacity read from the state."""
    base = hand_context(LATE_TRIP)
    battery = dataclasses.replace(base.scenario.battery, cycle_aging_scale=50.0, calendar=True)
    env = FleetChargingEnv(context=hand_context(LATE_TRIP, battery=battery))
    env.reset(seed=4, options={"start_s": 0, "soc": 0.3, "soh": 0.9})
    for _ in range(3):
        cap0 = float(env.view.capacity_kwh.sum())
        _, r, _, _, info = env.step(CHARGE_ALL)
        loss = cap0 - float(env.view.capacity_kwh.sum())
        assert loss > 0.0
        assert info["capacity_loss_kwh"] == pytest.approx(loss, rel=1e-9)
        assert info["reward_degradation"] == pytest.approx(-100.0 * loss, rel=1e-9)
        assert r == info["reward_jobs"] + info["reward_degradation"] + info["reward_grid"]


def test_info_terms_sum_to_reward(tiny_context: SimContext) -> None:
    """On random actions every step's reward equals the sum of the three info terms."""
    env = FleetChargingEnv(context=tiny_context, rl=RLConfig(episode_steps=48, reward_delta_kw=60.0))
    env.reset(seed=11)
    env.action_space.seed(11)
    seen_grid = False
    for _ in range(48):
        _, r, _, _, info = env.step(env.action_space.sample())
        assert r == info["reward_jobs"] + info["reward_degradation"] + info["reward_grid"]
        assert info["reward_jobs"] == info["jobs_completed"]
        seen_grid |= info["reward_grid"] < 0.0
    assert seen_grid


def test_dual_ascent_raises_mu_after_violating_episodes(hand_context: Callable[..., SimContext]) -> None:
    """With dual ascent, mu grows by lr x the episode's mean excess per step, and stays fixed with lr = 0."""
    ctx = hand_context(LATE_TRIP)
    rl = dataclasses.replace(ctx.scenario.rl, episode_steps=3, dual_ascent_lr=0.1)
    env = FleetChargingEnv(context=ctx, rl=rl)
    env.reset(seed=0, options={"start_s": 0, "soc": 0.2})
    excess = 0.0
    for _ in range(3):
        _, _, _, truncated, info = env.step(CHARGE_ALL)
        assert info["mu"] == 2.0
        excess += info["grid_excess_kwh"]
    assert truncated
    _, info = env.reset(seed=1)
    assert info["mu"] == pytest.approx(2.0 + 0.1 * excess / 3)
    d = DualAscent(1.0, 0.0)
    assert d.update(100.0) == 1.0


def test_dual_ascent_projects_to_zero() -> None:
    """Dual ascent never makes mu negative (projection on mu >= 0)."""
    d = DualAscent(0.5, 1.0, budget_kwh=10.0)
    assert d.update(0.0) == 0.0
    with pytest.raises(ConfigError, match="must all be >= 0"):
        DualAscent(-1.0, 0.1)
