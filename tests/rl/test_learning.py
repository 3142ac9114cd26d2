"""Learning sanity: PPO discovers the known best charging behaviour of a tiny fleet (slow tier)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evfleet.config import RLConfig  # noqa: E402
from evfleet.rl.context import SimContext  # noqa: E402
from evfleet.rl.encoders import encode_charge_action  # noqa: E402
from evfleet.rl.env import FleetChargingEnv  # noqa: E402
from evfleet.rl.train import evaluate, run_episodes, train  # noqa: E402


@pytest.mark.slow
def test_ppo_learns_to_charge_when_low(tiny_context: SimContext, tmp_path: Path) -> None:
    """With 20 kWh packs, dense demand and only the jobs term, PPO learns to charge low vehicles.

    Known structure: never charging strands the fleet within about an hour (24-h recovery), always
    charging serves nothing, and charging below about half SoC is near the best threshold rule. After
    24k steps the learned policy must beat never-charging by 3x and reach half of the best threshold rule.
    """
    sc = tiny_context.scenario
    vehicle = dataclasses.replace(sc.fleet.vehicle, capacity_kwh=20.0)
    rl = RLConfig(reward_lambda=0.0, reward_mu=0.0, episode_steps=24, initial_soc_lo=0.05, initial_soc_hi=0.6)
    sc = dataclasses.replace(sc, fleet=dataclasses.replace(sc.fleet, vehicle=vehicle), rl=rl)
    ctx = tiny_context._replace(scenario=sc)
    env = FleetChargingEnv(context=ctx)
    n = env.n_vehicles

    def threshold(th: float) -> float:
        rows = run_episodes(env, lambda obs: encode_charge_action(obs[n:] < th, 60.0, 60.0), episodes=10, seed=100)
        return float(np.mean([r["reward"] for r in rows]))

    never, always, best = threshold(0.0), threshold(1.01), max(threshold(t) for t in (0.3, 0.5, 0.7))
    assert always == 0.0 and best > 4 * never  # the task has the structure the test relies on
    res = train(sc, context=ctx, out=tmp_path / "m.zip", timesteps=24_576, seed=0,
                ppo_kwargs={"n_steps": 512, "batch_size": 64})
    learned = float(np.mean([r["reward"] for r in evaluate(res.model_path, context=ctx, episodes=10, seed=100)]))
    assert learned > 3 * never, (learned, never, best)
    assert learned > 0.5 * best, (learned, never, best)
