"""``render_mode="rgb_array"``: force vs. optimal force, valve opening and displacement so far."""

from __future__ import annotations

import numpy as np

from .physics.params import AbsorberParams


def render_history(history: np.ndarray, absorber: AbsorberParams) -> np.ndarray:
    """RGB image (H, W, 3) uint8 of an episode so far; ``history`` rows are (t, F_abs, F_opt, A_v, u) in SI."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.8), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax_f, ax_v, ax_u = fig.subplots(3, 1, sharex=True)
    if len(history):
        t_ms = history[:, 0] * 1e3
        ax_f.plot(t_ms, history[:, 1], label="F_abs")
        ax_f.plot(t_ms, history[:, 2], "--", label="F_opt (Eq. 29)")
        ax_v.step(t_ms, history[:, 3] * 1e6, where="pre")
        ax_u.plot(t_ms, history[:, 4] * 1e3)
    ax_f.set_ylabel("force [N]")
    ax_f.legend(loc="upper right", fontsize=7)
    ax_v.set_ylabel("valve [mm^2]")
    ax_v.set_ylim(0, absorber.valve_area_max_m2 * 1e6 * 1.05)
    ax_u.set_ylabel("u [mm]")
    ax_u.axhline(absorber.stroke_m * 1e3, color="k", lw=0.5)
    ax_u.set_xlabel("time [ms]")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()
