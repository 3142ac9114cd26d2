"""Battery degradation configuration (spec: shared/specs/battery-degradation.md, section 3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from evfleet.config.base import bounded, check_bounds, check_range
from evfleet.errors import ConfigError
from evfleet.units import DAYS_PER_YEAR

DegradationName = Literal["wan_rainflow", "wan_kernel", "yuhas2025_reference", "nrel_lfp_250ah", "paper_printed"]
ClimateName = Literal["none", "nyc", "chicago"]


@dataclass(frozen=True, kw_only=True)
class BatteryConfig:
    """Degradation model selection and its constants (defaults: spec section 3.4/3.6).

    Attributes:
        model: degradation model name; "paper_printed" is refused (spec section 2.3).
            "yuhas2025_reference" is the authors' per-call formula as coded: it ignores temp_mode and the
            C-rate/temperature clamps, and is valid only with 1-h ticks and their calling pattern.
            "nrel_lfp_250ah" is NREL BLAST-Lite's Lfp_Gr_250AhPrismatic calendar + cycle model
            (params/nrel_lfp_250ah.toml): it has its own calendar term and ignores n_cref, l_eol, the
            clamps, temp_mode, calendar* and parameter_set; cycle_aging_scale scales its cycle term.
        n_cref: reference cycles to end of life (Wan et al. 2024 via the authors' code), cycles.
        l_eol: fraction of nameplate capacity lost at end of life.
        cycle_aging_scale: multiplier kappa on cycle damage (2.4 reproduces the paper's ~75 %).
        c_clamp_lo_per_h, c_clamp_hi_per_h: C-rate clamp of the stress factor, 1/h.
        c_ref_per_h: reference C-rate, 1/h.
        temp_mode: "celsius" (default, as the authors coded), "kelvin" or "off".
        t_clamp_lo_c, t_clamp_hi_c: temperature clamp of the stress factor, deg C.
        t_ref_c: reference temperature, deg C.
        kernel_var: for wan_kernel: "soc" (as coded) or "dod_from_full" (as printed).
        calendar: enable the optional sqrt-time calendar aging term.
        calendar_k_ref_per_sqrt_yr: calendar rate at SoC 0.5 and 25 C, 1/sqrt(yr).
        calendar_a_soc: SoC sensitivity of the calendar rate.
        calendar_ea_over_r_k: activation energy over R, K.
        temperature_c: mean ambient/battery temperature, deg C (constant unless an amplitude is set).
        temperature_daily_amplitude_c: amplitude of the daily cosine around the mean, deg C.
        temperature_daily_peak_h: hour of the day (from scenario start) of the daily maximum, h.
        temperature_seasonal_amplitude_c: amplitude of the yearly cosine around the mean, deg C.
        temperature_seasonal_peak_day: day (from scenario start) of the seasonal maximum, days.
        climate: "none" (default: temperature_c and the cosines above), or a city of
            params/climate_normals.toml ("nyc", "chicago"): its monthly normal mean and daily range,
            by calendar day from the demand data's first day, with the daily cosine peaking at
            temperature_daily_peak_h. It replaces temperature_c and both amplitudes.
        parameter_set: name of the stage-parameter file in evfleet/battery/params/ (alpha, beta, psi
            per stage, with its citation and validity range).
        retire_below_soh: vehicles below this SoH leave service; None = never retire.
    """

    model: DegradationName = "wan_rainflow"
    n_cref: float = bounded(513.0, 0.0, None, lo_open=True)
    l_eol: float = bounded(0.20, 0.0, 1.0, lo_open=True)
    cycle_aging_scale: float = bounded(1.0, 0.0, 100.0)
    c_clamp_lo_per_h: float = bounded(0.5, 0.0, None, lo_open=True)
    c_clamp_hi_per_h: float = bounded(3.0, 0.0, None, lo_open=True)
    c_ref_per_h: float = bounded(0.5, 0.0, None, lo_open=True)
    temp_mode: Literal["celsius", "kelvin", "off"] = "celsius"
    t_clamp_lo_c: float = bounded(15.0, -60.0, 80.0)
    t_clamp_hi_c: float = bounded(35.0, -60.0, 80.0)
    t_ref_c: float = bounded(25.0, -60.0, 80.0)
    kernel_var: Literal["soc", "dod_from_full"] = "soc"
    calendar: bool = False
    calendar_k_ref_per_sqrt_yr: float = bounded(0.0115, 0.0, 1.0)
    calendar_a_soc: float = bounded(1.4, -2.0, 2.0)
    calendar_ea_over_r_k: float = bounded(5700.0, 0.0, 50_000.0)
    temperature_c: float = bounded(25.0, -60.0, 80.0)
    temperature_daily_amplitude_c: float = bounded(0.0, 0.0, 40.0)
    temperature_daily_peak_h: float = bounded(15.0, 0.0, 24.0, hi_open=True)
    temperature_seasonal_amplitude_c: float = bounded(0.0, 0.0, 40.0)
    temperature_seasonal_peak_day: float = bounded(196.0, 0.0, float(DAYS_PER_YEAR), hi_open=True)
    climate: ClimateName = "none"
    parameter_set: str = "wan2024"
    retire_below_soh: float | None = bounded(None, 0.0, 1.0)

    def __post_init__(self) -> None:
        check_bounds(self)
        if self.model == "paper_printed":
            raise ConfigError(
                "model = 'paper_printed' is refused: the formula as printed in the paper, "
                "(1 - Q/Qbar)^(-1/alpha) * (2C/dt)^(-1/beta), diverges as SoC -> 1 and as the C-rate -> 0 "
                "(a pack above 80 % SoC would lose > 3 kWh per tick, and idle packs would age), so it cannot "
                "have produced the paper's results (spec battery-degradation.md section 2.3). "
                "Use 'wan_rainflow' (default), 'wan_kernel', or 'yuhas2025_reference' to reproduce the paper."
            )
        check_range("c_clamp_hi_per_h", self.c_clamp_hi_per_h, self.c_clamp_lo_per_h, None)
        check_range("t_clamp_hi_c", self.t_clamp_hi_c, self.t_clamp_lo_c, None)
        if self.climate != "none" and (
            self.temperature_c != 25.0 or self.temperature_daily_amplitude_c or self.temperature_seasonal_amplitude_c
        ):
            raise ConfigError(
                f"climate = {self.climate!r} replaces temperature_c and the daily/seasonal amplitudes; "
                f"got temperature_c = {self.temperature_c!r}, temperature_daily_amplitude_c = "
                f"{self.temperature_daily_amplitude_c!r}, temperature_seasonal_amplitude_c = "
                f"{self.temperature_seasonal_amplitude_c!r}: set either the climate or the profile"
            )
        if self.temp_mode == "celsius":
            for name, value in (("t_clamp_lo_c", self.t_clamp_lo_c), ("t_ref_c", self.t_ref_c)):
                if value <= 0.0:
                    raise ConfigError(
                        f"{name} = {value!r} must be > 0 with temp_mode = 'celsius': the stress factor "
                        "exp(-psi (1/T - 1/T_ref)) takes T in deg C and is singular at 0 C (spec section 2.2)"
                    )
        if not self.parameter_set or not self.parameter_set.replace("_", "").replace("-", "").isalnum():
            raise ConfigError(
                f"parameter_set = {self.parameter_set!r} must be a file stem of evfleet/battery/params/ "
                "(letters, digits, '_' or '-')"
            )
