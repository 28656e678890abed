"""Kalman filter of object I's motion driven by the measured pneumatic force (compiled, one call per sample).

Model (per control period ``dt``, sample ``j`` at the end of step ``j``): the deceleration is affine in the
absorber's force ``F = A (p2 - p1) + F_stop`` (the pneumatic force from the gas filter and the end stop's at the
predicted motion, env -v1: an *input*, not a state),

    a = -mu F - d,

with ``mu = 1 / M`` the inverse mass and ``d`` the deceleration of every other force (disturbances, external
force, object II's contact), both random walks. Since ``F`` is known the model is *linear* in the state

    x = [u, v, mu, d, y, b_a, b_u, b_v]     (X_* indices)

(``y`` the accelerometer's low-pass output ``y <- y + alpha (a - y)``, ``b_*`` constant sensor biases), so this is
an exact linear time-varying Kalman filter (no linearisation): ``u`` and ``v`` advance with the trapezoidal
force over the step, the measurements are ``u + b_u``, ``v + b_v``, ``y + b_a``. What makes the biases
observable: ``u`` is 0 at first contact (the env's definition of t = 0), the velocity integrates to the
displacement, and the accelerometer's bias does not enter the velocity while ``d`` does. ``mu`` and ``d`` are
separable only while ``F`` changes (the build-up, a second impact); while ``F`` is held constant only
``-mu F - d`` (what EPPC needs) is observed and the filter's covariance says so.

A sudden change of the force balance (object II arriving) shows as an accelerometer innovation far outside
its covariance: when its normalised square exceeds ``change_gate`` the covariances of ``mu`` and ``d`` are
inflated before the update, so the filter re-identifies within a few samples instead of averaging over the
old regime. The updates are sequential scalar ones (independent channels), which also gives the normalised
innovation squared (NIS) of the sample: chi-square with 3 degrees of freedom when the model holds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

X_U, X_V, X_MU, X_D, X_Y, X_BA, X_BU, X_BV = 0, 1, 2, 3, 4, 5, 6, 7
N_X = 8


@njit(cache=True)
def mech_predict(x: np.ndarray, p: np.ndarray, f0: float, f1: float, dt: float, alpha: float,
                 q: np.ndarray, phi: np.ndarray, tmp: np.ndarray) -> None:
    """Advance ``x``, ``p`` over one step with the pneumatic force going from ``f0`` to ``f1`` [N] (linearly).

    ``q``: the per-step process variances (diagonal); ``phi``, ``tmp``: (N_X, N_X) work arrays. The random walks
    of ``mu`` and ``d`` happen at the start of the step, so the step's motion and filtered acceleration see them.
    """
    p[X_MU, X_MU] += q[X_MU]
    p[X_D, X_D] += q[X_D]
    for i in range(N_X):
        for k in range(N_X):
            phi[i, k] = 0.0
        phi[i, i] = 1.0
    f_bar = 0.5 * (f0 + f1)
    f_u = (2.0 * f0 + f1) / 3.0  # the displacement weights the force at the start of the step more
    phi[X_U, X_V] = dt
    phi[X_U, X_MU] = -0.5 * dt * dt * f_u
    phi[X_U, X_D] = -0.5 * dt * dt
    phi[X_V, X_MU] = -dt * f_bar
    phi[X_V, X_D] = -dt
    phi[X_Y, X_Y] = 1.0 - alpha
    phi[X_Y, X_MU] = -alpha * f1
    phi[X_Y, X_D] = -alpha
    xn = np.zeros(N_X)
    for i in range(N_X):
        s = 0.0
        for k in range(N_X):
            s += phi[i, k] * x[k]
        xn[i] = s
    x[:] = xn
    for i in range(N_X):  # tmp = phi p
        for k in range(N_X):
            s = 0.0
            for m in range(N_X):
                s += phi[i, m] * p[m, k]
            tmp[i, k] = s
    for i in range(N_X):  # p = tmp phi' + q
        for k in range(i, N_X):
            s = 0.0
            for m in range(N_X):
                s += tmp[i, m] * phi[k, m]
            p[i, k] = s
            p[k, i] = s
        if i != X_MU and i != X_D:
            p[i, i] += q[i]


@njit(cache=True, inline="always")
def _innovation(x: np.ndarray, p: np.ndarray, i0: int, i1: int, z: float, r: float) -> tuple[float, float]:
    """Innovation and its variance of the measurement ``z = x[i0] + x[i1] + noise(r)``."""
    nu = z - x[i0] - x[i1]
    s = p[i0, i0] + 2.0 * p[i0, i1] + p[i1, i1] + r
    return nu, s


@njit(cache=True)
def scalar_update(x: np.ndarray, p: np.ndarray, i0: int, i1: int, z: float, r: float, ph: np.ndarray) -> float:
    """Kalman update with ``z = x[i0] + x[i1] + noise`` of variance ``r``; returns the normalised innovation^2."""
    nu, s = _innovation(x, p, i0, i1, z, r)
    if not s > 0.0:
        return 0.0
    for i in range(N_X):
        ph[i] = p[i, i0] + p[i, i1]
    for i in range(N_X):
        x[i] += ph[i] * nu / s
    for i in range(N_X):
        for k in range(i, N_X):
            v = p[i, k] - ph[i] * ph[k] / s
            p[i, k] = v
            p[k, i] = v
    for i in range(N_X):  # round-off must not make a variance negative
        if p[i, i] < 0.0:
            p[i, i] = 0.0
    return nu * nu / s


@njit(cache=True)
def mech_update(x: np.ndarray, p: np.ndarray, z_u: float, z_v: float, z_a: float, r: np.ndarray, gate: float,
                inflate_mu: float, transient: bool, release: bool, mu_min: float, alpha: float,
                ph: np.ndarray) -> tuple[float, bool]:
    """Update with one sample (u, v, a measured; ``r`` their variances). Returns ``(NIS, change detected)``.

    An accelerometer innovation ``nu`` beyond ``gate`` (normalised square) is a change of the force balance (a
    second impact): the variance of ``d`` grows by ``nu^2``, so ``d`` follows the collision's force at once (the
    filtered acceleration ``y`` follows it through the model, as the sensor's low-pass does). While
    ``transient`` (the caller keeps it on for a few samples after the last change) ``mu`` is frozen (the update
    is conditioned on its value): a contact force that falls while the pneumatic one rises would fit a
    meaningless mass. At ``release`` (the first sample after the transient) the variance of ``mu`` grows by
    ``inflate_mu``: the mass (now object I with object II) is re-identified from clean samples. ``mu`` is kept
    at or above ``mu_min``; ``alpha`` is the accelerometer low-pass gain per step.
    """
    nu, s = _innovation(x, p, X_Y, X_BA, z_a, r[2])
    changed = s > 0.0 and nu * nu / s > gate
    if changed:
        # a jump of d over the last step, of variance nu^2: it moved the filtered acceleration by -alpha jump
        jump = nu * nu
        p[X_D, X_D] += jump
        p[X_Y, X_Y] += alpha * alpha * jump
        p[X_Y, X_D] -= alpha * jump
        p[X_D, X_Y] -= alpha * jump
    frozen = changed or transient
    keep_mu = p[X_MU, X_MU]
    if frozen and keep_mu > 0.0:
        # Condition on mu (as if measured exactly at its value): the other states keep only the variance that
        # is not mu's (y = -mu F - d must stay tied to d), and no sample moves mu.
        for i in range(N_X):
            ph[i] = p[i, X_MU]
        for i in range(N_X):
            for k in range(N_X):
                p[i, k] -= ph[i] * ph[k] / keep_mu
        for i in range(N_X):
            p[i, X_MU] = 0.0
            p[X_MU, i] = 0.0
    elif release:
        p[X_MU, X_MU] += inflate_mu
    nis = scalar_update(x, p, X_U, X_BU, z_u, r[0], ph)
    nis += scalar_update(x, p, X_V, X_BV, z_v, r[1], ph)
    nis += scalar_update(x, p, X_Y, X_BA, z_a, r[2], ph)
    if frozen:
        p[X_MU, X_MU] = keep_mu  # uncorrelated again: the next prediction ties it to the motion
    if x[X_MU] < mu_min:
        x[X_MU] = mu_min
    return nis, changed
