"""Learned charge scheduling: the Gymnasium env, encoders, reward terms, registration and SB3 glue.

Importing this package registers `evfleet/FleetCharging-v0` (the paper's flat observation) and
`evfleet/FleetChargingPerVehicle-v0` (per-vehicle features for the shared-weights policy). Gymnasium is
needed here; Stable-Baselines3 and torch only in `evfleet.rl.train`, `evfleet.rl.networks` and
`evfleet.rl.policy`. A missing extra raises `DependencyNotInstalled` with the pip command.

It also registers the policy prefix "ppo" with `evfleet.policies`, so "ppo:MODEL.zip" names a trained model
(`evfleet.rl.policy.PPOPolicy`) wherever a policy name is accepted (`evfleet run --policy ppo:MODEL.zip`).
"""

from __future__ import annotations

import importlib.util
from typing import Any

from evfleet.config.sim import PolicyConfig
from evfleet.errors import DependencyNotInstalled
from evfleet.policies import register_policy_prefix
from evfleet.sim.api import Policy


def require(module: str, package: str | None = None) -> None:
    """Raise DependencyNotInstalled (with `pip install "evfleet[rl]"`) if `module` cannot be imported."""
    if importlib.util.find_spec(module) is None:
        raise DependencyNotInstalled(package or module, "rl")


require("gymnasium")

import gymnasium  # noqa: E402

from evfleet.rl.env import ENV_ID, PER_VEHICLE_ENV_ID, FleetChargingEnv  # noqa: E402

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="evfleet.rl.env:FleetChargingEnv")
if PER_VEHICLE_ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=PER_VEHICLE_ENV_ID, entry_point="evfleet.rl.env:FleetChargingEnv", kwargs={"encoder": "per-vehicle"}
    )


def _ppo_factory(rest: str, cfg: PolicyConfig, scenario: Any) -> Policy:
    """Registry factory of "ppo:PATH.zip" (torch and SB3 are imported only now)."""
    from evfleet.rl.policy import make_ppo_policy

    return make_ppo_policy(f"ppo:{rest}")


register_policy_prefix("ppo", _ppo_factory)

__all__ = ["ENV_ID", "PER_VEHICLE_ENV_ID", "FleetChargingEnv", "require"]
