"""The realism-aware reference ``oracle-realism``: the oracle under ideal, exact predictions through the
episode's valve, and a lower bound of EPPC and hpc-analog episode by episode on lab and harsh."""

from __future__ import annotations

import numpy as np
import pytest

from impact_gym.baselines.controllers import make_controller
from impact_gym.baselines.episode import make_env, run_episode
from impact_gym.baselines.oracle import _valve_mean
from impact_gym.baselines.oracle_realism import RealismOracle, valve_model
from impact_gym.baselines.suites import random_suite
from impact_gym.physics.kernel import N_OUT, O_FORCE_ABS, step_one
from impact_gym.physics.params import S_TIME


def test_equals_the_oracle_under_ideal() -> None:
    """No realism: the same commands as the oracle, so the same peak force to the bit."""
    env = make_env()
    oracle, ref = make_controller("oracle", env), make_controller("oracle-realism", env)
    assert isinstance(ref, RealismOracle) and ref.privileged
    for entry in random_suite(6, seed=123):
        a = run_episode(env, oracle, entry.scenario, seed=entry.seed)
        b = run_episode(env, ref, entry.scenario, seed=entry.seed)
        assert a.record["peak_force"] == b.record["peak_force"]
        np.testing.assert_array_equal(a.trace["valve_area"], b.trace["valve_area"])


@pytest.mark.parametrize("realism", [
    "harsh",
    {"profile": "harsh", "valve_dead_steps": 3, "p_valve_stuck": 0.0, "p_valve_reduced": 1.0,
     "fault_time_s": 0.004},
])
def test_predicts_the_realised_valve_and_leak_exactly(realism) -> None:
    """What the reference predicts for its command (pending dead-time commands, then the valve's dynamics, fault
    and minimum opening, the kernel with the leak) is what the env then does, step by step."""
    env = make_env(realism=realism)
    ref = make_controller("oracle-realism", env)
    sim = env.unwrapped.simulator
    obs, _ = env.reset(seed=7, options={"scenario": "single-nominal"})
    ref.reset()
    out = np.empty(N_OUT)
    predicted: dict[int, tuple[float, float]] = {}  # step index -> (mean opening [m^2], end-of-step force [N])
    start, checked = True, 0
    for k in range(150):
        action, _ = ref.predict(obs, episode_start=np.array([start]))
        start = False
        command = (float(action[0]) + 1.0) / 2.0 * env.unwrapped.valve_area_max
        opening, pending, params = valve_model(sim.realism.valve, 0)
        state, prm = sim.state[0].copy(), sim.prm[0].copy()
        x = opening
        for c in [*pending, command]:  # the commands that act before this one, then this one
            x, mean = _valve_mean(x, c, state[S_TIME], sim.dt, env.unwrapped.valve_area_max, params)
            step_one(state, prm, mean, sim.dt, out)
        predicted[k + pending.size] = (mean, float(out[O_FORCE_ABS]))
        obs, _, terminated, truncated, info = env.step(action)
        if k in predicted:
            assert info["valve_area"] == pytest.approx(predicted[k][0], rel=1e-12, abs=1e-18)
            assert info["force_abs"] == pytest.approx(predicted[k][1], rel=1e-9)
            checked += 1
        assert not (terminated or truncated)
    assert checked >= 140 and max(f for _, f in predicted.values()) > 500.0


@pytest.mark.parametrize("realism", ["lab", "harsh"])
def test_beats_or_matches_eppc_and_hpc_analog_per_episode(realism: str) -> None:
    """Episode by episode the reference's peak is at most EPPC's and hpc-analog's (+0.5 %), or they bottomed out."""
    env = make_env(realism=realism)
    ctrls = {n: make_controller(n, env) for n in ("oracle-realism", "eppc", "hpc-analog")}
    ratios = []
    for entry in random_suite(8, seed=9000):
        rec = {n: run_episode(env, c, entry.scenario, seed=entry.seed).record for n, c in ctrls.items()}
        ref = rec["oracle-realism"]
        for n in ("eppc", "hpc-analog"):
            ratios.append(rec[n]["peak_force"] / ref["peak_force"])
            assert rec[n]["bottomed_out"] or rec[n]["peak_force"] >= 0.995 * ref["peak_force"], (entry.name, n)
            assert ref["bottomed_out"] <= rec[n]["bottomed_out"], (entry.name, n)
    assert np.mean(ratios) > 1.0


@pytest.mark.parametrize("fault_time_s", [0.002, 0.015])
def test_stuck_valve_plan_is_played_as_rolled_out(fault_time_s: float) -> None:
    """Knowing when the valve sticks, the reference sets the opening it sticks at: its rollout's peak is the
    episode's to the bit, and it is below the plain rule's (the ideal oracle's rule in the same env) and EPPC's."""
    env = make_env(realism={"profile": "harsh", "p_valve_stuck": 1.0, "p_valve_reduced": 0.0,
                            "fault_time_s": fault_time_s})
    ref = make_controller("oracle-realism", env)
    rec = run_episode(env, ref, "single-nominal", seed=3).record
    plan, (bottomed, peak) = ref.memory(0)["plan"], ref.memory(0)["plan_score"]
    assert plan is not None and 0 <= plan[0] <= round(fault_time_s / env.unwrapped.control_period_s)
    assert rec["peak_force"] == peak and rec["bottomed_out"] == bottomed
    for other in ("oracle", "eppc"):
        o = run_episode(env, make_controller(other, env), "single-nominal", seed=3).record
        assert (rec["bottomed_out"], rec["peak_force"]) < (o["bottomed_out"], 0.99 * o["peak_force"]), other


def test_slow_valve_horizon_beats_the_one_step_rule(monkeypatch: pytest.MonkeyPatch) -> None:
    """With a lagging, rate-limited valve with dead time, the horizon chosen by rollouts starts opening before
    the switch: a lower peak than the one-step rule, played exactly as rolled out."""
    from impact_gym.baselines import oracle_realism

    env = make_env(realism={"valve_tau_s": 0.5e-3, "valve_full_stroke_time_s": 2e-3, "valve_dead_steps": 1})
    ref = RealismOracle.from_env(env)
    rec = run_episode(env, ref, "single-nominal", seed=1).record
    memory = ref.memory(0)
    assert memory["horizon"] > 1 and memory["plan"] is None
    assert (rec["bottomed_out"], rec["peak_force"]) == memory["plan_score"]
    monkeypatch.setattr(oracle_realism, "HORIZONS_STEPS", (1,))
    one_step = run_episode(env, RealismOracle.from_env(env), "single-nominal", seed=1).record
    assert rec["peak_force"] < 0.99 * one_step["peak_force"]
