"""Soak test: many random episodes with random actions and random realism, through the vector and the single env.

    python benchmarks/soak.py [--episodes 10000] [--width 1000] [--seed 0] [--single-episodes N] [--out FILE]

Every step checks that nothing raises and every observation, reward and numeric ``info`` entry is finite; at
every episode end it checks the energy account of the true state (``impact_gym.physics.kernel``):

    E_kin(0) = E_kin(end) + (U_gas(end) - U_gas(0)) + W_dist + W_contact + residual

(kinetic energy of both objects, the gas internal energy ``(p1 V1 + p2 V2) / (kappa - 1)``, the work of the
disturbance and external forces and the work absorbed by the contact, accumulated by the kernel). Adiabatic
flow through the valve and the leak moves energy between the chambers but keeps their sum, so the residual is
the integrator's error only; ``ENERGY_TOLERANCE`` bounds it relative to the impact energy.

Random realism: ``CHAOS`` has every option of ``impact_gym.realism`` on with wide ranges (drawn per episode),
including 20 % stuck and 20 % reduced-maximum valve faults, and a 30 ms time limit (truncations); a quarter of
the envs use each of ``ideal``, ``lab``, ``harsh`` and ``CHAOS`` (the single-env soak takes them in turn).
``tests/test_soak.py`` runs a smaller count of the same checks in the suite.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

#: Bound on |residual| / E_imp at every episode end (measured worst case is far below; see the test's report).
ENERGY_TOLERANCE = 1e-4

CHAOS = {
    "noise_std": (1e-4, 0.02, 10.0, 5e3, 5e3, 1.0, 1.0, 5e-7, 1e-6),
    "noise_scale": (0.0, 2.0),
    "bias": (5e-4, 0.05, 5.0, 5e3, 5e3, 3.0, 3.0, 1e-6, 0.0),
    "quantization": (2.5e-5, 5e-3, 0.5, 250.0, 250.0, 0.1, 0.1, 1e-8, 0.0),
    "sensor_delay_steps": (0, 3),
    "accel_filter_tau_s": (0.0, 1e-3),
    "valve_tau_s": (0.0, 1e-3),
    "valve_full_stroke_time_s": (0.0, 5e-3),
    "valve_dead_steps": (0, 3),
    "valve_min_opening_frac": (0.0, 0.1),
    "leak_area_m2": (0.0, 5e-6),
    "p_valve_stuck": 0.2,
    "p_valve_reduced": 0.2,
    "fault_time_s": (0.0, 0.03),
    "fault_max_opening_frac": (0.0, 1.0),
}
PROFILES = ("ideal", "lab", "harsh", CHAOS)


def _time_limit(spec) -> float:
    """The CHAOS envs get a short time limit (30 ms) so truncations are soaked too; the others the default."""
    from impact_gym.config import DEFAULT_MAX_EPISODE_TIME_S

    return 0.03 if spec is CHAOS else DEFAULT_MAX_EPISODE_TIME_S


def _energy_residual(sim, rows: np.ndarray, gas_energy0: float) -> np.ndarray:
    """|E_kin(0) - E_kin - dU - W_dist - W_contact| / E_imp of the listed rows of an ``AbsorberBatch``."""
    from impact_gym.physics import kernel as K
    from impact_gym.physics.params import P_EIMP, S_W_CONTACT, S_W_DIST

    e_imp = sim.prm[rows, P_EIMP]
    out, st = sim.out[rows], sim.state[rows]
    left = out[:, K.O_KINETIC] + (out[:, K.O_GAS_ENERGY] - gas_energy0) + st[:, S_W_DIST] + st[:, S_W_CONTACT]
    return np.abs(e_imp - left) / e_imp


def _gas_energy0(absorber) -> float:
    return absorber.pressure0_pa * (absorber.top_volume0_m3 + absorber.bottom_volume0_m3) / (absorber.kappa - 1.0)


def _check_finite(obs, rewards, info, where: str) -> None:
    if not np.isfinite(obs).all():
        raise AssertionError(f"{where}: non-finite observation")
    if not np.isfinite(rewards).all():
        raise AssertionError(f"{where}: non-finite reward")
    for key, value in info.items():
        arr = np.asarray(value)
        if arr.dtype.kind in "fc" and not np.isfinite(arr).all():
            raise AssertionError(f"{where}: non-finite info[{key!r}]")


def random_actions(rng: np.random.Generator, level: np.ndarray) -> np.ndarray:
    """Uniform noise of +-0.5 around a per-env level (uniform in [-1, 0.5]), clipped to [-1, 1], float32.

    Uniform actions over [-1, 1] open the valve to A_max / 2 on average and nearly every episode bottoms out;
    the levels also give episodes that stop, rebound and run long.
    """
    return np.clip(level + rng.uniform(-0.5, 0.5, size=level.shape), -1.0, 1.0).astype(np.float32)


def soak_vector(n_episodes: int, width: int, seed: int = 0, realism=None) -> dict:
    """``n_episodes`` episodes through vector envs of total width ``width`` (random actions, NEXT_STEP resets).

    ``realism`` None: the width is split over one vector env per entry of ``PROFILES``.
    """
    from impact_gym.vector_env import PneumaticAbsorberVectorEnv

    specs = PROFILES if realism is None else (realism,)
    widths = [width // len(specs) + (1 if k < width % len(specs) else 0) for k in range(len(specs))]
    envs = [PneumaticAbsorberVectorEnv(num_envs=w, realism=spec, max_episode_time_s=_time_limit(spec))
            for w, spec in zip(widths, specs, strict=True)]
    u0 = _gas_energy0(envs[0].absorber)
    rng = np.random.default_rng(seed)
    levels = [rng.uniform(-1.0, 0.5, size=(env.num_envs, 1)) for env in envs]
    for k, env in enumerate(envs):
        env.reset(seed=seed + 100_000 * k)
    t0 = time.perf_counter()
    episodes = steps = bottomed = truncated = 0
    worst = 0.0
    per_profile = [0] * len(envs)
    while episodes < n_episodes:
        for k, env in enumerate(envs):
            actions = random_actions(rng, levels[k])
            obs, rewards, term, trunc, info = env.step(actions)
            steps += env.num_envs
            _check_finite(obs, rewards, info, f"vector env {k}")
            done = np.flatnonzero(term | trunc)
            if done.size:
                worst = max(worst, float(_energy_residual(env.simulator, done, u0).max()))
                episodes += done.size
                per_profile[k] += done.size
                bottomed += int(info["bottomed_out"][done].sum())
                truncated += int(trunc[done].sum())
    elapsed = time.perf_counter() - t0
    return {"mode": "vector", "width": width, "episodes": episodes, "env_steps": steps, "seconds": elapsed,
            "episodes_per_profile": per_profile, "bottomed_out": bottomed, "truncated": truncated,
            "worst_energy_residual": worst, "energy_tolerance": ENERGY_TOLERANCE}


def soak_single(n_episodes: int, seed: int = 0) -> dict:
    """``n_episodes`` episodes through single envs (the profiles in turn), random actions."""
    import gymnasium as gym

    import impact_gym

    envs = [gym.make(impact_gym.ENV_ID, realism=spec, max_episode_time_s=_time_limit(spec)) for spec in PROFILES]
    u0 = _gas_energy0(envs[0].unwrapped.absorber)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    steps = bottomed = truncated = 0
    worst = 0.0
    for ep in range(n_episodes):
        env = envs[ep % len(envs)]
        obs, info = env.reset(seed=seed + ep)
        level = rng.uniform(-1.0, 0.5, size=1)
        while True:
            obs, reward, term, trunc, info = env.step(random_actions(rng, level))
            steps += 1
            _check_finite(obs, np.array([reward]), {k: v for k, v in info.items() if k != "scenario"}, "single env")
            if term or trunc:
                break
        bottomed += int(info["bottomed_out"])
        truncated += int(trunc)
        worst = max(worst, float(_energy_residual(env.unwrapped.simulator, np.array([0]), u0)[0]))
    elapsed = time.perf_counter() - t0
    return {"mode": "single", "episodes": n_episodes, "env_steps": steps, "seconds": elapsed,
            "bottomed_out": bottomed, "truncated": truncated, "worst_energy_residual": worst,
            "energy_tolerance": ENERGY_TOLERANCE}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10_000)
    ap.add_argument("--width", type=int, default=1000)
    ap.add_argument("--single-episodes", type=int, default=None, help="single-env episodes (default: --episodes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    results = []
    warm = soak_vector(8, 8, seed=args.seed)  # compile and load the kernels before timing
    del warm
    for res in (soak_vector(args.episodes, args.width, args.seed),
                soak_single(args.single_episodes if args.single_episodes is not None else args.episodes, args.seed)):
        rate = res["env_steps"] / res["seconds"]
        print(f"{res['mode']:>6}: {res['episodes']} episodes, {res['env_steps']} env steps in {res['seconds']:.1f} s "
              f"({rate:,.0f} steps/s); bottomed out {res['bottomed_out']}, truncated {res['truncated']}; "
              f"worst energy residual "
              f"{res['worst_energy_residual']:.2e} E_imp (tolerance {ENERGY_TOLERANCE:g}); no exception, all finite")
        if res["worst_energy_residual"] > ENERGY_TOLERANCE:
            raise SystemExit(f"energy residual above tolerance in the {res['mode']} soak")
        results.append(res)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
