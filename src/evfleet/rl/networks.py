"""The per-vehicle actor-critic with shared weights (beyond the paper): one network for any fleet size.

The paper's policy is an MLP from 2|V| inputs to 2|V| outputs, so it is tied to one fleet size. Here every
vehicle's features (`evfleet.rl.encoders.PerVehicleEncoder`) together with the fleet context vector pass
through the same embedding network; the actor maps each vehicle's embedding, joined with the fleet's mean
embedding, to that vehicle's (charge, rate) pair, and the critic maps the mean embedding and the context
to one value. No parameter has a size that depends on the number of vehicles (the Gaussian log-std is one
value for all charge decisions and one for all rates), so a model trained on 50 vehicles in New York runs
unchanged on 30 vehicles in Chicago.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import Schedule
from torch import nn


class PerVehicleExtractor(nn.Module):
    """Shared per-vehicle embedding, mean pooling, actor and critic trunks.

    Input: observations of shape (batch, n x n_vehicle_features + n_global_features), n inferred from the
    width. Actor latent: (batch, n, hidden). Critic latent: (batch, hidden).

    Args:
        n_vehicle_features: features per vehicle.
        n_global_features: fleet context features (after the vehicle rows).
        hidden: width of every layer.
    """

    def __init__(self, n_vehicle_features: int, n_global_features: int, hidden: int = 64) -> None:
        super().__init__()
        self.n_vehicle_features = int(n_vehicle_features)
        self.n_global_features = int(n_global_features)
        self.latent_dim_pi = int(hidden)
        self.latent_dim_vf = int(hidden)
        fv, g, h = self.n_vehicle_features, self.n_global_features, int(hidden)
        self.embed = nn.Sequential(nn.Linear(fv + g, h), nn.Tanh(), nn.Linear(h, h), nn.Tanh())
        self.actor = nn.Sequential(nn.Linear(2 * h, h), nn.Tanh())
        self.critic = nn.Sequential(nn.Linear(h + g, h), nn.Tanh(), nn.Linear(h, h), nn.Tanh())

    def n_vehicles(self, width: int) -> int:
        """Fleet size of an observation `width` wide (raises ValueError if it does not fit the layout)."""
        n, rest = divmod(width - self.n_global_features, self.n_vehicle_features)
        if n < 1 or rest:
            raise ValueError(
                f"observation width {width} is not n x {self.n_vehicle_features} + {self.n_global_features}"
            )
        return n

    def _embed(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        b = obs.shape[0]
        n = self.n_vehicles(int(obs.shape[1]))
        veh = obs[:, : n * self.n_vehicle_features].reshape(b, n, self.n_vehicle_features)
        glob = obs[:, n * self.n_vehicle_features :]
        e = self.embed(th.cat([veh, glob.unsqueeze(1).expand(b, n, self.n_global_features)], dim=-1))
        return e, e.mean(dim=1), glob

    def forward_actor(self, obs: th.Tensor) -> th.Tensor:
        """Per-vehicle actor latent, shape (batch, n, hidden)."""
        e, pooled, _ = self._embed(obs)
        return self.actor(th.cat([e, pooled.unsqueeze(1).expand_as(e)], dim=-1))

    def forward_critic(self, obs: th.Tensor) -> th.Tensor:
        """Fleet critic latent, shape (batch, hidden)."""
        _, pooled, glob = self._embed(obs)
        return self.critic(th.cat([pooled, glob], dim=-1))

    def forward(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Actor and critic latents from one embedding pass."""
        e, pooled, glob = self._embed(obs)
        pi = self.actor(th.cat([e, pooled.unsqueeze(1).expand_as(e)], dim=-1))
        return pi, self.critic(th.cat([pooled, glob], dim=-1))


class PerVehiclePolicy(ActorCriticPolicy):
    """SB3 actor-critic over `PerVehicleExtractor` with a per-vehicle (charge, rate) Gaussian head.

    The action layout matches the env's: all charge decisions first, then all rates.

    Args:
        observation_space, action_space, lr_schedule: as for `ActorCriticPolicy`.
        n_vehicle_features, n_global_features: the encoder's layout (`PerVehicleEncoder`).
        hidden: layer width.
        **kwargs: passed to `ActorCriticPolicy` (net_arch is ignored).
    """

    def __init__(
        self,
        observation_space: gym.spaces.Space[Any],
        action_space: gym.spaces.Space[Any],
        lr_schedule: Schedule,
        *,
        n_vehicle_features: int,
        n_global_features: int,
        hidden: int = 64,
        **kwargs: Any,
    ) -> None:
        self.n_vehicle_features = int(n_vehicle_features)
        self.n_global_features = int(n_global_features)
        self.hidden = int(hidden)
        kwargs.pop("net_arch", None)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = PerVehicleExtractor(  # type: ignore[assignment]
            self.n_vehicle_features, self.n_global_features, self.hidden
        )

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("PerVehiclePolicy needs a Box action space with a diagonal Gaussian (no gSDE)")
        # Replace the fleet-size-dependent head built by the parent with a shared per-vehicle one.
        self.action_net = nn.Linear(self.hidden, 2)
        if self.ortho_init:
            nn.init.orthogonal_(self.action_net.weight, gain=0.01)
            nn.init.zeros_(self.action_net.bias)
        self.log_std = nn.Parameter(th.full((2,), float(self.log_std_init)), requires_grad=True)
        self.optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Distribution:
        b, n, _ = latent_pi.shape
        mean = self.action_net(latent_pi).permute(0, 2, 1).reshape(b, 2 * n)
        log_std = self.log_std.repeat_interleave(n)
        assert isinstance(self.action_dist, DiagGaussianDistribution)
        return self.action_dist.proba_distribution(mean, log_std)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            n_vehicle_features=self.n_vehicle_features, n_global_features=self.n_global_features, hidden=self.hidden
        )
        return data


def deterministic_action(policy: ActorCriticPolicy, obs: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """The policy's deterministic action for one observation, clipped to [-1, 1], as float32.

    Unlike `policy.predict`, this does not check the observation against the space the model was trained
    on, so a `PerVehiclePolicy` runs on any fleet size.
    """
    with th.no_grad():
        x = th.as_tensor(np.asarray(obs, dtype=np.float32)[None, :], device=policy.device)
        a = policy.get_distribution(x).get_actions(deterministic=True)
    out: np.ndarray[Any, Any] = np.clip(a.cpu().numpy()[0], -1.0, 1.0).astype(np.float32)
    return out
