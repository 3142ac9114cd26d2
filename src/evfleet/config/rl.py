"""Reinforcement-learning environment configuration (paper section "Charge Scheduling with RL")."""

from __future__ import annotations

from dataclasses import dataclass

from evfleet.config.base import check_range


@dataclass(frozen=True, kw_only=True)
class RLConfig:
    """Reward weights, episode shape and optional observation features of the Gymnasium env.

    Attributes:
        reward_lambda: weight of fleet capacity loss, per kWh (paper: 100).
        reward_delta_kw: grid limit delta of the Lagrangian term, kW (paper: 500).
        reward_mu: weight of grid-limit violation, per kW-hour above delta.
        dual_ascent_lr: if > 0, mu is adapted by dual ascent with this step size.
        episode_steps: decision steps per episode (paper: 168 = one week of 1-h steps).
        initial_soh_lo, initial_soh_hi: range of initial SoH drawn at reset.
        initial_soc_lo, initial_soc_hi: range of initial SoC drawn at reset.
        obs_time: add time-of-day/week features to the observation.
        obs_waiting_jobs: add the number of waiting jobs.
        obs_free_ports: add free ports per station.
        obs_grid_headroom: add grid headroom.
        obs_status: add one-hot vehicle status.
    """

    reward_lambda: float = 100.0
    reward_delta_kw: float = 500.0
    reward_mu: float = 1.0
    dual_ascent_lr: float = 0.0
    episode_steps: int = 168
    initial_soh_lo: float = 0.8
    initial_soh_hi: float = 1.0
    initial_soc_lo: float = 0.2
    initial_soc_hi: float = 1.0
    obs_time: bool = False
    obs_waiting_jobs: bool = False
    obs_free_ports: bool = False
    obs_grid_headroom: bool = False
    obs_status: bool = False

    def __post_init__(self) -> None:
        check_range("reward_lambda", self.reward_lambda, 0.0, None)
        check_range("reward_delta_kw", self.reward_delta_kw, 0.0, None, lo_open=True)
        check_range("reward_mu", self.reward_mu, 0.0, None)
        check_range("dual_ascent_lr", self.dual_ascent_lr, 0.0, None)
        check_range("episode_steps", self.episode_steps, 1, None)
        check_range("initial_soh_lo", self.initial_soh_lo, 0.0, 1.0, lo_open=True)
        check_range("initial_soh_hi", self.initial_soh_hi, self.initial_soh_lo, 1.0)
        check_range("initial_soc_lo", self.initial_soc_lo, 0.0, 1.0)
        check_range("initial_soc_hi", self.initial_soc_hi, self.initial_soc_lo, 1.0)
