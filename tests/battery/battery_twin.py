"""Slow plain-Python twin of the battery kernel, written line by line from the spec (not from the kernel).

shared/specs/battery-degradation.md sections 2.1 (reference), 3.3-3.6 (stages, rainflow, variants,
calendar). One object per vehicle; the rainflow residual is a Python list and D_k(R) is re-summed in full
on every segment, exactly as section 3.4 writes it. Used for parity tests and as the benchmark baseline.
"""

from __future__ import annotations

import math

from evfleet.config import BatteryConfig, VehicleConfig

# Spec section 3.3 (alpha_1 = 0.2171 as printed; the reference code's 0.2172 in REF_ALPHA).
STAGE_SOH_ABOVE = (0.933, 0.866)
ALPHA = (0.2171, 0.2652, 0.2611)
REF_ALPHA = (0.2172, 0.2652, 0.2611)
BETA = (24.2535, 9.9653, -15.1963)
PSI = (-12.0051, -29.0049, -22.5247)


class TwinBattery:
    """One vehicle's battery, updated by the spec's formulas in plain Python."""

    def __init__(self, battery: BatteryConfig, vehicle: VehicleConfig, soc0: float = 1.0, soh0: float = 1.0) -> None:
        self.cfg = battery
        self.q_nom = vehicle.capacity_kwh
        self.q_init = 1.0 - soh0
        self.q_cyc = 0.0
        self.q_cal = 0.0
        self.capacity = self.q_nom * (1.0 - self.q_init)
        self.energy = soc0 * self.capacity
        self.fec = 0.0
        self.residual: list[float] = [soc0]

    # ---- helpers -------------------------------------------------------------------------------
    @property
    def soh(self) -> float:
        """Q_bar / Q_nom."""
        return self.capacity / self.q_nom

    @property
    def soc(self) -> float:
        """E / Q_bar."""
        return self.energy / self.capacity if self.capacity > 0 else 0.0

    def stage(self) -> int:
        """Stage index from the total SoH (strict '>' as the reference code)."""
        if self.soh > STAGE_SOH_ABOVE[0]:
            return 0
        if self.soh > STAGE_SOH_ABOVE[1]:
            return 1
        return 2

    def inv_alpha(self, k: int) -> float:
        """1/alpha_k of the active model."""
        alpha = REF_ALPHA if self.cfg.model == "yuhas2025_reference" else ALPHA
        return 1.0 / alpha[k]

    def big_f(self, d: float, k: int) -> float:
        """Full-cycle damage F_k(d) / (L_EoL / N_cref) = d^(1/alpha_k)."""
        return d ** self.inv_alpha(k)

    def big_d(self, k: int) -> float:
        """Residual damage D_k(R) = sum 0.5 F_k(|R[i+1] - R[i]|)."""
        r = self.residual
        return sum(0.5 * self.big_f(abs(r[i + 1] - r[i]), k) for i in range(len(r) - 1))

    def push(self, x: float, k: int) -> float:
        """Streaming 4-point rainflow push; returns the damage of cycles closed now (+ frozen halves)."""
        r = self.residual
        if len(r) == 1:
            if x != r[0]:
                r.append(x)
        else:
            if (x - r[-1]) * (r[-1] - r[-2]) > 0:
                r[-1] = x
            elif x == r[-1]:
                pass
            else:
                r.append(x)
        closed = 0.0
        while len(r) > 32:
            closed += 0.5 * self.big_f(abs(r[1] - r[0]), k)
            del r[0]
        while len(r) >= 4:
            a, b, c, d = r[-4:]
            if abs(b - c) <= abs(a - b) and abs(b - c) <= abs(c - d):
                closed += self.big_f(abs(b - c), k)
                del r[-3]
                del r[-2]
            else:
                break
        return closed

    def f_c(self, c: float, k: int) -> float:
        """C-rate factor with clamp."""
        cc = min(max(c, self.cfg.c_clamp_lo_per_h), self.cfg.c_clamp_hi_per_h)
        return (cc / self.cfg.c_ref_per_h) ** (1.0 / BETA[k])

    def f_t(self, t_c: float, k: int) -> float:
        """Temperature factor in the configured mode."""
        t = min(max(t_c, self.cfg.t_clamp_lo_c), self.cfg.t_clamp_hi_c)
        if self.cfg.temp_mode == "celsius":
            return math.exp(-PSI[k] * (1.0 / t - 1.0 / self.cfg.t_ref_c))
        if self.cfg.temp_mode == "kelvin":
            return math.exp(-PSI[k] * (1.0 / (t + 273.15) - 1.0 / (self.cfg.t_ref_c + 273.15)))
        return 1.0

    def update_capacity(self) -> None:
        """Q_bar = max(0, Q_nom (1 - q_init - q_cyc - q_cal)); E <= Q_bar."""
        self.capacity = max(0.0, self.q_nom * (1.0 - self.q_init - self.q_cyc - self.q_cal))
        self.energy = min(self.energy, self.capacity)

    def calendar(self, dur_h: float, soc: float, t_c: float) -> None:
        """Spec 3.6 sqrt-time law with equivalent time (literal form)."""
        if not self.cfg.calendar or dur_h <= 0:
            return
        k = (
            self.cfg.calendar_k_ref_per_sqrt_yr
            * (1.0 + self.cfg.calendar_a_soc * (soc - 0.5))
            * math.exp(-self.cfg.calendar_ea_over_r_k * (1.0 / (t_c + 273.15) - 1.0 / (self.cfg.t_ref_c + 273.15)))
        )
        if k <= 0:
            return
        t_eq = (self.q_cal / k) ** 2
        self.q_cal += k * (math.sqrt(t_eq + dur_h / 8760.0) - math.sqrt(t_eq))
        self.update_capacity()

    # ---- API -----------------------------------------------------------------------------------
    def apply(self, de: float, dur_h: float, t_c: float = 25.0) -> float:
        """One constant-sign segment; returns capacity lost, kWh."""
        q_before = self.capacity
        if self.cfg.model == "yuhas2025_reference":
            self.reference(de, dur_h, t_c)
            self.calendar(dur_h, self.soc, t_c)
            return q_before - self.capacity
        e0 = self.energy
        de = min(max(de, -e0), self.capacity - e0)
        soc_mean = (e0 + 0.5 * de) / q_before if q_before > 0 else 0.0
        if de != 0:
            k = self.stage()
            if self.cfg.model == "wan_rainflow":
                d0 = self.big_d(k)
                s = self.residual[-1] + de / self.capacity
                closed = self.push(s, k)
                dd = closed + self.big_d(k) - d0
            else:
                x0, x1 = e0 / self.capacity, (e0 + de) / self.capacity
                if self.cfg.kernel_var == "dod_from_full":
                    x0, x1 = 1.0 - x0, 1.0 - x1
                x0, x1 = min(max(x0, 0.0), 1.0), min(max(x1, 0.0), 1.0)
                dd = 0.5 * abs(self.big_f(x1, k) - self.big_f(x0, k))
            assert dd >= -1e-15, dd
            dd = max(dd, 0.0)
            c = abs(de) / (dur_h * self.q_nom)
            dq = self.cfg.cycle_aging_scale * dd * self.cfg.l_eol / self.cfg.n_cref * self.f_c(c, k) * self.f_t(t_c, k)
            self.energy = e0 + de
            self.q_cyc += dq
            self.fec += abs(de) / (2 * self.q_nom)
            self.update_capacity()
        self.calendar(dur_h, soc_mean, t_c)
        return q_before - self.capacity

    def idle(self, dur_h: float, t_c: float = 25.0) -> float:
        """Rest: calendar only."""
        q_before = self.capacity
        self.calendar(dur_h, self.soc, t_c)
        return q_before - self.capacity

    def reference(self, dw: float, dur_h: float, t_a: float) -> None:
        """MultiStageBattery.recalculate_capacity(dW, dt, T_a) of the authors' code (spec 2.1)."""
        q = self.capacity
        if q <= 0:
            return
        soc = self.energy / q
        k = self.stage()
        x = (soc * q + dw) / q
        if x <= 0:
            x, dw = 0.0, q
        if x >= 1:
            x, dw = 1.0, (1 - soc) * q
        current = dw / dur_h  # kW: the code divides by dt / 3600 with dt in s
        i_ref = 0.5 * self.q_nom
        if abs(current) <= 1e-5:
            return
        f_t = math.exp(-PSI[k] * (1 / t_a - 1 / 25))
        theta = abs(x ** self.inv_alpha(k) * complex(current / i_ref) ** (1.0 / BETA[k]) * f_t)
        self.fec += abs(x * q - self.energy) / (2 * self.q_nom)
        self.q_cyc += self.cfg.cycle_aging_scale * theta / self.cfg.n_cref / self.q_nom
        self.update_capacity()
        self.energy = x * self.capacity
