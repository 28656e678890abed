"""The scripted baselines and the controller registry on the paper presets.

Reference numbers: ``shared/reference/facts.md`` (nominal case 5 kg at 5 m/s over the whole 94 mm: realisable
optimum 809-810 N with the switch at about 40.5 mm and at most about 13.4 mm^2 of opening; best fixed orifice
about 7.3 mm^2 and 1740-1770 N, 2.15 times the optimum). Since v1 the objects must stop at the end stop's face,
92 mm (``AbsorberParams.stop_position_m``): the optimum is 840.4 N with the switch at 41.9 mm.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import impact_gym
from impact_gym import PRESETS
from impact_gym.baselines.controllers import make_controller, scripted_controllers
from impact_gym.baselines.episode import run_episode
from impact_gym.baselines.evaluate import evaluate
from impact_gym.baselines.hpc import HPC, HPCAnalog
from impact_gym.baselines.oracle import Oracle
from impact_gym.baselines.passive import DEFAULT_PASSIVE_AREA_M2, Passive
from impact_gym.baselines.passive_tuning import tuned_passive_result
from impact_gym.baselines.suites import paper_suite

STROKE_END_M = impact_gym.AbsorberParams().stop_position_m  # the end stop's face, 92 mm
OPTIMUM_N = 840.4  # the oracle's peak on single-nominal over the 92 mm (809.5 N over 94 mm, facts.md)


@pytest.fixture(scope="module")
def env() -> gym.Env:
    return gym.make(impact_gym.ENV_ID)


_areas: list[tuple[float, float, float]] = []  # (displacement [m], opening [m^2], force [N]) of the last _play


def _play(env: gym.Env, controller, scenario: str) -> tuple[dict, list[dict]]:
    controller.reset()
    obs, info = env.reset(seed=0, options={"scenario": scenario})
    memories = []
    _areas.clear()
    while True:
        action, _ = controller.predict(obs)
        memories.append(dict(getattr(controller, "_memory", {}).get(0, {})))
        u = info["displacement"]
        obs, _, terminated, truncated, info = env.step(action)
        _areas.append((u, info["valve_area"], info["force_abs"]))
        if terminated or truncated:
            info["terminated"] = terminated
            return info, memories


def test_oracle_nominal_is_the_realisable_optimum(env: gym.Env) -> None:
    info, mem = _play(env, Oracle.from_env(env), "single-nominal")
    assert abs(info["peak_force"] - OPTIMUM_N) / OPTIMUM_N < 0.001
    assert abs(info["peak_force"] - 809.5 * 0.094 / STROKE_END_M) / 809.5 < 0.04  # facts.md's, scaled by d
    assert info["terminated"] and not info["bottomed_out"]
    assert STROKE_END_M - 1e-6 <= info["max_displacement"] < STROKE_END_M + 0.02e-3  # stops at the stop's face
    assert info["residual_energy"] < 0.01 * info["impact_energy"]
    phases = [m["phase"] for m in mem]
    k = phases.index("hold")
    assert all(p == "build" for p in phases[:k]) and "build" not in phases[k:]
    assert not any(m["saturated"] for m in mem)
    # facts.md: at most about 13.4 mm^2 while the force is held (the last steps before the stop open wider)
    held = [a for a, m in zip(_areas, mem, strict=True) if m["phase"] == "hold" and a[0] < STROKE_END_M - 1e-3]
    assert 12.5e-6 < max(a[1] for a in held) < 14.0e-6


def test_oracle_switch_point_nominal(env: gym.Env) -> None:
    oracle = Oracle.from_env(env)
    oracle.reset()
    obs, info = env.reset(seed=0, options={"scenario": "single-nominal"})
    while True:
        action, _ = oracle.predict(obs)
        if oracle._memory[0]["phase"] == "hold":
            assert abs(info["displacement"] - 0.0405) < 2.0e-3  # facts.md: about 40.5 mm (41.9 over 92 mm)
            assert abs(info["force_abs"] - OPTIMUM_N) < 10.0
            break
        obs, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)


@pytest.mark.parametrize("scenario", list(PRESETS))
def test_oracle_stops_every_preset_without_bottoming_out(env: gym.Env, scenario: str) -> None:
    info, mem = _play(env, Oracle.from_env(env), scenario)
    assert info["terminated"] and not info["bottomed_out"]
    assert not any(m.get("saturated") for m in mem)
    assert max(m["peak_area"] for m in mem) < env.unwrapped.valve_area_max


def test_oracle_needs_its_env() -> None:
    with pytest.raises(ValueError, match="from_env"):
        Oracle(30e-6, 1e-4)


def test_oracle_ratio_to_itself_is_one() -> None:
    suite = [e for e in paper_suite() if e.name in ("single-nominal", "double-10.4ms")]
    run = evaluate(["oracle"], suite, progress=False, keep_traces=False)
    assert [r["peak_force_ratio"] for r in run.records] == [1.0, 1.0]


def test_passive_tuned_matches_facts() -> None:
    area, peak, n_eval = tuned_passive_result()
    assert 7.0e-6 <= area <= 7.5e-6  # facts.md: about 7.3 mm^2
    assert 1720.0 <= peak <= 1775.0  # facts.md: about 1740-1770 N
    assert abs(peak / 809.5 - 2.15) < 0.05  # facts.md's ratio, against its 94 mm optimum
    assert n_eval <= 40
    assert tuned_passive_result() == (area, peak, n_eval)  # cached


def test_passive_tuned_controller_stops_nominal(env: gym.Env) -> None:
    ctrl = make_controller("passive-tuned", env)
    area, peak, _ = tuned_passive_result()
    assert ctrl.area_m2 == pytest.approx(area)
    info, _ = _play(env, ctrl, "single-nominal")
    assert not info["bottomed_out"]
    assert info["residual_energy"] <= 1e-4 * info["impact_energy"]
    assert info["peak_force"] == pytest.approx(peak, rel=1e-9)


def test_passive_default_and_validation(env: gym.Env) -> None:
    assert Passive.from_env(env).area_m2 == DEFAULT_PASSIVE_AREA_M2
    assert Passive.from_env(env, area_m2=5e-6).decide({}, {}) == 5e-6
    with pytest.raises(ValueError, match="largest opening"):
        Passive.from_env(env, area_m2=1.0)
    with pytest.raises(ValueError, match="area_m2"):
        Passive.from_env(env, area_m2=-1e-6)


@pytest.mark.parametrize("cls", [HPC, HPCAnalog])
@pytest.mark.parametrize("scenario", list(PRESETS))
def test_hpc_stops_within_the_stroke(env: gym.Env, cls: type, scenario: str) -> None:
    info, mem = _play(env, cls.from_env(env), scenario)
    assert info["terminated"] and not info["bottomed_out"]
    assert info["max_displacement"] < STROKE_END_M + 0.2e-3  # at most touching the end stop, without bottoming out
    assert mem[0]["phase"] == "build"  # closed at first contact
    assert "track" in {m["phase"] for m in mem}


def test_hpc_identifies_the_mass_and_tracks(env: gym.Env) -> None:
    info, mem = _play(env, HPCAnalog.from_env(env), "single-nominal")
    masses = [m["equivalent_mass"] for m in mem if math.isfinite(m.get("equivalent_mass", math.nan))]
    assert np.median(masses) == pytest.approx(5.0, rel=0.01)  # no disturbance: M_eq = M (Eq. 36)
    # It tracks within 2 % while the force is held; HPC has no final opening, so it reaches the stop at 0.14 m/s
    # and the stop's spike (1359 N measured) is its peak.
    held = max(f for u, _, f in _areas if u < STROKE_END_M - 1e-3)
    assert held < 1.02 * OPTIMUM_N
    assert info["peak_force"] > 1.3 * OPTIMUM_N
    info_d, _ = _play(env, HPC.from_env(env), "single-nominal")
    assert info_d["peak_force"] < 3.0 * OPTIMUM_N  # on/off is coarser and touches the stop (2213 N), but bounded


def test_hpc_validation(env: gym.Env) -> None:
    with pytest.raises(ValueError, match="hysteresis"):
        HPC.from_env(env, hysteresis=1.5)
    with pytest.raises(ValueError, match="gain"):
        HPCAnalog.from_env(env, gain=-1.0)


@pytest.mark.parametrize("name", ["eppc", "eppc-optimal"])
def test_eppc_through_the_registry(env: gym.Env, name: str) -> None:
    ctrl = make_controller(name, env)
    assert ctrl.name == name
    info, mem = _play(env, ctrl, "single-nominal")
    assert not info["bottomed_out"]
    assert info["peak_force"] < 1.03 * OPTIMUM_N
    assert any(math.isfinite(m.get("equivalent_mass", math.nan)) for m in mem)


def test_registry_builds_every_scripted_controller(env: gym.Env) -> None:
    for name in scripted_controllers():
        ctrl = make_controller(name, env)
        assert ctrl.name == name
        assert ctrl.privileged == name.startswith("oracle")


def test_registry_errors(env: gym.Env, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown controller 'nope'.*eppc"):
        make_controller("nope", env)
    with pytest.raises(ValueError, match="no SB3 model file"):
        make_controller(str(tmp_path / "missing.zip"), env)
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a loadable SB3 model"):
        make_controller(str(bad), env)


def test_shipped_ppo_agent_stops_the_paper_single_impacts(env: gym.Env) -> None:
    """The pure PPO agent in agents/pretrained_ppo (trained on -v1) loads by name and stops the paper's single impacts
    within the stroke, short of the end stop, with a peak force between the realisable optimum and 1.4x it
    (measured 1.11, 1.17, 1.34; docs/agents.md)."""
    from impact_gym.baselines.episode import run_episode
    from impact_gym.baselines.oracle_reference import oracle_peak_force

    agent = make_controller("pretrained-ppo", env)
    for name in ("single-nominal", "single-elastic", "single-viscous"):
        rec = run_episode(env, agent, name).record
        assert not rec["bottomed_out"]
        ratio = rec["peak_force"] / oracle_peak_force(name)
        assert 0.99 < ratio < 1.4, (name, ratio)


def test_shipped_residual_agent_corrects_eppc(env: gym.Env) -> None:
    """The EPPC-residual agent in agents/pretrained (``pretrained``) loads by name with its map and features, and on the
    paper's single impacts and a double impact stays near EPPC: within the stroke, its peak force within 10 %
    of EPPC's (measured 1.00-1.03x, README), and not equal to it everywhere (the policy does act)."""
    from impact_gym.baselines.episode import run_episode
    from impact_gym.baselines.eppc import EPPC

    agent = make_controller("pretrained", env)
    assert (agent.valve_action, agent.feature_set) == ("eppc-residual", "eppc")
    slow = gym.make(impact_gym.ENV_ID, control_period_s=2e-4)
    assert make_controller("pretrained", slow).control_period_s == 2e-4  # its EPPC plans for its env
    eppc = EPPC.from_env(env)
    travel = []
    for name in ("single-nominal", "single-elastic", "single-viscous", "double-6.8ms"):
        ours, base = run_episode(env, agent, name).record, run_episode(env, eppc, name).record
        assert not ours["bottomed_out"]
        assert 0.97 < ours["peak_force"] / base["peak_force"] < 1.1, name
        travel.append((ours["valve_travel"], base["valve_travel"]))
    assert any(abs(a - b) > 0.05 * b for a, b in travel)  # the policy acts: not EPPC with a rounding error


def test_sb3_model_is_scored_like_a_scripted_controller(env: gym.Env, tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from impact_gym.agents.normalization import save_stats

    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, policy_kwargs={"net_arch": [8]}, seed=0, device="cpu")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    model.save(run_dir / "model.zip")
    ctrl = make_controller(str(run_dir / "model.zip"), env)
    assert not ctrl.privileged
    res = run_episode(env, ctrl, "single-nominal", controller_name="ppo")
    assert res.record["n_steps"] > 0 and res.record["equivalent_mass_source"] == "env"
    assert np.isfinite(res.trace["force_abs"]).all()
    # A VecNormalize file beside the zip normalises the observations.
    vn = VecNormalize(DummyVecEnv([lambda: gym.make(impact_gym.ENV_ID)]), norm_obs=True, norm_reward=False)
    vn.obs_rms.mean = np.full(9, 0.5)
    vn.obs_rms.var = np.full(9, 4.0)
    save_stats(vn, run_dir / "vecnormalize.json")
    ctrl = make_controller(str(run_dir / "model.zip"), env)
    x = np.ones(9, dtype=np.float32)
    # A bare zip is a policy of the raw observation: the policy input is the normalised observation itself.
    assert np.allclose(ctrl.preprocess(x[None]), (1.0 - 0.5) / np.sqrt(4.0 + 1e-8), atol=1e-6)
    # A model for another env is refused with both shapes in the message.
    other = PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=64, batch_size=32, device="cpu")
    other.save(tmp_path / "pendulum.zip")
    with pytest.raises(ValueError, match="incompatible"):
        make_controller(str(tmp_path / "pendulum.zip"), env)
    # A corrupt normalisation file is a clear error naming it.
    (run_dir / "vecnormalize.json").write_text('{"format": "impact-gym/vecnormalize/1", "norm_obs": 1}')
    with pytest.raises(ValueError, match="vecnormalize.json: norm_obs must be a boolean"):
        make_controller(str(run_dir / "model.zip"), env)
    # SB3's own pickled file is refused without trust, and with it normalises as the JSON did.
    (run_dir / "vecnormalize.json").unlink()
    vn.save(str(run_dir / "vecnormalize.pkl"))
    with pytest.raises(ValueError, match="vecnormalize.pkl: a VecNormalize file is a pickle.*--trust-model"):
        make_controller(str(run_dir / "model.zip"), env)
    with pytest.warns(UserWarning, match="--trust-model: loading the VecNormalize file"):
        ctrl = make_controller(str(run_dir / "model.zip"), env, trust_model=True)
    assert np.allclose(ctrl.preprocess(x[None]), (1.0 - 0.5) / np.sqrt(4.0 + 1e-8), atol=1e-6)


def test_reactive_oracle_equals_the_oracle_unless_object_two_bounces(env: gym.Env) -> None:
    """Where the objects move together the two oracles agree; after a bounce the reactive one (which, like any
    controller seeing object I only, does not brake for the returning object II) needs a higher peak."""
    from impact_gym.baselines.episode import run_episode

    oracle, reactive = make_controller("oracle", env), make_controller("oracle-reactive", env)
    for name in ("double-10.4ms", "double-elastic"):
        a = run_episode(env, oracle, name).record["peak_force"]
        b = run_episode(env, reactive, name).record["peak_force"]
        assert abs(a - b) / a < 1e-9
    a = run_episode(env, oracle, "bouncing-10.4ms-contact-low").record
    b = run_episode(env, reactive, "bouncing-10.4ms-contact-low").record
    # 1.48x measured (v1: the late return of object II reaches even the oracle near the end stop, 3091 N)
    assert b["peak_force"] > 1.3 * a["peak_force"] and not a["bottomed_out"] and not b["bottomed_out"]


def test_shipped_robust_agent_is_a_residual_of_eppc_robust_under_the_realism_mix() -> None:
    """``pretrained-robust`` (agents/pretrained_robust, docs/agents_robust.md) loads by name as PPO correcting
    ``eppc-robust`` with the realism mix it was trained under; on the first 30 scenarios of the lab and harsh
    tracks it stays near its prior (mean peak within 5 % of eppc-robust's on the same episodes, no more
    bottom-outs) and acts (not eppc-robust with a rounding error)."""
    from impact_gym.agents.policy import AgentController
    from impact_gym.agents.seed_eval import ZeroPolicy
    from impact_gym.agents.track_eval import evaluate_batched
    from impact_gym.baselines.tracks import get_track

    robust = make_controller("pretrained-robust", gym.make(impact_gym.ENV_ID, realism="harsh"))
    assert (robust.valve_action, robust.feature_set) == ("eppc-robust-bounded-residual", "eppc-robust")
    assert robust.meta["realism_mix"] == {"ideal": 0.2, "lab": 0.4, "harsh": 0.4}
    assert robust.meta["env_id"] == impact_gym.ENV_ID
    prior = AgentController(ZeroPolicy(), dict(robust.meta))  # b = 0: eppc-robust (tests/test_robust_prior.py)
    for name in ("lab", "harsh"):
        track = get_track(name)
        suite = track.suite(30)
        ours, base = (evaluate_batched(a, suite, realism=track.realism) for a in (robust, prior))
        ratio = np.array([a["peak_force"] / b["peak_force"] for a, b in zip(ours, base, strict=True)])
        assert 0.95 < ratio.mean() < 1.05, (name, ratio.mean())
        assert np.abs(ratio - 1.0).max() > 1e-3  # the policy acts
        assert sum(r["bottomed_out"] for r in ours) <= sum(r["bottomed_out"] for r in base)
