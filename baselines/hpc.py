"""Hybrid prediction control (HPC): closed until the optimal force is reached, then on/off or proportional tracking.

HPC (the paper's refs. [42, 43]; Table 1: "updated system path, approximate solution") is the simplified
predecessor of EPPC: it tracks the same actually optimal force, but instead of solving the one-step
optimal control problem (Eqs. 31-37) it switches the valve. Our version, with the identification of EPPC:

1. *Identification* (Eq. 36): ``F_p = A (p2 - p1)`` from the measured pressures, the measured acceleration
   ``a``, the inverse equivalent mass ``mu = 1 / M_eq = -a / F_p`` (floored at ``1 / equivalent_mass_cap_kg``:
   a pushed object that does not decelerate, e.g. at a second impact where ``M_eq`` passes through infinity,
   counts as a heavy one). Disturbances are not measured: ``M_eq`` absorbs them (Eqs. 32-36).
2. *Target* (Eq. 37): ``F* = M_eq v^2 / (2 (d - u))`` (``d - u`` floored at ``end_margin_m``). With
   ``M_eq = -F_p / a`` the test ``F_p >= F*`` is the kinematic condition of Eq. (35),
   ``-a >= v^2 / (2 (d - u))``: the object decelerates at least as fast as the constant deceleration that
   stops it at the stroke end.
3. *Build*: the valve is closed while ``F_p`` is below ``force_threshold_n`` (no pressure difference to
   identify from) or has not yet reached ``F*`` for the first time (paper section 5: the initial closed phase);
   the digital variant ends it one step early if the closed valve is predicted to reach ``F*`` in this step.
4. *Tracking*, with the relative error ``e = (F_p - F*) / F*``:

   - digital (``"hpc"``, ``HPC``): on/off with a hysteresis band ``h`` (``hysteresis``) around ``F*`` on the
     *predicted* end-of-step force (``HPC.predicted_force``: one explicit-Euler step of the adiabatic chamber
     pressures with the valve flow, nominal absorber): a closed valve opens to ``on_area_m2`` when it would
     reach ``F* (1 + h)`` by the end of the step, an open one closes when it would fall to ``F* (1 - h)``, and
     the valve keeps its state in between. The prediction (the "P" of HPC) is what keeps the on/off force
     ripple bounded near the stroke end, where the bottom chamber is small and one closed step raises the
     force by a large fraction (deciding on the measured force alone there gives spikes of about twice
     ``F*``). The build phase ends in the step in which the closed valve would reach ``F*``;
   - analogue (``"hpc-analog"``, ``HPCAnalog``): ``A_v = clip(A_ff + k_p (F* - F_p) / (dF/dA), 0, A_max)``,
     proportional to the force error around the opening ``A_ff`` that the same one-step Euler model predicts
     to keep the force constant; the gain is ``k_p`` (``gain``, 0.5: half of the error corrected per step)
     over the model's sensitivity ``dF/dA`` of the end-of-step force to the opening, which shrinks with the
     bottom chamber, so the correction stays proportionate near the stroke end (``HPCAnalog._linear_model``).

   A second impact makes ``a`` change sign, ``M_eq`` jumps to the cap, ``F*`` far above ``F_p``: both close
   the valve until the joint force is built (paper section 5.2).
5. *Termination*: full opening once the object has stopped (``v <= stop_velocity_m_s``), the end of Fig. 2.

Both write ``memory["equivalent_mass"]`` (identified ``-F_p / a`` [kg], ``nan`` below the force threshold),
``memory["target_force"]`` [N] and ``memory["phase"]`` (``"build"``, ``"track"``, ``"end"``).
"""

from __future__ import annotations

import math
from typing import Any

from impact_gym.physics.flow import mass_flow
from impact_gym.physics.gas import VOLUME_FLOOR_M3, chamber_volumes
from impact_gym.physics.params import AbsorberParams

from .base import Controller

DEFAULT_ON_AREA_M2 = 20e-6
#: Floors of the measured pressures [Pa] and temperatures [K] in the one-step model (a noisy sensor may read 0).
PRESSURE_FLOOR_PA = 1.0
TEMPERATURE_FLOOR_K = 1.0


class HPC(Controller):
    """Digital HPC: closed, then on/off around ``F*`` with a hysteresis band (module docstring).

    Parameters (SI): ``on_area_m2`` the "on" opening (clipped to ``A_max``); ``hysteresis`` the relative half
    band ``h``; ``equivalent_mass_cap_kg``, ``force_threshold_n``, ``stop_velocity_m_s`` as in EPPC.
    """

    name = "hpc"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        on_area_m2: float = DEFAULT_ON_AREA_M2,
        hysteresis: float = 0.02,
        equivalent_mass_cap_kg: float = 100.0,
        force_threshold_n: float = 1.0,
        stop_velocity_m_s: float = 1e-3,
    ) -> None:
        super().__init__(valve_area_max_m2, control_period_s, absorber)
        if not on_area_m2 > 0.0:
            raise ValueError(f"on_area_m2 must be > 0 m^2, got {on_area_m2!r}")
        if not 0.0 <= hysteresis < 1.0:
            raise ValueError(f"hysteresis must be in [0, 1), got {hysteresis!r}")
        if not equivalent_mass_cap_kg > 0.0:
            raise ValueError(f"equivalent_mass_cap_kg must be > 0 kg, got {equivalent_mass_cap_kg!r}")
        if not force_threshold_n >= 0.0:
            raise ValueError(f"force_threshold_n must be >= 0 N, got {force_threshold_n!r}")
        self.on_area_m2 = min(float(on_area_m2), self.valve_area_max_m2)
        self.hysteresis = float(hysteresis)
        self.mu_min_per_kg = 1.0 / float(equivalent_mass_cap_kg)
        self.force_threshold_n = float(force_threshold_n)
        self.stop_velocity_m_s = float(stop_velocity_m_s)

    def _identify(self, m: dict[str, float], memory: dict[str, Any]) -> tuple[str, float, float]:
        """``(phase, F_p [N], F* [N])``; records the identification in ``memory``."""
        ab = self.absorber
        f_p = ab.piston_area_m2 * (m["pressure_bottom_pa"] - m["pressure_top_pa"])
        acc = m["acceleration_m_s2"]
        v = m["velocity_m_s"]
        if f_p <= self.force_threshold_n:
            memory["equivalent_mass"] = math.nan
        else:
            memory["equivalent_mass"] = -f_p / acc if acc != 0.0 else math.inf
        if v <= self.stop_velocity_m_s:
            memory["target_force"] = 0.0
            return "end", f_p, 0.0
        if f_p <= self.force_threshold_n:
            memory["target_force"] = math.inf
            return "build", f_p, math.inf
        mu = max(-acc / f_p, self.mu_min_per_kg)
        remaining = max(ab.stop_position_m - m["displacement_m"], 0.1 * ab.end_margin_m)
        f_star = v * v / (2.0 * mu * remaining)
        memory["target_force"] = f_star
        if not memory.get("reached", False):
            if f_p < f_star:
                return "build", f_p, f_star
            memory["reached"] = True
        return "track", f_p, f_star

    def _chambers(self, m: dict[str, float], area_m2: float) -> tuple[float, float, float, float, float, float]:
        """``(p1, p2 [Pa], V1, V2 [m^3], Q [kg/s], T_up [K])`` of the one-step model at the measured state.

        Chamber volumes at the measured displacement (floored: the bottom one at half the end margin's) and the
        valve flow ``Q`` (``flow.mass_flow``, nominal absorber) through ``area_m2`` from the bottom (2) into the
        top (1) chamber. Measured pressures and temperatures are floored at ``PRESSURE_FLOOR_PA`` and
        ``TEMPERATURE_FLOOR_K``: a noisy sensor may read zero.
        """
        ab = self.absorber
        area = ab.piston_area_m2
        u = m["displacement_m"]
        p1, p2 = max(m["pressure_top_pa"], PRESSURE_FLOOR_PA), max(m["pressure_bottom_pa"], PRESSURE_FLOOR_PA)
        t1 = max(m["temperature_top_k"], TEMPERATURE_FLOOR_K)
        t2 = max(m["temperature_bottom_k"], TEMPERATURE_FLOOR_K)
        vol1, vol2 = chamber_volumes(u, area, ab.top_volume0_m3, ab.bottom_volume0_m3, VOLUME_FLOOR_M3,
                                     area * ab.end_margin_m * 0.5)
        q, t_up = mass_flow(area_m2, p1, t1, p2, t2, ab.kappa, ab.gas_constant_j_kgk, ab.discharge_coefficient,
                            ab.laminar_pressure_ratio)
        return p1, p2, vol1, vol2, q, t_up

    def predicted_force(self, m: dict[str, float], area_m2: float) -> float:
        """One-step (explicit Euler) prediction of ``F_p`` [N] at the end of the step for a constant opening.

        Adiabatic chambers with the valve flow ``Q`` (``HPC._chambers``) from the bottom (2) into the top (1)
        chamber: ``dp2/dt = kappa (p2 A v - R T2 Q) / V2``, ``dp1/dt = kappa (R T_up Q - p1 A v) / V1``,
        ``dF_p/dt = A (dp2/dt - dp1/dt)``.
        """
        ab = self.absorber
        area = ab.piston_area_m2
        v = m["velocity_m_s"]
        p1, p2, vol1, vol2, q, t_up = self._chambers(m, area_m2)
        gas_r = ab.gas_constant_j_kgk
        dp2 = ab.kappa * (p2 * area * v - gas_r * t_up * q) / vol2
        dp1 = ab.kappa * (gas_r * t_up * q - p1 * area * v) / vol1
        return area * (p2 - p1) + area * (dp2 - dp1) * self.control_period_s

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Opening [m^2]: closed until ``F*`` is reached, then on/off in the band around ``F*`` (predicted)."""
        phase, f_p, f_star = self._identify(measurement, memory)
        # The build phase ends as soon as the closed valve would reach F* within this step.
        if phase == "build" and math.isfinite(f_star) and self.predicted_force(measurement, 0.0) >= f_star:
            memory["reached"] = True
            phase = "track"
        memory["phase"] = phase
        if phase == "end":
            return self.valve_area_max_m2
        if phase == "build":
            memory["open"] = False
            return 0.0
        is_open = memory.get("open", False)
        if is_open:
            if self.predicted_force(measurement, self.on_area_m2) <= f_star * (1.0 - self.hysteresis):
                is_open = False
        elif self.predicted_force(measurement, 0.0) >= f_star * (1.0 + self.hysteresis):
            is_open = True
        memory["open"] = is_open
        return self.on_area_m2 if is_open else 0.0


class HPCAnalog(HPC):
    """Analogue HPC: closed, then ``A_ff + k_p (F* - F_p) / (dF/dA)`` (module docstring); ``gain`` is ``k_p``."""

    name = "hpc-analog"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: AbsorberParams | None = None,
        gain: float = 0.5,
        **kwargs: Any,
    ) -> None:
        super().__init__(valve_area_max_m2, control_period_s, absorber, **kwargs)
        if not gain >= 0.0:
            raise ValueError(f"gain must be >= 0, got {gain!r}")
        self.gain = float(gain)

    def _linear_model(self, m: dict[str, float]) -> tuple[float, float]:
        """``(A_ff [m^2], dF/dA [N/m^2])`` of the one-step Euler force model (``HPC.predicted_force``).

        With the flow linear in the opening at the measured pressures, ``Q = A_v Q_1``, the predicted end-of-step
        force is ``F_p + dt A kappa [A v (p2/V2 + p1/V1) - R T_up A_v Q_1 (1/V1 + 1/V2)]``, linear in ``A_v``:
        ``A_ff`` keeps it constant, ``dF/dA`` is its (negative) slope.
        """
        ab = self.absorber
        area = ab.piston_area_m2
        v = max(m["velocity_m_s"], 0.0)
        p1, p2, vol1, vol2, q_unit, t_up = self._chambers(m, 1.0)
        outflow = ab.gas_constant_j_kgk * t_up * q_unit * (1.0 / vol1 + 1.0 / vol2)
        if outflow <= 0.0:
            return self.valve_area_max_m2, 0.0
        a_ff = area * v * (p2 / vol2 + p1 / vol1) / outflow
        slope = -self.control_period_s * area * ab.kappa * outflow
        return a_ff, slope

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Opening [m^2]: closed until ``F*`` is reached, then feedforward plus proportional correction."""
        phase, f_p, f_star = self._identify(measurement, memory)
        memory["phase"] = phase
        if phase == "end":
            return self.valve_area_max_m2
        if phase == "build":
            return 0.0
        a_ff, slope = self._linear_model(measurement)
        if slope == 0.0:
            return 0.0 if f_p < f_star else self.valve_area_max_m2
        area = a_ff + self.gain * (f_star - f_p) / slope
        return min(max(area, 0.0), self.valve_area_max_m2)
