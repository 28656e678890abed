"""The single Gymnasium environment ``ImpactGym/PneumaticAbsorber-v1``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .absorber_batch import AbsorberBatch
from .action import action_to_area
from .config import DEFAULT_CONTROL_PERIOD_S, DEFAULT_MAX_EPISODE_TIME_S, EnvConfig
from .env_facts import AbsorberEnvFacts
from .observation import observation_space
from .scenario import Scenario


def validate_actions(action: Any, n: int, vector: bool = False) -> np.ndarray:
    """Actions as a float64 ``(n,)`` array; a wrong shape, non-finite or outside [-1, 1] is an error (never
    clipped, never reshaped). Accepted shapes: the action space's and the one without its last axis, i.e.
    ``(n, 1)`` or ``(n,)`` for a vector env (``vector``), ``(1,)`` or ``()`` for the single env. Every row is
    checked before any sub-env advances."""
    shapes = ((n, 1), (n,)) if vector else ((1,), ())
    wanted = " or ".join(map(str, shapes))
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be numbers of shape {wanted}, got "
                         f"{type(action).__name__} {str(action)[:40]!r}") from None
    if a.shape not in shapes:
        raise ValueError(f"action must have shape {wanted}, got shape {a.shape}")
    a = a.reshape(n)
    bad = np.flatnonzero(~np.isfinite(a) | (np.abs(a) > 1.0 + 1e-6))
    if bad.size:
        where = f" for sub-env(s) {bad[:10].tolist()}" if vector else ""
        raise ValueError(f"action must be finite and in [-1, 1] (Box action space){where}, got "
                         f"{a[bad[:10]].tolist()}; no sub-env was stepped")
    return np.minimum(np.maximum(a, -1.0), 1.0)  # only float32 round-off beyond +-1 gets here


class PneumaticAbsorberEnv(AbsorberEnvFacts, gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    A double-chamber pneumatic shock absorber (cylinder, rodless piston, a controllable valve between the
    chambers) is hit by an object of unknown mass and velocity, possibly by a second object a few ms later,
    under unknown disturbance forces (Graczykowski and Faraj, Sensors 2023, 23, 9471, Fig. 1). The agent
    sets the valve opening every control period so that the whole impact energy is absorbed within the
    stroke with the lowest possible force: it tracks the actually optimal force (paper Eq. 29)
    ``F_opt = M_I v^2 / (2 (d - u)) + F_c + F_ext``. The physics is the full adiabatic two-chamber ideal-gas
    model of Eqs. (4)-(18) with flow in both directions (``impact_gym.physics``), absorber of Table 2.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, mapped linearly to the valve area ``A_v = (a + 1) / 2 * A_max`` [m^2], held
    for the control period; ``A_max`` is ``env.unwrapped.valve_area_max`` (30 mm^2 by default). Actions that
    are non-finite or outside [-1, 1] raise ``ValueError``.

    ## Observation Space

    ``Box(9,) float32`` of what sensors on a real absorber measure, on fixed scales (``observation.py``);
    ``impact_gym.decode_observation(obs)`` gives SI values back.

    | Num | Observation                          | Scale      | Min   | Max  |
    |-----|--------------------------------------|------------|-------|------|
    | 0   | displacement of object I [m]         | 0.1 m      | -10   | 10   |
    | 1   | velocity of object I [m/s]           | 10 m/s     | -10   | 10   |
    | 2   | acceleration of object I [m/s^2]     | 1000 m/s^2 | -1000 | 1000 |
    | 3   | top-chamber pressure [Pa]            | 1 MPa      | 0     | 1000 |
    | 4   | bottom-chamber pressure [Pa]         | 1 MPa      | 0     | 1000 |
    | 5   | top-chamber temperature [K]          | 300 K      | 0     | 100  |
    | 6   | bottom-chamber temperature [K]       | 300 K      | 0     | 100  |
    | 7   | valve opening applied last step [m^2]| 1e-5 m^2   | 0     | 100  |
    | 8   | time since first contact [s]         | 0.1 s      | 0     | 1000 |

    Never the masses or the disturbances: controllers must infer them.

    ## Rewards

    ``-(dt / T_ref) * mean over the step of min(((F_abs - F_opt) / F_ref)^2, 10^2)`` with ``F_ref = E_imp / d``,
    ``T_ref = d / v_I0``; at the episode end ``-5`` if bottomed out and ``-5 E_kin / E_imp`` for the kinetic energy
    left (``impact_gym.reward``). The components are in ``info`` (``reward_tracking``, ``reward_bottom_out``,
    ``reward_residual_energy``).

    ## Starting State

    Object I touches the piston at ``u = 0`` with its velocity; both chambers at 300 kPa and 293.15 K (Table 2);
    the valve closed. The scenario comes from ``reset(options={"scenario": ...})`` (a preset name of
    ``impact_gym.PRESETS`` or a dict, see ``impact_gym.scenario``), else from the ``scenario`` argument, else it is
    drawn from the ``randomization`` spec with ``np_random``.

    ## Episode End

    ``terminated`` when object I has stopped or rebounds (velocity <= 0 at the start and at the end of a step, no
    second object still to come or still pushing): the gas, or the end stop, has taken its motion, and the step
    after the stop has been played (a controller's final action, e.g. EPPC's full opening, acts in it).
    The end stop is physics: a polyurethane bumper
    whose face is at ``d_s = d - end_margin`` (92 mm, the usable stroke and Eq. 29's ``d``;
    ``impact_gym.physics.params``); its force is part of ``force_abs`` and so of the peak force. The episode has
    *bottomed out* (``info["bottomed_out"]``) if the objects reach the stop with more than 2 % of the impact
    energy. A stop compressed to 80 % of its thickness is crushed, and the top end of the cylinder (top chamber
    down to 0.25 mm, reached only by a rebound while object II is still to come or a pulling external force)
    ends the episode too, bottomed out with more than 2 % left. ``truncated`` at ``max_episode_time_s``.

    ## Info

    ``time`` [s], ``force_abs``, ``force_pneumatic``, ``force_opt``, ``force_contact``, ``force_stop`` [N],
    ``displacement`` [m],
    ``velocity`` [m/s], ``acceleration`` [m/s^2], ``pressure_top``, ``pressure_bottom`` [Pa], ``valve_area``
    [m^2], ``equivalent_mass`` [kg] (Eq. 36 on the true state, limited to +-1e6 kg), ``kinetic_energy`` [J],
    ``bottomed_out``, reward components, ``substeps``, and ``scenario`` (dict); at the episode end also
    ``peak_force`` [N], ``max_displacement`` [m], ``residual_energy`` [J], ``impact_energy`` [J] and
    ``valve_travel`` [m^2] (total variation of the opening).

    ## Arguments

    ``gym.make("ImpactGym/PneumaticAbsorber-v1", render_mode=None, absorber=None, control_period_s=1e-4,
    max_episode_time_s=0.15, randomization=None, reward=None, scenario=None, realism=None)``: ``absorber`` an
    ``AbsorberParams`` or dict, ``randomization`` a ``RandomizationSpec`` or dict, ``reward`` a ``RewardParams``
    or dict, ``scenario`` fixes the scenario of every reset. ``render_mode="rgb_array"`` draws force vs.
    optimal force, valve opening and displacement so far.

    ``realism`` (default ``None`` = ``"ideal"``, bit for bit the paper's ideal case): real sensors, valve,
    faults and leakage (``impact_gym.realism``): a profile name, a dict of ``RealismParams`` fields (optionally
    with ``"profile"`` as the base), or a ``RealismParams``. Ranges are drawn at every reset from a generator
    derived from ``np_random`` (the scenarios of a seed do not change). Only the observation is degraded;
    ``info`` keeps the true values, ``valve_area`` is the valve's actual (mean) opening over the step, and
    ``info["valve_command"]`` (present when realism is on) the commanded one.

    | profile | sensor noise std (p, u, a); bias; ADC; delay    | valve                                | leak [mm^2] |
    |---------|-------------------------------------------------|--------------------------------------|-------------|
    | ideal   | none                                            | ideal                                | 0           |
    | lab     | 1 kPa, 20 um, 2 m/s^2; yes; 16 bit; 1 period    | lag 0.15-0.25 ms                     | 0.05-0.2    |
    | harsh   | 5 kPa, 0.2 mm, 10 m/s^2; yes; 12 bit; 2 periods | lag 0.4-0.6 ms, 10-20 mm^2/ms, dead  | 0.3-1.5     |
    |         |                                                 | 0-1 period, min 0-2 %; faults: 4 %   |             |
    |         |                                                 | stuck, 4 % max opening 30-70 %       |             |

    (noise scaled by 0.5-1.5 per episode; the full table with units is in ``impact_gym.realism``).

    ## Version History

    * v1: the end stop is physics (a Hunt-Crossley bumper at ``d - end_margin``, its force in ``force_abs`` and the
      peak force; ``info["force_stop"]``); Eq. (29)'s ``d`` is its face (92 mm); the episode ends when object I
      has stopped or rebounds (the step after the stop played) instead of 0.25 mm before the stroke end, and
      ``bottomed_out`` means reaching the
      stop with more than 2 % of the impact energy. Later in v1, with the same dynamics for every accepted input:
      a validated envelope (docs/envelope.md) refuses scenarios the integrator cannot resolve (one-line errors
      naming the field; some were accepted before and gave finite garbage), and the kernel's physical guard
      refuses a step that breaks positivity or the energy balance (``PhysicsGuardError``). Later still, a numerical
      fix for scenarios outside the benchmark suites, with the results of every suite, preset, track and the demo
      unchanged to the bit: a control step that ends with the energy balance off by more than 5e-5 of the energy in
      play is integrated again with 2, 4, 8 or 16 times the sub-steps (``kernel.step_one``; such steps were
      integrated less accurately before, never in a suite), and an impact whose energy in play is below 3e-7 of the
      gas's internal energy (28 uJ for Table 2's absorber) is refused, naming the velocity (docs/envelope.md).
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        render_mode: str | None = None,
        absorber: Any = None,
        control_period_s: float = DEFAULT_CONTROL_PERIOD_S,
        max_episode_time_s: float = DEFAULT_MAX_EPISODE_TIME_S,
        randomization: Any = None,
        reward: Any = None,
        scenario: Any = None,
        realism: Any = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.config = EnvConfig.build(absorber, control_period_s, max_episode_time_s, randomization, reward, scenario,
                                      realism)
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = observation_space()
        self._sim = AbsorberBatch(1, self.config.absorber, self.config.control_period_s,
                                  self.config.max_episode_time_s, self.config.reward, realism=self.config.realism)
        self._scenario_dict: dict[str, Any] = {}
        self._history: list[tuple[float, ...]] = []
        self._done = True

    @property
    def scenario(self) -> Scenario | None:
        """The current episode's scenario (privileged: for the oracle and the harness, not for controllers)."""
        return self._sim.scenarios[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        scenario = self._pick_scenario(options)
        self._sim.begin_episode(0, scenario, self.np_random)
        self._scenario_dict = scenario.to_dict()
        self._done = False
        info = self._sim.info_row(0)
        info["scenario"] = dict(self._scenario_dict)
        self._history = []
        if self.render_mode is not None:
            self._record(info)
        return self._sim.obs[0].copy(), info

    def _pick_scenario(self, options: dict[str, Any] | None) -> Scenario:
        if options:
            unknown = sorted(set(options) - {"scenario"})
            if unknown:
                raise ValueError(f"reset options: unknown key(s) {unknown}; accepted keys are ['scenario']")
            if options.get("scenario") is not None:
                return self.config.check_scenario(options["scenario"])
        if self.config.scenario is not None:
            return self.config.scenario
        return self.config.randomization.sample(self.np_random, self.config.absorber.stroke_m,
                                               self.config.max_episode_time_s)

    def step(self, action: np.ndarray):
        if self._done:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        a = validate_actions(action, 1)
        sim = self._sim
        sim.step(action_to_area(a, self.valve_area_max))
        terminated, truncated = bool(sim.flags[0, 0]), bool(sim.flags[0, 1])
        info = sim.info_row(0)
        info["scenario"] = dict(self._scenario_dict)
        if terminated or truncated:
            info.update(sim.final_info_row(0))
            self._done = True
        if self.render_mode is not None:
            self._record(info)
        return sim.obs[0].copy(), float(sim.reward[0]), terminated, truncated, info

    def _record(self, info: dict[str, Any]) -> None:
        self._history.append(
            (info["time"], info["force_abs"], info["force_opt"], info["valve_area"], info["displacement"])
        )

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .rendering import render_history

        return render_history(np.array(self._history), self.config.absorber)
