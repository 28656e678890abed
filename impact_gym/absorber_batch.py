"""A batch of absorbers on the compiled kernel: the one simulation core of the single and the vector env.

``AbsorberBatch`` owns the float64 kernel state of ``n`` absorbers and turns it into what the envs return:
float32 observations (sensor model of ``observation.py``), rewards (``reward.py``), episode flags and the
physical quantities of ``info``. The single env is a batch of width one, so both envs run the same code
path and agree bit for bit on the same seeds. A step the kernel's guard refuses is rolled back and raised
(``guard_errors.py``); what the envs expose about themselves is ``env_facts.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .guard_errors import PhysicsGuardError, energy_accuracy_target_j, energy_tolerance_j, guard_reason
from .observation import N_OBS, encode_value
from .physics import guard
from .physics import kernel as K
from .physics.params import (
    N_STATE,
    P_BONDED,
    P_C_CONTACT,
    P_CONTACT_EXP,
    P_DAMP,
    P_E0,
    P_EACC,
    P_EIMP,
    P_ERR_CAP,
    P_ETOL,
    P_F_EXT,
    P_FREF,
    P_FRICTION,
    P_K_CONTACT,
    P_MASS1,
    P_MASS2,
    P_STIFF,
    P_T_CONTACT,
    P_TREF,
    P_VEL2_0,
    S_SECOND_ACTIVE,
    S_STOP_KE,
    S_T1,
    S_T2,
    S_TIME,
    S_U1,
    S_V1,
    S_V2,
    AbsorberParams,
    absorber_row,
    initial_state,
)
from .realism import RealismParams
from .realism_batch import RealismBatch
from .reward import (
    RewardParams,
    end_rewards,
    is_bottomed_out,
    reference_force_n,
    reference_time_s,
    tracking_reward,
)
from .scenario import Scenario

EQUIVALENT_MASS_LIMIT_KG = 1e6  # |M_eq| passes through infinity when the acceleration changes sign


@njit(cache=True)
def _encode(state: np.ndarray, out: np.ndarray, area: np.ndarray, obs: np.ndarray) -> None:
    for i in range(state.shape[0]):
        vals = (
            state[i, S_U1],
            state[i, S_V1],
            out[i, K.O_ACCEL1],
            out[i, K.O_P1],
            out[i, K.O_P2],
            state[i, S_T1],
            state[i, S_T2],
            area[i],
            state[i, S_TIME],
        )
        for j in range(N_OBS):
            obs[i, j] = encode_value(j, vals[j])


@njit(cache=True)
def _post_step(
    state: np.ndarray,
    prm: np.ndarray,
    out: np.ndarray,
    v_start: np.ndarray,
    dt: float,
    max_time: float,
    bottom_penalty: float,
    residual_weight: float,
    flags: np.ndarray,
    reward: np.ndarray,
    components: np.ndarray,
) -> None:
    """Episode flags (terminated, truncated, bottomed out), reward and its three components per row.

    Object I has *stopped* when its velocity was <= 0 at the start of the step and still is at its end (no object
    II still to come or still pushing): the step after the stop (or the rebound from the end stop) is played, so
    a controller's final action (EPPC's full opening, Fig. 2) acts and the residual energy is taken after it.
    """
    for i in range(state.shape[0]):
        e_imp = prm[i, P_EIMP]
        kinetic = out[i, K.O_KINETIC]
        reached_end = out[i, K.O_REACHED_END] > 0.5  # the stop crushed, or the top end of the cylinder
        bottomed = is_bottomed_out(state[i, S_STOP_KE], reached_end, kinetic, e_imp)
        second_pending = prm[i, P_MASS2] > 0.0 and state[i, S_SECOND_ACTIVE] < 0.5
        second_moving = state[i, S_SECOND_ACTIVE] > 0.5 and state[i, S_V2] > 0.0
        stopped = v_start[i] <= 0.0 and state[i, S_V1] <= 0.0 and not second_pending and not second_moving
        terminated = reached_end or stopped
        truncated = (not terminated) and state[i, S_TIME] >= max_time - 1e-12
        r_track = tracking_reward(out[i, K.O_ERR2_MEAN], dt, prm[i, P_TREF])
        r_bottom, r_res = end_rewards(terminated or truncated, bottomed, kinetic, e_imp, bottom_penalty,
                                      residual_weight)
        flags[i, 0] = terminated
        flags[i, 1] = truncated
        flags[i, 2] = bottomed
        components[i, 0] = r_track
        components[i, 1] = r_bottom
        components[i, 2] = r_res
        reward[i] = r_track + r_bottom + r_res


class AbsorberBatch:
    """``n`` absorbers with their scenarios, stepped together by the compiled kernel."""

    def __init__(
        self,
        n: int,
        absorber: AbsorberParams,
        control_period_s: float,
        max_episode_time_s: float,
        reward: RewardParams,
        parallel: bool = False,
        realism: RealismParams | None = None,
    ) -> None:
        self.n = n
        self.absorber = absorber
        self.dt = control_period_s
        self.max_time = max_episode_time_s
        self.reward_params = reward
        self._step = K.step_batch_parallel if parallel else K.step_batch
        self._row = absorber_row(absorber)
        self.state = np.zeros((n, N_STATE))
        self.prm = np.tile(self._row, (n, 1))
        self.area = np.zeros(n)
        self.out = np.zeros((n, K.N_OUT))
        self._v_start = np.zeros(n)  # velocity of object I at the start of the last step [m/s]
        self.obs = np.zeros((n, N_OBS), dtype=np.float32)
        self.flags = np.zeros((n, 3), dtype=np.bool_)
        self.reward = np.zeros(n)
        self.components = np.zeros((n, 3))
        self.peak_force = np.zeros(n)
        self.max_displacement = np.zeros(n)
        self.valve_travel = np.zeros(n)
        self.scenarios: list[Scenario | None] = [None] * n
        # Realism (``realism.py``): None on the ideal path. ``command`` is what was asked of the valve [m^2],
        # ``area`` what it applied over the last step.
        self.command = np.zeros(n)
        self.realism = RealismBatch.create(realism, n, absorber.valve_area_max_m2, control_period_s)

    def begin_episode(self, i: int, scenario: Scenario, rng: np.random.Generator | None = None) -> None:
        """Put absorber ``i`` at the first contact of ``scenario`` (valve closed)."""
        row = self._row.copy()
        row[P_MASS1] = scenario.mass
        row[P_STIFF] = scenario.stiffness
        row[P_DAMP] = scenario.damping
        row[P_FRICTION] = scenario.friction
        row[P_F_EXT] = scenario.external_force
        row[P_K_CONTACT] = scenario.contact_stiffness
        row[P_C_CONTACT] = scenario.contact_damping
        row[P_BONDED] = 1.0 if scenario.contact_bonded else 0.0
        row[P_CONTACT_EXP] = scenario.contact_exponent if scenario.contact_law == "hunt-crossley" else 0.0
        if scenario.has_second_impact:
            row[P_MASS2] = scenario.second_mass
            row[P_VEL2_0] = scenario.second_velocity
            row[P_T_CONTACT] = scenario.second_time
        else:
            row[P_MASS2] = 0.0
            row[P_VEL2_0] = 0.0
            row[P_T_CONTACT] = math.inf
        e_imp = scenario.impact_energy_j
        row[P_EIMP] = e_imp
        row[P_FREF] = reference_force_n(e_imp, self.absorber.stroke_m)
        row[P_TREF] = reference_time_s(self.absorber.stroke_m, scenario.velocity)
        row[P_ERR_CAP] = self.reward_params.error_cap
        self.prm[i] = row
        self.state[i] = initial_state(self.absorber, scenario.velocity, row[P_VEL2_0])
        self.prm[i, P_E0] = guard.energy_total(self.state[i], row)
        self.prm[i, P_ETOL] = energy_tolerance_j(self.absorber, scenario)
        self.prm[i, P_EACC] = energy_accuracy_target_j(self.absorber, scenario)
        self.area[i] = 0.0
        self.scenarios[i] = scenario
        self.peak_force[i] = 0.0
        self.max_displacement[i] = 0.0
        self.valve_travel[i] = 0.0
        K.observe_batch(self.state[i : i + 1], self.prm[i : i + 1], self.area[i : i + 1], self.out[i : i + 1])
        self.flags[i] = False
        self.reward[i] = 0.0
        self.components[i] = 0.0
        _encode(self.state[i : i + 1], self.out[i : i + 1], self.area[i : i + 1], self.obs[i : i + 1])
        self.command[i] = 0.0
        if self.realism is not None:  # the episode's leak, valve and sensors, from the env's np_random ``rng``
            self.realism.begin_episode(i, rng, self)

    def _step_arrays(self) -> list[np.ndarray]:
        """Every array a step changes before the sensor model (the valve model's too)."""
        arrays = [self.state, self.area, self.out, self.command, self.valve_travel, self.peak_force,
                  self.max_displacement, self.flags, self.reward, self.components, self.obs]
        valve = getattr(self.realism, "valve", None)
        if valve is not None:
            arrays += [valve.opening, valve.queue, valve.head, valve.applied]
        return arrays

    def step(self, area_m2: np.ndarray) -> None:
        """Advance every absorber by one control period at the given valve areas [m^2] (already validated).

        All or nothing: if the kernel fails for any absorber (or its result is refused), every absorber is put
        back where it was before the step (none advances, none skips a step) and the error is raised."""
        arrays = self._step_arrays()
        saved = [a.copy() for a in arrays]
        try:
            self._step_all(area_m2)
        except BaseException:
            for a, old in zip(arrays, saved, strict=True):
                a[...] = old
            raise

    def _step_all(self, area_m2: np.ndarray) -> None:
        self.command[:] = area_m2
        if self.realism is not None:  # the valve model between the command and the kernel
            area_m2 = self.realism.actuate(area_m2, self.state[:, S_TIME])
        self.valve_travel += np.abs(area_m2 - self.area)
        self.area[:] = area_m2
        self._v_start[:] = self.state[:, S_V1]
        if self._step(self.state, self.prm, self.area, self.dt, self.out):
            self._refuse()
        np.maximum(self.peak_force, self.out[:, K.O_PEAK_FORCE], out=self.peak_force)
        np.maximum(self.max_displacement, self.state[:, S_U1], out=self.max_displacement)
        _post_step(
            self.state,
            self.prm,
            self.out,
            self._v_start,
            self.dt,
            self.max_time,
            self.reward_params.bottom_out_penalty,
            self.reward_params.residual_energy_weight,
            self.flags,
            self.reward,
            self.components,
        )
        _encode(self.state, self.out, self.area, self.obs)
        if self.realism is not None:  # the sensor model replaces the ideal observation
            self.realism.sense(self)

    def _refuse(self) -> None:
        """Raise for the rows the kernel flagged: non-finite values, or refused by the physical guard."""
        finite = np.isfinite(self.state).all(axis=1) & np.isfinite(self.out).all(axis=1)
        bad = np.flatnonzero(~finite)
        if bad.size:
            raise FloatingPointError(
                f"impact-gym kernel produced a non-finite state for env(s) {bad.tolist()}; scenarios "
                f"{[self.scenarios[i] for i in bad[:3]]}. This is a bug: please report it with the scenario."
            )
        bad = np.flatnonzero(self.out[:, K.O_GUARD] != 0.0)
        i = bad[0]
        reason = guard_reason(int(self.out[i, K.O_GUARD]), self.out[i], self.state[i], self.prm[i])
        raise PhysicsGuardError(
            f"impact-gym kernel: physical guard refused the step of env(s) {bad.tolist()} at t = "
            f"{self.state[i, S_TIME]:.6g} s: {reason}; "
            f"scenario {self.scenarios[i]}. The scenario is inside the validated envelope (docs/envelope.md), where "
            "this is a bug: please report it with the scenario and the valve signal."
        )

    def equivalent_mass(self) -> np.ndarray:
        """M_eq = -F_p / a from the true state (Eq. 36) [kg], limited to +-1e6 kg where a passes through zero."""
        f_p = self.out[:, K.O_FORCE_PNEU]
        acc = self.out[:, K.O_ACCEL1]
        with np.errstate(divide="ignore", invalid="ignore"):
            m_eq = np.where(np.abs(acc) > 1e-12, -f_p / np.where(acc == 0.0, 1.0, acc), EQUIVALENT_MASS_LIMIT_KG)
        return np.clip(m_eq, -EQUIVALENT_MASS_LIMIT_KG, EQUIVALENT_MASS_LIMIT_KG)

    def info_arrays(self) -> dict[str, np.ndarray]:
        """Physical quantities of every absorber now (SI units), keyed as in the envs' ``info``."""
        out = self.out
        return {
            "time": self.state[:, S_TIME].copy(),
            "force_abs": out[:, K.O_FORCE_ABS].copy(),
            "force_pneumatic": out[:, K.O_FORCE_PNEU].copy(),
            "force_opt": out[:, K.O_FORCE_OPT].copy(),
            "force_contact": out[:, K.O_FORCE_CONTACT].copy(),
            "force_stop": out[:, K.O_FORCE_STOP].copy(),
            "displacement": self.state[:, S_U1].copy(),
            "velocity": self.state[:, S_V1].copy(),
            "acceleration": out[:, K.O_ACCEL1].copy(),
            "pressure_top": out[:, K.O_P1].copy(),
            "pressure_bottom": out[:, K.O_P2].copy(),
            "valve_area": self.area.copy(),
            **({"valve_command": self.command.copy()} if self.realism is not None else {}),
            "equivalent_mass": self.equivalent_mass(),
            "kinetic_energy": out[:, K.O_KINETIC].copy(),
            "bottomed_out": self.flags[:, 2].copy(),
            "reward_tracking": self.components[:, 0].copy(),
            "reward_bottom_out": self.components[:, 1].copy(),
            "reward_residual_energy": self.components[:, 2].copy(),
            "substeps": out[:, K.O_N_SUBSTEPS].astype(np.int64),
        }

    def info_row(self, i: int) -> dict[str, float | bool | int]:
        """``info_arrays`` of absorber ``i`` as Python scalars, without building the arrays (single-env path)."""
        out, st, comp = self.out[i], self.state[i], self.components[i]
        f_p, acc = float(out[K.O_FORCE_PNEU]), float(out[K.O_ACCEL1])
        m_eq = -f_p / acc if abs(acc) > 1e-12 else EQUIVALENT_MASS_LIMIT_KG
        return {
            "time": float(st[S_TIME]),
            "force_abs": float(out[K.O_FORCE_ABS]),
            "force_pneumatic": f_p,
            "force_opt": float(out[K.O_FORCE_OPT]),
            "force_contact": float(out[K.O_FORCE_CONTACT]),
            "force_stop": float(out[K.O_FORCE_STOP]),
            "displacement": float(st[S_U1]),
            "velocity": float(st[S_V1]),
            "acceleration": acc,
            "pressure_top": float(out[K.O_P1]),
            "pressure_bottom": float(out[K.O_P2]),
            "valve_area": float(self.area[i]),
            **({"valve_command": float(self.command[i])} if self.realism is not None else {}),
            "equivalent_mass": min(max(m_eq, -EQUIVALENT_MASS_LIMIT_KG), EQUIVALENT_MASS_LIMIT_KG),
            "kinetic_energy": float(out[K.O_KINETIC]),
            "bottomed_out": bool(self.flags[i, 2]),
            "reward_tracking": float(comp[0]),
            "reward_bottom_out": float(comp[1]),
            "reward_residual_energy": float(comp[2]),
            "substeps": int(out[K.O_N_SUBSTEPS]),
        }

    def final_info_row(self, i: int) -> dict[str, float]:
        """``final_info_arrays`` of absorber ``i`` as Python floats."""
        return {
            "peak_force": float(self.peak_force[i]),
            "max_displacement": float(self.max_displacement[i]),
            "residual_energy": float(self.out[i, K.O_KINETIC]),
            "impact_energy": float(self.prm[i, P_EIMP]),
            "valve_travel": float(self.valve_travel[i]),
        }

    def final_info_arrays(self) -> dict[str, np.ndarray]:
        """Episode summaries, meaningful once an episode has ended."""
        e_imp = self.prm[:, P_EIMP]
        return {
            "peak_force": self.peak_force.copy(),
            "max_displacement": self.max_displacement.copy(),
            "residual_energy": self.out[:, K.O_KINETIC].copy(),
            "impact_energy": e_imp.copy(),
            "valve_travel": self.valve_travel.copy(),
        }
