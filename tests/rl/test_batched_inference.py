"""The compiled batched actor of a per-vehicle PPO model gives the torch network's actions on any fleet size."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evfleet.rl.networks import deterministic_action  # noqa: E402
from evfleet.rl.policy import PPOPolicy  # noqa: E402


@pytest.mark.parametrize("n_vehicles", [1, 7, 50])
def test_compiled_actions_equal_torch(n_vehicles: int) -> None:
    """On random observations the compiled batched pass equals SB3's deterministic action."""
    pol = PPOPolicy("paper-nyc-per-vehicle")
    assert pol.network is not None
    fv, g = int(pol.network[0]), int(pol.network[1])
    rng = np.random.default_rng(n_vehicles)
    for _ in range(5):
        obs = rng.uniform(-1.0, 1.0, n_vehicles * fv + g).astype(np.float32)
        act = pol.act(obs)
        assert act.dtype == np.float32 and act.shape == (2 * n_vehicles,)
        np.testing.assert_allclose(act, deterministic_action(pol.model.policy, obs), atol=2e-5)
