"""Stable-Baselines3 glue: vector envs, PPO training with logs, model metadata, evaluation episodes.

`train` reproduces the paper's setup by default: PPO with an MLP of two 64-unit layers and SB3 defaults
otherwise (n_steps 2048, batch 64, 10 epochs, lr 3e-4, gamma 0.99), 1e4 steps, episodes of 168 one-hour
steps, on the CPU. With several environments the rollout stays 2048 steps (n_steps = 2048 // n_envs).

The saved MODEL.zip is an ordinary SB3 archive with one extra member, `evfleet.json` (`ModelMetadata`):
the encoder and its RL flags, the scenario, seed, timesteps, the exact command and library versions, so
`evfleet run --policy ppo:MODEL.zip` rebuilds the same observation and action scaling.
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from evfleet.config.base import to_dict
from evfleet.config.scenario import Scenario
from evfleet.errors import ConfigError, ModelFileError
from evfleet.io import atomic_path, check_file_writable, git_revision
from evfleet.rl import require
from evfleet.rl.context import SimContext, load_context, resolve_scenario
from evfleet.rl.encoders import PerVehicleEncoder
from evfleet.rl.env import EnvFactory, FleetChargingEnv
from evfleet.rl.modelfile import (
    POLICIES,
    ModelMetadata,
    library_versions,
    read_metadata,
    write_metadata,
)

require("stable_baselines3", "stable-baselines3")
require("torch")

import torch as th  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor, VecNormalize  # noqa: E402

from evfleet.rl.networks import PerVehiclePolicy, deterministic_action  # noqa: E402

#: The paper's rollout length per PPO iteration (SB3's default n_steps).
ROLLOUT_STEPS = 2048


def load_model(model_path: str | os.PathLike[str]) -> tuple[PPO, ModelMetadata]:
    """Load a model archive on the CPU with its metadata (no environment attached)."""
    meta = read_metadata(model_path)
    try:
        model = PPO.load(str(model_path), device="cpu")
    except Exception as exc:  # SB3 raises many kinds for a damaged archive
        raise ModelFileError(f"{model_path}: cannot load the PPO model: {exc}") from None
    return model, meta


# ----------------------------------------------------------------------------------------------------
# environments


def encoder_of(policy: str) -> str:
    """The observation encoder a policy kind needs.

    >>> encoder_of("flat"), encoder_of("per-vehicle")
    ('flat', 'per-vehicle')
    """
    if policy not in POLICIES:
        raise ConfigError(f"unknown policy kind {policy!r}; choose one of {', '.join(POLICIES)}")
    return policy


def make_vec_env(
    context: SimContext,
    n_envs: int = 1,
    *,
    encoder: str = "flat",
    data_dir: str | os.PathLike[str] | None = None,
    subprocess: bool | None = None,
) -> VecEnv:
    """`n_envs` copies of the env as an SB3 VecEnv (seed it with `venv.seed(seed)` before the first reset).

    Args:
        context: the loaded scenario (shared by in-process copies).
        n_envs: number of environments.
        encoder: "flat" or "per-vehicle".
        data_dir: data root for subprocess copies (each loads its own context).
        subprocess: run copies in worker processes (default: when n_envs > 1).
    """
    if n_envs < 1:
        raise ConfigError(f"n_envs = {n_envs} must be >= 1")
    use_sub = n_envs > 1 if subprocess is None else subprocess
    if use_sub:
        dd = None if data_dir is None else str(data_dir)
        fns: list[Callable[[], gym.Env[Any, Any]]] = [
            EnvFactory(context.scenario, dd, encoder) for _ in range(n_envs)
        ]
        return SubprocVecEnv(fns, start_method="spawn")
    envs = [FleetChargingEnv(context=context, encoder=encoder) for _ in range(n_envs)]
    return DummyVecEnv([_Const(e) for e in envs])


class _Const:
    def __init__(self, env: gym.Env[Any, Any]) -> None:
        self.env = env

    def __call__(self) -> gym.Env[Any, Any]:
        return self.env


# ----------------------------------------------------------------------------------------------------
# training


#: The reward terms of the env's `info`, in the order they sum to the reward.
REWARD_TERMS = ("reward_jobs", "reward_degradation", "reward_grid", "reward_peak", "reward_life")

EPISODE_COLUMNS = (
    "timesteps", "env", "episode", "reward", *REWARD_TERMS, "mu",
    "jobs_completed", "capacity_loss_kwh", "grid_excess_kwh", "revenue", "wall_s",
)


CURVE_COLUMNS = (
    "timesteps", "episodes", "reward", *REWARD_TERMS, "mu",
    "jobs_completed", "grid_excess_kwh", "revenue", "wall_s",
)


class EpisodeLog(BaseCallback):
    """Sums each env's reward terms over its episodes; writes one CSV row per finished episode.

    `episodes.csv` (columns `EPISODE_COLUMNS`) has every finished episode; `learning_curve.csv` (columns
    `CURVE_COLUMNS`, written at the end) the means of the episodes finished in each PPO rollout. The
    rollout means also go to the SB3 logger as `episode/*` (progress.csv, TensorBoard).
    """

    def __init__(self, path: Path | None) -> None:
        super().__init__()
        self.path = path
        self.rows: list[dict[str, float]] = []
        self.curve: list[dict[str, float]] = []
        self._mark = 0
        self._acc: list[dict[str, float]] = []
        self._count: list[int] = []
        self._t0 = time.perf_counter()
        self._file: Any = None
        self._writer: Any = None

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._acc = [_zero_terms() for _ in range(n)]
        self._count = [0] * n
        self._t0 = time.perf_counter()
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._writer = csv.DictWriter(self._file, fieldnames=EPISODE_COLUMNS)
            self._writer.writeheader()

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        dones = self.locals["dones"]
        for i, info in enumerate(infos):
            a = self._acc[i]
            # the raw reward (the sum of its terms), also when training sees normalised rewards
            a["reward"] += sum(float(info.get(k, 0.0)) for k in REWARD_TERMS)
            for k in (*REWARD_TERMS, "jobs_completed", "capacity_loss_kwh", "grid_excess_kwh", "revenue"):
                a[k] += float(info.get(k, 0.0))
            a["mu"] = float(info.get("mu", 0.0))
            if dones[i]:
                self._count[i] += 1
                row = {"timesteps": float(self.num_timesteps), "env": float(i), "episode": float(self._count[i]),
                       "wall_s": time.perf_counter() - self._t0, **a}
                self.rows.append(row)
                if self._writer is not None:
                    self._writer.writerow(row)
                    self._file.flush()
                self._acc[i] = _zero_terms()
        return True

    def _on_rollout_end(self) -> None:
        recent = self.rows[self._mark :]
        self._mark = len(self.rows)
        if not recent:
            return
        row = {"timesteps": float(self.num_timesteps), "episodes": float(len(recent)),
               "wall_s": time.perf_counter() - self._t0}
        for k in CURVE_COLUMNS[2:-1]:
            row[k] = float(np.mean([r[k] for r in recent]))
        self.curve.append(row)
        for k in ("reward", *REWARD_TERMS, "mu"):
            self.logger.record(f"episode/{k}", row[k])

    def _on_training_end(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self.path is not None:
            with open(self.path.with_name("learning_curve.csv"), "w", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=CURVE_COLUMNS)
                w.writeheader()
                w.writerows(self.curve)


def _zero_terms() -> dict[str, float]:
    return {k: 0.0 for k in EPISODE_COLUMNS if k not in ("timesteps", "env", "episode", "wall_s")}


@dataclass(frozen=True)
class TrainResult:
    """Outcome of `train`.

    Attributes:
        model_path: the saved MODEL.zip.
        metadata: what was stored beside the weights.
        wall_s: training wall time, s.
        env_steps: environment steps taken.
        episodes: finished-episode rows of the learning curve (`EPISODE_COLUMNS`).
    """

    model_path: Path
    metadata: ModelMetadata
    wall_s: float
    env_steps: int
    episodes: list[dict[str, float]]


def train(
    scenario: Scenario | str | os.PathLike[str],
    *,
    out: str | os.PathLike[str],
    timesteps: int = 10_000,
    seed: int = 0,
    n_envs: int = 1,
    policy: str = "flat",
    log_dir: str | os.PathLike[str] | None = None,
    data_dir: str | os.PathLike[str] | None = None,
    context: SimContext | None = None,
    progress_bar: bool = False,
    verbose: int = 0,
    torch_threads: int = 1,
    normalize_reward: bool = False,
    ppo_kwargs: dict[str, Any] | None = None,
    command: Sequence[str] | None = None,
) -> TrainResult:
    """Train PPO on the scenario's env and save MODEL.zip with its metadata.

    Args:
        scenario: a Scenario, TOML path or built-in name.
        out: where to save the model (.zip).
        timesteps: environment steps (SB3 rounds up to whole rollouts).
        seed: seeds PPO (torch, SB3) and the environments (env i gets seed + i).
        n_envs: parallel environments (worker processes when > 1).
        policy: "flat" (the paper's MLP 64x64) or "per-vehicle" (shared weights).
        log_dir: write progress.csv, TensorBoard events and episodes.csv (the learning curve) here.
        data_dir: root of the trip data.
        context: an already loaded context (skips loading the scenario).
        progress_bar: show SB3's progress bar.
        verbose: SB3 verbosity (1: print rollout statistics).
        torch_threads: torch intra-op threads (1 keeps runs reproducible and suits small nets).
        normalize_reward: train on rewards scaled by a running estimate of the return's standard deviation
            (SB3 VecNormalize, observations untouched, so evaluation needs nothing extra); the logs and the
            learning curve keep the raw rewards. Off for the paper's setup.
        ppo_kwargs: PPO arguments replacing the defaults (e.g. {"n_steps": 256} for a smoke test).
        command: the command line to record (default: a description of this call).
    """
    encoder = encoder_of(policy)
    if timesteps < 1:
        raise ConfigError(f"timesteps = {timesteps} must be >= 1")
    out_path = Path(out)
    if out_path.suffix != ".zip":
        raise ConfigError(f"--out {out_path}: the model file must end in .zip")
    check_file_writable(out_path)  # before training, not after it
    ctx = context if context is not None else load_context(resolve_scenario(scenario), data_dir)
    th.set_num_threads(max(1, int(torch_threads)))
    venv = make_vec_env(ctx, n_envs, encoder=encoder, data_dir=data_dir)
    venv.seed(seed)
    venv = VecMonitor(venv)
    if normalize_reward:
        venv = VecNormalize(venv, norm_obs=False, norm_reward=True)
    kwargs: dict[str, Any] = {"n_steps": max(64, ROLLOUT_STEPS // n_envs)}
    if policy == "flat":
        kwargs["policy_kwargs"] = {"net_arch": [64, 64]}
        policy_cls: Any = "MlpPolicy"
    else:
        kwargs["policy_kwargs"] = {
            "n_vehicle_features": PerVehicleEncoder.n_vehicle_features,
            "n_global_features": PerVehicleEncoder.n_global_features,
            "hidden": 64,
        }
        policy_cls = PerVehiclePolicy
    kwargs.update(ppo_kwargs or {})
    model = PPO(policy_cls, venv, seed=seed, device="cpu", verbose=verbose, **kwargs)
    ep_path = None
    if log_dir is not None:
        ld = Path(log_dir)
        ld.mkdir(parents=True, exist_ok=True)
        formats = ["csv", "tensorboard"] + (["stdout"] if verbose else [])
        model.set_logger(configure(str(ld), formats))
        ep_path = ld / "episodes.csv"
    log = EpisodeLog(ep_path)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=int(timesteps), callback=log, progress_bar=progress_bar)
    finally:
        venv.close()
        if log_dir is not None:
            model.logger.close()  # SB3 keeps progress.csv open otherwise (a ResourceWarning)
    wall = time.perf_counter() - t0
    sc = ctx.scenario
    meta = ModelMetadata(
        policy=policy, rl=to_dict(sc.rl), scenario=sc.name, scenario_hash=sc.hash(), n_vehicles=sc.fleet.size,
        seed=int(seed), timesteps=int(timesteps), n_envs=int(n_envs), normalize_reward=bool(normalize_reward),
        command=" ".join(command) if command is not None else (
            f"evfleet.rl.train.train({sc.name!r}, timesteps={timesteps}, seed={seed}, n_envs={n_envs}, "
            f"policy={policy!r}, ppo_kwargs={ppo_kwargs!r})"
        ),
        wall_s=round(wall, 3), versions=library_versions(), git_rev=git_revision(),
    )
    # Published atomically: a full disk or a kill keeps the old model at out_path and leaves no temp file.
    with atomic_path(out_path) as tmp:
        with open(tmp, "wb") as fh:
            model.save(fh)
        write_metadata(tmp, meta)
    return TrainResult(out_path, meta, wall, int(model.num_timesteps), log.rows)


# ----------------------------------------------------------------------------------------------------
# evaluation


def evaluate(
    model_path: str | os.PathLike[str],
    scenario: Scenario | str | os.PathLike[str] | None = None,
    *,
    episodes: int = 5,
    seed: int = 0,
    data_dir: str | os.PathLike[str] | None = None,
    context: SimContext | None = None,
) -> list[dict[str, float]]:
    """Run the model's deterministic policy for `episodes` env episodes (seeds seed, seed + 1, ...).

    The environment uses the model's RL settings (observation flags, reward weights). Returns one dict
    per episode with the summed reward, its terms and counters.
    """
    model, meta = load_model(model_path)
    ctx = context if context is not None else load_context(resolve_scenario(scenario or meta.scenario), data_dir)
    env = FleetChargingEnv(context=ctx, encoder=encoder_of(meta.policy), rl=meta.rl_config)
    if meta.policy == "flat" and env.n_vehicles != meta.n_vehicles:
        raise ModelFileError(
            f"{model_path}: the flat policy was trained on {meta.n_vehicles} vehicles; the scenario has "
            f"{env.n_vehicles} (use a per-vehicle model for another fleet size)"
        )
    return run_episodes(env, lambda obs: deterministic_action(model.policy, obs), episodes=episodes, seed=seed)


def run_episodes(
    env: FleetChargingEnv,
    act: Callable[[np.ndarray[Any, Any]], np.ndarray[Any, Any]],
    *,
    episodes: int,
    seed: int,
) -> list[dict[str, float]]:
    """Roll out `act` (observation -> action) for whole episodes; sum reward terms per episode."""
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        acc = _zero_terms()
        acc["steps"] = 0.0
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(act(obs))
            acc["reward"] += float(r)
            acc["steps"] += 1.0
            for key in (*REWARD_TERMS, "jobs_completed", "capacity_loss_kwh", "grid_excess_kwh", "revenue"):
                acc[key] += float(info[key])
            acc["mu"] = float(info["mu"])
            done = bool(term or trunc)
        out.append(acc)
    return out
