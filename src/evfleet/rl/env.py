"""The Gymnasium environment `evfleet/FleetCharging-v0`: a thin adapter over the simulator's decision loop."""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from evfleet.arrays import F32, F64
from evfleet.config.rl import RLConfig
from evfleet.config.scenario import Scenario
from evfleet.errors import ConfigError, SimulationError
from evfleet.fleet.status import VehicleStatus
from evfleet.rl.context import SimContext, load_context, resolve_scenario
from evfleet.rl.encoders import ObservationEncoder, OrderBuffer, decode_action, make_encoder
from evfleet.rl.reward import DualAscent, RewardTerms, RewardWeights, life_price_per_kwh, reward_terms
from evfleet.sim.api import SimView, StepStats
from evfleet.sim.engine import Simulator
from evfleet.units import SECONDS_PER_HOUR

ENV_ID = "evfleet/FleetCharging-v0"
PER_VEHICLE_ENV_ID = "evfleet/FleetChargingPerVehicle-v0"

Obs = F32
Act = F32


class FleetChargingEnv(gym.Env[Obs, Act]):
    """Charge scheduling of an electric taxi fleet (Yuhas et al., section "Charge Scheduling with RL").

    ## Description
    Every step is one policy decision interval of the scenario (`clock.decision_interval_s`, paper: 1 h)
    simulated over the scenario's physics tick by the same `Simulator.apply_orders` / `advance_until` path
    that `evfleet run` uses. The agent chooses, per vehicle, whether to charge and at which rate. Routing is
    fixed as in the paper: a vehicle told to charge finishes any passenger trip (legs are never interrupted)
    and then drives to the nearest station by expected travel time; every other vehicle stops charging and
    is dispatched to waiting jobs by the scenario's dispatcher (`policy.dispatch`).

    ## Action Space
    `Box(-1, 1, (2 n,), float32)` for n vehicles: entries [0, n) are the charge decisions, [n, 2n) the rates.
    Inside, u = (a + 1) / 2: vehicle v charges when u[v] > 0.5, at grid-side rate u[n + v] x the vehicle's
    maximum charging power (0 kW keeps it plugged in without drawing). See `evfleet.rl.encoders`.

    ## Observation Space
    encoder "flat" (default, the paper's): SoH then SoC of every vehicle, `Box(0, 1, (2 n,))`, plus the
    optional features enabled by `RLConfig.obs_*` (time, waiting jobs, free ports, grid headroom, status).
    encoder "per-vehicle": a row of features per vehicle plus a fleet context vector
    (`evfleet.rl.encoders.PerVehicleEncoder`), for the shared-weights policy.

    ## Rewards
    Per step: jobs completed in the step - lambda x fleet capacity loss in the step (kWh) - mu x grid energy
    above delta in the step (kWh); `evfleet.rl.reward`. Two optional terms (`RLConfig`, off by default):
    the peak term - `reward_peak_per_kw` x max(0, P_peak - `peak_delta_kw`), with P_peak the step's
    highest tick-mean fleet power (kW), and the battery-life term - c_life x fleet capacity loss (kWh),
    c_life = `reward_life_jobs` / (nominal capacity x (1 - retirement SoH)) jobs per kWh, the jobs the lost
    capacity would have earned before the vehicle retires (retirement SoH: `battery.retire_below_soh`, else
    1 - `battery.l_eol`). `info` carries the five terms (`reward_jobs`, `reward_degradation`,
    `reward_grid`, `reward_peak`, `reward_life`), which sum to the reward, and the raw counters.

    ## Starting State
    A random whole decision interval of the cycled demand period (the replayed weeks of trip data), each
    vehicle at its depot with SoH ~ U[initial_soh_lo, initial_soh_hi] and SoC ~ U[initial_soc_lo,
    initial_soc_hi] (`RLConfig`), so the agent sees aged fleets. `reset(options=...)` may fix "start_s"
    (s, a multiple of the decision interval), "soc" and "soh" (scalar or per vehicle) instead.

    ## Episode End
    Never terminated. Truncated after `RLConfig.episode_steps` steps (paper: 168 = one week), so PPO
    bootstraps the value of the last state.

    ## Arguments
    - scenario: a Scenario, TOML path or built-in name (default "paper-nyc", which needs the NYC data).
    - encoder: "flat" or "per-vehicle".
    - rl: RL settings replacing the scenario's `[rl]` table.
    - data_dir: root of the trip data.
    - context: an already loaded `SimContext` (shared by vector envs; `scenario` and `data_dir` are then
      ignored except that `rl` still applies).
    - render_mode: None or "ansi".

    ## Version History
    - v0: initial version (the paper's observation, action and reward); the optional peak and battery-life
      terms (off by default, so the default reward is unchanged) and their info keys were added later.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi"], "render_fps": 1}

    def __init__(
        self,
        scenario: Scenario | str | os.PathLike[str] = "paper-nyc",
        *,
        encoder: str = "flat",
        rl: RLConfig | None = None,
        data_dir: str | os.PathLike[str] | None = None,
        context: SimContext | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode = {render_mode!r}; supported: {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        if context is None:
            context = load_context(resolve_scenario(scenario), data_dir)
        sc = context.scenario if rl is None else dataclasses.replace(context.scenario, rl=rl)
        self.context = context._replace(scenario=sc)
        self.scenario = sc
        self.rl: RLConfig = sc.rl
        self.encoder: ObservationEncoder = make_encoder(encoder, self.rl)
        self.n_vehicles = sc.fleet.size
        self.step_s = sc.clock.decision_interval_s
        self.episode_s = self.rl.episode_steps * self.step_s
        self.n_starts = max(1, context.replay.period_s // self.step_s)
        self.dual = DualAscent(self.rl.reward_mu, self.rl.dual_ascent_lr, self.rl.dual_budget_kwh)
        # A probe simulator gives the spaces (sizes, station count) without running anything.
        self._sim: Simulator | None = self._make_sim(0, 0, None, None)
        view = self._sim.view
        self.max_rate_kw = float(view.vehicle_max_charge_kw)
        self.weights = RewardWeights(
            self.rl.reward_lambda, self.rl.peak_delta_kw, self.rl.reward_peak_per_kw or 0.0,
            _life_price(sc, float(view.capacity_nominal_kwh)),
        )
        lo, hi = self.encoder.bounds(view)
        self.observation_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2 * self.n_vehicles,), dtype=np.float32)
        self._orders = OrderBuffer(self.n_vehicles)
        self._started = False
        self._steps = 0
        self._excess_kwh = 0.0

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Obs, dict[str, Any]]:
        """Start an episode (see the class docstring, Starting State); `seed` makes it reproducible."""
        super().reset(seed=seed)
        if self._started and self._sim is not None and self._sim.done and self._steps > 0:
            self.dual.update(self._excess_kwh / self._steps)  # dual ascent after each complete episode
        rng = self.np_random
        n, rl = self.n_vehicles, self.rl
        start_s = int(rng.integers(self.n_starts)) * self.step_s
        soc = rng.uniform(rl.initial_soc_lo, rl.initial_soc_hi, n)
        soh = rng.uniform(rl.initial_soh_lo, rl.initial_soh_hi, n)
        sim_seed = int(rng.integers(0, 2**63 - 1))
        opts = dict(options or {})
        if "start_s" in opts:
            start_s = int(opts.pop("start_s"))
            if start_s < 0 or start_s % self.step_s:
                raise ConfigError(f"reset option start_s = {start_s} must be a multiple of {self.step_s} s >= 0")
        if "soc" in opts:
            soc = np.broadcast_to(np.asarray(opts.pop("soc"), dtype=np.float64), (n,)).copy()
        if "soh" in opts:
            soh = np.broadcast_to(np.asarray(opts.pop("soh"), dtype=np.float64), (n,)).copy()
        if opts:
            raise ConfigError(f"unknown reset option(s) {sorted(opts)}; known: start_s, soc, soh")
        self._sim = self._make_sim(sim_seed, start_s, soc, soh)
        self._started = True
        self._steps = 0
        self._excess_kwh = 0.0
        info = {"t_s": start_s, "start_s": start_s, "sim_seed": sim_seed, "mu": self.dual.mu}
        return self.encoder.encode(self._sim.view), info

    def step(self, action: Act) -> tuple[Obs, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply the action's orders, simulate one decision interval, return the step's reward."""
        sim = self._sim
        if sim is None or not self._started:
            raise SimulationError("FleetChargingEnv.step called before reset")
        if sim.done:
            raise SimulationError("FleetChargingEnv.step called after the episode was truncated; call reset")
        sim.apply_orders(self._orders.fill(decode_action(action, self.n_vehicles, self.max_rate_kw)))
        stats = sim.advance_until(sim.next_decision_s)
        mu = self.dual.mu
        terms = reward_terms(
            stats.jobs_completed, stats.capacity_loss_kwh, stats.grid_excess_kwh, stats.grid_peak_kw, mu, self.weights
        )
        self._steps += 1
        self._excess_kwh += stats.grid_excess_kwh
        truncated = sim.done
        return self.encoder.encode(sim.view), terms.total, False, truncated, _step_info(stats, terms, mu)

    def render(self) -> str | None:
        """A one-line text summary of the fleet (render_mode "ansi")."""
        if self.render_mode != "ansi" or self._sim is None:
            return None
        v = self._sim.view
        counts = np.bincount(v.status, minlength=len(VehicleStatus))
        status = " ".join(f"{s.name.lower()}={int(counts[s])}" for s in VehicleStatus if counts[s])
        return (
            f"t={v.t_s / SECONDS_PER_HOUR:.0f}h soc[min/med]={v.soc.min():.2f}/{np.median(v.soc):.2f} "
            f"soh[med]={np.median(v.soh):.4f} grid={v.grid_power_kw:.0f}kW waiting={v.n_waiting} {status}"
        )

    def close(self) -> None:
        """Drop the simulator."""
        self._sim = None
        self._started = False

    # ------------------------------------------------------------------ helpers
    @property
    def sim(self) -> Simulator:
        """The simulator of the current episode (for inspection; drive it through `step`)."""
        if self._sim is None:
            raise SimulationError("the environment is closed")
        return self._sim

    @property
    def view(self) -> SimView:
        """The read-only view of the current episode's simulator."""
        return self.sim.view

    @property
    def life_per_kwh(self) -> float:
        """Price of a kWh of lost capacity in jobs of battery life (0: the life term is off)."""
        return self.weights.life_per_kwh

    def _make_sim(
        self,
        seed: int,
        start_s: int,
        soc: F64 | None,
        soh: F64 | None,
    ) -> Simulator:
        ctx = self.context
        return Simulator(
            self.scenario, ctx.replay, ctx.travel, seed=seed, start_s=start_s, horizon_s=self.episode_s,
            soc0=soc, soh0=soh, record=False, record_events=False,
        )


class EnvFactory:
    """A picklable constructor of the env for worker processes (each loads its own context).

    Args:
        scenario: the resolved scenario.
        data_dir: root of the trip data.
        encoder: "flat" or "per-vehicle".
    """

    def __init__(self, scenario: Scenario, data_dir: str | None, encoder: str) -> None:
        self.scenario, self.data_dir, self.encoder = scenario, data_dir, encoder

    def __call__(self) -> FleetChargingEnv:
        """A fresh env; in a worker process, Ctrl-C is left to the parent.

        The terminal sends SIGINT to every process of the group: a worker that died of it closed its pipe
        before the parent's KeyboardInterrupt, and the parent ended in "Connection reset by peer" instead of
        stopping its workers itself.
        """
        if multiprocessing.parent_process() is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        return FleetChargingEnv(context=load_context(self.scenario, self.data_dir), encoder=self.encoder)


def _life_price(sc: Scenario, capacity_nominal_kwh: float) -> float:
    """The battery-life term's jobs per kWh of lost capacity (0 when `rl.reward_life_jobs` is None)."""
    if sc.rl.reward_life_jobs is None:
        return 0.0
    b = sc.battery
    soh_end = b.retire_below_soh if b.retire_below_soh is not None else 1.0 - b.l_eol
    return life_price_per_kwh(sc.rl.reward_life_jobs, capacity_nominal_kwh, soh_end)


def _step_info(stats: StepStats, terms: RewardTerms, mu: float) -> dict[str, Any]:
    return {
        "t_s": stats.t1_s,
        "reward_jobs": terms.jobs,
        "reward_degradation": terms.degradation,
        "reward_grid": terms.grid,
        "reward_peak": terms.peak,
        "reward_life": terms.life,
        "mu": mu,
        "jobs_completed": stats.jobs_completed,
        "jobs_released": stats.jobs_released,
        "jobs_rejected": stats.jobs_rejected,
        "jobs_failed": stats.jobs_failed,
        "revenue": stats.revenue,
        "capacity_loss_kwh": stats.capacity_loss_kwh,
        "energy_grid_kwh": stats.energy_grid_kwh,
        "grid_peak_kw": stats.grid_peak_kw,
        "grid_excess_kwh": stats.grid_excess_kwh,
        "strandings": stats.strandings,
    }
