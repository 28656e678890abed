"""``render_mode="rgb_array"``: force vs. optimal force, valve opening and displacement so far.

One figure per absorber is kept (``HistoryRenderer``) and a frame redraws only its lines over the saved axes
(blitting): building a matplotlib figure and laying it out per frame cost about 50x more. The axes grow by
doubling when the episode outgrows them (time, force), which redraws them once; the valve and displacement axes
are fixed to the absorber's range. ``benchmarks/bench_render.py`` measures a frame against the 20 ms budget.
"""

from __future__ import annotations

import numpy as np

from .physics.params import AbsorberParams

_T0_MS = 10.0  # the time axis starts at 10 ms and doubles
_F0_N = 500.0  # the force axis starts at 500 N and doubles


class HistoryRenderer:
    """The figure of one absorber; ``render(history)`` draws an episode so far into an RGB array."""

    def __init__(self, absorber: AbsorberParams) -> None:
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=(6.4, 4.8), dpi=80)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax_f, self.ax_v, self.ax_u = self.fig.subplots(3, 1, sharex=True)
        # animated: the full draw leaves them out, so the saved background holds the axes only.
        (self.f_abs,) = self.ax_f.plot([], [], label="F_abs", animated=True)
        (self.f_opt,) = self.ax_f.plot([], [], "--", label="F_opt (Eq. 29)", animated=True)
        (self.valve,) = self.ax_v.plot([], [], drawstyle="steps-pre", animated=True)
        (self.disp,) = self.ax_u.plot([], [], animated=True)
        self.ax_f.set_ylabel("force [N]")
        self.ax_f.legend(loc="upper right", fontsize=7)
        self.ax_v.set_ylabel("valve [mm^2]")
        self.ax_v.set_ylim(0, absorber.valve_area_max_m2 * 1e6 * 1.05)
        self.ax_u.set_ylabel("u [mm]")
        self.ax_u.set_ylim(0, absorber.stroke_m * 1e3 * 1.05)
        self.ax_u.axhline(absorber.stroke_m * 1e3, color="k", lw=0.5)
        self.ax_u.set_xlabel("time [ms]")
        self.ax_u.set_xlim(0, _T0_MS)
        self.ax_f.set_ylim(0, _F0_N)
        self.fig.tight_layout()
        self._background = None

    def _fit(self, t_end_ms: float, f_max_n: float) -> None:
        """Time and force axes of the smallest doubling that holds the data (so they only grow within an episode
        and start small again with the next); a new background when they change."""
        t_top, f_top = _T0_MS, _F0_N
        while t_end_ms > t_top:
            t_top *= 2.0
        while f_max_n > f_top:
            f_top *= 2.0
        if (t_top, f_top) != (self.ax_u.get_xlim()[1], self.ax_f.get_ylim()[1]) or self._background is None:
            self.ax_u.set_xlim(0, t_top)
            self.ax_f.set_ylim(0, f_top)
            self.fig.tight_layout()  # the tick labels' widths change with the limits
            self.canvas.draw()
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def render(self, history: np.ndarray) -> np.ndarray:
        """RGB image (H, W, 3) uint8; ``history`` rows are (t, F_abs, F_opt, A_v, u) in SI."""
        history = np.asarray(history, dtype=float).reshape(-1, 5)
        t_ms = history[:, 0] * 1e3
        forces = history[:, 1:3]
        finite = forces[np.isfinite(forces)]
        self._fit(float(t_ms.max()) if t_ms.size else 0.0, float(finite.max()) if finite.size else 0.0)
        self.canvas.restore_region(self._background)
        for line, y in ((self.f_abs, history[:, 1]), (self.f_opt, history[:, 2]), (self.valve, history[:, 3] * 1e6),
                        (self.disp, history[:, 4] * 1e3)):
            line.set_data(t_ms, y)
            line.axes.draw_artist(line)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


_RENDERERS: dict[tuple[float, float], HistoryRenderer] = {}


def render_history(history: np.ndarray, absorber: AbsorberParams) -> np.ndarray:
    """RGB image (H, W, 3) uint8 of an episode so far; ``history`` rows are (t, F_abs, F_opt, A_v, u) in SI.

    The figure is kept per absorber range (valve opening, stroke) and reused from frame to frame."""
    key = (float(absorber.valve_area_max_m2), float(absorber.stroke_m))
    if key not in _RENDERERS:
        _RENDERERS[key] = HistoryRenderer(absorber)
    return _RENDERERS[key].render(history)
