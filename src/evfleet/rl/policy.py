"""The `ppo:MODEL.zip` charging policy: a trained model behind the ordinary Policy protocol.

`evfleet run --policy ppo:MODEL.zip` (or `[policy] name = "ppo:MODEL.zip"`) resolves here through the
policy registry's prefix hook, so a learned policy runs the same multi-year loop and writes the same
outputs as any baseline. Observations and action scaling are the env's own (`evfleet.rl.encoders`), with
the observation flags stored in the model, so evaluation sees exactly what training saw. Actions are the
policy's deterministic (mean) output, so a run is reproducible for a seed. A per-vehicle model runs compiled
(`evfleet.sim.learned`: all vehicles in one batched pass of its weights, inside the kernel's loop when
`evfleet run` drives it); a flat (paper) model runs through torch on the CPU.
"""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from functools import cached_property
from typing import Any

import numpy as np

from evfleet.arrays import F32, F64
from evfleet.errors import ModelFileError
from evfleet.rl.encoders import ObservationEncoder, PerVehicleEncoder, action_orders, decode_action, make_encoder
from evfleet.rl.modelfile import ModelMetadata, read_metadata, resolve_model_path
from evfleet.sim.api import NativePolicySpec, Orders, PolicyState, SimView
from evfleet.sim.learned import actions, pack_network
from evfleet.sim.state import POLICY_NETWORK

#: Prefix of learned-policy names ("ppo:PATH.zip").
PREFIX = "ppo"
#: The member of an SB3 archive with the policy's weights (a torch state dict).
WEIGHTS_MEMBER = "policy.pth"


class PPOPolicy:
    """A trained PPO model (flat or per-vehicle) as a `evfleet.sim.api.Policy`.

    A per-vehicle model needs only its weights (read with torch, without Stable-Baselines3); the SB3
    model (`model`) is loaded when first used (a flat model, or a caller that asks for it).

    Args:
        model_path: MODEL.zip written by `evfleet rl train`, or the name of a shipped model.

    Raises:
        ModelFileError: unreadable model, missing metadata, or (at `reset`) a flat model on a fleet of
            another size.
    """

    def __init__(self, model_path: str | os.PathLike[str]) -> None:
        self.path = resolve_model_path(model_path)
        self.meta = read_metadata(self.path)
        self.name = f"{PREFIX}:{model_path}"
        self.encoder: ObservationEncoder = make_encoder(self.meta.policy, self.meta.rl_config)
        #: the per-vehicle actor's packed weights (None: a flat model, evaluated by torch)
        self.network = load_actor(self.path) if self.meta.policy == PerVehicleEncoder.name else None
        if self.network is None:
            self.model  # noqa: B018  (a flat model is evaluated by SB3: load it now, failing early)

    @cached_property
    def model(self) -> Any:
        """The SB3 PPO model (loaded on first use)."""
        from evfleet.rl.train import load_model

        return load_model(self.path)[0]

    @property
    def metadata(self) -> ModelMetadata:
        """The model's training metadata."""
        return self.meta

    def reset(self, view: SimView, seed: int) -> None:
        """Check the fleet fits the model (the policy is deterministic, so `seed` is not used)."""
        if self.meta.policy == "flat" and view.n_vehicles != self.meta.n_vehicles:
            raise ModelFileError(
                f"{self.path}: the flat (paper) policy was trained on {self.meta.n_vehicles} vehicles but this "
                f"fleet has {view.n_vehicles}; train a per-vehicle model (--policy per-vehicle) for other sizes"
            )
        want = self.model.observation_space.shape
        if self.meta.policy == "flat" and want is not None:
            got = self.encoder.bounds(view).low.shape
            if tuple(got) != tuple(want):
                raise ModelFileError(
                    f"{self.path}: the model expects observations of shape {want}, this scenario gives {got} "
                    "(another number of stations with obs_free_ports?)"
                )

    def state_dict(self) -> PolicyState:
        """Stateless (a deterministic function of the view): nothing to save."""
        return {}

    def load_state_dict(self, state: PolicyState) -> None:
        """Stateless: nothing to restore."""

    def native_spec(self) -> NativePolicySpec | None:
        """A per-vehicle model's compiled form (the kernel encodes and acts at each decision); None if flat."""
        if self.network is None:
            return None
        nan = float("nan")
        return NativePolicySpec(POLICY_NETWORK, nan, nan, nan, nan, nan, nan, network=self.network)

    def act(self, obs: F32) -> F32:
        """The deterministic action of an observation of the model's encoder, in [-1, 1]."""
        if self.network is None:
            from evfleet.rl.networks import deterministic_action

            out: F32 = deterministic_action(self.model.policy, obs)
            return out
        fv, g = int(self.network[0]), int(self.network[1])
        x = np.asarray(obs, np.float64)
        n = (x.shape[0] - g) // fv
        return actions(self.network, x[: n * fv].reshape(n, fv), x[n * fv:])

    def decide(self, view: SimView) -> Orders:
        """Charge decisions and rates for every vehicle from the current view."""
        action = self.act(self.encoder.encode(view))
        return action_orders(decode_action(action, view.n_vehicles, float(view.vehicle_max_charge_kw)))


def pack_state_dict(sd: dict[str, Any], where: str = "model") -> F64:
    """The actor weights of a `PerVehiclePolicy` state dict, packed for `evfleet.sim.learned.actions`.

    Raises:
        ModelFileError: a weight is missing or of the wrong shape (naming `where`).
    """
    keys = {"e0": "mlp_extractor.embed.0", "e1": "mlp_extractor.embed.2", "a0": "mlp_extractor.actor.0",
            "out": "action_net"}
    try:
        w = {}
        for k, name in keys.items():
            w[k + "_w"] = sd[name + ".weight"].detach().cpu().numpy().T
            w[k + "_b"] = sd[name + ".bias"].detach().cpu().numpy()
        return pack_network(w, PerVehicleEncoder.n_vehicle_features, PerVehicleEncoder.n_global_features,
                            int(w["e1_w"].shape[0]))
    except (KeyError, ValueError) as exc:
        raise ModelFileError(f"{where}: not the weights of a per-vehicle policy ({exc})") from None


def load_actor(path: str | os.PathLike[str]) -> F64:
    """The packed actor of a per-vehicle model archive (its `policy.pth`, read with torch on the CPU).

    Raises:
        ModelFileError: the archive has no readable weights of a per-vehicle policy.
    """
    from evfleet.rl import require

    require("torch")
    import torch as th

    try:
        with zipfile.ZipFile(path) as z:
            raw = z.read(WEIGHTS_MEMBER)
        sd = th.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except (KeyError, zipfile.BadZipFile, RuntimeError, pickle.UnpicklingError, EOFError) as exc:
        raise ModelFileError(f"{path}: cannot read the weights ({WEIGHTS_MEMBER}): {exc}") from None
    return pack_state_dict(sd, str(path))


def make_ppo_policy(spec: str) -> PPOPolicy:
    """Build the policy of a registry name "ppo:PATH.zip" or "ppo:NAME" of a shipped model (`shipped_models`).

    >>> make_ppo_policy("ppo:")  # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    evfleet.errors.ConfigError: policy 'ppo:' names no model file
    """
    from evfleet.errors import ConfigError

    path = spec[len(PREFIX) + 1 :] if spec.startswith(f"{PREFIX}:") else spec
    if not path:
        raise ConfigError(f"policy {spec!r} names no model file; use ppo:PATH.zip")
    return PPOPolicy(path)
