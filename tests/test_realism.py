"""Realism options (``impact_gym.realism``): the ideal profile is the ideal env bit for bit; every sensor feature
has its intended, measurable effect (the valve, its faults and the leak: ``test_realism_valve.py``); seeds
reproduce; sub-env i of the vector env equals a single env seeded seed + i with realism on; every field is
validated."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from lockstep import compare_vector_with_singles, make_vec
from realism_cases import DT, NOMINAL, TRUE_KEYS, act, area_of, episode, make, rollout

import impact_gym
from impact_gym import REALISM_PROFILES, RealismParams, decode_observation
from impact_gym.realism_batch import derive_generator
from impact_gym.sensors import gaussian
from impact_gym.vector_env import PARALLEL_MIN_ENVS


# ---------------------------------------------------------------------------------------------- ideal
@pytest.mark.parametrize("spec", [
    "ideal",
    {},
    {"profile": "ideal"},
    RealismParams(),
    {"noise_std": (1e-3,) * 9, "noise_scale": (0.0, 0.0)},  # noise switched off by its scale
    {"profile": "ideal", "fault_time_s": (0.0, 0.01), "fault_max_opening_frac": 0.3},  # no fault probability
])
def test_ideal_realism_is_the_ideal_env_bit_for_bit(spec) -> None:
    ref = rollout(make(), 11, 700)
    env = make(realism=spec)
    assert env.unwrapped.simulator.realism is None  # the ideal code path
    got = rollout(env, 11, 700)
    assert len(got) == len(ref) and sum(s[2] or s[3] for s in ref) >= 2  # several episodes
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(ref, got, strict=True):
        assert o1.tobytes() == o2.tobytes()
        assert np.float64(r1).tobytes() == np.float64(r2).tobytes()
        assert (te1, tr1) == (te2, tr2)
        assert i1 == i2  # same keys (no valve_command), same values


def test_ideal_realism_vector_env_is_the_ideal_vector_env_bit_for_bit() -> None:
    a, b = make_vec(3), make_vec(3, realism="ideal")
    oa, ia = a.reset(seed=5)
    ob, ib = b.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(400):
        assert oa.tobytes() == ob.tobytes() and set(ia) == set(ib)
        for key in ia:
            assert np.asarray(ia[key]).tobytes() == np.asarray(ib[key]).tobytes(), key
        actions = rng.uniform(-1.0, -0.2, size=(3, 1)).astype(np.float32)
        oa, ra, ta, tra, ia = a.step(actions)
        ob, rb, tb, trb, ib = b.step(actions)
        assert ra.tobytes() == rb.tobytes() and (ta == tb).all() and (tra == trb).all()


def test_profiles_are_documented_and_valid() -> None:
    assert set(REALISM_PROFILES) == {"ideal", "lab", "harsh"}
    assert REALISM_PROFILES["ideal"] == RealismParams() and RealismParams().is_ideal
    lab, harsh = REALISM_PROFILES["lab"], REALISM_PROFILES["harsh"]
    assert not lab.is_ideal and not harsh.is_ideal
    assert lab.sensor_delay_steps == (1, 1) and harsh.sensor_delay_steps == (2, 2)
    assert 0.15e-3 <= lab.valve_tau_s[0] <= lab.valve_tau_s[1] <= 0.25e-3
    assert 0.4e-3 <= harsh.valve_tau_s[0] <= harsh.valve_tau_s[1] <= 0.6e-3 and harsh.valve_full_stroke_time_s[0] > 0
    assert lab.leak_area_m2[0] > 0 and harsh.leak_area_m2[0] > lab.leak_area_m2[1]
    assert 0.05 <= harsh.p_valve_stuck + harsh.p_valve_reduced <= 0.10
    assert max(harsh.noise_std) > max(lab.noise_std)
    # A dict with a profile base and overrides; a profile name through gym.make.
    p = RealismParams.from_any({"profile": "harsh", "p_valve_stuck": 0.0, "valve_tau_s": [1e-4, 2e-4]})
    assert p.p_valve_stuck == 0.0 and p.valve_tau_s == (1e-4, 2e-4) and p.leak_area_m2 == harsh.leak_area_m2
    assert make(realism="lab").unwrapped.config.realism == lab


def test_fault_probabilities_of_the_harsh_profile() -> None:
    rng = np.random.default_rng(0)
    draws = [REALISM_PROFILES["harsh"].sample(rng) for _ in range(5000)]
    stuck = np.mean([d.fault == "stuck" for d in draws])
    reduced = np.mean([d.fault == "reduced_max" for d in draws])
    assert abs(stuck - 0.04) < 0.01 and abs(reduced - 0.04) < 0.01
    fracs = [d.fault_max_opening_frac for d in draws if d.fault == "reduced_max"]
    assert min(fracs) >= 0.3 and max(fracs) <= 0.7
    assert all(0.0 <= d.fault_time_s <= 0.02 for d in draws if d.fault != "none")


# ---------------------------------------------------------------------------------------------- sensors
def test_sensors_degrade_only_the_observation_info_keeps_the_truth() -> None:
    spec = {"noise_std": {"pressure_top_pa": 2e3, "displacement_m": 1e-4}, "bias": {"velocity_m_s": 0.05},
            "quantization": {"pressure_bottom_pa": 500.0}, "sensor_delay_steps": 2, "accel_filter_tau_s": 2e-4}
    ref, got = rollout(make(), 3, 500), rollout(make(realism=spec), 3, 500)
    differ = 0
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(ref, got, strict=True):
        assert r1 == r2 and (te1, tr1) == (te2, tr2)
        assert i2.pop("valve_command") == i2["valve_area"] or i1["time"] == 0.0  # the ideal valve applies it
        assert i1 == i2  # the true physics and info, bit for bit
        differ += o1.tobytes() != o2.tobytes()
    assert differ == len(ref)


def _errors(envs, n_steps, seed=0):
    """Measured minus true value per channel (SI) over a vector run, from the observation and info."""
    obs, info = envs.reset(seed=seed)
    errs = {c: [] for c in TRUE_KEYS}
    rng = np.random.default_rng(seed)
    for _ in range(n_steps):
        meas = decode_observation(obs)
        for c, key in TRUE_KEYS.items():
            errs[c].append(meas[c] - info[key])
        obs, _, _, _, info = envs.step(rng.uniform(-1.0, -0.3, size=(envs.num_envs, 1)).astype(np.float32))
    return {c: np.concatenate(v) for c, v in errs.items()}


def test_noise_std_of_the_observation_error_matches_the_setting() -> None:
    std = {"displacement_m": 1e-4, "velocity_m_s": 0.02, "acceleration_m_s2": 20.0, "pressure_top_pa": 2e3,
           "pressure_bottom_pa": 5e3, "valve_area_m2": 1e-6}
    errs = _errors(make_vec(16, realism={"noise_std": std}), 200)
    n = errs["time_s"].size
    assert n == 16 * 200
    for c, s in std.items():
        e = errs[c]
        assert abs(e.mean()) < 4.0 * s / math.sqrt(n), c  # unbiased
        assert abs(e.std() / s - 1.0) < 0.05, (c, e.std() / s)  # the set standard deviation
    assert np.abs(errs["time_s"]).max() < 1e-9  # a channel without noise stays exact (float32 round-off only)
    # Independent channels: the two pressure errors are uncorrelated.
    assert abs(np.corrcoef(errs["pressure_top_pa"], errs["pressure_bottom_pa"])[0, 1]) < 0.06
    # The noise scale range multiplies the std per episode.
    scaled = _errors(make_vec(16, realism={"noise_std": std, "noise_scale": 2.0}), 100)
    assert abs(scaled["pressure_top_pa"].std() / 4e3 - 1.0) < 0.07


def test_counter_based_gaussian_is_standard_normal() -> None:
    z = np.array([gaussian(np.uint64(12345), n, j) for n in range(4000) for j in range(9)])
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.02
    assert abs(np.mean(z**4) - 3.0) < 0.15  # Gaussian kurtosis
    z2 = np.array([gaussian(np.uint64(12346), n, j) for n in range(4000) for j in range(9)])
    assert abs(np.corrcoef(z, z2)[0, 1]) < 0.03  # neighbouring keys are independent streams


def test_bias_is_constant_within_an_episode_and_drawn_per_episode() -> None:
    bound = {"pressure_top_pa": 1e4, "displacement_m": 1e-3}
    env = make(realism={"bias": bound})
    sim = env.unwrapped.simulator
    biases = []
    for ep in range(4):
        obs, infos = episode(env, [-0.5], seed=None if ep else 0, options=NOMINAL)
        drawn = sim.realism.draws[0].bias
        for c, b in bound.items():
            j = impact_gym.OBS_FIELDS.index(c)
            err = np.array([decode_observation(o)[c] - i[TRUE_KEYS[c]] for o, i in zip(obs, infos, strict=True)])
            assert abs(drawn[j]) <= b and np.allclose(err, drawn[j], rtol=0, atol=1e-6 * (1e6 if "pa" in c else 0.1))
        biases.append(drawn[3])
    assert len(set(biases)) == 4  # a new bias every episode


def test_quantisation_rounds_to_the_step() -> None:
    q = {"pressure_bottom_pa": 1e3, "displacement_m": 1e-4}
    obs, infos = episode(make(realism={"quantization": q}), [-0.5])
    for c, step in q.items():
        meas = np.array([decode_observation(o)[c] for o in obs])
        true = np.array([i[TRUE_KEYS[c]] for i in infos])
        units = meas / step
        assert np.abs(units - np.round(units)).max() < 1e-3  # multiples of the step (float32 obs)
        assert np.abs(meas - true).max() <= 0.5 * step * (1 + 1e-3)
        assert np.unique(np.round(units)).size > 10  # the signal moved over many steps


@pytest.mark.parametrize("k", [1, 3])
def test_sensor_delay_shifts_the_observation_sequence_by_k_steps(k: int) -> None:
    actions = np.random.default_rng(1).uniform(-1.0, -0.3, 400)
    ideal, _ = episode(make(), actions)
    delayed, _ = episode(make(realism={"sensor_delay_steps": k}), actions)
    assert len(ideal) == len(delayed) > 100
    for n in range(len(ideal)):
        assert delayed[n].tobytes() == ideal[max(n - k, 0)].tobytes(), n


def test_harsh_observation_is_two_periods_old() -> None:
    obs, infos = episode(make(realism="harsh"), [-0.5])
    t_obs = np.array([decode_observation(o)["time_s"] for o in obs])
    t_true = np.array([i["time"] for i in infos])
    assert np.allclose(t_obs[2:], t_true[:-2], atol=1e-9) and (t_obs[:3] == 0.0).all()


def test_accelerometer_low_pass() -> None:
    tau = 3e-4
    obs, infos = episode(make(realism={"accel_filter_tau_s": tau}), [-0.6])
    measured = np.array([decode_observation(o)["acceleration_m_s2"] for o in obs])
    true = np.array([i["acceleration"] for i in infos])
    alpha = 1.0 - math.exp(-DT / tau)
    y = np.empty_like(true)
    y[0] = true[0]
    for n in range(1, len(true)):
        y[n] = y[n - 1] + alpha * (true[n] - y[n - 1])
    assert np.allclose(measured, y, rtol=0, atol=1e-4 * 1000.0)
    assert np.abs(measured).max() < np.abs(true).max()  # the peak is smoothed
    assert np.abs(measured - true).max() > 10.0  # and the lag is visible


# ---------------------------------------------------------------------------------------------- seeds
def test_realism_is_reproducible_from_the_seed_and_keeps_the_scenarios() -> None:
    kw = {"realism": "harsh", "max_episode_time_s": 0.02}
    a = rollout(make(**kw), 21, 600, low=-1.0, high=0.0)
    b = rollout(make(**kw), 21, 600, low=-1.0, high=0.0)
    assert all(x[0].tobytes() == y[0].tobytes() and x[1] == y[1] and x[4] == y[4] for x, y in zip(a, b, strict=True))
    c = rollout(make(**kw), 22, 600, low=-1.0, high=0.0)
    assert a[0][0].tobytes() != c[0][0].tobytes()
    # Same seed with and without realism: the same scenario sequence (realism draws from its own child stream).
    ideal = rollout(make(max_episode_time_s=0.02), 21, 600, low=-1.0, high=0.0)
    resets_a = [s[4]["scenario"] for s in a if s[4]["time"] == 0.0]
    resets_i = [s[4]["scenario"] for s in ideal if s[4]["time"] == 0.0]
    n = min(len(resets_a), len(resets_i))
    assert n >= 3 and resets_a[:n] == resets_i[:n]


def test_reseeding_restarts_the_realism_stream() -> None:
    env = make(realism="harsh")
    first = rollout(env, 8, 50)
    env.reset()  # an unseeded reset moves on ...
    again = rollout(env, 8, 50)  # ... and reseeding replays
    assert all(x[0].tobytes() == y[0].tobytes() for x, y in zip(first, again, strict=True))
    d = derive_generator(np.random.default_rng(8)).random(3)
    assert (d == derive_generator(np.random.default_rng(8)).random(3)).all()


def test_env_with_realism_pickles_mid_episode() -> None:
    env = make(realism="harsh")
    env.reset(seed=4, options=NOMINAL)
    for _ in range(20):
        env.step(act(-0.5))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        o1, r1, *_ = env.step(act(-0.4))
        o2, r2, *_ = clone.step(act(-0.4))
        assert o1.tobytes() == o2.tobytes() and r1 == r2


REALISM_INFO_KEYS = ("displacement", "pressure_bottom", "valve_area", "valve_command", "reward_tracking")
CHAOS = {"profile": "harsh", "sensor_delay_steps": (0, 3), "valve_dead_steps": (0, 2), "p_valve_stuck": 0.3,
         "p_valve_reduced": 0.3, "fault_time_s": (0.0, 0.01), "valve_min_opening_frac": (0.0, 0.05)}


@pytest.mark.parametrize("realism", ["lab", "harsh", CHAOS])
def test_vector_sub_env_i_equals_a_single_env_seeded_seed_plus_i_with_realism(realism) -> None:
    ended = compare_vector_with_singles(4, 700, seed=42, action_range=(-1.0, 0.0), info_keys=REALISM_INFO_KEYS,
                                        realism=realism, max_episode_time_s=0.02)
    assert ended >= 4 * 3


def test_parallel_vector_env_with_realism_equals_single_envs() -> None:
    n = PARALLEL_MIN_ENVS + 8
    ended = compare_vector_with_singles(n, 300, seed=9, rows=[0, 37, n - 1], action_range=(-1.0, 0.0),
                                        info_keys=REALISM_INFO_KEYS, realism=CHAOS, max_episode_time_s=0.02)
    assert ended >= 3


# ---------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize(("spec", "message"), [
    ({"noise_std": (1.0,) * 8}, "realism.noise_std must be 9 numbers"),
    ({"noise_std": {"pressure_top_pa": -1.0}}, r"realism.noise_std\[pressure_top_pa\] must be >= 0"),
    ({"noise_std": {"pressure": 1.0}}, r"realism.noise_std: unknown channel\(s\) \['pressure'\]"),
    ({"bias": (math.nan,) * 9}, r"realism.bias\[displacement_m\] must be finite"),
    ({"quantization": "fine"}, "realism.quantization must be 9 numbers"),
    ({"noise_scale": (2.0, 1.0)}, r"realism.noise_scale must be .* within \[0, 10\] with low <= high"),
    ({"noise_scale": 11.0}, r"within \[0, 10\]"),
    ({"sensor_delay_steps": 1.5}, r"realism.sensor_delay_steps must be an integer .* within \[0, 100\]"),
    ({"sensor_delay_steps": (0, 101)}, r"realism.sensor_delay_steps .* \[0, 100\] control periods"),
    ({"accel_filter_tau_s": 0.2}, r"realism.accel_filter_tau_s must be .* \[0, 0.1\] s"),
    ({"valve_tau_s": -1e-4}, r"realism.valve_tau_s must be .* \[0, 0.1\] s"),
    ({"valve_tau_s": (1e-4, 2e-4, 3e-4)}, "realism.valve_tau_s must be"),
    ({"valve_full_stroke_time_s": 2.0}, r"realism.valve_full_stroke_time_s must be .* \[0, 1\] s"),
    ({"valve_dead_steps": -1}, r"realism.valve_dead_steps must be .* \[0, 100\]"),
    ({"valve_dead_steps": True}, "realism.valve_dead_steps must be an integer"),
    ({"valve_min_opening_frac": 1.5}, r"realism.valve_min_opening_frac must be .* \[0, 1\] \(fraction of A_max\)"),
    ({"leak_area_m2": 1e-3}, r"realism.leak_area_m2 must be .* \[0, 0.0001\] m\^2"),
    ({"p_valve_stuck": 1.5}, r"realism.p_valve_stuck must be a probability in \[0, 1\]"),
    ({"p_valve_reduced": "often"}, "realism.p_valve_reduced must be a number"),
    ({"p_valve_stuck": 0.6, "p_valve_reduced": 0.6}, r"realism.p_valve_reduced must be in \[0, 1 - p_valve_stuck\]"),
    ({"fault_time_s": (-1.0, 0.0)}, r"realism.fault_time_s must be .* \[0, 10\] s"),
    ({"fault_max_opening_frac": 2.0}, r"realism.fault_max_opening_frac must be .* \[0, 1\]"),
    ({"nois_std": (0.0,) * 9}, r"realism: unknown key\(s\) \['nois_std'\]; accepted keys are"),
    ({"profile": "field"}, r"unknown realism profile 'field'; profiles are \['harsh', 'ideal', 'lab'\]"),
    ("field", "unknown realism profile 'field'"),
    (3, "realism must be a profile name"),
])
def test_every_realism_field_is_validated(spec, message) -> None:
    with pytest.raises(ValueError, match=message):
        RealismParams.from_any(spec)
    with pytest.raises(ValueError, match=message):
        make(realism=spec)


def test_vector_env_validates_realism_too() -> None:
    with pytest.raises(ValueError, match="realism.valve_tau_s"):
        make_vec(2, realism={"valve_tau_s": 1.0})


def test_info_reports_command_and_actual_area_only_with_realism() -> None:
    _, info = make().reset(seed=0)
    assert "valve_command" not in info
    env = make(realism="lab")
    _, info = env.reset(seed=0)
    assert info["valve_command"] == 0.0 and info["valve_area"] == 0.0
    *_, info = env.step(act(0.0))
    assert info["valve_command"] == area_of(0.0) and 0.0 < info["valve_area"] < info["valve_command"]  # the lag
    envs = make_vec(2, realism="lab")
    envs.reset(seed=0)
    *_, info = envs.step(np.zeros((2, 1), dtype=np.float32))
    assert info["valve_command"].shape == (2,) and (info["valve_area"] < info["valve_command"]).all()
