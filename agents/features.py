"""Observation preprocessing of the agents: derived features computed from the observation alone.

The agent sees exactly what the scripted controllers see (the 9 sensor channels). An MLP finds products and
quotients of inputs hard to learn, so the preprocessing appends what a control engineer computes from the
same measurements (no privileged information):

| feature                    | definition (SI from ``decode_observation``)                     | scale    |
|----------------------------|------------------------------------------------------------------|----------|
| pneumatic force            | F_p = A (p_bottom - p_top)                                       | 1 kN     |
| equivalent mass            | M_eq = -F_p / a (Eq. 36), 0 where a >= 0, limited to [0, 50 kg]  | 10 kg    |
| optimal deceleration       | v+^2 / (2 max(d - u, 1 mm))                                      | 1e3 m/s^2|
| estimated target force     | M_eq v+^2 / (2 (d - u)) (Eq. 37)                                 | 1 kN     |
| relative force error       | (F_p - target) / max(target, 100 N), limited to [-10, 10]        | 1        |

The ``model`` feature set (``feature_set="model"``) appends one more, from the gas model of Eqs. (8)-(11)
with the upstream chamber's enthalpy carried by the flow (the kernel's model, nominal absorber):

| feature                    | definition                                                       | scale    |
|----------------------------|------------------------------------------------------------------|----------|
| hold action                | the action of the valve area with dF_p/dt = 0 (below)            | [-1, 1]  |

With ``V1 = V1_0 + A u``, ``V2 = V2_0 - A u`` and the flow ``Q`` from the bottom chamber, ``dp2/dt = dp1/dt``
gives ``Q = A v (p2 / V2 + p1 / V1) / (R T2 (1 / V1 + 1 / V2))``, and the area is ``Q`` over the flow through a
unit area (``flow.mass_flow``). It is the opening that holds the force where it is (the ideal valve: a
realism profile's parasitic leak is not subtracted); ``A_max`` at equal pressures (no flow can hold the force,
e.g. at first contact), 0 while the piston does not move into the absorber or the top chamber is upstream,
limited to [0, A_max], and given as the action that
applies it, ``2 A / A_max - 1`` (bounded, so the observation normalisation is not dominated by the near-infinite
openings of equal pressures). It is what EPPC's predictive model computes at ``beta = 0``
(``impact_gym.baselines.eppc``),
a sensor-only quantity that an MLP cannot easily form.

The ``eppc`` feature set (``feature_set="eppc"``) appends, after the model set's, EPPC's own decision on the
same observation, as an action in [-1, 1] (``impact_gym.baselines.eppc.EPPC`` with its defaults, the nominal absorber
and
the agent's control period): the prior controller's answer, for an agent that corrects it
(``impact_gym.agents.actions``, ``valve_action = "eppc-residual"``) or learns when to follow it.
The ``eppc-robust`` set is the model set plus the command of the robust prior ``eppc-robust`` (a stateful
controller on the state estimator, so computed once per step by its valve map, ``impact_gym.agents.robust_prior``,
and handed over as a 10th observation column).

One function, ``absorber_features``, serves training (``AbsorberFeatures`` for single envs and rl-zoo3's
``env_wrapper``, ``VecAbsorberFeatures`` for the native vector env) and evaluation (``impact_gym.agents.policy``).
"""

from __future__ import annotations

from functools import lru_cache

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit
from stable_baselines3.common.vec_env import VecEnvWrapper

from impact_gym.action import fraction_to_action
from impact_gym.config import DEFAULT_CONTROL_PERIOD_S
from impact_gym.observation import N_OBS, observation_to_si
from impact_gym.physics.flow import mass_flow
from impact_gym.physics.gas import VOLUME_FLOOR_M3, chamber_volumes
from impact_gym.physics.params import (
    G_AREA,
    G_CD,
    G_KAPPA,
    G_R,
    G_RLAM,
    G_V1_0,
    G_V2_0,
    N_GAS,
    AbsorberParams,
    gas_model_constants,
)

#: Feature sets and how many features each appends to the 9 sensor channels.
FEATURE_SETS: dict[str, int] = {"basic": 5, "model": 6, "eppc": 7, "eppc-robust": 7}
N_FEATURES = FEATURE_SETS["basic"]
MASS_LIMIT_KG = 50.0


def check_feature_set(feature_set: str) -> str:
    if feature_set not in FEATURE_SETS:
        raise ValueError(f"feature_set must be one of {sorted(FEATURE_SETS)}, got {feature_set!r}")
    return feature_set


def feature_width(feature_set: str | None) -> int:
    """Width of one preprocessed observation: the 9 channels plus the set's features (``None``: raw)."""
    return N_OBS + (0 if feature_set is None else FEATURE_SETS[check_feature_set(feature_set)])


@njit(cache=True)
def _hold_area(u: np.ndarray, v: np.ndarray, p1: np.ndarray, p2: np.ndarray, t1: np.ndarray, t2: np.ndarray,
               c: np.ndarray) -> np.ndarray:
    """Valve area [m^2] with dF_p/dt = 0 (module docstring), elementwise; ``c`` from ``_model_constants``."""
    area, v1_0, v2_0, kappa, gas_r = c[G_AREA], c[G_V1_0], c[G_V2_0], c[G_KAPPA], c[G_R]
    cd, r_lam, limit = c[G_CD], c[G_RLAM], c[N_GAS]
    out = np.zeros(u.shape[0])
    for i in range(u.shape[0]):
        if not (v[i] > 0.0 and p2[i] >= p1[i] and p1[i] > 0.0 and t1[i] > 0.0 and t2[i] > 0.0):
            continue
        vol1, vol2 = chamber_volumes(u[i], area, v1_0, v2_0, VOLUME_FLOOR_M3, VOLUME_FLOOR_M3)
        q = area * v[i] * (p2[i] / vol2 + p1[i] / vol1) / (gas_r * t2[i] * (1.0 / vol1 + 1.0 / vol2))
        q_unit, _ = mass_flow(1.0, p1[i], t1[i], p2[i], t2[i], kappa, gas_r, cd, r_lam)
        out[i] = limit if q >= limit * q_unit else q / q_unit
    return out


def _model_constants(absorber: AbsorberParams) -> np.ndarray:
    """The nominal gas model's constants (``params.gas_model_constants``, layout ``G_*``), then ``A_max`` [m^2]."""
    return np.append(gas_model_constants(absorber), absorber.valve_area_max_m2)


@njit(cache=True)
def _chamber_volumes(u: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    vol1, vol2 = np.empty(u.shape[0]), np.empty(u.shape[0])
    for i in range(u.shape[0]):
        vol1[i], vol2[i] = chamber_volumes(u[i], c[G_AREA], c[G_V1_0], c[G_V2_0], VOLUME_FLOOR_M3, VOLUME_FLOOR_M3)
    return vol1, vol2


def chamber_volumes_at(u: np.ndarray, absorber: AbsorberParams) -> tuple[np.ndarray, np.ndarray]:
    """The chambers' volumes [m^3] ``(n,)`` at measured displacements ``u`` [m] ``(n,)`` (nominal absorber, the
    kernel's ``gas.chamber_volumes``)."""
    return _chamber_volumes(np.ascontiguousarray(u, dtype=np.float64), _model_constants(absorber))


def hold_area(si: np.ndarray, absorber: AbsorberParams) -> np.ndarray:
    """The hold opening [m^2] of SI observations ``(..., 9)`` (``OBS_SCALES`` applied), in [0, A_max]."""
    flat = np.ascontiguousarray(si, dtype=np.float64).reshape(-1, N_OBS)
    cols = [np.ascontiguousarray(flat[:, j]) for j in (0, 1, 3, 4, 5, 6)]
    return _hold_area(*cols, _model_constants(absorber)).reshape(si.shape[:-1])


@lru_cache(maxsize=16)
def _eppc(absorber: AbsorberParams, control_period_s: float):
    # The agents sit beside the controllers (README layout): EPPC is the agents' prior model here, imported on
    # first use so the other feature sets do not load it.
    from impact_gym.baselines.eppc import EPPC

    return EPPC(absorber.valve_area_max_m2, control_period_s, absorber)


#: The last ``eppc_opening`` call's key and result. Each step of a residual agent asks twice for the same
#: observations (the ``eppc`` feature, then the ``eppc-residual`` map, in training and at evaluation); EPPC is
#: the costly part of both (about 7 us per row), so the second call reuses the first's exact float64 result.
_last_opening: list = [None, None]


def eppc_opening(raw_obs: np.ndarray, absorber: AbsorberParams,
                 control_period_s: float = DEFAULT_CONTROL_PERIOD_S) -> np.ndarray:
    """EPPC's opening as a fraction of ``A_max`` ``(n,)`` for raw observations ``(n, 9)`` (the residual's base)."""
    si = observation_to_si(np.asarray(raw_obs).reshape(-1, N_OBS))
    key = (absorber, float(control_period_s), si.tobytes())
    if _last_opening[0] != key:
        opening = _eppc(absorber, float(control_period_s)).areas(si) / absorber.valve_area_max_m2
        _last_opening[:] = [key, np.clip(opening, 0.0, 1.0)]
    return _last_opening[1].copy()


def absorber_features(obs: np.ndarray, absorber: AbsorberParams | None = None,
                      feature_set: str = "basic", control_period_s: float = DEFAULT_CONTROL_PERIOD_S) -> np.ndarray:
    """Observations ``(..., 9)`` to ``(..., 9 + n)`` float32: the raw channels then the set's derived features.

    The ``eppc-robust`` set takes ``(..., 10)``: the 9 channels and the prior's command as an action
    (``impact_gym.agents.robust_prior``), which becomes its last feature."""
    check_feature_set(feature_set)
    absorber = absorber or AbsorberParams()
    raw = np.asarray(obs, dtype=np.float32)
    prior = None
    if feature_set == "eppc-robust":
        if raw.shape[-1] != N_OBS + 1:
            raise ValueError(f"feature_set 'eppc-robust' needs the 9 channels and the prior's command "
                             f"(valve_action 'eppc-robust-residual'), got {raw.shape[-1]} columns")
        raw, prior = raw[..., :N_OBS], raw[..., N_OBS]
    si = observation_to_si(raw)
    u, v, acc = si[..., 0], si[..., 1], si[..., 2]
    f_p = absorber.piston_area_m2 * (si[..., 4] - si[..., 3])
    with np.errstate(divide="ignore", invalid="ignore"):
        m_eq = np.where(acc < -1e-6, -f_p / np.where(acc < -1e-6, acc, -1.0), 0.0)
    m_eq = np.clip(m_eq, 0.0, MASS_LIMIT_KG)
    vp = np.maximum(v, 0.0)
    decel_opt = vp * vp / (2.0 * np.maximum(absorber.stroke_m - u, 1e-3))
    target = m_eq * decel_opt
    rel_err = np.clip((f_p - target) / np.maximum(target, 100.0), -10.0, 10.0)
    columns = [f_p / 1e3, m_eq / 10.0, decel_opt / 1e3, target / 1e3, rel_err]
    if feature_set in ("model", "eppc", "eppc-robust"):
        columns.append(fraction_to_action(hold_area(si, absorber) / absorber.valve_area_max_m2))
    if feature_set == "eppc":
        columns.append(2.0 * eppc_opening(raw, absorber, control_period_s).reshape(u.shape) - 1.0)
    if prior is not None:
        columns.append(prior)
    extra = np.stack(columns, axis=-1)
    return np.concatenate([raw, extra.astype(np.float32)], axis=-1)


def _feature_space(feature_set: str) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(feature_width(feature_set),), dtype=np.float32)


class AbsorberFeatures(gym.ObservationWrapper):
    """Single-env wrapper appending ``absorber_features`` (usable as rl-zoo3's ``env_wrapper``, with
    ``{impact_gym.agents.features.AbsorberFeatures: {feature_set: model}}`` for the model set)."""

    def __init__(self, env: gym.Env, feature_set: str = "basic") -> None:
        super().__init__(env)
        self.feature_set = check_feature_set(feature_set)
        self.observation_space = _feature_space(feature_set)
        self._absorber = env.unwrapped.absorber
        self._control_period_s = env.unwrapped.config.control_period_s

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return absorber_features(observation, self._absorber, self.feature_set, self._control_period_s)


class VecAbsorberFeatures(VecEnvWrapper):
    """SB3 vec-env wrapper appending ``absorber_features`` to every observation (terminal ones included)."""

    def __init__(self, venv, absorber: AbsorberParams | None = None, feature_set: str = "basic",
                 control_period_s: float = DEFAULT_CONTROL_PERIOD_S) -> None:
        self.feature_set = check_feature_set(feature_set)
        super().__init__(venv, observation_space=_feature_space(feature_set))
        self._absorber = absorber or AbsorberParams()
        self._control_period_s = float(control_period_s)

    def _features(self, obs: np.ndarray) -> np.ndarray:
        return absorber_features(obs, self._absorber, self.feature_set, self._control_period_s)

    def reset(self) -> np.ndarray:
        return self._features(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self._features(info["terminal_observation"])
        return self._features(obs), rewards, dones, infos
