"""EPPC with a contact observer (``"eppc-contact"``): EPPC that identifies object II from the contact itself.

Why. The paper's identification (Eq. 36, ``M_eq = -F_p / a``) sees only what touches object I. When object II
bounces off (a softly damped contact, paper Fig. 7), ``M_eq`` falls back to object I's mass, EPPC eases the
force, and object II returns late, with little stroke left: 1.2-2.6x the oracle's peak on the five soft-contact
presets (README). Yet object I's own motion while object II touches it carries what is missing: the
contact force on object I is observable, and its time course is set by object II's mass and velocity.

What it adds to ``EPPC`` (``impact_gym.baselines.eppc``), from the observation only (a prior *model* of the objects,
never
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
   ``max_rel_error`` (5 %), two consecutive fits agree within ``agreement`` (2 %), and it is at most
   ``engage_window_s`` (6 ms) after the contact began (later, object II may be back with little stroke left,
   and a late switch of target does more harm than good: with slightly noisy sensors the first contact's fits
   fail the gates and only the return's would pass). Refits with more samples
   (every ``REFIT_EVERY`` steps in contact) replace it when they agree with the previous refit and their
   standard error is no larger. With ideal sensors, on the ten
   double presets, the first estimate is used 1.1-4.5 ms after object II arrives, within 3 %, and refits bring
   it within 0.05 %.
4. *Target*: object II's velocity now is ``v_II - I1 / M_II`` (its momentum less the impulse it has given
   object I, every later contact included), the pair's centre-of-mass velocity
   ``v_c = (M_I v + M_II v_II(t)) / (M_I + M_II)``, the total force that stops the pair at the stroke end
   ``F_tot = (M_I + M_II) v_c^2 / (2 (d - u))`` (the oracle's target, from estimates) and the pneumatic target
   ``F* = F_tot - F_dist(u, v)``. EPPC tracks ``F*`` with its own prediction, constraints and termination:
   the observer hands it the acceleration ``-F_p mu`` with ``mu = v^2 / (2 (d - u) F*)``, for which Eq. (37)
   returns ``F*`` (the way ``docs/experiments/eppc_identification.py`` feeds its filtered masses).

5. *Consistency*: while steering, object II's estimated velocity relative to object I, integrated over each
   run of contact steps, is the overlap change the estimate implies; in contact the overlap stays within what
   the contact's stiffness allows (0.05-1.5 mm on the presets here), so an estimate implying more than
   ``max_overlap_drift_m`` (2 mm) is dropped for good (``memory["estimate_rejected_s"]``) and EPPC finishes.

Until object II is identified the controller is EPPC to the bit: single impacts, and double impacts before
the contact, are EPPC's. If no fit ever counts (no contact, or one the model does not describe) it stays EPPC.

Limits. The contact law is the model's assumption: a contact of another form (Hertzian, plastic) fits worse,
and then the observer leaves EPPC alone, or, if the fit passes, steers by a biased estimate. On the paper's
Hunt-Crossley presets of env -v1 (Figs. 7 and 10, ``impact_gym.scenario``) both happen: on the three low-damping
ones no fit passes and it is EPPC (1.38-1.43 of the oracle); on the high and intermediate ones a fit passes with
M_II = 1.77 and 1.09 kg (true 2 kg), step 5 drops it at 29.7 and 20.9 ms, and it ends at 1.60 and 1.25 of the
oracle (2.72 and 10.3, bottoming out, without step 5; EPPC alone 1.01 and 1.12). Use it on linear contacts (the
bouncing suite, where step 5 never fires). The estimates come
from object I's acceleration and position over a few milliseconds, so they need clean sensors: under the
``lab`` and ``harsh`` realism profiles (noise, a low-passed accelerometer, delay) no fit passes the gates and
the controller is EPPC to the bit (README, "Real sensors and valves"). A second impact within the first
``min_free_steps + RECENT_STEPS`` steps (1.6 ms at 0.1 ms) comes before object I's model and is not observed.
The step counts assume a fine control period: at 0.1 and 0.2 ms object II is identified on all ten double
presets; at 0.5 ms a short contact gives too few samples before ``engage_window_s`` (6 of 10); at 1 ms none, and
the controller is EPPC to the bit.

``memory`` holds EPPC's entries plus ``second_mass_estimate`` [kg] and ``second_velocity_estimate`` [m/s]
(``nan`` until identified), ``contact_detected`` and ``object_mass_estimate`` [kg] (``M_I`` of step 1). While the
observer steers, ``equivalent_mass`` stays Eq. 36 of the measurement and ``equivalent_mass_used`` is the pair's
effective mass ``1 / mu`` that EPPC was handed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .contact_fit import compile_fits, fit_contact, fit_object_model
from .eppc import EPPC
from .eppc_model import C_F_MIN, C_STROKE, C_V_STOP, measured_equivalent_mass

#: Column scales of object I's regression rows ``(a, u, v, 1)``: entries of order one for the paper's absorber.
_FREE_SCALE = np.array([1e-2, 1e2, 1.0, 1.0])
#: Contact means a contact-force estimate above this many times the noise of object I's fit (rms residual).
NOISE_FACTOR = 6.0
#: Once object II is identified, the fit is refined at every this many steps in contact (30-50 us a fit).
REFIT_EVERY = 8
#: The smallest pneumatic target handed to EPPC [N] (EPPC's force threshold may be 0).
MIN_TARGET_N = 1e-3
#: Object I's model leaves out the last this many steps (a slowly rising contact may be in them).
RECENT_STEPS = 6
#: A step is quiet (no contact) when its contact-force estimate is within this many times the model's noise.
QUIET_FACTOR = 3.0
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
    last_seen_s: float = -math.inf  # the observation time of the last decision [s]
    residual_n: float = 0.0  # rms residual of object I's fit [N]: the sensors' noise as the observer sees it
    object_model: np.ndarray | None = None  # (M_I [kg], k [N/m], c [N s/m], F_0 [N])
    recent: list[tuple[float, float, float, float, float]] = field(default_factory=list)  # (t, u, v, a, F_p)
    contact: tuple[float, float, float] | None = None  # (t0, u0, v0): the reference step, once in contact
    last_time_s: float = math.nan
    # (P, Q, g): P = integral g dt and Q = integral P dt since t0 of g = F_p + F_dist [N], and g at the last step.
    integrals: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Row 0: the reference (t0, u0, v0, 0, 0, 0); then the samples in contact (t, u, v, F_c, I1, I2).
    fit_rows: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    n_fit: int = 0
    candidate: tuple[float, float, float] | None = None  # the last fit, used once the next one agrees
    second: tuple[float, float, float] | None = None  # (M_II [kg], v_II [m/s], relative standard error)
    # Step 5: the overlap change [m] the estimate implies over the current contact run, its last (t, v_II - v),
    # and when [s] an estimate was found inconsistent (then no estimate is used again: EPPC to the end).
    overlap_drift_m: float = 0.0
    last_relative: tuple[float, float] | None = None
    rejected_s: float = math.nan

    def object_mass_kg(self) -> float:
        return math.nan if self.object_model is None else float(self.object_model[0])

    def disturbance_n(self, u: float, v: float) -> float:
        """``k u + c v + F_0`` [N] of object I's model (opposing the motion; 0 without a model)."""
        if self.object_model is None:
            return 0.0
        m = self.object_model
        return float(m[1] * u + m[2] * v + m[3])

    def contact_force_n(self, acc: float, f_p: float, u: float, v: float) -> float:
        """The contact-force estimate ``M_I a + F_p + F_dist(u, v)`` [N] of module step 2 (needs the model)."""
        return self.object_mass_kg() * acc + f_p + self.disturbance_n(u, v)


def _agree(a: tuple[float, ...], b: tuple[float, ...], tolerance: float) -> bool:
    """Two ``(M_II, v_II)`` fits within ``tolerance`` (relative) of each other in both."""
    return abs(a[0] - b[0]) <= tolerance * b[0] and abs(a[1] - b[1]) <= tolerance * abs(b[1])


class EPPCContact(EPPC):
    """EPPC with a contact observer for object II (module docstring).

    Parameters beyond ``EPPC``'s (SI units): ``contact_threshold_n`` and ``contact_threshold_rel`` (detection,
    20 N + 2 % of ``F_p``), ``identification_window_s`` (15 ms of steps in contact at most), ``engage_window_s``
    (a first estimate at most 6 ms after the contact began), ``fit_tolerance``
    (rms residual over peak contact force, 0.05), ``max_rel_error`` (relative standard error of ``M_II`` and
    ``v_II``, 0.05), ``agreement`` (consecutive fits, 0.02), ``min_free_steps``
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
        engage_window_s: float = 6e-3,
        max_overlap_drift_m: float = 2e-3,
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
            ("engage_window_s", engage_window_s, engage_window_s > 0.0, "> 0 s"),
            ("max_overlap_drift_m", max_overlap_drift_m, max_overlap_drift_m > 0.0, "> 0 m"),
            ("agreement", agreement, 0.0 < agreement < 1.0, "in (0, 1)"),
            ("max_rel_error", max_rel_error, 0.0 < max_rel_error < 1.0, "in (0, 1)"),
            ("fit_tolerance", fit_tolerance, 0.0 < fit_tolerance < 1.0, "in (0, 1)"),
        )
        for label, value, ok, rule in checks:
            if not (math.isfinite(value) and ok):
                raise ValueError(f"{label} must be {rule}, got {value!r}")
        # Object I's model has 4 unknowns and its noise estimate divides by (steps - 4); the contact fit has 5.
        for label, value, low in (("min_free_steps", min_free_steps, 5), ("min_contact_steps", min_contact_steps, 7)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{label} must be an integer >= {low}, got {value!r}")
        try:
            lo, hi = (float(x) for x in mass_range_kg)
        except (TypeError, ValueError):
            raise ValueError(f"mass_range_kg must be a (low, high) pair in kg, got {mass_range_kg!r}") from None
        if not (0.0 < lo < hi and math.isfinite(hi)):
            raise ValueError(f"mass_range_kg must be (low, high) kg with 0 < low < high, got {mass_range_kg!r}")
        self.contact_threshold_n = float(contact_threshold_n)
        self.contact_threshold_rel = float(contact_threshold_rel)
        self.identification_window_s = float(identification_window_s)
        self.engage_window_s = float(engage_window_s)
        self.max_overlap_drift_m = float(max_overlap_drift_m)
        self.agreement = float(agreement)
        self.max_rel_error = float(max_rel_error)
        self.fit_tolerance = float(fit_tolerance)
        self.min_free_steps = int(min_free_steps)
        self.min_contact_steps = int(min_contact_steps)
        self.mass_range_kg = (lo, hi)
        super().__init__(valve_area_max_m2, control_period_s, absorber, **eppc_kwargs)

    def areas(self, si: np.ndarray) -> np.ndarray:
        """Not available: unlike EPPC, this controller keeps state between steps (the observer)."""
        raise NotImplementedError("eppc-contact keeps an observer state per episode; use predict() or decide()")

    def _warm_up(self) -> None:
        """EPPC's warm-up, and the contact fit compiled (or loaded from numba's cache) now, not at the first contact."""
        super()._warm_up()
        compile_fits()

    def decide(self, measurement: dict[str, float], memory: dict[str, Any]) -> float:
        """Valve area [m^2]: EPPC, with the pair's target once object II is identified (module docstring)."""
        m = measurement
        f_p = self.absorber.piston_area_m2 * (m["pressure_bottom_pa"] - m["pressure_top_pa"])
        acc, v, u, t = m["acceleration_m_s2"], m["velocity_m_s"], m["displacement_m"], m["time_s"]
        st: ContactObserverState = memory.setdefault("contact_observer", ContactObserverState())
        if t < st.last_seen_s:  # a new episode without ``episode_start`` (the clock restarts): a new observer
            st = memory["contact_observer"] = ContactObserverState()
        st.last_seen_s = t
        if st.contact is None and not self._detect(st, f_p, acc, u, v, t):
            return self._eppc(m, memory, st)
        i1 = self._record_contact(st, t, u, v, acc, f_p)
        m_i = st.object_mass_kg()
        if st.second is None or not m_i > 0.0 or not self._consistent(st, t, u, v, acc, f_p, i1):
            return self._eppc(m, memory, st)
        f_dist = st.disturbance_n(u, v)
        m_ii, v_ii0, _ = st.second
        total = m_i + m_ii
        v_c = (m_i * v + m_ii * (v_ii0 - i1 / m_ii)) / total
        remaining = self._c[C_STROKE] - u  # EPPC's target stroke end (d less its stroke margin)
        # Where EPPC decides without a target (stopped, no pneumatic force yet) it keeps its own rules. Where the
        # disturbance alone would stop the pair, the target is a vanishing force (EPPC then opens).
        if v > self._c[C_V_STOP] and f_p > self._c[C_F_MIN] and v_c > 0.0 and remaining > 0.0:
            f_star = max(total * v_c * v_c / (2.0 * remaining) - f_dist, self._c[C_F_MIN], MIN_TARGET_N)
            mu = max(v * v / (2.0 * remaining * f_star), 1.0 / self.equivalent_mass_cap_kg)
            area = self._eppc({**m, "acceleration_m_s2": -f_p * mu}, memory, st)
            # EPPC recorded the M_eq of the acceleration it was handed; keep Eq. 36 of the measurement instead
            # (the pair's effective mass 1 / mu stays in "equivalent_mass_used").
            memory["equivalent_mass"] = measured_equivalent_mass(f_p, acc)
            return area
        return self._eppc(m, memory, st)

    def _consistent(self, st: ContactObserverState, t: float, u: float, v: float, acc: float, f_p: float,
                    i1: float) -> bool:
        """Step 5: False (and the estimate dropped for good) once object II, as estimated, would have moved more
        than ``max_overlap_drift_m`` into (or out of) object I during one run of contact steps: in contact the
        overlap stays within what the contact's stiffness allows (a few tenths of a mm to 1.5 mm here), so an
        estimate implying more is not the object that is pushing (a contact law the fit does not describe)."""
        assert st.second is not None
        m_ii, v_ii0, _ = st.second
        relative = v_ii0 - i1 / m_ii - v  # object II's velocity as estimated, relative to object I's [m/s]
        if st.contact_force_n(acc, f_p, u, v) > self._threshold_n(st):
            if st.last_relative is not None:
                t_prev, rel_prev = st.last_relative
                st.overlap_drift_m += 0.5 * (relative + rel_prev) * (t - t_prev)
            st.last_relative = (t, relative)
        else:
            st.overlap_drift_m, st.last_relative = 0.0, None
        if abs(st.overlap_drift_m) <= self.max_overlap_drift_m:
            return True
        st.second, st.candidate, st.rejected_s = None, None, t
        return False

    def _eppc(self, m: dict[str, float], memory: dict[str, Any], st: ContactObserverState) -> float:
        area = super().decide(m, memory)
        memory["contact_detected"] = st.contact is not None
        memory["object_mass_estimate"] = st.object_mass_kg()
        memory["second_mass_estimate"] = math.nan if st.second is None else st.second[0]
        memory["second_velocity_estimate"] = math.nan if st.second is None else st.second[1]
        memory["estimate_rejected_s"] = st.rejected_s
        return area

    def _threshold_n(self, st: ContactObserverState) -> float:
        """The contact-force level [N] that counts as contact: ``contact_threshold_n`` or, with noisy sensors,
        ``NOISE_FACTOR`` times the rms residual of object I's fit, whichever is larger."""
        return max(self.contact_threshold_n, NOISE_FACTOR * st.residual_n)

    def _detect(self, st: ContactObserverState, f_p: float, acc: float, u: float, v: float, t: float) -> bool:
        """Steps 1 and 2: True at the step a contact is detected (the contact's first steps then replayed).

        Object I's model is fitted on the steps older than ``RECENT_STEPS``: a contact whose force rises slowly
        (object II barely faster than object I) stays below the threshold for a few steps, and those steps
        must neither bias the model nor be missing from the contact's impulse. At detection the reference is the
        last recent step whose contact-force estimate is quiet (within ``QUIET_FACTOR`` times the model's noise,
        at least 10 % of ``contact_threshold_n``); the steps after it are the contact's first samples.
        """
        threshold = self._threshold_n(st) + self.contact_threshold_rel * abs(f_p)
        if st.object_model is not None and st.contact_force_n(acc, f_p, u, v) > threshold:
            quiet = max(QUIET_FACTOR * st.residual_n, 0.1 * self.contact_threshold_n)
            forces = [st.contact_force_n(r[3], r[4], r[1], r[2]) for r in st.recent]
            first = next((i for i in range(len(forces) - 1, -1, -1) if forces[i] <= quiet), 0)
            t0, u0, v0, _, f_p0 = st.recent[first] if st.recent else (t, u, v, acc, f_p)
            st.contact = (t0, u0, v0)
            st.last_time_s = t0
            st.integrals = (0.0, 0.0, f_p0 + st.disturbance_n(u0, v0))
            st.fit_rows = np.zeros((round(self.identification_window_s / self.control_period_s) + 2, 6))
            st.fit_rows[0, :3] = st.contact
            st.n_fit = 1
            for ti, ui, vi, ai, fpi in st.recent[first + 1:]:
                self._record_contact(st, ti, ui, vi, ai, fpi)
            return True
        st.recent.append((t, u, v, acc, f_p))
        if len(st.recent) > RECENT_STEPS:
            t_old, u_old, v_old, a_old, f_p_old = st.recent.pop(0)
            row = np.array([a_old, u_old, v_old, 1.0]) * _FREE_SCALE
            st.gram += np.outer(row, row)
            st.moment -= f_p_old * row
            st.sum_squares += f_p_old * f_p_old
            st.free_steps += 1
            if st.free_steps >= self.min_free_steps:
                fit = fit_object_model(st.gram, st.moment)
                ss = max(st.sum_squares - float(fit @ st.moment), 0.0)
                st.residual_n = math.sqrt(ss / (st.free_steps - 4))
                st.object_model = fit * _FREE_SCALE
        return False

    def _record_contact(self, st: ContactObserverState, t: float, u: float, v: float, acc: float, f_p: float) -> float:
        """A contact sample: impulse integrals from object I's momentum, a refit while in contact; returns ``I1``."""
        assert st.contact is not None
        m_i = st.object_mass_kg()
        g = f_p + st.disturbance_n(u, v)
        f_c = st.contact_force_n(acc, f_p, u, v)
        p_old, q_old, g_old = st.integrals
        dt = t - st.last_time_s
        st.last_time_s = t
        p_new = p_old + 0.5 * (g + g_old) * dt
        q_new = q_old + p_old * dt + (g_old / 3.0 + g / 6.0) * dt * dt
        st.integrals = (p_new, q_new, g)
        t0, u0, v0 = st.contact
        i1 = m_i * (v - v0) + p_new
        # In contact the law holds (not in flight after a bounce); refit within the window's samples.
        threshold = self._threshold_n(st)
        if f_c > threshold and st.n_fit < len(st.fit_rows) and math.isnan(st.rejected_s):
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
                # A first estimate only within ``engage_window_s`` of the contact: later, object II may already be
                # back with little stroke left, and a switch of target then does more harm than good.
                in_time = st.second is not None or t - t0 <= self.engage_window_s
                if (fit is not None and st.candidate is not None and _agree(fit, st.candidate, self.agreement)
                        and (st.second is None or fit[2] <= st.second[2]) and in_time):
                    st.second = fit
                st.candidate = fit
        return i1
