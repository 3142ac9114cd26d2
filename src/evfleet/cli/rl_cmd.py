"""`evfleet rl train|evaluate|info`: train PPO charge schedulers and evaluate them on env episodes."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from evfleet.cli.options import add_group, at_least


def register(sub: Any) -> None:
    """Add the `rl` subcommand group."""
    rsub = add_group(sub, "rl", "train and evaluate learned (PPO) charging policies", "rl_command")

    tr = rsub.add_parser(
        "train",
        help="train PPO on the scenario's Gymnasium env and save MODEL.zip",
        description="Train PPO (SB3 defaults, MLP 64x64 for the paper's flat policy) on evfleet/FleetCharging-v0. "
        "The model archive records the command, seed, timesteps and library versions.",
    )
    tr.add_argument("--scenario", required=True, help="built-in name (paper-nyc, demo, ...) or TOML file")
    tr.add_argument("--timesteps", type=at_least(1), default=10_000,
                    help="environment steps (default 10000, the paper's)")
    tr.add_argument("--out", required=True, help="model file to write (.zip)")
    tr.add_argument("--seed", type=at_least(0), default=0, help="seed of PPO and the environments (default 0)")
    tr.add_argument("--n-envs", type=at_least(1), default=1, help="parallel environments (worker processes when > 1)")
    tr.add_argument("--log-dir", help="write progress.csv, TensorBoard events and episodes.csv here")
    tr.add_argument(
        "--policy", choices=("flat", "per-vehicle"), default="flat",
        help="flat: the paper's MLP over SoH/SoC of every vehicle; per-vehicle: shared weights, any fleet size",
    )
    tr.add_argument("--data-dir", help="root of the trip data (default: $EVFLEET_DATA or the download cache)")
    tr.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                    help="override a scenario field, e.g. --set rl.dual_ascent_lr=0.5 (TOML value syntax)")
    tr.add_argument("--normalize-reward", action="store_true",
                    help="train on return-normalised rewards (SB3 VecNormalize; not the paper's setup)")
    tr.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    tr.add_argument("--verbose", action="store_true", help="print SB3's rollout statistics")
    tr.set_defaults(func=_train)

    ev = rsub.add_parser("evaluate", help="run a model's deterministic policy on env episodes; print reward terms")
    ev.add_argument("--model", required=True, help="MODEL.zip from `evfleet rl train`")
    ev.add_argument("--scenario", help="scenario (default: the one the model was trained on)")
    ev.add_argument("--episodes", type=at_least(1), default=5, help="episodes (seeds seed, seed + 1, ...; default 5)")
    ev.add_argument("--seed", type=at_least(0), default=0, help="first episode seed (default 0)")
    ev.add_argument("--data-dir", help="root of the trip data")
    ev.add_argument("--json", action="store_true", help="print one JSON object per episode")
    ev.set_defaults(func=_evaluate)

    info = rsub.add_parser("info", help="print the metadata stored in a model file")
    info.add_argument("model")
    info.set_defaults(func=_info)


def _overrides(pairs: list[str]) -> dict[str, Any]:
    from evfleet.cli.options import parse_sets

    return parse_sets(pairs, example="rl.reward_mu=2.0")


def _train(args: argparse.Namespace) -> int:
    from evfleet.cli.options import compile_engine_first
    from evfleet.config import load_scenario
    from evfleet.rl.train import train

    scenario = load_scenario(args.scenario)
    if args.set:
        scenario = scenario.with_overrides(_overrides(args.set))
    command = ["evfleet", "rl", "train", *sys.argv[3:]] if sys.argv[1:3] == ["rl", "train"] else None
    compile_engine_first()
    res = train(
        scenario, out=args.out, timesteps=args.timesteps, seed=args.seed, n_envs=args.n_envs,
        policy=args.policy, log_dir=args.log_dir, data_dir=args.data_dir, progress_bar=not args.no_progress,
        verbose=1 if args.verbose else 0, normalize_reward=args.normalize_reward, command=command,
    )
    rate = res.env_steps / res.wall_s if res.wall_s > 0 else float("nan")
    print(f"saved {res.model_path} ({res.env_steps} steps in {res.wall_s:.1f} s, {rate:.0f} steps/s)")
    if res.episodes:
        last = res.episodes[-max(1, args.n_envs) :]
        mean = sum(r["reward"] for r in last) / len(last)
        print(f"episodes: {len(res.episodes)}; mean reward of the last {len(last)}: {mean:.1f}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from evfleet.cli.options import compile_engine_first
    from evfleet.rl.train import REWARD_TERMS, evaluate

    compile_engine_first()
    rows = evaluate(args.model, args.scenario, episodes=args.episodes, seed=args.seed, data_dir=args.data_dir)
    if args.json:
        for r in rows:
            print(json.dumps(r))
        return 0
    keys = ("reward", *REWARD_TERMS, "grid_excess_kwh", "revenue")
    print("episode " + " ".join(f"{k:>18s}" for k in keys))
    for i, r in enumerate(rows):
        print(f"{args.seed + i:7d} " + " ".join(f"{r[k]:18.2f}" for k in keys))
    n = len(rows)
    print("   mean " + " ".join(f"{sum(r[k] for r in rows) / n:18.2f}" for k in keys))
    return 0


def _info(args: argparse.Namespace) -> int:
    import dataclasses

    from evfleet.rl.modelfile import read_metadata

    print(json.dumps(dataclasses.asdict(read_metadata(args.model)), indent=2, sort_keys=True))
    return 0
