"""Robustness under bad input: a soak of random episodes with random actions and random realism (no exception,
nothing non-finite, the energy accounted for), and bit-identical results across processes.

The suite runs 1000 episodes through a 1000-wide vector env (about 12 s on one core) and 40 through single envs;
``python benchmarks/soak.py`` runs the full 10 000 through both and prints the throughput (see its docstring).
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import os
from pathlib import Path

import numpy as np
import pytest

_SOAK_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "soak.py"
_spec = importlib.util.spec_from_file_location("impact_gym_soak", _SOAK_PATH)
soak = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(soak)


@pytest.mark.slow
def test_soak_vector_env_random_actions_random_realism() -> None:
    res = soak.soak_vector(1000, 1000, seed=0)
    print(f"\nvector soak: {res}")
    assert res["episodes"] >= 1000
    assert min(res["episodes_per_profile"]) >= 150  # ideal, lab, harsh and the all-on CHAOS realism
    assert res["worst_energy_residual"] < soak.ENERGY_TOLERANCE
    assert 0 < res["bottomed_out"] < res["episodes"]  # the random actions cover both outcomes ...
    assert res["truncated"] > 0  # ... and the time limit


@pytest.mark.slow
def test_soak_single_env_random_actions_random_realism() -> None:
    res = soak.soak_single(40, seed=1)
    print(f"\nsingle soak: {res}")
    assert res["worst_energy_residual"] < soak.ENERGY_TOLERANCE


def test_energy_account_detects_an_error() -> None:
    # The residual the soak bounds is live: 1 % of the impact energy booked wrongly shows as 1e-2.
    from impact_gym.physics.params import P_EIMP, S_W_DIST
    from impact_gym.vector_env import PneumaticAbsorberVectorEnv

    env = PneumaticAbsorberVectorEnv(num_envs=2, realism="harsh")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.full((2, 1), -0.5, dtype=np.float32))
    sim = env.simulator
    u0 = soak._gas_energy0(env.absorber)
    rows = np.arange(2)
    assert soak._energy_residual(sim, rows, u0).max() < 1e-6
    sim.state[0, S_W_DIST] += 0.01 * sim.prm[0, P_EIMP]
    assert soak._energy_residual(sim, rows, u0)[0] == pytest.approx(0.01, rel=1e-4)


def test_random_garbage_actions_are_rejected_cleanly_with_realism() -> None:
    import gymnasium as gym

    import impact_gym

    env = gym.make(impact_gym.ENV_ID, realism="harsh")
    env.reset(seed=0)
    for bad in (np.array([np.nan], np.float32), np.array([np.inf], np.float32), np.array([1.5], np.float32),
                np.zeros(2, np.float32)):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    obs, r, *_ = env.step(np.array([0.0], np.float32))  # the env is still usable
    assert np.isfinite(obs).all() and np.isfinite(r)


# ---------------------------------------------------------------------------------------------- processes
_DIGEST = """
import hashlib
import numpy as np
import gymnasium as gym
import impact_gym


def digest(kind, realism, seed):
    h = hashlib.sha256()
    rng = np.random.default_rng(seed)
    if kind == "single":
        env = gym.make(impact_gym.ENV_ID, realism=realism, max_episode_time_s=0.02)
        obs, info = env.reset(seed=seed)
        h.update(obs.tobytes())
        for _ in range(600):
            obs, r, te, tr, info = env.step(rng.uniform(-1.0, 0.0, 1).astype(np.float32))
            h.update(obs.tobytes() + np.float64(r).tobytes() + np.float64(info["force_abs"]).tobytes())
            if te or tr:
                obs, info = env.reset()
                h.update(obs.tobytes())
    else:  # 80 envs: the parallel kernel
        envs = gym.make_vec(impact_gym.ENV_ID, num_envs=80, vectorization_mode="vector_entry_point",
                            realism=realism, max_episode_time_s=0.02)
        obs, info = envs.reset(seed=seed)
        h.update(obs.tobytes())
        for _ in range(300):
            obs, r, te, tr, info = envs.step(rng.uniform(-1.0, 0.0, (80, 1)).astype(np.float32))
            h.update(obs.tobytes() + r.tobytes() + te.tobytes() + tr.tobytes() + info["force_abs"].tobytes())
    return h.hexdigest()


CASES = [(kind, realism, 7) for kind in ("single", "vector") for realism in (None, "harsh")]
if "out" in globals():
    out.put([digest(*case) for case in CASES])
"""


def test_same_seed_is_bit_identical_in_a_spawned_process() -> None:
    ns: dict = {}
    exec(_DIGEST, ns)  # the same code here and in the child
    here = [ns["digest"](*case) for case in ns["CASES"]]
    assert len(set(here)) == len(here)  # the cases differ from each other
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    # A different hash seed and a single numba thread in the child: neither may change a bit.
    old = {k: os.environ.get(k) for k in ("PYTHONHASHSEED", "NUMBA_NUM_THREADS")}
    os.environ.update(PYTHONHASHSEED="12345", NUMBA_NUM_THREADS="1")
    try:
        proc = ctx.Process(target=exec, args=(_DIGEST, {"out": queue}))
        proc.start()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    try:
        there = queue.get(timeout=180)
    finally:
        proc.join(timeout=60)
    assert proc.exitcode == 0
    assert there == here
