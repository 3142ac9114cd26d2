"""Simulation clock, scheduling policy and output configuration."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from evfleet.config.base import check_range
from evfleet.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class ClockConfig:
    """Integer-second clock: physics tick, policy decision interval and horizon.

    Attributes:
        tick_s: physics tick, s (events inside a tick still happen at their true times).
        decision_interval_s: how often the policy is asked for orders, s (paper: 3600).
        horizon_days: simulated days (paper: 5 years = 1826 days).
    """

    tick_s: int = 60
    decision_interval_s: int = 3600
    horizon_days: float = 7.0

    def __post_init__(self) -> None:
        check_range("tick_s", self.tick_s, 1, 86_400)
        check_range("decision_interval_s", self.decision_interval_s, 1, 7 * 86_400)
        check_range("horizon_days", self.horizon_days, 0.0, 36_600.0, lo_open=True)
        if self.decision_interval_s % self.tick_s:
            raise ConfigError(
                f"decision_interval_s = {self.decision_interval_s} must be a multiple of tick_s = {self.tick_s}"
            )

    @property
    def horizon_s(self) -> int:
        """Horizon in whole seconds."""
        return int(round(self.horizon_days * 86_400))


@dataclass(frozen=True, kw_only=True)
class PolicyConfig:
    """Charging policy and dispatcher selection.

    Dispatch "nearest-vehicle" gives each job, in release order, to the closest available vehicle by
    expected travel time, at true times (when a job is released and when a vehicle frees up); "batch" is
    a min-cost matching of waiting jobs to available vehicles at each tick boundary. The threshold and
    uncontrolled policies read rate_kw, low_soc, high_soc and the window (uncontrolled: idle vehicles
    below high_soc charge to full; busy ones below low_soc after drop-off).

    Attributes:
        name: "eighty-twenty", "threshold", "uncontrolled", "ppo:PATH.zip", or "module:Class".
        dispatch: "nearest-vehicle" (paper; applied when a job is released or a vehicle frees up) or "batch".
        low_soc: threshold policy: go to charge below this SoC.
        high_soc: threshold policy: charge until this SoC.
        rate_kw: requested charging power, kW (grid side); None = the maximum possible.
        window_start_h, window_end_h: optional daily window in which charging is allowed (hours);
            None = always.
        max_pickup_s: dispatch ignores vehicles farther than this from a pickup (expected time), s.
        range_check: dispatch offers a job only to vehicles whose stored energy covers the expected
            pickup drive, the trip's recorded distance and the drive from the drop-off to its nearest
            station, plus `reserve_kwh` (an operator's range check); False = the paper's literal rule
            (any IDLE vehicle may take any job and strand on the way).
        reserve_kwh: extra energy a vehicle must keep after that, kWh (with range_check).
    """

    name: str = "eighty-twenty"
    dispatch: Literal["nearest-vehicle", "batch"] = "nearest-vehicle"
    low_soc: float = 0.2
    high_soc: float = 0.8
    rate_kw: float | None = None
    window_start_h: float | None = None
    window_end_h: float | None = None
    max_pickup_s: float = 3600.0
    range_check: bool = True
    reserve_kwh: float = 3.0

    def __post_init__(self) -> None:
        if not self.name:
            raise ConfigError("name must not be empty")
        check_range("low_soc", self.low_soc, 0.0, 1.0)
        check_range("high_soc", self.high_soc, self.low_soc, 1.0)
        check_range("rate_kw", self.rate_kw, 0.0, None, lo_open=True)
        check_range("window_start_h", self.window_start_h, 0.0, 24.0)
        check_range("window_end_h", self.window_end_h, 0.0, 24.0)
        if (self.window_start_h is None) != (self.window_end_h is None):
            raise ConfigError("window_start_h and window_end_h must be given together")
        check_range("max_pickup_s", self.max_pickup_s, 0.0, None, lo_open=True)
        check_range("reserve_kwh", self.reserve_kwh, 0.0, None)


@dataclass(frozen=True, kw_only=True)
class OutputConfig:
    """What a run writes.

    Attributes:
        timeseries_interval_s: aggregation interval of the fleet time series, s (multiple of tick_s).
        vehicle_daily: write the per-vehicle daily state table.
        job_outcomes: write the per-job outcome table.
        event_log: keep an event log (and its hash in the summary).
        checkpoint_every_days: write a resumable checkpoint this often, days; None = never.
    """

    timeseries_interval_s: int = 3600
    vehicle_daily: bool = True
    job_outcomes: bool = True
    event_log: bool = False
    checkpoint_every_days: float | None = None

    def __post_init__(self) -> None:
        check_range("timeseries_interval_s", self.timeseries_interval_s, 1, 86_400)
        check_range("checkpoint_every_days", self.checkpoint_every_days, 0.0, None, lo_open=True)
