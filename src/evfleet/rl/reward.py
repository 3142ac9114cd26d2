"""Reward terms of one decision step (paper eq. 1 with a Lagrangian grid term) and dual ascent on mu.

Paper, section "Charge Scheduling with Reinforcement Learning": maximise the jobs completed minus lambda
times the fleet's capacity loss, subject to a fleet charging power below delta at all times. The
constraint enters the reward through a Lagrange multiplier mu (Gao et al. 2025, cited there)::

    r_k = J_k - lambda * dQ_k - mu * E_k

with, over step k: J_k the jobs that entered COMPLETE, dQ_k the fleet capacity lost in kWh, and E_k the
grid energy above delta in kWh, i.e. the integral of max(0, P(t) - delta) over the step at the tick
resolution of the simulator (`StepStats.grid_excess_kwh`). Each term is per step, never cumulative (the
authors' code rewarded the cumulative job count; shared/specs/reference-implementation.md, B10).
"""

from __future__ import annotations

from typing import NamedTuple

from evfleet.errors import ConfigError
from evfleet.sim.api import StepStats


class RewardTerms(NamedTuple):
    """The signed terms of one step's reward; `total` is their sum.

    Attributes:
        jobs: + jobs completed in the step.
        degradation: - lambda x fleet capacity loss in the step (kWh).
        grid: - mu x energy above delta in the step (kWh).
    """

    jobs: float
    degradation: float
    grid: float

    @property
    def total(self) -> float:
        """Jobs + degradation + grid, summed in that order.

        >>> RewardTerms(3.0, -0.5, -1.25).total
        1.25
        """
        return self.jobs + self.degradation + self.grid


def reward_terms(
    jobs_completed: int, capacity_loss_kwh: float, grid_excess_kwh: float, reward_lambda: float, mu: float
) -> RewardTerms:
    """The three reward terms of a step from its counters (a pure function).

    Args:
        jobs_completed: jobs completed in the step.
        capacity_loss_kwh: fleet capacity lost in the step, kWh (>= 0).
        grid_excess_kwh: grid energy drawn above delta in the step, kWh (>= 0).
        reward_lambda: weight of capacity loss, per kWh (paper: 100).
        mu: Lagrange multiplier of the grid constraint, per kWh.

    >>> reward_terms(4, 0.01, 2.0, 100.0, 0.5)
    RewardTerms(jobs=4.0, degradation=-1.0, grid=-1.0)
    """
    return RewardTerms(
        jobs=float(jobs_completed),
        degradation=-reward_lambda * float(capacity_loss_kwh),
        grid=-mu * float(grid_excess_kwh),
    )


def step_reward_terms(stats: StepStats, reward_lambda: float, mu: float) -> RewardTerms:
    """`reward_terms` of a simulator step."""
    return reward_terms(stats.jobs_completed, stats.capacity_loss_kwh, stats.grid_excess_kwh, reward_lambda, mu)


class DualAscent:
    """Projected dual ascent on the grid multiplier: mu <- max(0, mu + lr * (mean excess - budget)).

    Called once per episode with the episode's mean excess energy per step. With lr = 0 mu stays fixed.

    Args:
        mu0: initial multiplier, per kWh.
        lr: step size, per kWh^2 (0: fixed mu).
        budget_kwh: tolerated mean excess per step, kWh.

    >>> d = DualAscent(1.0, 0.5, 0.0)
    >>> d.update(4.0), d.update(0.0)
    (3.0, 3.0)
    """

    def __init__(self, mu0: float, lr: float, budget_kwh: float = 0.0) -> None:
        if mu0 < 0.0 or lr < 0.0 or budget_kwh < 0.0:
            raise ConfigError(f"dual ascent: mu0 = {mu0}, lr = {lr}, budget_kwh = {budget_kwh} must all be >= 0")
        self.mu = float(mu0)
        self.lr = float(lr)
        self.budget_kwh = float(budget_kwh)

    def update(self, mean_excess_kwh: float) -> float:
        """Take one ascent step with the episode's mean excess per step; return the new mu."""
        if self.lr > 0.0:
            self.mu = max(0.0, self.mu + self.lr * (float(mean_excess_kwh) - self.budget_kwh))
        return self.mu
