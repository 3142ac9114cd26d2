"""The Gymnasium env: checkers, registration, seeding, truncation, the shared engine path, errors."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evfleet.rl
from evfleet.config import RLConfig
from evfleet.errors import ConfigError, SimulationError
from evfleet.rl.context import SimContext
from evfleet.rl.env import FleetChargingEnv


@pytest.mark.parametrize("encoder", ["flat", "per-vehicle"])
def test_gymnasium_check_env(tiny_context: SimContext, encoder: str) -> None:
    """Gymnasium's env checker passes for both encoders (spaces, seeding, determinism, API)."""
    env = FleetChargingEnv(context=tiny_context, encoder=encoder, rl=RLConfig(episode_steps=24, obs_time=True))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env, skip_render_check=True)


def test_sb3_check_env(tiny_context: SimContext) -> None:
    """Stable-Baselines3's env checker passes without warnings."""
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = FleetChargingEnv(context=tiny_context, rl=RLConfig(episode_steps=24))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_env_checker.check_env(env, warn=True)


def test_registered_ids_make_the_env(tiny_context: SimContext) -> None:
    """evfleet/FleetCharging-v0 and the per-vehicle id are registered and build the env class."""
    env = gym.make(evfleet.rl.ENV_ID, context=tiny_context)
    assert isinstance(env.unwrapped, FleetChargingEnv)
    assert env.unwrapped.encoder.name == "flat"
    env2 = gym.make(evfleet.rl.PER_VEHICLE_ENV_ID, context=tiny_context)
    assert env2.unwrapped.encoder.name == "per-vehicle"  # type: ignore[attr-defined]


def _rollout(env: FleetChargingEnv, seed: int, steps: int) -> tuple[list[np.ndarray], list[float], str]:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out, rewards = [obs], []
    for _ in range(steps):
        obs, r, _, _, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(obs)
        rewards.append(float(r))
    return out, rewards, env.sim.state_hash()


def test_reset_and_step_are_deterministic_for_a_seed(tiny_context: SimContext) -> None:
    """Two envs reset with the same seed and fed the same actions give identical observations, rewards, state."""
    a = _rollout(FleetChargingEnv(context=tiny_context), 5, 30)
    b = _rollout(FleetChargingEnv(context=tiny_context), 5, 30)
    for x, y in zip(a[0], b[0], strict=True):
        np.testing.assert_array_equal(x, y)
    assert a[1] == b[1] and a[2] == b[2]
    c = _rollout(FleetChargingEnv(context=tiny_context), 6, 30)
    assert c[2] != a[2]


def test_reset_draws_start_and_initial_state_from_ranges(tiny_context: SimContext) -> None:
    """Reset starts at a whole hour of the cycled demand period with SoH/SoC drawn inside the RL ranges."""
    rl = RLConfig(initial_soh_lo=0.85, initial_soh_hi=0.9, initial_soc_lo=0.4, initial_soc_hi=0.5)
    env = FleetChargingEnv(context=tiny_context, rl=rl)
    starts = set()
    for seed in range(8):
        obs, info = env.reset(seed=seed)
        assert info["start_s"] % 3600 == 0 and 0 <= info["start_s"] < tiny_context.replay.period_s
        assert env.view.t_s == info["start_s"]
        assert ((obs[:4] >= 0.85) & (obs[:4] <= 0.9)).all() and ((obs[4:] >= 0.4) & (obs[4:] <= 0.5)).all()
        starts.add(info["start_s"])
    assert len(starts) > 4


def test_truncation_at_168_steps(tiny_context: SimContext) -> None:
    """The default episode is 168 one-hour steps, ending with truncated=True and never terminated."""
    env = FleetChargingEnv(context=tiny_context)
    _, info = env.reset(seed=3)
    start = info["start_s"]
    for k in range(1, 169):
        _, _, terminated, truncated, info = env.step(-np.ones(8, np.float32))
        assert not terminated
        assert truncated == (k == 168), k
    assert info["t_s"] == start + 168 * 3600
    with pytest.raises(SimulationError, match="after the episode was truncated"):
        env.step(-np.ones(8, np.float32))
    env.reset(seed=4)  # a new episode after truncation
    env.step(-np.ones(8, np.float32))


def test_step_interval_is_the_decision_interval(tiny_context: SimContext) -> None:
    """One step advances the clock by clock.decision_interval_s (here 2 h with a 60-s tick)."""
    sc = tiny_context.scenario
    clock = dataclasses.replace(sc.clock, decision_interval_s=7200)
    ctx = tiny_context._replace(scenario=dataclasses.replace(sc, clock=clock))
    env = FleetChargingEnv(context=ctx, rl=RLConfig(episode_steps=5))
    _, info = env.reset(seed=0, options={"start_s": 7200})
    _, _, _, _, info = env.step(-np.ones(8, np.float32))
    assert info["t_s"] == 7200 + 7200


def test_rates_reach_the_simulator_at_the_bounds(tiny_context: SimContext) -> None:
    """Charge orders carry rate = vehicle max for raw +1 and 0 kW for raw -1."""
    env = FleetChargingEnv(context=tiny_context)
    env.reset(seed=0, options={"start_s": 0, "soc": 0.3})
    env.step(np.array([1, 1, 1, 1, 1, 1, -1, -1], np.float32))
    np.testing.assert_array_equal(env.view.charge_rate_kw, [60.0, 60.0, 0.0, 0.0])


def test_step_errors(tiny_context: SimContext) -> None:
    """Stepping before reset, a wrong action shape and unknown reset options raise clear errors."""
    env = FleetChargingEnv(context=tiny_context)
    with pytest.raises(SimulationError, match="before reset"):
        env.step(np.zeros(8, np.float32))
    env.reset(seed=0)
    with pytest.raises(SimulationError, match="expected 2 x 4"):
        env.step(np.zeros(6, np.float32))
    with pytest.raises(ConfigError, match="unknown reset option"):
        env.reset(options={"soc0": 0.5})
    with pytest.raises(ConfigError, match="multiple of 3600"):
        env.reset(options={"start_s": 1800})
    with pytest.raises(ConfigError, match="render_mode"):
        FleetChargingEnv(context=tiny_context, render_mode="human")


def test_render_ansi(tiny_context: SimContext) -> None:
    """render_mode 'ansi' returns a one-line summary with the time and grid power."""
    env = FleetChargingEnv(context=tiny_context, render_mode="ansi")
    env.reset(seed=0, options={"start_s": 3600})
    text = env.render()
    assert isinstance(text, str) and text.startswith("t=1h") and "grid=0kW" in text
