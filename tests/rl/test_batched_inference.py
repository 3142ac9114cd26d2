"""A per-vehicle PPO model loads its weights alone and its compiled actor gives the torch network's actions."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from evfleet.errors import ModelFileError  # noqa: E402
from evfleet.rl.modelfile import resolve_model_path  # noqa: E402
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


def test_per_vehicle_model_runs_without_stable_baselines3() -> None:
    """Building and acting with a per-vehicle model imports torch for its weights but not Stable-Baselines3."""
    code = ("import sys, numpy as np\n"
            "from evfleet.rl.policy import PPOPolicy\n"
            "p = PPOPolicy('paper-nyc-per-vehicle')\n"
            "p.act(np.zeros(3 * int(p.network[0]) + int(p.network[1]), np.float32))\n"
            "print('stable_baselines3' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_archive_without_weights_is_a_model_file_error(tmp_path: Path) -> None:
    """A per-vehicle archive without its policy.pth, or with other weights in it, names the file and the cause."""
    src = resolve_model_path("paper-nyc-per-vehicle")
    for name, weights in (("none.zip", None), ("other.zip", b"not torch")):
        out = tmp_path / name
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
            for member in zin.namelist():
                if member != "policy.pth":
                    zout.writestr(member, zin.read(member))
            if weights is not None:
                zout.writestr("policy.pth", weights)
        with pytest.raises(ModelFileError, match=f"{name}: cannot read the weights"):
            PPOPolicy(out)
