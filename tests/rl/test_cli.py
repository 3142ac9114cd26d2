"""`evfleet rl train` and `evfleet run --policy ppo:MODEL.zip` end to end on the tiny scenario."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from evfleet.cli import main  # noqa: E402
from evfleet.config import Scenario  # noqa: E402
from evfleet.rl.modelfile import read_metadata  # noqa: E402


@pytest.fixture(scope="module")
def scenario_file(tiny_scenario: Scenario, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny scenario written as a TOML file (as a user would pass it)."""
    p = tmp_path_factory.mktemp("cli") / "tiny.toml"
    p.write_text(tiny_scenario.to_toml(), encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def cli_model(scenario_file: Path) -> Path:
    """A model trained by the CLI (one 2048-step PPO rollout, the paper's settings)."""
    out = scenario_file.parent / "model.zip"
    rc = main(["rl", "train", "--scenario", str(scenario_file), "--timesteps", "64", "--out", str(out),
               "--seed", "2", "--log-dir", str(scenario_file.parent / "logs"), "--no-progress"])
    assert rc == 0
    return out


def test_rl_train_cli_records_seed_and_timesteps(cli_model: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The CLI writes the model with its seed and timesteps; `rl info` prints them as JSON."""
    meta = read_metadata(cli_model)
    assert (meta.seed, meta.timesteps, meta.policy) == (2, 64, "flat")
    assert main(["rl", "info", str(cli_model)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["seed"] == 2 and info["scenario"] == "rl-tiny"
    assert (cli_model.parent / "logs" / "episodes.csv").is_file()


def test_run_with_ppo_policy_is_deterministic(cli_model: Path, scenario_file: Path, tmp_path: Path) -> None:
    """`evfleet run --policy ppo:MODEL.zip` writes a normal run directory; the same seed gives the same run."""
    summaries = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        rc = main(["run", str(scenario_file), "--policy", f"ppo:{cli_model}", "--days", "2", "--seed", "5",
                   "--out", str(out), "--no-progress"])
        assert rc == 0
        for name in ("scenario.toml", "manifest.json", "summary.json", "timeseries.parquet", "sessions.parquet"):
            assert (out / name).is_file(), name
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["policy"] == f"ppo:{cli_model}"
        s = json.loads((out / "summary.json").read_text())
        s.pop("wall_time_s")
        summaries.append(s)
    assert summaries[0] == summaries[1]
    assert summaries[0]["jobs_completed"] > 0


def test_rl_evaluate_cli(cli_model: Path, scenario_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`evfleet rl evaluate` prints one JSON row per episode with the reward and its terms."""
    assert main(["rl", "evaluate", "--model", str(cli_model), "--scenario", str(scenario_file),
                 "--episodes", "1", "--json"]) == 0
    row = json.loads(capsys.readouterr().out.strip())
    assert row["steps"] == 168.0
    assert row["reward"] == pytest.approx(row["reward_jobs"] + row["reward_degradation"] + row["reward_grid"])
