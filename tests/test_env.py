"""The single env's Gymnasium contract: checkers, seeding, pickling, validation, episode end, info, sensors."""

from __future__ import annotations

import multiprocessing as mp
import pickle
import warnings

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest

import impact_gym
from impact_gym import PRESETS, decode_observation

DT = 1e-4
A_MAX = impact_gym.AbsorberParams().valve_area_max_m2

INFO_KEYS = {
    "time", "force_abs", "force_pneumatic", "force_opt", "force_contact", "force_stop", "displacement", "velocity",
    "acceleration", "pressure_top", "pressure_bottom", "valve_area", "equivalent_mass", "kinetic_energy",
    "bottomed_out", "reward_tracking", "reward_bottom_out", "reward_residual_energy", "substeps", "scenario",
}
FINAL_KEYS = {"peak_force", "max_displacement", "residual_energy", "impact_energy", "valve_travel"}


def make(**kwargs) -> gym.Env:
    return gym.make(impact_gym.ENV_ID, **kwargs)


def act(a: float) -> np.ndarray:
    return np.array([a], dtype=np.float32)


def rollout(env: gym.Env, seed: int | None, action_seed: int, n: int = 1500, options=None):
    """Observations, rewards and flags over up to ``n`` steps (resets on episode end) with seeded random actions."""
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed, options=options)
    out_obs, out_rew, out_flags = [obs], [], []
    for _ in range(n):
        obs, r, te, tr, _ = env.step(rng.uniform(-1.0, -0.3, size=(1,)).astype(np.float32))
        out_obs.append(obs)
        out_rew.append(r)
        out_flags.append((te, tr))
        if te or tr:
            obs, _ = env.reset()
            out_obs.append(obs)
    return np.array(out_obs), np.array(out_rew), out_flags


def run_to_end(env: gym.Env, action: float, max_steps: int = 3000):
    infos = []
    for _ in range(max_steps):
        obs, r, te, tr, info = env.step(act(action))
        infos.append((obs, r, te, tr, info))
        if te or tr:
            return infos
    raise AssertionError("episode did not end")


# ---------------------------------------------------------------------------------------------- checkers
def test_gymnasium_check_env_passes_without_warnings() -> None:
    from gymnasium.utils.env_checker import check_env

    env = make()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


def test_sb3_check_env_passes_without_warnings() -> None:
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(make(), warn=True)
        check_env(make().unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []


# ---------------------------------------------------------------------------------------------- seeding
def test_same_seed_gives_identical_sequences_and_different_seeds_differ() -> None:
    a = rollout(make(), seed=123, action_seed=9)
    b = rollout(make(), seed=123, action_seed=9)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes() and a[2] == b[2]
    assert sum(te or tr for te, tr in a[2]) >= 2  # spans several episodes (resets without a seed too)
    c = rollout(make(), seed=124, action_seed=9)
    n = min(len(a[0]), len(c[0]))
    assert not np.array_equal(a[0][:n], c[0][:n])


def test_seeded_reset_draws_the_same_scenario_and_reseeding_restarts_the_stream() -> None:
    env = make()
    _, i1 = env.reset(seed=7)
    _, i2 = env.reset()
    _, i3 = env.reset(seed=7)
    assert i1["scenario"] == i3["scenario"] and i1["scenario"] != i2["scenario"]


# ---------------------------------------------------------------------------------------------- pickling
@pytest.mark.parametrize("dumps, loads", [(pickle.dumps, pickle.loads), (cloudpickle.dumps, cloudpickle.loads)])
def test_pickled_env_mid_episode_continues_identically(dumps, loads) -> None:
    env = make()
    env.reset(seed=5, options={"scenario": "double-10.4ms"})
    for k in range(60):
        env.step(act(-1.0 + 0.01 * k))
    copy = loads(dumps(env))
    rng = np.random.default_rng(1)
    while True:  # alternate: a copy sharing state with the original would drift
        a = rng.uniform(-1.0, -0.3, size=(1,)).astype(np.float32)
        o1, r1, te1, tr1, i1 = env.step(a)
        o2, r2, te2, tr2, i2 = copy.step(a)
        assert o1.tobytes() == o2.tobytes() and r1 == r2 and (te1, tr1) == (te2, tr2)
        assert i1 == i2
        if te1 or tr1:
            break
    assert "peak_force" in i1
    # The copies are still envs: both reset to the same seeded start.
    assert env.reset(seed=3)[0].tobytes() == copy.reset(seed=3)[0].tobytes()


# ---------------------------------------------------------------------------------------------- registration
_SPAWNED = """
import sys
import numpy as np
import gymnasium as gym
assert "impact_gym" not in sys.modules
env = gym.make("impact_gym:ImpactGym/PneumaticAbsorber-v1")
obs, info = env.reset(seed=0, options={"scenario": "single-nominal"})
total = 0.0
for _ in range(3000):
    obs, r, te, tr, info = env.step(np.array([-1.0], dtype=np.float32))
    total += r
    if te or tr:
        break
out.put((type(env.unwrapped).__name__, obs.tobytes(), total, bool(te), info["peak_force"]))
"""


def test_string_entry_point_works_in_a_spawned_process() -> None:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=exec, args=(_SPAWNED, {"out": queue}))
    proc.start()
    try:
        name, obs_bytes, total, terminated, peak = queue.get(timeout=120)
    finally:
        proc.join(timeout=60)
    assert proc.exitcode == 0
    assert name == "PneumaticAbsorberEnv" and terminated
    # The same episode here gives the same result: the child ran the real env, not a stub.
    env = gym.make("impact_gym:ImpactGym/PneumaticAbsorber-v1")
    env.reset(seed=0, options={"scenario": "single-nominal"})
    steps = run_to_end(env, -1.0)
    assert steps[-1][0].tobytes() == obs_bytes
    assert sum(s[1] for s in steps) == total and steps[-1][4]["peak_force"] == peak


# ---------------------------------------------------------------------------------------------- reset options
@pytest.mark.parametrize("name", sorted(PRESETS))
def test_reset_with_a_preset_loads_it(name: str) -> None:
    _, info = make().reset(seed=0, options={"scenario": name})
    assert info["scenario"] == PRESETS[name].to_dict()
    assert info["kinetic_energy"] == pytest.approx(0.5 * PRESETS[name].mass * PRESETS[name].velocity ** 2
                                                   + 0.5 * (PRESETS[name].second_mass or 0.0)
                                                   * (PRESETS[name].second_velocity or 0.0) ** 2)


def test_reset_with_a_dict_scenario_fills_defaults_and_sets_the_physics() -> None:
    env = make()
    obs, info = env.reset(seed=0, options={"scenario": {"mass": 2.5, "velocity": 7.0, "damping": 10.0}})
    sc = info["scenario"]
    got = (sc["mass"], sc["velocity"], sc["damping"], sc["stiffness"], sc["second_mass"])
    assert got == (2.5, 7.0, 10.0, 0.0, None)
    assert decode_observation(obs)["velocity_m_s"] == pytest.approx(7.0, rel=1e-6)
    # A fixed scenario kwarg applies to every reset; an option overrides it.
    env2 = make(scenario="single-viscous")
    assert env2.reset(seed=1)[1]["scenario"] == PRESETS["single-viscous"].to_dict()
    assert env2.reset(seed=2)[1]["scenario"] == PRESETS["single-viscous"].to_dict()
    assert env2.reset(options={"scenario": "double-6.8ms"})[1]["scenario"] == PRESETS["double-6.8ms"].to_dict()


@pytest.mark.parametrize(
    "options, names",
    [
        ({"scenarios": ["single-nominal"]}, ["scenarios"]),
        ({"sceanrio": "single-nominal"}, ["sceanrio"]),
        ({"scenario": {"mass": 5.0, "velocity": 5.0, "stifness": 1.0}}, ["stifness"]),
        ({"scenario": "no-such-preset"}, ["no-such-preset"]),
        ({"scenario": {"mass": 0.0, "velocity": 5.0}}, ["mass"]),
        ({"scenario": {"mass": -2.0, "velocity": 5.0}}, ["mass"]),
        ({"scenario": {"mass": 5.0, "velocity": 0.0}}, ["velocity"]),
        ({"scenario": {"mass": 5.0, "velocity": float("nan")}}, ["velocity"]),
        ({"scenario": {"mass": 5.0, "velocity": 5.0, "damping": -1.0}}, ["damping"]),
        ({"scenario": {"mass": 5.0, "velocity": 5.0, "second_mass": 2.0}}, ["second_velocity", "second_time"]),
        ({"scenario": {"mass": 5.0, "velocity": 5.0, "second_mass": 2.0, "second_velocity": 5.0}}, ["second_time"]),
        ({"scenario": {"mass": 5.0, "velocity": 5.0, "second_mass": 2.0, "second_velocity": 5.0,
                       "second_time": 0.0}}, ["second_time"]),
        ({"scenario": {"mass": 5.0, "velocity": 5.0, "second_mass": 2.0, "second_velocity": 5.0,
                       "second_time": -1e-3}}, ["second_time"]),
        ({"scenario": {"mass": 5.0, "velocity": 5.0, "contact_stiffness": 0.0}}, ["contact_stiffness"]),
        ({"scenario": {"velocity": 5.0}}, ["mass"]),
        ({"scenario": 42}, ["scenario"]),
    ],
)
def test_bad_reset_options_raise_value_error_naming_the_problem(options, names) -> None:
    env = make()
    env.reset(seed=0)  # (a first reset that raises trips Gymnasium 1.4's PassiveEnvChecker on the next step)
    with pytest.raises(ValueError) as exc:
        env.reset(seed=0, options=options)
    for name in names:
        assert name in str(exc.value)
    # The env is still usable afterwards.
    env.reset(seed=0)
    env.step(act(0.0))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1.01, -1.5, 3.0])
def test_non_finite_or_out_of_space_actions_raise(bad: float) -> None:
    env = make()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([bad], dtype=np.float32))
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(np.array([bad]))
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([0.0, 0.0], dtype=np.float32))
    env.step(act(1.0))  # the bounds themselves are fine
    env.step(act(-1.0))


def test_step_after_the_end_needs_a_reset() -> None:
    env = make().unwrapped
    env.reset(seed=0, options={"scenario": "single-nominal"})
    run_to_end(env, -1.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(act(0.0))


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"control_period_s": 0.0}, "control_period_s"),
        ({"control_period_s": 1e-7}, "control_period_s"),
        ({"control_period_s": 0.5}, "control_period_s"),
        ({"control_period_s": float("nan")}, "control_period_s"),
        ({"max_episode_time_s": 0.0}, "max_episode_time_s"),
        ({"max_episode_time_s": float("inf")}, "max_episode_time_s"),
        ({"randomization": {"mass": (1.0, 2.0)}}, "mass"),
        ({"randomization": {"mass_kg": (2.0, 1.0)}}, "mass_kg"),
        ({"randomization": {"mass_kg": (0.0, 1.0)}}, "mass_kg"),
        ({"randomization": {"p_elastic": 1.5}}, "p_elastic"),
        ({"randomization": "wide"}, "randomization"),
        ({"reward": {"bottom_penalty": 1.0}}, "bottom_penalty"),
        ({"absorber": {"stroke_m": -0.1}}, "stroke_m"),
        ({"absorber": {"piston_diam": 0.04}}, "piston_diam"),
        ({"scenario": {"mass": -1.0, "velocity": 1.0}}, "mass"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
def test_bad_kwargs_raise_value_error_naming_the_argument(kwargs, name) -> None:
    with pytest.raises(ValueError) as exc, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym.make's own warning about an unknown render mode
        make(**kwargs)
    assert name in str(exc.value)


def test_randomization_override_changes_the_drawn_scenarios() -> None:
    default, custom = make(), make(randomization={"mass_kg": [40.0, 50.0], "velocity_m_s": (10.0, 12.0),
                                                  "p_second_impact": 1.0, "p_elastic": 0.0})
    for seed in range(8):
        sd = default.reset(seed=seed)[1]["scenario"]
        sc = custom.reset(seed=seed)[1]["scenario"]
        assert 3.0 <= sd["mass"] <= 8.0 and 40.0 <= sc["mass"] <= 50.0
        assert 10.0 <= sc["velocity"] <= 12.0 and sc["second_mass"] is not None and sc["stiffness"] == 0.0
    # Unset keys keep their defaults.
    assert 1.0 <= sc["second_mass"] <= 3.0


# ---------------------------------------------------------------------------------------------- episode end
def test_terminated_when_the_object_stops() -> None:
    env = make()
    env.reset(seed=0, options={"scenario": "single-nominal"})
    steps = run_to_end(env, -1.0)
    obs, r, te, tr, info = steps[-1]
    assert te and not tr and not info["bottomed_out"]
    # Stopped: the velocity is <= 0 at the start and the end of the last step (the step after the stop is played)
    assert info["velocity"] <= 0.0 and steps[-2][4]["velocity"] <= 0.0 < steps[-3][4]["velocity"]
    assert info["reward_bottom_out"] == 0.0
    assert info["reward_residual_energy"] == pytest.approx(-5.0 * info["kinetic_energy"] / 62.5)
    assert all(not s[2] and not s[3] for s in steps[:-1])


def test_bottomed_out_with_the_valve_wide_open_on_a_fast_light_impact() -> None:
    env = make()
    env.reset(seed=0, options={"scenario": {"mass": 2.0, "velocity": 12.0}})
    steps = run_to_end(env, 1.0)
    obs, r, te, tr, info = steps[-1]
    absorber = impact_gym.AbsorberParams()
    assert te and not tr and info["bottomed_out"]
    # It hits the end stop (v1: physics, not the episode's end) and rebounds: the stop's spike is the peak force
    # (many times the ideal force E / d) and the episode ends with the rebound's energy as the residual.
    assert info["max_displacement"] > absorber.stop_position_m
    assert info["peak_force"] > 10.0 * info["impact_energy"] / absorber.stop_position_m
    assert info["velocity"] < 0.0 and 0.0 < info["residual_energy"] < info["impact_energy"]
    assert info["reward_bottom_out"] == -5.0  # the default penalty
    assert r == pytest.approx(info["reward_tracking"] + info["reward_bottom_out"] + info["reward_residual_energy"])
    assert r < -5.0
    # The penalty is only paid at the end, and a custom penalty is used.
    assert all(s[4]["reward_bottom_out"] == 0.0 for s in steps[:-1])
    env2 = make(reward={"bottom_out_penalty": 2.0})
    env2.reset(seed=0, options={"scenario": {"mass": 2.0, "velocity": 12.0}})
    assert run_to_end(env2, 1.0)[-1][4]["reward_bottom_out"] == -2.0


def test_truncated_at_max_episode_time() -> None:
    env = make(max_episode_time_s=5e-3)
    env.reset(seed=0, options={"scenario": "single-nominal"})
    steps = run_to_end(env, -1.0)
    obs, r, te, tr, info = steps[-1]
    assert tr and not te and len(steps) == 50
    assert info["time"] == pytest.approx(5e-3)
    assert set(info) >= FINAL_KEYS
    assert info["reward_residual_energy"] == pytest.approx(-5.0 * info["kinetic_energy"] / 62.5)


# ---------------------------------------------------------------------------------------------- info and obs
def test_info_has_the_documented_keys_with_si_values() -> None:
    env = make()
    obs, info = env.reset(seed=0, options={"scenario": "single-nominal"})
    assert set(info) == INFO_KEYS
    assert info["pressure_top"] == pytest.approx(300e3) and info["pressure_bottom"] == pytest.approx(300e3)
    assert info["time"] == 0.0 and info["velocity"] == 5.0 and info["kinetic_energy"] == pytest.approx(62.5)
    actions = np.linspace(-1.0, -0.2, 40)
    steps = []
    for k, a in enumerate(actions):
        step = env.step(act(a))
        steps.append(step)
        info = step[4]
        assert set(info) == INFO_KEYS  # end-of-episode keys only at the end
        assert info["time"] == pytest.approx((k + 1) * DT)
        assert info["valve_area"] == pytest.approx((np.float32(a) + 1.0) / 2.0 * A_MAX, rel=1e-12)
        assert step[1] == pytest.approx(info["reward_tracking"])
        # No disturbance: F_abs = F_p, the object decelerates by F_p / M, and Eq. (36) identifies M = 5 kg.
        assert info["force_abs"] == pytest.approx(info["force_pneumatic"])
        assert info["force_pneumatic"] == pytest.approx(
            np.pi * 0.02**2 * (info["pressure_bottom"] - info["pressure_top"]), rel=1e-9)
        assert info["acceleration"] == pytest.approx(-info["force_pneumatic"] / 5.0)
        assert info["equivalent_mass"] == pytest.approx(5.0, rel=1e-9)
        d_stop = impact_gym.AbsorberParams().stop_position_m  # Eq. (29)'s d: the end stop's face (v1)
        assert info["force_opt"] == pytest.approx(5.0 * info["velocity"] ** 2 / (2 * (d_stop - info["displacement"])))
        assert info["kinetic_energy"] == pytest.approx(0.5 * 5.0 * info["velocity"] ** 2)
        assert isinstance(info["bottomed_out"], bool) and isinstance(info["substeps"], int)
    rest = run_to_end(env, -0.2)
    steps += rest
    final = rest[-1][4]
    assert set(final) == INFO_KEYS | FINAL_KEYS
    forces = [s[4]["force_abs"] for s in steps]
    # The peak is over the sub-steps: this episode ends on the end stop, whose spike peaks between step ends.
    assert final["peak_force"] >= max(forces) and final["peak_force"] <= 1.1 * max(forces)
    assert final["max_displacement"] == pytest.approx(max(s[4]["displacement"] for s in steps))
    assert final["impact_energy"] == pytest.approx(62.5)
    assert final["residual_energy"] == final["kinetic_energy"]
    areas = [0.0] + [s[4]["valve_area"] for s in steps]
    assert final["valve_travel"] == pytest.approx(np.abs(np.diff(areas)).sum())


def test_observations_are_float32_in_the_space_and_decode_to_info() -> None:
    env = make()
    space = env.observation_space
    rng = np.random.default_rng(2)
    obs, info = env.reset(seed=11)
    pairs = [(obs, info)]
    for _ in range(600):
        obs, _, te, tr, info = env.step(rng.uniform(-1.0, -0.2, size=(1,)).astype(np.float32))
        pairs.append((obs, info))
        if te or tr:
            obs, info = env.reset()
            pairs.append((obs, info))
    fields = {"displacement_m": "displacement", "velocity_m_s": "velocity", "acceleration_m_s2": "acceleration",
              "pressure_top_pa": "pressure_top", "pressure_bottom_pa": "pressure_bottom",
              "valve_area_m2": "valve_area", "time_s": "time"}
    for obs, info in pairs:
        assert obs.dtype == np.float32 and obs.shape == (9,) and space.contains(obs)
        si = decode_observation(obs)
        for key, ikey in fields.items():
            assert si[key] == pytest.approx(info[ikey], rel=3e-7, abs=1e-30), key
    # Temperatures are observed too: the bottom chamber heats up during compression.
    temps = [decode_observation(o)["temperature_bottom_k"] for o, _ in pairs]
    assert min(temps) == pytest.approx(293.15, rel=1e-6)
    assert max(temps) > 330.0
    # Batch decoding gives arrays.
    batch = decode_observation(np.stack([p[0] for p in pairs[:5]]))
    assert batch["displacement_m"].shape == (5,)


def test_render_rgb_array_returns_an_image() -> None:
    env = make(render_mode="rgb_array")
    env.reset(seed=0, options={"scenario": "single-nominal"})
    first = env.render()
    for _ in range(50):
        env.step(act(-0.5))
    img = env.render()
    for frame in (first, img):
        assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert img.shape == first.shape and img.shape[0] > 100 and img.shape[1] > 100
    assert not np.array_equal(img, first)  # the curves were drawn
    plain = make()
    plain.reset(seed=0)
    assert plain.unwrapped.render() is None


def test_second_impact_after_the_time_limit_is_a_clear_error() -> None:
    env = gym.make(impact_gym.ENV_ID, max_episode_time_s=0.01)
    with pytest.raises(ValueError, match="second_time"):
        env.reset(options={"scenario": {"mass": 4.0, "velocity": 4.5, "second_mass": 2.0,
                                         "second_velocity": 5.0, "second_time": 0.02}})
    with pytest.raises(ValueError, match="second_time"):
        gym.make(impact_gym.ENV_ID, max_episode_time_s=0.01, scenario="double-13.4ms")


def test_reward_weights_must_be_finite() -> None:
    with pytest.raises(ValueError, match="bottom_out_penalty"):
        gym.make(impact_gym.ENV_ID, reward={"bottom_out_penalty": float("inf")})


def test_absorber_whose_bottom_chamber_vanishes_before_the_stroke_end_is_rejected() -> None:
    with pytest.raises(ValueError, match="bottom_volume0_m3"):
        gym.make(impact_gym.ENV_ID, absorber={"bottom_volume0_m3": 100e-6})
