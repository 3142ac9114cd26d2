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

import os

import numpy as np
import numpy.typing as npt

from evfleet.errors import ModelFileError
from evfleet.rl.encoders import ObservationEncoder, action_orders, decode_action, make_encoder
from evfleet.rl.modelfile import resolve_model_path
from evfleet.rl.train import ModelMetadata, encoder_of, load_model
from evfleet.sim.api import NativePolicySpec, Orders, SimView
from evfleet.sim.learned import actions, pack_network
from evfleet.sim.state import POLICY_NETWORK

#: Prefix of learned-policy names ("ppo:PATH.zip").
PREFIX = "ppo"


class PPOPolicy:
    """A trained PPO model (flat or per-vehicle) as a `evfleet.sim.api.Policy`.

    Args:
        model_path: MODEL.zip written by `evfleet rl train`, or the name of a shipped model.

    Raises:
        ModelFileError: unreadable model, missing metadata, or (at `reset`) a flat model on a fleet of
            another size.
    """

    def __init__(self, model_path: str | os.PathLike[str]) -> None:
        self.path = resolve_model_path(model_path)
        self.model, self.meta = load_model(self.path)
        self.name = f"{PREFIX}:{model_path}"
        self.encoder: ObservationEncoder = make_encoder(encoder_of(self.meta.policy), self.meta.rl_config)
        from evfleet.rl.networks import PerVehiclePolicy, deterministic_action

        #: the per-vehicle actor's packed weights (None: a flat model, evaluated by torch)
        self.network = pack_actor(self.model.policy) if isinstance(self.model.policy, PerVehiclePolicy) else None
        self._act = deterministic_action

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

    def native_spec(self) -> NativePolicySpec | None:
        """A per-vehicle model's compiled form (the kernel encodes and acts at each decision); None if flat."""
        if self.network is None:
            return None
        nan = float("nan")
        return NativePolicySpec(POLICY_NETWORK, nan, nan, nan, nan, nan, nan, network=self.network)

    def act(self, obs: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """The deterministic action of an observation of the model's encoder, in [-1, 1]."""
        if self.network is None:
            out: npt.NDArray[np.float32] = self._act(self.model.policy, obs)
            return out
        fv, g = int(self.network[0]), int(self.network[1])
        x = np.asarray(obs, np.float64)
        n = (x.shape[0] - g) // fv
        return actions(self.network, x[: n * fv].reshape(n, fv), x[n * fv:])

    def decide(self, view: SimView) -> Orders:
        """Charge decisions and rates for every vehicle from the current view."""
        action = self.act(self.encoder.encode(view))
        return action_orders(decode_action(action, view.n_vehicles, float(view.vehicle_max_charge_kw)))


def pack_actor(policy: object) -> npt.NDArray[np.float64]:
    """The actor weights of a trained `PerVehiclePolicy`, packed for `evfleet.sim.learned.actions`."""
    sd = policy.state_dict()  # type: ignore[attr-defined]
    keys = {"e0": "mlp_extractor.embed.0", "e1": "mlp_extractor.embed.2", "a0": "mlp_extractor.actor.0",
            "out": "action_net"}
    w = {}
    for k, name in keys.items():
        w[k + "_w"] = sd[name + ".weight"].detach().cpu().numpy().T
        w[k + "_b"] = sd[name + ".bias"].detach().cpu().numpy()
    return pack_network(w, policy.n_vehicle_features, policy.n_global_features,  # type: ignore[attr-defined]
                        policy.hidden)  # type: ignore[attr-defined]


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
