"""Bad env inputs, tried as a user would (issue 15's first attack, rerun): every one must be refused with a clear
one-line error that names the field.

    python benchmarks/bad_inputs.py [--out FILE.json]

Each case builds or drives the env (single and vector) with one bad value: non-finite, negative, huge, of the
wrong type or shape, an unknown name, a reversed range, a probability outside [0, 1]. Counted per case:

- ``clear``: a ``ValueError``/``TypeError`` (or a subclass; for the reset seed, Gymnasium's own
  ``gymnasium.error.Error``) on one line whose message names the field;
- ``unclear``: refused, but with another exception type, several lines, or without the field's name;
- ``accepted``: not refused (or NaN/inf in an observation or reward).

Prints the count of each and every case that is not ``clear``; ``--out`` writes them all as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import impact_gym

ENV_ID = impact_gym.ENV_ID
NAN, INF = math.nan, math.inf
SCENARIO_NUMERIC = ("mass", "velocity", "stiffness", "damping", "friction", "external_force", "second_mass",
                    "second_velocity", "second_time", "contact_stiffness", "contact_damping", "contact_exponent")
SECOND = {"second_mass": 1.0, "second_velocity": 3.0, "second_time": 0.005}


def _scenario_case(field: str, value: Any) -> Callable[[], Any]:
    def run() -> Any:
        sc: dict[str, Any] = {"mass": 5.0, "velocity": 5.0}
        if field.startswith("second_") or field.startswith("contact_"):
            sc.update(SECOND)
        if field == "contact_exponent":
            sc["contact_law"] = "hunt-crossley"
        sc[field] = value
        env = gym.make(ENV_ID)
        return env.reset(seed=0, options={"scenario": sc})
    return run


def _make(**kwargs: Any) -> Callable[[], Any]:
    def run() -> Any:
        env = gym.make(ENV_ID, **kwargs)
        obs, _ = env.reset(seed=0)
        return env.step(np.zeros(1, dtype=np.float32))
    return run


def _step(action: Any) -> Callable[[], Any]:
    def run() -> Any:
        env = gym.make(ENV_ID)
        env.reset(seed=0)
        return env.step(action)
    return run


def _vector(action: Any = None, reset_mask: Any = None, n: int = 4) -> Callable[[], Any]:
    def run() -> Any:
        venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
        if reset_mask is not None:
            return venv.reset(seed=0, options={"reset_mask": reset_mask})
        venv.reset(seed=0)
        return venv.step(action)
    return run


def cases() -> list[tuple[str, str, Callable[[], Any]]]:
    """``(label, field the error must name, call)``."""
    out: list[tuple[str, str, Callable[[], Any]]] = []
    for field in SCENARIO_NUMERIC:
        bad = [NAN, INF, 1e300, "5", [1.0]] + ([] if field == "external_force" else [-1.0])
        for v in bad:
            out.append((f"scenario.{field}={v!r}", field, _scenario_case(field, v)))
    out += [("scenario.contact_law='bogus'", "contact_law", _scenario_case("contact_law", "bogus")),
            ("scenario.contact_bonded='yes'", "contact_bonded", _scenario_case("contact_bonded", "yes")),
            ("scenario.mas=5 (unknown key)", "mas", _scenario_case("mas", 5.0)),
            ("scenario='no-such-preset'", "scenario", lambda: gym.make(ENV_ID).reset(options={"scenario": "nope"})),
            ("scenario=42", "scenario", lambda: gym.make(ENV_ID).reset(options={"scenario": 42}))]
    defaults = impact_gym.AbsorberParams()
    for field in ("piston_diameter_m", "top_volume0_m3", "bottom_volume0_m3", "stroke_m", "pressure0_pa",
                  "temperature0_k", "gas_constant_j_kgk", "discharge_coefficient", "valve_area_max_m2",
                  "stop_stiffness_n_m", "stop_damping_n_s_m2"):
        for v in (NAN, -abs(getattr(defaults, field)), 1e300, "x"):
            out.append((f"absorber.{field}={v!r}", field, _make(absorber={field: v})))
    out.append(("absorber.bogus=1 (unknown key)", "bogus", _make(absorber={"bogus": 1.0})))
    for field, values in (("control_period_s", (NAN, 0.0, -1e-4, 10.0, "x")),
                          ("max_episode_time_s", (NAN, 0.0, -1.0, INF, "x"))):
        for v in values:
            out.append((f"{field}={v!r}", field, _make(**{field: v})))
    out.append(("bogus_kwarg=1", "bogus_kwarg", _make(bogus_kwarg=1)))
    out.append(("realism='bogus'", "realism", _make(realism="bogus")))
    for field, v in (("noise_scale", -1.0), ("noise_scale", NAN), ("sensor_delay_steps", -1),
                     ("sensor_delay_steps", 1.5), ("valve_tau_s", -1e-3), ("valve_tau_s", INF),
                     ("p_valve_stuck", 2.0), ("p_valve_reduced", -0.5), ("fault_time_s", (0.02, 0.01)),
                     ("leak_area_m2", -1e-6), ("valve_min_opening_frac", 1.5), ("bogus", 1.0)):
        out.append((f"realism.{field}={v!r}", field, _make(realism={"profile": "lab", field: v})))
    for field, v in (("mass_kg", (5.0, 1.0)), ("mass_kg", (-1.0, 5.0)), ("velocity_m_s", (NAN, 5.0)),
                     ("velocity_m_s", (1.0, INF)), ("p_elastic", 2.0), ("p_second_impact", -0.1),
                     ("second_time_s", (0.01, 0.001)), ("damping_rel", "x"), ("mass_kg", 5.0), ("bogus", 1.0)):
        out.append((f"randomization.{field}={v!r}", field, _make(randomization={field: v})))
    out += [("action=[nan]", "action", _step(np.array([NAN], dtype=np.float32))),
            ("action=[inf]", "action", _step(np.array([INF], dtype=np.float32))),
            ("action shape (2,)", "action", _step(np.zeros(2, dtype=np.float32))),
            ("action='x'", "action", _step("x")),
            ("action=None", "action", _step(None)),
            ("vector action shape (2, 2) for 4 envs", "action", _vector(np.zeros((2, 2), dtype=np.float32))),
            ("vector action with one nan", "action", _vector(np.array([[0.0], [NAN], [0.0], [0.0]], np.float32))),
            ("vector action shape (3, 1) for 4 envs", "action", _vector(np.zeros((3, 1), dtype=np.float32))),
            ("vector reset_mask of length 3 for 4 envs", "reset_mask", _vector(reset_mask=np.ones(3, dtype=bool))),
            ("vector reset_mask of floats", "reset_mask", _vector(reset_mask=np.ones(4))),
            ("vector num_envs=0", "num_envs",
             lambda: gym.make_vec(ENV_ID, num_envs=0, vectorization_mode="vector_entry_point")),
            ("reset seed=-1", "seed", lambda: gym.make(ENV_ID).reset(seed=-1)),
            ("reset seed='x'", "seed", lambda: gym.make(ENV_ID).reset(seed="x")),
            ("reset options={'bogus': 1}", "bogus", lambda: gym.make(ENV_ID).reset(options={"bogus": 1}))]
    return out


def classify(field: str, call: Callable[[], Any]) -> tuple[str, str]:
    try:
        result = call()
    except (ValueError, TypeError, gym.error.Error) as err:  # gym.error.Error: Gymnasium's own seed checks
        msg = str(err)
        if "\n" in msg.strip():
            return "unclear", f"{type(err).__name__} on several lines: {msg[:160]!r}"
        if field.split(".")[-1].lower() not in msg.lower():
            return "unclear", f"{type(err).__name__} not naming {field!r}: {msg[:160]}"
        return "clear", f"{type(err).__name__}: {msg[:160]}"
    except Exception as err:  # noqa: BLE001 - counted, not hidden
        return "unclear", f"{type(err).__name__}: {str(err)[:160]}"
    flat = [x for x in (result if isinstance(result, tuple) else (result,)) if isinstance(x, (np.ndarray, float))]
    if any(not np.all(np.isfinite(np.asarray(x, dtype=np.float64))) for x in flat):
        return "accepted", "non-finite output"
    return "accepted", "no error"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=None)
    a = p.parse_args()
    rows = []
    for label, field, call in cases():
        verdict, detail = classify(field, call)
        rows.append({"case": label, "field": field, "verdict": verdict, "detail": detail})
    counts = {v: sum(r["verdict"] == v for r in rows) for v in ("clear", "unclear", "accepted")}
    print(f"{len(rows)} bad inputs: {counts['clear']} clear, {counts['unclear']} unclear, "
          f"{counts['accepted']} accepted")
    for r in rows:
        if r["verdict"] != "clear":
            print(f"  {r['verdict']:8s} {r['case']}: {r['detail']}")
    if a.out:
        with open(a.out, "w") as f:
            json.dump({"counts": counts, "cases": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
