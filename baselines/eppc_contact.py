"""EPPC with a contact observer (``"eppc-contact"``): EPPC that identifies object II from the contact itself.

Why. The paper's identification (Eq. 36, ``M_eq = -F_p / a``) sees only what touches object I. When object II
bounces off (a softly damped contact, paper Fig. 7), ``M_eq`` falls back to object I's mass, EPPC eases the
force, and object II returns late, with little stroke left: 1.2-2.6x the oracle's peak on the five soft-contact
presets (README). Yet object I's own motion while object II touches it carries what is missing: the
contact force on object I is observable, and its time course is set by object II's mass and velocity.

What it adds to ``EPPC`` (``baselines.eppc``), from the observation only (a prior *model* of the objects, never
the simulator's state):

1. *Object I's model*, before any contact: least squares over every step so far of
   ``-F_p = M_I a + k u + c v + F_0``, object I's mass and a linear disturbance (spring, damper, and, while
   the object moves, constant friction and external force: the disturbance kinds of ``RandomizationSpec``).
2. *Contact detection*: the contact-force estimate ``F_c = M_I a + F_p + F_dist(u, v)`` rises above
   ``contact_threshold_n + contact_threshold_rel * F_p`` (20 N + 2 %). Then object I's model is frozen.
3. *Identification of object II* from the steps in contact (contact force above ``contact_threshold_n``),
   up to ``identification_window_s`` (15 ms) of them, across bounces: object II is a free mass ``M_II``
   arriving at ``v_II`` with a spring-damper contact ``F_c = k_c delta + c_c d delta/dt``,
   ``delta = u_II - u_I``. With ``t0`` the last step before the first contact, ``tau = t - t0``, the impulse
   ``I1 = integral F_c dt`` (from object I's momentum, ``M_I (v - v0) + integral (F_p + F_dist) dt``, exact
   across the force jump of a damped contact), ``I2 = integral I1 dt``, ``W = u - u0 - v0 tau`` and
   ``Wd = v - v0``, object II's motion ``u_II = u_II(t0) + v_II tau - I2 / M_II`` gives the contact law

       F_c = k_c v_rel tau + C - k_c (I2 / M_II + W) - c_c (I1 / M_II + Wd),   v_rel = v_II - v0,

   linear in ``(k_c v_rel, C, k_c, c_c)`` for a given ``M_II``: the estimate is the ``M_II`` whose linear fit
   leaves the least residual (variable projection, ``fit_contact``), then ``v_II = v0 + v_rel``. It is used
   when the rms residual is within ``fit_tolerance`` (5 %) of the largest contact force, ``k_c > 0``,
   ``v_rel > 0``, the relative standard errors of ``M_II`` and ``v_II`` (from the residual) within
   ``max_rel_error`` (5 %), and two consecutive fits agree within ``agreement`` (2 %). Refits with more samples
   (every ``REFIT_EVERY`` steps in contact) replace it when they agree with the previous refit and their
   standard error is no larger. With ideal sensors object
   II is identified within 0.1 % during its first contact, 1-4 ms after it arrives (the 13 presets).
4. *Target*: object II's velocity now is ``v_II - I1 / M_II`` (its momentum less the impulse it has given
   object I, every later contact included), the pair's centre-of-mass velocity
   ``v_c = (M_I v + M_II v_II(t)) / (M_I + M_II)``, the total force that stops the pair at the stroke end
   ``F_tot = (M_I + M_II) v_c^2 / (2 (d - u))`` (the oracle's target, from estimates) and the pneumatic target
   ``F* = F_tot - F_dist(u, v)``. EPPC tracks ``F*`` with its own prediction, constraints and termination:
   the observer hands it the acceleration ``-F_p mu`` with ``mu = v^2 / (2 (d - u) F*)``, for which Eq. (37)
   returns ``F*`` (the way ``docs/experiments/eppc_identification.py`` feeds its filtered masses).

Until object II is identified the controller is EPPC to the bit: single impacts, and double impacts before
the contact, are EPPC's. If no fit ever counts (no contact, or one the model does not describe) it stays EPPC.

Limits. The contact law is the model's assumption: a contact of another form (Hertzian, plastic) fits worse,
and then the observer leaves EPPC alone, or, if the fit passes, steers by a biased estimate. The estimates come
from object I's acceleration and position over a few milliseconds, so they need clean sensors: under the
``lab`` and ``harsh`` realism profiles (noise, a low-passed accelerometer, delay) they degrade (README,
"Real sensors and valves").

``memory`` holds EPPC's entries plus ``second_mass_estimate`` [kg] and ``second_velocity_estimate`` [m/s]
(``nan`` until identified), ``contact_detected`` and ``object_mass_estimate`` [kg] (``M_I`` of step 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .eppc import C_F_MIN, C_V_STOP, EPPC

#: Column scales of object I's regression rows ``(a, u, v, 1)``: entries of order one for the paper's absorber.
_FREE_SCALE = np.array([1e-2, 1e2, 1.0, 1.0])
#: Contact means a contact-force estimate above this many times the noise of object I's fit (rms residual).
NOISE_FACTOR = 6.0
#: Once object II is identified, the fit is refined at every this many steps in contact (it costs 0.1-0.2 ms).
REFIT_EVERY = 8
#: A fit needs a contact force of at least this many times the threshold among its steps.
CONTACT_PEAK_FACTOR = 5.0


@dataclass
class ContactObserverState:
    """Per-episode state of the observer (kept in the controller's memory)."""

    # Normal equations of object I's regression, rows (a, u, v, 1) in _FREE_SCALE units against -F_p.
    gram: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    moment: np.ndarray = field(default_factory=lambda: np.zeros(4))
    sum_squares: float = 0.0  # of -F_p [N^2]
    free_steps: int = 0
    residual_n: float = 0.0  # rms residual of object I's fit [N]: the sensors' noise as the observer sees it
    object_model: np.ndarray | None = None  # (M_I, k, c, F_0) in _FREE_SCALE units
    reference: tuple[float, float, float] | None = None  # (t, u, v) of the last step before the contact
    contact: tuple[float, float, float] | None = None  # (t0, u0, v0): the reference step, once in contact
    last_time_s: float = math.nan
    integrals: tuple[float, float, float] = (0.0, 0.0, math.nan)  # (P, Q, F_p + F_dist at the last step)
    # Row 0: the reference (t0, u0, v0, 0, 0, 0); then the samples in contact (t, u, v, F_c, I1, I2).
    fit_rows: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    n_fit: int = 0
    candidate: tuple[float, float, float] | None = None  # the last fit, used once the next one agrees
    second: tuple[float, float, float] | None = None  # (M_II [kg], v_II [m/s], relative standard error)

    def object_mass_kg(self) -> float:
        return math.nan if self.object_model is None else float(self.object_model[0] * _FREE_SCALE[0])

    def disturbance_n(self, u: float, v: float) -> float:
        """``k u + c v + F_0`` [N] of object I's model (opposing the motion; 0 without a model)."""
        if self.object_model is None:
            return 0.0
        m = self.object_model * _FREE_SCALE
        return float(m[1] * u + m[2] * v + m[3])


def fit_object_model(gram: np.ndarray, moment: np.ndarray) -> np.ndarray:
    """Least-squares ``(M_I, k, c, F_0)`` (in ``_FREE_SCALE`` units) from the normal equations of module step 1.

    The minimum-norm solution where the steps so far do not tell the terms apart (a constant deceleration
    looks like a mass as much as like a constant force).
    """
    return np.linalg.lstsq(gram, moment, rcond=None)[0]


#: Log-spaced masses of the coarse search of ``fit_contact`` (then a fine one around the best, then a parabola).
_GRID_POINTS = 48


def _profile(nus: np.ndarray, parts: tuple[np.ndarray, ...], yy: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual sum of squares [N^2] of the linear fit at each inverse mass ``nu`` [1/kg] (batched): ``(rss, theta,
    inverse of the normal matrix)``; ``theta`` = ``(k_c v_rel, C, k_c, c_c)`` in the scaled columns."""
    a0, a1, a2, b0, b1 = parts
    a = a0 + nus[:, None, None] * a1 + (nus * nus)[:, None, None] * a2
    b = b0 + nus[:, None] * b1
    d = np.sqrt(np.einsum("nii->ni", a))
    d[d == 0.0] = 1.0
    outer = d[:, :, None] * d[:, None, :]
    try:
        inv = np.linalg.inv(a / outer) / outer
    except np.linalg.LinAlgError:  # a singular fit (too few distinct samples): least-norm
        inv = np.linalg.pinv(a / outer) / outer
    theta = np.einsum("nij,nj->ni", inv, b)
    return yy - np.einsum("ni,ni->n", theta, b), theta, inv


def _direct_rss(base: np.ndarray, y: np.ndarray, transform: np.ndarray) -> float:
    """Residual sum of squares [N^2] of the linear fit on the columns ``base @ transform``, from the residual."""
    x = base @ transform
    scale = np.abs(x).max(axis=0)
    scale[scale == 0.0] = 1.0
    theta = np.linalg.lstsq(x / scale, y, rcond=None)[0]
    resid = y - (x / scale) @ theta
    return float(resid @ resid)


def fit_contact(samples: np.ndarray, fit_tolerance: float, mass_range_kg: tuple[float, float],
                max_rel_error: float = 0.05) -> tuple[float, float, float] | None:
    """``(M_II [kg], v_II [m/s], relative standard error)`` from the contact samples ``(t, u, v, F_c, I1, I2)``
    (module step 3), or None.

    Row 0 is the reference step before the contact (it fixes ``t0, u0, v0``; the law does not hold there).
    Variable projection: for a given ``M_II`` the law is linear in ``(k_c v_rel, C, k_c, c_c)``, so ``M_II`` is the
    one-dimensional minimum of that fit's residual (a log-spaced search over ``mass_range_kg``, a finer one around
    the best, a parabola through the three best), and ``v_rel`` follows from the linear fit there. (Fitting the
    six lifted products directly is far worse conditioned: over one contact their columns are nearly dependent.)
    None unless the rms residual is within ``fit_tolerance`` of the largest contact force and both estimates
    have a relative standard error (from the residual: ``var(log M_II) = 2 s^2 / RSS''``) within
    ``max_rel_error``.
    """
    t0, u0, v0 = samples[0, 0], samples[0, 1], samples[0, 2]
    s = samples[1:]
    n = len(s)
    y = s[:, 3]
    peak = float(np.max(np.abs(y))) if n else 0.0
    if n < 6 or not peak > 0.0:
        return None
    tau = s[:, 0] - t0
    base = np.column_stack([tau, np.ones_like(tau), s[:, 5], s[:, 1] - u0 - v0 * tau, s[:, 4], s[:, 2] - v0])
    scale = np.abs(base).max(axis=0)
    scale[scale == 0.0] = 1.0
    base /= scale
    gram, moment = base.T @ base, base.T @ y
    # The fit's columns (tau, 1, -(I2 / M + W), -(I1 / M + Wd)) = base @ (t_0 + nu t_1), nu = 1 / M, so its
    # normal matrix is a quadratic in nu: one pass over the samples serves every mass tried.
    t_0, t_1 = np.zeros((6, 4)), np.zeros((6, 4))
    t_0[0, 0], t_0[1, 1], t_0[3, 2], t_0[5, 3] = scale[0], scale[1], -scale[3], -scale[5]
    t_1[2, 2], t_1[4, 3] = -scale[2], -scale[4]
    cross = t_0.T @ gram @ t_1
    parts = (t_0.T @ gram @ t_0, cross + cross.T, t_1.T @ gram @ t_1, t_0.T @ moment, t_1.T @ moment)
    yy = float(y @ y)
    lo, hi = math.log(mass_range_kg[0] if mass_range_kg[0] > 0.0 else 1e-3), math.log(mass_range_kg[1])
    grid = np.linspace(lo, hi, _GRID_POINTS)
    for _ in range(2):  # coarse, then fine around the best
        rss = _profile(np.exp(-grid), parts, yy)[0]
        i = int(np.argmin(rss))
        if i in (0, len(grid) - 1):
            return None  # at the edge of the plausible range: not a minimum
        grid = np.linspace(grid[i - 1], grid[i + 1], _GRID_POINTS)
    # The parabola through three residuals computed directly: ``yy - theta . b`` cancels to rounding noise where
    # the fit is as tight as with ideal sensors.
    i = min(max(int(np.argmin(rss)), 1), len(grid) - 2)
    x = grid[i - 1:i + 2]
    r = np.array([_direct_rss(base, y, t_0 + math.exp(-xi) * t_1) for xi in x])
    h = x[1] - x[0]
    curvature = (r[0] - 2.0 * r[1] + r[2]) / (h * h)
    if not curvature > 0.0:
        return None
    log_mass = float(x[1] - 0.5 * h * (r[2] - r[0]) / (r[0] - 2.0 * r[1] + r[2]))
    _, theta, inv = (q[0] for q in _profile(np.array([math.exp(-log_mass)]), parts, yy))
    rss_min = _direct_rss(base, y, t_0 + math.exp(-log_mass) * t_1)
    s2 = rss_min / max(n - 5, 1)
    k_c = theta[2]
    if math.sqrt(rss_min / n) > fit_tolerance * peak or not k_c > 0.0:
        return None
    v_rel = theta[0] / k_c
    if not (v_rel > 0.0 and math.isfinite(v_rel)):
        return None
    var_a, var_k, cov_ak = s2 * inv[0, 0], s2 * inv[2, 2], s2 * inv[0, 2]
    rel_v_rel = math.sqrt(max(var_a / theta[0] ** 2 + var_k / k_c**2 - 2.0 * cov_ak / (theta[0] * k_c), 0.0))
    # The velocity's error relative to v_II (what the target uses), not to the small v_rel.
    rel_error = max(math.sqrt(2.0 * s2 / curvature), rel_v_rel * v_rel / (v0 + v_rel))
    if rel_error > max_rel_error:
        return None
    return float(math.exp(log_mass)), float(v0 + v_rel), rel_error


def _agree(a: tuple[float, ...], b: tuple[float, ...], tolerance: float) -> bool:
    """Two ``(M_II, v_II)`` fits within ``tolerance`` (relative) of each other in both."""
    return abs(a[0] - b[0]) <= tolerance * b[0] and abs(a[1] - b[1]) <= tolerance * abs(b[1])


class EPPCContact(EPPC):
    """EPPC with a contact observer for object II (module docstring).

    Parameters beyond ``EPPC``'s (SI units): ``contact_threshold_n`` and ``contact_threshold_rel`` (detection,
    20 N + 2 % of ``F_p``), ``identification_window_s`` (15 ms of steps in contact at most), ``fit_tolerance``
    (rms residual over peak contact force, 0.05), ``agreement`` (consecutive fits, 0.02), ``min_free_steps``
    (steps of object I's regression before detection starts, 10), ``min_contact_steps`` (steps in contact
    before a fit, 8) and ``mass_range_kg`` (the plausible ``M_II``, (0.05, 100) kg).
    """

    name = "eppc-contact"

    def __init__(
        self,
        valve_area_max_m2: float,
        control_period_s: float,
        absorber: Any = None,
        *,
        contact_threshold_n: float = 20.0,
        contact_threshold_rel: float = 0.02,
        identification_window_s: float = 15e-3,
        agreement: float = 0.02,
        max_rel_error: float = 0.05,
        fit_tolerance: float = 0.05,
        min_free_steps: int = 10,
        min_contact_steps: int = 8,
        mass_range_kg: tuple[float, float] = (0.05, 100.0),
        **eppc_kwargs: Any,
    ) -> None:
        checks = (
            ("contact_threshold_n", contact_threshold_n, contact_threshold_n > 0.0, "> 0 N"),
            ("contact_threshold_rel", contact_threshold_rel, 0.0 <= contact_threshold_rel < 1.0, "in [0, 1)"),
            ("identification_window_s", identification_window_s, identification_window_s > 0.0, "> 0 s"),
            ("agreement", agreement, 0.0 < agreement < 1.0, "in (0, 1)"),
            ("max_rel_error", max_rel_error, 0.0 < max_rel_error < 1.0, "in (0, 1)"),
            ("fit_tolerance", fit_tolerance, 0.0 < fit_tolerance < 1.0, "in (0, 1)"),
            ("min_free_steps", min_free_steps, min_free_steps >= 4, "an integer >= 4"),
            ("min_contact_steps", min_contact_steps, min_contact_steps >= 7, "an integer >= 7"),
        )
        for label, value, ok, rule in checks:
            if not (math.isfinite(value) and ok):
                raise ValueError(f"{label} must be {rule}, got {value!r}")
        lo, hi = (float(x) for x in mass_range_kg)
        if not (0.0 <= lo < hi and math.isfinite(hi)):
            raise ValueError(f"mass_range_kg must be (low, high) kg with 0 <= low < high, got {mass_range_kg!r}")
        self.contact_threshold_n = float(contact_threshold_n)
        self.contact_threshold_rel = float(contact_threshold_rel)
        self.identification_window_s = float(identification_window_s)
        self.agreement = float(agreement)
        self.max_rel_error = float(max_rel_error)
        self.fit_tolerance = float(fit_tolerance)
        self.min_free_steps = int(min_free_steps)
        self.min_contact_steps = int(min_contact_steps)
        self.mass_range_kg = (lo, hi)
        super().__init__(valve_area_max_m2, control_period_s, absorber, **eppc_kwargs)

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve area [m^2]: EPPC, with the pair's target once object II is identified (module docstring)."""
        m = measurement
        f_p = self.absorber.piston_area_m2 * (m["pressure_bottom_pa"] - m["pressure_top_pa"])
        acc, v, u, t = m["acceleration_m_s2"], m["velocity_m_s"], m["displacement_m"], m["time_s"]
        st: ContactObserverState = memory.setdefault("contact_observer", ContactObserverState())
        if st.contact is None and not self._detect(st, f_p, acc, u, v, t):
            return self._eppc(m, memory, st)
        f_dist = st.disturbance_n(u, v)
        m_i = st.object_mass_kg()
        i1 = self._record_contact(st, f_p + f_dist, m_i * acc + f_p + f_dist, t, u, v, m_i)
        if st.second is None or not m_i > 0.0:
            return self._eppc(m, memory, st)
        m_ii, v_ii0, _ = st.second
        total = m_i + m_ii
        v_c = (m_i * v + m_ii * (v_ii0 - i1 / m_ii)) / total
        remaining = self.absorber.stroke_m - u
        # Where EPPC decides without a target (stopped, no pneumatic force yet) it keeps its own rules.
        if v > self._c[C_V_STOP] and f_p > self._c[C_F_MIN] and v_c > 0.0 and remaining > 0.0:
            f_star = max(total * v_c * v_c / (2.0 * remaining) - f_dist, self._c[C_F_MIN])
            mu = max(v * v / (2.0 * remaining * f_star), 1.0 / self.equivalent_mass_cap_kg)
            m = {**m, "acceleration_m_s2": -f_p * mu}
        return self._eppc(m, memory, st)

    def _eppc(self, m: dict[str, float], memory: dict[str, Any], st: ContactObserverState) -> float:
        area = super().decide(m, memory)
        memory["contact_detected"] = st.contact is not None
        memory["object_mass_estimate"] = st.object_mass_kg()
        memory["second_mass_estimate"] = math.nan if st.second is None else st.second[0]
        memory["second_velocity_estimate"] = math.nan if st.second is None else st.second[1]
        return area

    def _threshold_n(self, st: ContactObserverState) -> float:
        """The contact-force level [N] that counts as contact: ``contact_threshold_n`` or, with noisy sensors,
        ``NOISE_FACTOR`` times the rms residual of object I's fit, whichever is larger."""
        return max(self.contact_threshold_n, NOISE_FACTOR * st.residual_n)

    def _detect(self, st: ContactObserverState, f_p: float, acc: float, u: float, v: float, t: float) -> bool:
        """Step 2 (and step 1 while there is no contact): True at the first step of a contact."""
        if st.object_model is not None:
            f_c = st.object_mass_kg() * acc + f_p + st.disturbance_n(u, v)
            if f_c > self._threshold_n(st) + self.contact_threshold_rel * abs(f_p):
                st.contact = st.reference if st.reference is not None else (t, u, v)
                st.last_time_s = st.contact[0]
                st.fit_rows = np.zeros((round(self.identification_window_s / self.control_period_s) + 2, 6))
                st.fit_rows[0, :3] = st.contact
                st.n_fit = 1
                return True
        row = np.array([acc, u, v, 1.0]) * _FREE_SCALE
        st.gram += np.outer(row, row)
        st.moment -= f_p * row
        st.sum_squares += f_p * f_p
        st.free_steps += 1
        if st.free_steps >= self.min_free_steps:
            st.object_model = fit_object_model(st.gram, st.moment)
            ss = max(st.sum_squares - float(st.object_model @ st.moment), 0.0)
            st.residual_n = math.sqrt(ss / (st.free_steps - 4))
        st.reference = (t, u, v)
        return False

    def _record_contact(self, st: ContactObserverState, g: float, f_c: float, t: float, u: float, v: float,
                        m_i: float) -> float:
        """A contact sample: impulse integrals from object I's momentum, a refit while in contact; returns ``I1``."""
        assert st.contact is not None
        p_old, q_old, g_old = st.integrals
        if math.isnan(g_old):
            g_old = g  # the first contact step: the (smooth) force of the step before is taken as this one's
        dt = t - st.last_time_s
        st.last_time_s = t
        p_new = p_old + 0.5 * (g + g_old) * dt
        q_new = q_old + p_old * dt + (g_old / 3.0 + g / 6.0) * dt * dt
        st.integrals = (p_new, q_new, g)
        t0, u0, v0 = st.contact
        i1 = m_i * (v - v0) + p_new
        # In contact the law holds (not in flight after a bounce); refit within the window's samples.
        threshold = self._threshold_n(st)
        if f_c > threshold and st.n_fit < len(st.fit_rows):
            st.fit_rows[st.n_fit] = (t, u, v, f_c, i1, m_i * (u - u0 - v0 * (t - t0)) + q_new)
            st.n_fit += 1
            if st.n_fit > self.min_contact_steps and (st.second is None or st.n_fit % REFIT_EVERY == 0):
                rows = st.fit_rows[:st.n_fit]
                fit = None
                if rows[1:, 3].max() >= CONTACT_PEAK_FACTOR * threshold:  # a collision, not a run of noise
                    fit = fit_contact(rows, self.fit_tolerance, self.mass_range_kg, self.max_rel_error)
                # Used once two consecutive fits agree; a refit replaces it only if it is no less certain. (A
                # model error, e.g. of object I's disturbance deep in a long contact, shows as a larger residual;
                # without this rule it can carry the estimate away.)
                if (fit is not None and st.candidate is not None and _agree(fit, st.candidate, self.agreement)
                        and (st.second is None or fit[2] <= st.second[2])):
                    st.second = fit
                st.candidate = fit
        return i1
