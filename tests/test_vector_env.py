"""The native vector env: ``make_vec``, equality with single envs through NEXT_STEP autoresets, the parallel
kernel, and the ``scenarios`` / ``reset_mask`` options."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from lockstep import compare_vector_with_singles, make_vec

import impact_gym
from impact_gym import PRESETS, decode_observation
from impact_gym.physics import kernel as K
from impact_gym.physics.params import N_STATE
from impact_gym.vector_env import PARALLEL_MIN_ENVS, PneumaticAbsorberVectorEnv


def test_make_vec_with_the_vector_entry_point() -> None:
    envs = make_vec(3)
    assert isinstance(envs.unwrapped, PneumaticAbsorberVectorEnv) and envs.num_envs == 3
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.single_observation_space == gym.make(impact_gym.ENV_ID).observation_space
    assert envs.single_action_space == gym.make(impact_gym.ENV_ID).action_space
    obs, info = envs.reset(seed=0)
    assert obs.shape == (3, 9) and obs.dtype == np.float32 and envs.observation_space.contains(obs)
    obs, rew, te, tr, info = envs.step(np.zeros((3, 1), dtype=np.float32))
    assert rew.shape == (3,) and rew.dtype == np.float64 and te.dtype == np.bool_ and tr.dtype == np.bool_
    assert info["displacement"].shape == (3,)
    # The "module:" string form imports the package itself.
    envs2 = gym.make_vec("impact_gym:ImpactGym/PneumaticAbsorber-v1", num_envs=2,
                         vectorization_mode="vector_entry_point")
    assert envs2.reset(seed=0)[0].shape == (2, 9)


def test_sub_env_i_equals_a_single_env_seeded_with_seed_plus_i_through_autoresets() -> None:
    # A short time limit mixes truncations with terminations; each sub-env goes through several episodes.
    ended = compare_vector_with_singles(4, 1000, seed=42, max_episode_time_s=0.03)
    assert ended >= 4 * 3


def test_parallel_kernel_vector_env_equals_single_envs() -> None:
    n = PARALLEL_MIN_ENVS + 8
    assert make_vec(n).unwrapped.simulator._step is K.step_batch_parallel  # the parallel path is under test
    ended = compare_vector_with_singles(n, 260, seed=7)
    assert ended >= n // 4


def test_parallel_kernel_equals_serial_kernel_bit_for_bit() -> None:
    # Random scenarios including double impacts and disturbances, random valve areas, many steps.
    n = 128
    envs = make_vec(n, randomization={"p_second_impact": 0.5, "p_friction": 0.5, "p_external": 0.5})
    envs.reset(seed=3)
    sim = envs.unwrapped.simulator
    state_a, state_b = sim.state.copy(), sim.state.copy()
    prm = sim.prm.copy()
    out_a, out_b = np.zeros((n, K.N_OUT)), np.zeros((n, K.N_OUT))
    rng = np.random.default_rng(0)
    assert state_a.shape == (n, N_STATE)
    for _ in range(200):
        area = rng.uniform(0.0, 0.5, n) * sim.absorber.valve_area_max_m2
        K.step_batch(state_a, prm, area, sim.dt, out_a)
        K.step_batch_parallel(state_b, prm, area, sim.dt, out_b)
        assert state_a.tobytes() == state_b.tobytes()
        assert out_a.tobytes() == out_b.tobytes()
    assert np.isfinite(state_a).all() and (state_a[:, 0] > 0.02).all()  # the absorbers did move


def test_reset_option_scenarios_gives_one_scenario_each() -> None:
    envs = make_vec(3)
    names = ["single-nominal", "double-6.8ms", "single-viscous"]
    custom = {"mass": 7.0, "velocity": 3.5}
    obs, info = envs.reset(seed=0, options={"scenarios": [names[0], names[1], custom]})
    sim = envs.unwrapped.simulator
    assert sim.scenarios[0] == PRESETS["single-nominal"] and sim.scenarios[1] == PRESETS["double-6.8ms"]
    assert sim.scenarios[2].mass == 7.0
    np.testing.assert_allclose(decode_observation(obs)["velocity_m_s"], [5.0, 4.5, 3.5], rtol=1e-6)
    np.testing.assert_allclose(info["kinetic_energy"], [62.5, 0.5 * 4 * 4.5**2 + 0.5 * 2 * 5**2, 0.5 * 7 * 3.5**2])
    # The same scenario for all.
    obs, _ = envs.reset(options={"scenario": "single-elastic"})
    assert all(s == PRESETS["single-elastic"] for s in sim.scenarios)
    with pytest.raises(ValueError, match="3 scenarios"):
        envs.reset(options={"scenarios": names[:2]})
    with pytest.raises(ValueError, match="mass"):
        envs.reset(options={"scenarios": [names[0], names[1], {"mass": -1.0, "velocity": 1.0}]})
    with pytest.raises(ValueError, match="scenarios_typo"):
        envs.reset(options={"scenarios_typo": names})


def test_reset_mask_resets_only_the_masked_sub_envs() -> None:
    envs = make_vec(4)
    envs.reset(seed=10)
    for _ in range(30):
        obs, *_ = envs.step(np.full((4, 1), -0.6, dtype=np.float32))
    mask = np.array([True, False, True, False])
    new_obs, info = envs.reset(seed=100, options={"reset_mask": mask})
    assert new_obs[1].tobytes() == obs[1].tobytes() and new_obs[3].tobytes() == obs[3].tobytes()
    assert (decode_observation(new_obs[mask])["time_s"] == 0.0).all()
    assert (decode_observation(new_obs[~mask])["time_s"] > 0.0).all()
    # The masked ones were reseeded with seed + i, exactly like a fresh single env.
    for i in np.flatnonzero(mask):
        single_obs, _ = gym.make(impact_gym.ENV_ID).reset(seed=100 + int(i))
        assert single_obs.tobytes() == new_obs[i].tobytes()
    # The unmasked ones carry on as if nothing happened.
    ref = make_vec(4)
    ref.reset(seed=10)
    for _ in range(31):
        ref_obs, *_ = ref.step(np.full((4, 1), -0.6, dtype=np.float32))
    cont, *_ = envs.step(np.full((4, 1), -0.6, dtype=np.float32))
    assert cont[1].tobytes() == ref_obs[1].tobytes() and cont[3].tobytes() == ref_obs[3].tobytes()
    # A mask with a scenario option, and a bad mask.
    envs.reset(options={"reset_mask": [False, True, False, False], "scenario": "double-13.4ms"})
    assert envs.unwrapped.simulator.scenarios[1] == PRESETS["double-13.4ms"]
    assert envs.unwrapped.simulator.scenarios[0] != PRESETS["double-13.4ms"]
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": [True, False]})


def test_vector_env_validates_actions_and_arguments() -> None:
    envs = make_vec(2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 1), dtype=np.float32))
    envs.reset(seed=0)
    for bad in ([[0.0], [np.nan]], [[0.0], [1.2]], [[0.0]], [[np.inf], [0.0]]):
        with pytest.raises(ValueError, match="action"):
            envs.step(np.array(bad, dtype=np.float32))
    envs.step(np.array([[1.0], [-1.0]], dtype=np.float32))  # the bounds are fine
    with pytest.raises(ValueError, match="control_period_s"):
        make_vec(2, control_period_s=1.0)
    with pytest.raises(ValueError, match="bogus"):
        make_vec(2, randomization={"bogus": (0, 1)})
    with pytest.raises(ValueError, match="seed"):
        envs.reset(seed=[1, 2, 3])


def test_parallel_switch_gives_bit_identical_results() -> None:
    runs = []
    for parallel in (True, False):
        venv = gym.make_vec(impact_gym.ENV_ID, num_envs=8, vectorization_mode="vector_entry_point", parallel=parallel)
        assert venv.unwrapped.simulator._step is (K.step_batch_parallel if parallel else K.step_batch)
        obs, _ = venv.reset(seed=3)
        rng = np.random.default_rng(0)
        trace = [obs]
        for _ in range(50):
            obs, rew, *_ = venv.step(rng.uniform(-1, 1, (8, 1)).astype(np.float32))
            trace.append(obs)
            trace.append(rew)
        runs.append(trace)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="parallel"):
        gym.make_vec(impact_gym.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", parallel="yes")


def test_first_reset_must_load_every_sub_env() -> None:
    """A first reset whose mask leaves a sub-env out would leave it without an episode (the kernel then divided
    by zero on the next step): refused, naming the sub-env, before anything changes."""
    envs = make_vec(3)
    with pytest.raises(ValueError, match=r"reset_mask leaves sub-env\(s\) \[1\] out.*never been reset"):
        envs.reset(seed=0, options={"reset_mask": [True, False, True]})
    with pytest.raises(RuntimeError, match="reset"):  # the refused reset started nothing
        envs.step(np.zeros((3, 1)))
    obs, _ = envs.reset(seed=0)
    ref, _ = make_vec(3).reset(seed=0)
    assert obs.tobytes() == ref.tobytes()  # the refused reset did not touch the seeds either
    envs.reset(seed=5, options={"reset_mask": [False, True, False]})  # every sub-env has an episode now
    out = envs.step(np.zeros((3, 1)))
    assert np.isfinite(out[0]).all()


def _run(envs, actions, bad_at: int | None = None, bad=None):
    obs = []
    for k, a in enumerate(actions):
        if k == bad_at:
            with pytest.raises((ValueError, FloatingPointError)):
                bad(envs)
        o, r, term, trunc, _ = envs.step(a)
        obs.append((o.copy(), r.copy(), term.copy(), trunc.copy()))
    return obs


@pytest.mark.parametrize("realism", [None, "lab"])
def test_a_refused_step_advances_no_sub_env(realism, monkeypatch) -> None:
    """A bad action in one sub-env, or a kernel result refused for one sub-env, leaves every sub-env where it
    was: the run then continues exactly as one that never made the bad call (no sub-env skips a step)."""
    kwargs = {"realism": realism} if realism else {}
    rng = np.random.default_rng(1)
    actions = [rng.uniform(-1, -0.2, (4, 1)) for _ in range(40)]
    ref = make_vec(4, **kwargs)
    ref.reset(seed=11)
    expected = _run(ref, actions)

    def bad_action(envs):
        a = np.zeros((4, 1))
        a[2] = np.nan
        with pytest.raises(ValueError, match=r"sub-env\(s\) \[2\].*no sub-env was stepped"):
            envs.step(a)
        raise ValueError("refused")

    sim = None

    def failing_kernel(envs):
        real = sim._step

        def step_then_fail(state, prm, area, dt, out):
            real(state, prm, area, dt, out)
            state[3, 0] = np.nan  # as if sub-env 3 diverged, after the kernel advanced all of them
            return 1  # the kernel's count of failed rows (``kernel.step_batch``)

        monkeypatch.setattr(sim, "_step", step_then_fail)
        try:
            with pytest.raises(FloatingPointError, match=r"env\(s\) \[3\]"):
                envs.step(np.full((4, 1), -0.5))
        finally:
            monkeypatch.setattr(sim, "_step", real)
        raise FloatingPointError("refused")

    for bad in (bad_action, failing_kernel):
        envs = make_vec(4, **kwargs)
        envs.reset(seed=11)
        sim = envs.unwrapped.simulator
        got = _run(envs, actions, bad_at=17, bad=bad)
        for (o, r, te, tr), (eo, er, ete, etr) in zip(got, expected, strict=True):
            assert o.tobytes() == eo.tobytes() and r.tobytes() == er.tobytes()
            assert (te == ete).all() and (tr == etr).all()


def test_action_shapes_are_checked_exactly() -> None:
    envs = make_vec(4)
    envs.reset(seed=0)
    for shape in ((2, 2), (1, 4), (4, 1, 1), (8,), ()):
        with pytest.raises(ValueError, match=r"action must have shape \(4, 1\) or \(4,\)"):
            envs.step(np.zeros(shape))
    envs.step(np.zeros((4, 1)))
    envs.step(np.zeros(4))
    env = gym.make(impact_gym.ENV_ID)
    env.reset(seed=0)
    for shape in ((1, 1), (2,)):
        with pytest.raises(ValueError, match=r"action must have shape \(1,\) or \(\)"):
            env.step(np.zeros(shape))
    env.step(np.zeros(1))
    env.step(np.float32(0.0))
