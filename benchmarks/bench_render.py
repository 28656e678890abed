"""``env.render()`` (``render_mode="rgb_array"``) against the 20 ms frame budget, with references from the same run.

    python benchmarks/bench_render.py [--episodes 3] [--out results/bench_render.json]

Plays the paper presets ``single-nominal`` and ``double-10.4ms`` with a fixed valve opening and renders after
every control step (the frame grows with the episode). Reported, each the median over the frames after the
first of an episode (the first builds the figure):

- ``frame_ms``: one ``env.render()`` of ``impact_gym.rendering`` (a kept figure, lines blitted over its axes);
- ``fresh_figure_ms``: the reference measured in the same run, a new figure drawn and laid out per frame (how
  frames were drawn before), on the same histories;
- ``ratio``: frame / fresh figure, and ``frame_per_step``: frame / one env step of the same run.

Target: ``frame_ms < 20`` (a frame fits a 50 fps video). The machine is shared (2 cores): the JSON records the
load average before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from machine import machine_info  # benchmarks/machine.py, beside this script

import impact_gym
from impact_gym.physics.params import AbsorberParams

TARGET_FRAME_MS = 20.0
SCENARIOS = ("single-nominal", "double-10.4ms")


def fresh_figure_frame(history: np.ndarray, absorber: AbsorberParams) -> np.ndarray:
    """The reference: the whole figure built, laid out and drawn for one frame."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax_f, ax_v, ax_u = fig.subplots(3, 1, sharex=True)
    t_ms = history[:, 0] * 1e3
    ax_f.plot(t_ms, history[:, 1], label="F_abs")
    ax_f.plot(t_ms, history[:, 2], "--", label="F_opt (Eq. 29)")
    ax_v.step(t_ms, history[:, 3] * 1e6, where="pre")
    ax_u.plot(t_ms, history[:, 4] * 1e3)
    ax_f.legend(loc="upper right", fontsize=7)
    ax_v.set_ylim(0, absorber.valve_area_max_m2 * 1e6 * 1.05)
    ax_u.axhline(absorber.stroke_m * 1e3, color="k", lw=0.5)
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def measure(episodes: int, reference_every: int = 10) -> dict[str, float]:
    frames, steps, fresh = [], [], []
    for k in range(episodes):
        for name in SCENARIOS:
            env = gym.make(impact_gym.ENV_ID, render_mode="rgb_array")
            env.reset(seed=k, options={"scenario": name})
            env.render()  # the first frame builds the figure
            done, n = False, 0
            while not done:
                t0 = time.perf_counter()
                _, _, terminated, truncated, _ = env.step(np.array([-0.1], dtype=np.float32))
                steps.append(time.perf_counter() - t0)
                done = terminated or truncated
                t0 = time.perf_counter()
                env.render()
                frames.append(time.perf_counter() - t0)
                n += 1
                if n % reference_every == 0:  # the slow reference on every 10th history, interleaved
                    history = np.array(env.unwrapped._history)
                    t0 = time.perf_counter()
                    fresh_figure_frame(history, env.unwrapped.config.absorber)
                    fresh.append(time.perf_counter() - t0)
            env.close()
    frame_ms = statistics.median(frames) * 1e3
    fresh_ms = statistics.median(fresh) * 1e3
    step_ms = statistics.median(steps) * 1e3
    return {"frames": len(frames), "frame_ms": frame_ms, "fresh_figure_ms": fresh_ms,
            "ratio": frame_ms / fresh_ms, "step_ms": step_ms, "frame_per_step": frame_ms / step_ms}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--out", default="results/bench_render.json")
    args = p.parse_args(argv)
    load_before = os.getloadavg()
    res = measure(args.episodes)
    res["target_frame_ms"] = TARGET_FRAME_MS
    res["meets_target"] = res["frame_ms"] < TARGET_FRAME_MS
    res["machine"] = machine_info(load_before, os.getloadavg())
    print(f"render: {res['frame_ms']:.1f} ms a frame (target < {TARGET_FRAME_MS:.0f} ms: "
          f"{'met' if res['meets_target'] else 'NOT met'}) over {res['frames']} frames; a fresh figure per frame "
          f"{res['fresh_figure_ms']:.1f} ms (ratio {res['ratio']:.3f}); an env step {res['step_ms']:.3f} ms")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
