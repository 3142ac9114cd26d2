"""The model shipped in evfleet/rl/models: loads by name, matches its recorded command, drives any fleet."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evfleet.config import PolicyConfig  # noqa: E402
from evfleet.policies import make_policy  # noqa: E402
from evfleet.rl.context import SimContext  # noqa: E402
from evfleet.rl.modelfile import MODELS_DIR, read_metadata, shipped_models  # noqa: E402
from evfleet.rl.policy import PPOPolicy  # noqa: E402
from evfleet.sim.api import OrderKind  # noqa: E402
from evfleet.sim.engine import Simulator  # noqa: E402

NAME = "paper-nyc-per-vehicle"


def test_shipped_model_is_listed_small_and_documented() -> None:
    """The shipped model is listed, under 1 MB, and its JSON records the archive's command, seed and steps."""
    assert NAME in shipped_models()
    path = MODELS_DIR / f"{NAME}.zip"
    assert path.stat().st_size < 1_000_000
    meta = read_metadata(path)
    side = json.loads((MODELS_DIR / f"{NAME}.json").read_text(encoding="utf-8"))
    assert side["training"]["command"] == meta.command
    assert (side["training"]["seed"], side["training"]["timesteps"]) == (meta.seed, meta.timesteps)
    assert meta.command.startswith("evfleet rl train --scenario paper-nyc --policy per-vehicle")
    assert (meta.policy, meta.scenario, meta.n_vehicles) == ("per-vehicle", "paper-nyc", 50)
    assert (MODELS_DIR / "README.md").is_file()


def test_shipped_model_runs_by_name_on_another_fleet(tiny_context: SimContext) -> None:
    """'ppo:paper-nyc-per-vehicle' resolves to the shipped file and drives a 4-vehicle synthetic fleet."""
    policy = make_policy(PolicyConfig(name=f"ppo:{NAME}"))
    assert isinstance(policy, PPOPolicy) and policy.path == MODELS_DIR / f"{NAME}.zip"
    ctx = tiny_context
    sim = Simulator(ctx.scenario, ctx.replay, ctx.travel, seed=0, horizon_s=6 * 3600, record=False)
    policy.reset(sim.view, 0)
    kinds = []
    while not sim.done:
        orders = policy.decide(sim.view)
        kinds.append(orders.kind.copy())
        sim.apply_orders(orders)
        sim.advance_until(sim.next_decision_s)
    assert np.concatenate(kinds).shape == (6 * 4,)
    assert sim.totals()["jobs_completed"] > 0


def _first_orders(policy: Any, ctx: SimContext, soc: float) -> np.ndarray:
    """The order kinds of the policy's first decision on the tiny fleet with every vehicle at `soc`."""
    sc = ctx.scenario.with_overrides({"fleet.initial_soc": soc})
    sim = Simulator(sc, ctx.replay, ctx.travel, seed=0, horizon_s=3600, record=False)
    policy.reset(sim.view, 0)
    return np.asarray(policy.decide(sim.view).kind)


def test_shipped_model_charges_shallowly_unlike_80_20(tiny_context: SimContext) -> None:
    """At 35 % SoC the model sends every vehicle to charge (80-20 waits for 20 %); at 90 % it serves.

    This is the behaviour the model's README reports over 5 years ("charges often and shallowly", median SoH
    0.945 against 0.744): a model file that were not the trained one, or read with the wrong observation
    encoder, would not show it.
    """
    ppo = make_policy(PolicyConfig(name=f"ppo:{NAME}"))
    base = make_policy(PolicyConfig(name="eighty-twenty"))
    assert np.all(_first_orders(ppo, tiny_context, 0.35) == OrderKind.CHARGE)
    assert not np.any(_first_orders(base, tiny_context, 0.35) == OrderKind.CHARGE)
    assert np.all(_first_orders(ppo, tiny_context, 0.9) == OrderKind.SERVE)
    assert np.all(_first_orders(base, tiny_context, 0.1) == OrderKind.CHARGE)  # the contrast is not vacuous
