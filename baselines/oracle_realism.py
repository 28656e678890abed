"""The realism-aware privileged reference ``oracle-realism``: the oracle's rule through the episode's own valve.

Under a realism profile the ideal oracle (``baselines.oracle``) is the realisable optimum of a *different*
absorber: an ideal valve, no leak. The ratio against it mixes what the sensors and the valve cost with what the
controller loses. ``RealismOracle`` is the reference of the realism tracks: on the same realism draw it

- reads the true state (``env.unwrapped.simulator``: no sensors, so no noise, bias, delay or filter);
- knows the leak (the kernel's ``P_LEAK_AREA`` is in the parameter row it predicts with, as for the oracle);
- knows the episode's valve (``simulator.realism.valve``: lag, rate limit, dead time, minimum opening, the
  fault, its time and reduced maximum) and its current opening and queue of issued commands;
- suffers them like any controller: it only issues commands, which the env passes through the same valve.

Rule (``oracle.planned_area``): the oracle's closed-then-hold rule on the predicted end-of-step force, with the
prediction played through the valve: first the commands already issued that act before this one (dead time),
then the valve's dynamics from its current opening towards the candidate command (``valve_advance``: lag,
rate limit, minimum opening, fault) and the kernel at the mean opening it gives. It picks the command whose
step meets the target force, the closed valve while even that overshoots, the full command when even that
undershoots. A valve with dynamics (lag, rate limit, dead time) cannot follow a one-step rule: it opens too
late at the switch and the force overshoots. So the rule holds the candidate command for ``horizon`` steps in
the prediction, and the horizon (1, 2, 3, 5 or 8 steps, ``HORIZONS_STEPS``) is chosen at the episode's first
decision by rollouts (below): the one with the lowest peak.

A *stuck* valve (it freezes at its opening from the fault time on) is the one fault a step-by-step rule cannot
plan for: the opening it happens to hold at the fault time is the passive orifice for the rest of the stroke.
Knowing the fault time, the reference plans it at the episode's first decision by rollouts on a shadow copy of
its absorber (the env's own ``AbsorberBatch.step``: valve, kernel, leak, episode end and bottom-out rule; the
horizon is chosen the same way): the plain rule, and the rule until ``lead`` steps before the fault followed
by a constant command ``A`` (the valve then freezes wherever its dynamics have brought it), over a grid of
leads and openings with a local refinement; it plays the plan with the fewest bottom-outs, then the lowest
peak force. The plan is played exactly as rolled out (deterministic model), so the reference is never worse
than its plain rule. The rollouts see the whole episode, object II included: only the choice of the stuck
opening uses that.

Under the ideal profile (no realism batch) it is the oracle exactly (the same function on the ideal valve);
the harness then reuses the oracle's run. Its peak is computed once per scenario and realism draw (the env
seed). Limits: like the oracle it is not clairvoyant about object II (a controller can come in a few per cent
under it on a double impact); its rule is a one-parameter family (the horizon), not an optimal control of the
whole stroke, so a cleverer controller can beat it by a little on a slow valve. Cost: about 0.3-1 s of
rollouts per episode with valve dynamics or a stuck valve, none otherwise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from impact_gym.absorber_batch import AbsorberBatch
from impact_gym.action import action_to_area
from impact_gym.valve import FAULT_STUCK

from .oracle import (
    IDEAL_VALVE,
    NO_PENDING,
    V_AREA_MIN,
    V_FAULT_FRAC,
    V_FAULT_KIND,
    V_FAULT_TIME,
    V_RATE,
    V_TAU,
    Oracle,
    planned_area,
)


def valve_model(valve: Any, i: int) -> tuple[float, np.ndarray, np.ndarray]:
    """``(opening [m^2], pending commands [m^2], V_* parameters)`` of valve ``i`` of a ``ValveBatch`` now.

    ``pending``: the commands issued that still act before the next one, oldest first (its dead time).
    """
    params = IDEAL_VALVE.copy()
    params[V_TAU] = valve.tau[i]
    params[V_RATE] = valve.rate[i]
    params[V_AREA_MIN] = valve.area_min[i]
    params[V_FAULT_KIND] = float(valve.fault_kind[i])
    params[V_FAULT_TIME] = valve.fault_time[i]
    params[V_FAULT_FRAC] = valve.fault_frac[i]
    dead = int(valve.dead[i])
    if dead == 0:
        return float(valve.opening[i]), NO_PENDING, params
    length = valve.queue.shape[1]
    head = int(valve.head[i])
    pending = np.array([valve.queue[i, (head - dead + j) % length] for j in range(dead)])
    return float(valve.opening[i]), pending, params


#: Prediction horizons [control steps] tried for a valve with dynamics (lag, rate limit, dead time).
HORIZONS_STEPS: tuple[int, ...] = (1, 2, 3, 5, 8)
#: Steps before the fault at which a stuck-valve plan leaves the rule for its constant command.
STUCK_LEADS_STEPS: tuple[int, ...] = (0, 5, 15, 40)
STUCK_GRID = 13  # constant commands on [0, A_max] per lead, then ``STUCK_REFINE`` halvings around the best
STUCK_REFINE = 5


def _array_attrs(obj: Any) -> dict[str, np.ndarray]:
    return {k: v for k, v in vars(obj).items() if isinstance(v, np.ndarray)}


class _Shadow:
    """A one-row copy of a batch's absorber ``i`` (valve and sensors included) to play plans on."""

    def __init__(self, sim: AbsorberBatch) -> None:
        self.batch = AbsorberBatch(1, sim.absorber, sim.dt, sim.max_time, sim.reward_params,
                                   realism=sim.realism.params)
        self._parts = (self.batch, self.batch.realism.valve, self.batch.realism.sensors)

    def begin_episode(self, sim: AbsorberBatch, i: int) -> None:
        """Copy row ``i`` of every per-env array of ``sim`` (and of its valve and sensors) into the shadow."""
        for src, dst in zip((sim, sim.realism.valve, sim.realism.sensors), self._parts, strict=True):
            for name, arr in _array_attrs(src).items():
                mine = getattr(dst, name)
                if arr.ndim and arr.shape[0] == src.n and mine.shape[:1] == (1,) and mine.shape[1:] == arr.shape[1:]:
                    mine[0] = arr[i]
        self.batch.scenarios[0] = sim.scenarios[i]

    def save(self) -> list[dict[str, np.ndarray]]:
        return [{k: v.copy() for k, v in _array_attrs(part).items()} for part in self._parts]

    def restore(self, snapshot: list[dict[str, np.ndarray]]) -> None:
        for part, arrays in zip(self._parts, snapshot, strict=True):
            for k, v in arrays.items():
                getattr(part, k)[...] = v

    def step(self, area_m2: float) -> bool:
        """One control step at the commanded area; True once the episode has ended."""
        self.batch.step(np.array([area_m2]))
        return bool(self.batch.flags[0, 0] or self.batch.flags[0, 1])

    def score(self) -> tuple[bool, float]:
        """(bottomed out, peak force [N]) of the episode so far: the plans' order."""
        return bool(self.batch.flags[0, 2]), float(self.batch.peak_force[0])


class RealismOracle(Oracle):
    """The oracle's rule planned through the episode's realised valve and leak (module docstring).

    ``memory["horizon"]``: the prediction horizon [steps] of the rule this episode (1 without valve dynamics);
    ``memory["plan"]``: ``None`` (the rule throughout) or ``(switch_step, command_m2)`` for a stuck valve;
    ``memory["plan_score"]``: the rollouts' (bottomed out, peak force [N]) of what is played (None: no rollouts).
    """

    name = "oracle-realism"
    privileged = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._shadow: _Shadow | None = None
        self._horizon = 1

    def _plan(self, sim: Any, state: np.ndarray, prm: np.ndarray) -> tuple[float, int, bool]:
        return self._rule(sim, self.env_index, state, prm, self._horizon)

    def _rule(self, sim: Any, i: int, state: np.ndarray, prm: np.ndarray, horizon: int) -> tuple[float, int, bool]:
        realism = getattr(sim, "realism", None)
        if realism is None:  # the ideal path: the oracle itself
            return super()._plan(sim, state, prm)
        opening, pending, params = valve_model(realism.valve, i)
        return planned_area(state, prm, sim.dt, self.valve_area_max_m2, self.area_tolerance_m2, self.count_separated,
                            opening, pending, params, horizon)

    def _applied(self, command_m2: float) -> float:
        """The area the env makes of a command: through the float32 action, as ``predict`` sends it."""
        action = np.float32(self.area_to_action(command_m2))
        return action_to_area(float(action), self.valve_area_max_m2)

    def _rule_step(self, shadow: _Shadow, horizon: int) -> bool:
        b = shadow.batch
        area, _, _ = self._rule(b, 0, np.ascontiguousarray(b.state[0]), np.ascontiguousarray(b.prm[0]), horizon)
        return shadow.step(self._applied(area))

    def _best_horizon(self, shadow: _Shadow, start: Any) -> tuple[int, tuple[bool, float]]:
        """The rule's horizon with the best rollout (fewest bottom-outs, then lowest peak) and its score."""
        best: tuple[tuple[bool, float], int] | None = None
        for horizon in HORIZONS_STEPS:
            shadow.restore(start)
            while not self._rule_step(shadow, horizon):
                if best is not None and not best[0][0] and shadow.batch.peak_force[0] > best[0][1]:
                    break  # already worse than the best
            if best is None or shadow.score() < best[0]:
                best = (shadow.score(), horizon)
        assert best is not None
        return best[1], best[0]

    def _stuck_plan(self, shadow: _Shadow, start: Any, sim: Any, horizon: int,
                    rule_score: tuple[bool, float]) -> tuple[tuple[int, float] | None, tuple[bool, float]]:
        """The best stuck-valve plan by rollouts from the first state (None: the rule is best) and its
        predicted (bottomed out, peak force [N])."""
        fault_step = math.ceil(float(sim.realism.valve.fault_time[self.env_index]) / sim.dt - 1e-9)
        forks: dict[int, Any] = {}
        switches = {max(fault_step - lead, 0) for lead in STUCK_LEADS_STEPS}
        shadow.restore(start)
        step, done = 0, False
        while not done and step <= max(switches):
            if step in switches:
                forks[step] = shadow.save()
            done = self._rule_step(shadow, horizon)
            step += 1
        best: tuple[tuple[bool, float], tuple[int, float] | None] = (rule_score, None)
        if done and step <= fault_step:  # the episode ends before the valve sticks
            return best[1], best[0]

        def rollout(switch: int, command: float) -> tuple[bool, float]:
            """The plan's score, or once its peak passes the best plan's (which did not bottom out) a score
            that is already worse than that."""
            shadow.restore(forks[switch])
            applied = self._applied(command)
            bound = math.inf if best[0][0] else best[0][1]
            while not shadow.step(applied):
                if shadow.batch.peak_force[0] > bound:
                    break
            return shadow.score()

        a_max = self.valve_area_max_m2
        grid = [a_max * k / (STUCK_GRID - 1) for k in range(STUCK_GRID)]
        for switch in sorted(forks):
            scores = [rollout(switch, a) for a in grid]
            k = min(range(STUCK_GRID), key=lambda j: scores[j])
            cand = [(scores[k], grid[k])]
            width = a_max / (STUCK_GRID - 1)
            for _ in range(STUCK_REFINE):  # halve the bracket around the best opening
                width *= 0.5
                centre = cand[0][1]
                for m in (centre - width, centre + width):
                    if 0.0 <= m <= a_max:
                        cand.append((rollout(switch, m), m))
                cand.sort(key=lambda c: c[0])
            if cand[0][0] < best[0]:
                best = (cand[0][0], (switch, cand[0][1]))
        return best[1], best[0]

    def _episode_plan(self, sim: Any, memory: dict[str, Any]) -> None:
        """At the first decision: the horizon (a valve with dynamics) and the stuck-valve plan, by rollouts."""
        memory["horizon"], memory["plan"], memory["plan_score"] = 1, None, None
        realism = getattr(sim, "realism", None)
        if realism is None:
            return
        valve, i = realism.valve, self.env_index
        slow = valve.tau[i] > 0.0 or valve.rate[i] > 0.0 or valve.dead[i] > 0
        stuck = int(valve.fault_kind[i]) == FAULT_STUCK
        if not (slow or stuck):
            return
        if self._shadow is None:
            self._shadow = _Shadow(sim)
        shadow = self._shadow
        shadow.begin_episode(sim, i)
        start = shadow.save()
        if slow:
            memory["horizon"], memory["plan_score"] = self._best_horizon(shadow, start)
        else:
            shadow.restore(start)
            while not self._rule_step(shadow, 1):
                pass
            memory["plan_score"] = shadow.score()
        if stuck:
            memory["plan"], memory["plan_score"] = self._stuck_plan(shadow, start, sim, memory["horizon"],
                                                                    memory["plan_score"])

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Opening [m^2]: the planned constant command of a stuck-valve plan after its switch, else the rule."""
        sim = self._base_env.simulator
        if "plan" not in memory:
            self._episode_plan(sim, memory)
            memory["step"] = 0
        self._horizon = memory["horizon"]
        plan, step = memory["plan"], memory["step"]
        memory["step"] = step + 1
        area = super().decide(measurement, memory)
        if plan is not None and step >= plan[0]:
            memory["phase"] = "stuck-plan"
            return plan[1]
        return area
