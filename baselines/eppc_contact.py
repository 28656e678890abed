"""EPPC with a contact observer (``"eppc-contact"``): EPPC that identifies object II from the contact itself.

Why. The paper's identification (Eq. 36, ``M_eq = -F_p / a``) sees only what touches object I. When object II
bounces off (a softly damped contact, paper Fig. 7), ``M_eq`` falls back to object I's mass, EPPC eases the
force, and object II returns late, with little stroke left: 1.2-2.6x the oracle's peak on the five soft-contact
presets (README). Yet object I's own motion during the first contact carries what is missing: the contact
force on object I is observable, and its time course is set by object II's mass and velocity.

What it adds to ``EPPC`` (``baselines.eppc``), from the observation only (a prior *model* of the objects, never
the simulator's state):

1. *Object I's model*, before any contact: least squares over every step so far of
   ``-F_p = M_I a + k u + c v + F_0``, object I's mass and a linear disturbance (spring, damper, and, while
   the object moves, constant friction and external force: the disturbance kinds of ``RandomizationSpec``).
2. *Contact detection*: the contact-force estimate ``F_c = M_I a + F_p + F_dist(u, v)`` rises above
   ``contact_threshold_n + contact_threshold_rel * F_p`` (20 N + 2 %). Then object I's model is frozen.
3. *Identification of object II* over its first contact, up to ``identification_window_s`` (6 ms): object II
   is a free mass ``M_II`` arriving at ``v_II`` with a spring-damper contact ``F_c = k_c delta + c_c d delta/dt``,
   ``delta = u_II - u_I``. With ``t0`` the last step before the contact, ``tau = t - t0``, the impulse
   ``I1 = integral F_c dt`` (from object I's momentum, ``M_I (v - v0) + integral (F_p + F_dist) dt``, exact
   across the force jump of a damped contact), ``I2 = integral I1 dt``, ``W = u - u0 - v0 tau`` and
   ``Wd = v - v0``, object II's motion ``u_II = u_II(t0) + v_II tau - I2 / M_II`` makes the contact law linear
   in six lifted parameters::

       F_c = (k_c v_rel) tau + C - (k_c / M_II) I2 - k_c W - (c_c / M_II) I1 - c_c Wd,   v_rel = v_II - v0,

   solved by least squares at each step of the contact: ``M_II = k_c / (k_c / M_II)``; then, with ``M_II``
   fixed, the law is linear in ``(k_c v_rel, C, k_c, c_c)``, and ``v_II = v0 + v_rel`` (``fit_contact``).
   A fit counts when its rms residual is within ``fit_tolerance`` (5 %) of the largest contact force, and
   ``0 < k_c``, ``mass_range_kg[0] < M_II < mass_range_kg[1]``, ``v_rel > 0``.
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


@dataclass
class ContactObserverState:
    """Per-episode state of the observer (kept in the controller's memory)."""

    # Normal equations of object I's regression, rows (a, u, v, 1) in _FREE_SCALE units against -F_p.
    gram: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    moment: np.ndarray = field(default_factory=lambda: np.zeros(4))
    free_steps: int = 0
    object_model: np.ndarray | None = None  # (M_I, k, c, F_0) in _FREE_SCALE units
    reference: tuple[float, float, float] | None = None  # (t, u, v) of the last step before the contact
    contact: list[tuple[float, float, float, float, float, float]] | None = None  # (t, u, v, F_c, I1, I2)
    integrals: tuple[float, float, float] = (0.0, 0.0, math.nan)  # (P, Q, F_p + F_dist at the last step)
    identifying: bool = True
    second: tuple[float, float] | None = None  # (M_II [kg], v_II [m/s])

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


def _lstsq(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """Least squares with columns scaled to unit maximum; ``(theta, rms residual)``."""
    scale = np.abs(x).max(axis=0)
    scale[scale == 0.0] = 1.0
    theta = np.linalg.lstsq(x / scale, y, rcond=None)[0] / scale
    return theta, math.sqrt(float(np.mean((y - x @ theta) ** 2)))


def fit_contact(samples: np.ndarray, fit_tolerance: float, mass_range_kg: tuple[float, float]
                ) -> tuple[float, float] | None:
    """``(M_II [kg], v_II [m/s])`` from the contact samples ``(t, u, v, F_c, I1, I2)`` (module step 3), or None.

    Row 0 is the reference step before the contact (it fixes ``t0, u0, v0``; the law does not hold there).
    Two stages: the six-parameter lifted fit gives ``M_II`` from the stiffness terms; then, with ``M_II`` fixed,
    the law is linear in ``(k_c v_rel, C, k_c, c_c)`` and gives ``v_rel``. (The lifted fit alone cannot tell
    ``k_c v_rel`` from the damping terms when the pneumatic force is constant over the contact: then
    ``Wd = (I1 - F_p tau) / M_I`` is a combination of ``I1`` and ``tau``.)
    """
    t0, u0, v0 = samples[0, 0], samples[0, 1], samples[0, 2]
    s = samples[1:]
    tau = s[:, 0] - t0
    w, wd, i1, i2, y = s[:, 1] - u0 - v0 * tau, s[:, 2] - v0, s[:, 4], s[:, 5], s[:, 3]
    peak = float(np.max(np.abs(y)))
    if not peak > 0.0:
        return None
    ones = np.ones_like(tau)
    theta, _ = _lstsq(np.column_stack([tau, ones, i2, w, i1, wd]), y)
    k_c, k_over_m = -theta[3], -theta[2]
    if not (k_c > 0.0 and k_over_m > 0.0):
        return None
    mass = k_c / k_over_m
    if not mass_range_kg[0] < mass < mass_range_kg[1]:
        return None
    theta, rms = _lstsq(np.column_stack([tau, ones, -(i2 / mass + w), -(i1 / mass + wd)]), y)
    if rms > fit_tolerance * peak or not theta[2] > 0.0:
        return None
    v_rel = theta[0] / theta[2]
    if not (v_rel > 0.0 and math.isfinite(v_rel)):
        return None
    return float(mass), float(v0 + v_rel)


class EPPCContact(EPPC):
    """EPPC with a contact observer for object II (module docstring).

    Parameters beyond ``EPPC``'s (SI units): ``contact_threshold_n`` and ``contact_threshold_rel`` (detection,
    20 N + 2 % of ``F_p``), ``identification_window_s`` (6 ms of the first contact at most), ``fit_tolerance``
    (rms residual over peak contact force, 0.05), ``min_free_steps`` (steps of object I's regression before
    detection starts, 10), ``min_contact_steps`` (contact steps before a fit, 8) and ``mass_range_kg`` (the
    plausible ``M_II``, (0.05, 100) kg).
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
        identification_window_s: float = 6e-3,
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
        m_ii, v_ii0 = st.second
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

    def _detect(self, st: ContactObserverState, f_p: float, acc: float, u: float, v: float, t: float) -> bool:
        """Step 2 (and step 1 while there is no contact): True at the first step of a contact."""
        if st.object_model is not None:
            f_c = st.object_mass_kg() * acc + f_p + st.disturbance_n(u, v)
            if f_c > self.contact_threshold_n + self.contact_threshold_rel * abs(f_p):
                ref = st.reference if st.reference is not None else (t, u, v)
                st.contact = [(*ref, 0.0, 0.0, 0.0)]
                return True
        row = np.array([acc, u, v, 1.0]) * _FREE_SCALE
        st.gram += np.outer(row, row)
        st.moment -= f_p * row
        st.free_steps += 1
        if st.free_steps >= self.min_free_steps:
            st.object_model = fit_object_model(st.gram, st.moment)
        st.reference = (t, u, v)
        return False

    def _record_contact(self, st: ContactObserverState, g: float, f_c: float, t: float, u: float, v: float,
                        m_i: float) -> float:
        """Append a contact sample (impulse integrals from object I's momentum), refit; returns ``I1`` [N s]."""
        samples = st.contact
        assert samples is not None
        p_old, q_old, g_old = st.integrals
        if math.isnan(g_old):
            g_old = g  # the first contact step: the (smooth) force of the step before is taken as this one's
        dt = t - samples[-1][0]
        p_new = p_old + 0.5 * (g + g_old) * dt
        q_new = q_old + p_old * dt + (g_old / 3.0 + g / 6.0) * dt * dt
        st.integrals = (p_new, q_new, g)
        t0, u0, v0 = samples[0][0], samples[0][1], samples[0][2]
        i1 = m_i * (v - v0) + p_new
        i2 = m_i * (u - u0 - v0 * (t - t0)) + q_new
        samples.append((t, u, v, f_c, i1, i2))
        if st.identifying:
            ended = f_c < self.contact_threshold_n and len(samples) > 2
            if ended or t - t0 > self.identification_window_s:
                st.identifying = False
            elif len(samples) > self.min_contact_steps:
                fit = fit_contact(np.array(samples), self.fit_tolerance, self.mass_range_kg)
                if fit is not None:
                    st.second = fit
        return i1
