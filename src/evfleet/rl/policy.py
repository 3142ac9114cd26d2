"""The `ppo:MODEL.zip` charging policy: a trained model behind the ordinary Policy protocol.

`evfleet run --policy ppo:MODEL.zip` (or `[policy] name = "ppo:MODEL.zip"`) resolves here through the
policy registry's prefix hook, so a learned policy runs the same multi-year loop and writes the same
outputs as any baseline. Observations and action scaling are the env's own (`evfleet.rl.encoders`), with
the observation flags stored in the model, so evaluation sees exactly what training saw. Actions are the
policy's deterministic (mean) output, so a run is reproducible for a seed; the model runs on the CPU.
"""

from __future__ import annotations

import os

from evfleet.errors import ModelFileError
from evfleet.rl.encoders import ObservationEncoder, action_orders, decode_action, make_encoder
from evfleet.rl.modelfile import resolve_model_path
from evfleet.rl.train import ModelMetadata, encoder_of, load_model
from evfleet.sim.api import Orders, SimView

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
        from evfleet.rl.networks import deterministic_action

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

    def decide(self, view: SimView) -> Orders:
        """Charge decisions and rates for every vehicle from the current view."""
        action = self._act(self.model.policy, self.encoder.encode(view))
        return action_orders(decode_action(action, view.n_vehicles, float(view.vehicle_max_charge_kw)))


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
