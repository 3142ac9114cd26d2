"""PPO smoke tests: train a few hundred steps, save, load through the policy registry, evaluate."""

from __future__ import annotations

import csv
import dataclasses
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evfleet.config import PolicyConfig, RLConfig  # noqa: E402
from evfleet.errors import ModelFileError  # noqa: E402
from evfleet.policies import make_policy  # noqa: E402
from evfleet.rl.context import SimContext  # noqa: E402
from evfleet.rl.modelfile import read_metadata  # noqa: E402
from evfleet.rl.policy import PPOPolicy  # noqa: E402
from evfleet.rl.train import evaluate, train  # noqa: E402
from evfleet.sim.api import OrderKind  # noqa: E402
from evfleet.sim.engine import Simulator  # noqa: E402

SMOKE_PPO = {"n_steps": 128, "batch_size": 64, "n_epochs": 2}


@pytest.fixture(scope="module")
def short_context(tiny_context: SimContext) -> SimContext:
    """The tiny scenario with 24-step episodes (so evaluation is quick)."""
    sc = dataclasses.replace(tiny_context.scenario, rl=RLConfig(episode_steps=24, reward_delta_kw=150.0))
    return tiny_context._replace(scenario=sc)


@pytest.fixture(scope="module")
def flat_model(short_context: SimContext, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A flat (paper) model trained for 256 steps, with logs."""
    d = tmp_path_factory.mktemp("flat")
    res = train(short_context.scenario, context=short_context, out=d / "m.zip", timesteps=256, seed=1,
                log_dir=d / "logs", ppo_kwargs=SMOKE_PPO)
    assert res.env_steps == 256
    return res.model_path


def _run_policy(ctx: SimContext, policy: PPOPolicy, hours: int, seed: int = 0) -> str:
    """The scheduler loop of evfleet.sim.api, run for `hours` decision steps; returns the state hash."""
    sim = Simulator(ctx.scenario, ctx.replay, ctx.travel, seed=seed, horizon_s=hours * 3600, record=False)
    policy.reset(sim.view, seed)
    while not sim.done:
        orders = policy.decide(sim.view)
        assert orders.n_vehicles == sim.n_vehicles
        assert set(np.unique(orders.kind).tolist()) <= {OrderKind.CHARGE, OrderKind.SERVE}
        sim.apply_orders(orders)
        sim.advance_until(sim.next_decision_s)
    return sim.state_hash()


def test_train_saves_model_metadata_and_logs(flat_model: Path) -> None:
    """Training writes MODEL.zip with evfleet.json (policy, seed, timesteps, versions) and CSV logs."""
    meta = read_metadata(flat_model)
    assert (meta.policy, meta.seed, meta.timesteps, meta.n_vehicles, meta.scenario) == ("flat", 1, 256, 4, "rl-tiny")
    assert meta.rl_config.episode_steps == 24
    assert "torch" in meta.versions and "stable_baselines3" in meta.versions
    logs = flat_model.parent / "logs"
    with open(logs / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 256 // 24
    for r in rows:
        total = float(r["reward_jobs"]) + float(r["reward_degradation"]) + float(r["reward_grid"])
        assert float(r["reward"]) == pytest.approx(total, rel=1e-6, abs=1e-6)
    assert (logs / "progress.csv").is_file()
    with open(logs / "learning_curve.csv", newline="") as f:
        curve = list(csv.DictReader(f))
    assert [int(float(r["timesteps"])) for r in curve] == [128, 256]
    assert sum(int(float(r["episodes"])) for r in curve) == len(rows)


def test_ppo_prefix_loads_and_runs_deterministically(flat_model: Path, short_context: SimContext) -> None:
    """'ppo:MODEL.zip' resolves through the policy registry; the same seed gives the same simulation."""
    policy = make_policy(PolicyConfig(name=f"ppo:{flat_model}"))
    assert isinstance(policy, PPOPolicy)
    assert policy.name == f"ppo:{flat_model}"
    h1 = _run_policy(short_context, policy, 12)
    h2 = _run_policy(short_context, make_policy(PolicyConfig(name=f"ppo:{flat_model}")), 12)  # type: ignore[arg-type]
    assert h1 == h2


def test_evaluate_runs_whole_episodes(flat_model: Path, short_context: SimContext) -> None:
    """evaluate() plays deterministic episodes of the model's length; terms sum to each episode's reward."""
    rows = evaluate(flat_model, context=short_context, episodes=2, seed=3)
    assert [r["steps"] for r in rows] == [24.0, 24.0]
    for r in rows:
        assert r["reward"] == pytest.approx(r["reward_jobs"] + r["reward_degradation"] + r["reward_grid"])
    assert rows == evaluate(flat_model, context=short_context, episodes=2, seed=3)


def test_flat_model_refuses_another_fleet_size(flat_model: Path, short_context: SimContext) -> None:
    """The paper's flat network is tied to its fleet size: another size raises ModelFileError at reset."""
    sc = short_context.scenario
    ctx6 = short_context._replace(scenario=dataclasses.replace(sc, fleet=dataclasses.replace(sc.fleet, size=6)))
    with pytest.raises(ModelFileError, match="trained on 4 vehicles"):
        _run_policy(ctx6, PPOPolicy(flat_model), 2)


def test_per_vehicle_model_runs_on_another_fleet_size(short_context: SimContext, tmp_path: Path) -> None:
    """A per-vehicle (shared-weights) model trained on 4 vehicles drives a fleet of 7."""
    res = train(short_context.scenario, context=short_context, out=tmp_path / "pv.zip", timesteps=128,
                policy="per-vehicle", ppo_kwargs={"n_steps": 64, "batch_size": 32, "n_epochs": 1})
    sc = short_context.scenario
    ctx7 = short_context._replace(scenario=dataclasses.replace(sc, fleet=dataclasses.replace(sc.fleet, size=7)))
    policy = PPOPolicy(res.model_path)
    assert policy.metadata.policy == "per-vehicle"
    h = _run_policy(ctx7, policy, 6)
    assert h == _run_policy(ctx7, PPOPolicy(res.model_path), 6)
    rows = evaluate(res.model_path, context=ctx7, episodes=1)
    assert rows[0]["steps"] == 24.0


def test_model_file_errors(tmp_path: Path, flat_model: Path) -> None:
    """Missing files, non-zip files and SB3 archives without evfleet.json raise ModelFileError."""
    with pytest.raises(ModelFileError, match="not found"):
        read_metadata(tmp_path / "nope.zip")
    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    with pytest.raises(ModelFileError, match="not a zip"):
        read_metadata(bad)
    bare = tmp_path / "bare.zip"
    with zipfile.ZipFile(flat_model) as zin, zipfile.ZipFile(bare, "w") as zout:
        for name in zin.namelist():
            if name != "evfleet.json":
                zout.writestr(name, zin.read(name))
    with pytest.raises(ModelFileError, match="evfleet rl train"):
        PPOPolicy(bare)
    with pytest.raises(Exception, match="names no model file"):
        make_policy(PolicyConfig(name="ppo:"))


def test_training_is_reproducible_for_a_seed(short_context: SimContext, tmp_path: Path) -> None:
    """Two trainings with the same seed give bit-identical weights; another seed gives different ones."""
    import torch

    def weights(seed: int, name: str) -> list[torch.Tensor]:
        res = train(short_context.scenario, context=short_context, out=tmp_path / name, timesteps=128, seed=seed,
                    ppo_kwargs={"n_steps": 64, "batch_size": 32, "n_epochs": 2})
        return [p.detach().clone() for p in PPOPolicy(res.model_path).model.policy.parameters()]

    a, b, c = weights(4, "a.zip"), weights(4, "b.zip"), weights(5, "c.zip")
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(torch.equal(x, y) for x, y in zip(a, c, strict=True))
