"""The fits of ``eppc-contact``'s observer (``impact_gym.baselines.eppc_contact`` has the method): object I's free
model from the normal equations of its regression (``fit_object_model``, module step 1 there) and object II's mass
and velocity from the samples in contact (``fit_contact``, step 3, variable projection), compiled with numba.
"""

from __future__ import annotations

import math

import numpy as np

# The njit(cache=True) functions of this module are cached under its import name, impact_gym.baselines.
from numba import njit


def fit_object_model(gram: np.ndarray, moment: np.ndarray) -> np.ndarray:
    """Least-squares ``(M_I, k, c, F_0)`` (in ``_FREE_SCALE`` units: times ``_FREE_SCALE`` gives SI) from the normal
    equations of module step 1.

    Compiled elimination on the equilibrated system; where the steps so far do not tell the terms apart (a
    constant deceleration looks like a mass as much as like a constant force) the minimum-norm solution.
    """
    out = np.empty(4)
    if _equilibrated_solve4(gram, moment, out):
        return out
    return np.linalg.lstsq(gram, moment, rcond=None)[0]


#: Log-spaced masses of the coarse search of ``fit_contact`` (then a fine one around the best, then a parabola).
_GRID_POINTS = 48


@njit(cache=True)
def _solve4(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> bool:
    """``a x = b`` for a 4x4 ``a`` (Gaussian elimination, partial pivoting) into ``out``; False if singular."""
    m = a.copy()
    r = b.copy()
    for col in range(4):
        piv = col
        for row in range(col + 1, 4):
            if abs(m[row, col]) > abs(m[piv, col]):
                piv = row
        if not abs(m[piv, col]) > 1e-13:
            return False
        if piv != col:
            for k in range(4):
                m[col, k], m[piv, k] = m[piv, k], m[col, k]
            r[col], r[piv] = r[piv], r[col]
        for row in range(col + 1, 4):
            f = m[row, col] / m[col, col]
            for k in range(col, 4):
                m[row, k] -= f * m[col, k]
            r[row] -= f * r[col]
    for col in range(3, -1, -1):
        acc = r[col]
        for k in range(col + 1, 4):
            acc -= m[col, k] * out[k]
        out[col] = acc / m[col, col]
    return True


@njit(cache=True)
def _equilibrated_solve4(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> bool:
    """``a x = b`` for a symmetric positive semi-definite 4x4 ``a``, scaled to a unit diagonal first; False if
    (near) singular."""
    d = np.empty(4)
    for i in range(4):
        if not a[i, i] > 0.0:
            return False
        d[i] = math.sqrt(a[i, i])
    scaled = np.empty((4, 4))
    rhs = np.empty(4)
    for i in range(4):
        rhs[i] = b[i] / d[i]
        for j in range(4):
            scaled[i, j] = a[i, j] / (d[i] * d[j])
    if not _solve4(scaled, rhs, out):
        return False
    for i in range(4):
        out[i] /= d[i]
    return True


@njit(cache=True)
def _projected_fit(nu: float, r_mat: np.ndarray, c: np.ndarray, scale: np.ndarray, theta: np.ndarray,
                   d: np.ndarray, a: np.ndarray, m: np.ndarray, rhs: np.ndarray, z: np.ndarray) -> float:
    """The linear fit at ``nu`` on the QR-reduced problem: ``theta`` = ``(k_c v_rel, C, k_c, c_c)`` (physical), ``a``
    the equilibrated normal matrix and ``d`` its column norms; returns the residual sum of squares [N^2] in the
    six-dimensional range of the samples (inf if singular), computed from the residual itself. ``m``, ``rhs``,
    ``z``: work arrays."""
    # The fit's columns in the orthonormal basis of the samples' (scaled) columns: R times
    # (tau, 1, -(nu I2 + W), -(nu I1 + Wd)).
    for i in range(6):
        m[i, 0] = r_mat[i, 0] * scale[0]
        m[i, 1] = r_mat[i, 1] * scale[1]
        m[i, 2] = -(nu * scale[2] * r_mat[i, 2] + scale[3] * r_mat[i, 3])
        m[i, 3] = -(nu * scale[4] * r_mat[i, 4] + scale[5] * r_mat[i, 5])
    for j in range(4):
        norm = 0.0
        for i in range(6):
            norm += m[i, j] * m[i, j]
        d[j] = math.sqrt(norm) if norm > 0.0 else 1.0
    for i in range(4):
        acc = 0.0
        for k in range(6):
            acc += m[k, i] * c[k]
        rhs[i] = acc / d[i]
        for j in range(4):
            acc = 0.0
            for k in range(6):
                acc += m[k, i] * m[k, j]
            a[i, j] = acc / (d[i] * d[j])
    if not _solve4(a, rhs, z):
        return math.inf
    for j in range(4):
        theta[j] = z[j] / d[j]
    total = 0.0
    for i in range(6):
        r = c[i] - (m[i, 0] * theta[0] + m[i, 1] * theta[1] + m[i, 2] * theta[2] + m[i, 3] * theta[3])
        total += r * r
    return total


@njit(cache=True)
def _fit_contact(samples: np.ndarray, fit_tolerance: float, log_lo: float, log_hi: float, max_rel_error: float
                 ) -> tuple[bool, float, float, float]:
    """The compiled ``fit_contact``: ``(ok, M_II, v_II, relative standard error)``."""
    n = samples.shape[0] - 1
    if n < 6:
        return False, math.nan, math.nan, math.nan
    t0, u0, v0 = samples[0, 0], samples[0, 1], samples[0, 2]
    base = np.empty((n, 6))
    y = np.empty(n)
    peak = 0.0
    for i in range(n):
        row = samples[i + 1]
        tau = row[0] - t0
        base[i, 0], base[i, 1], base[i, 2] = tau, 1.0, row[5]
        base[i, 3], base[i, 4], base[i, 5] = row[1] - u0 - v0 * tau, row[4], row[2] - v0
        y[i] = row[3]
        peak = max(peak, abs(row[3]))
    if not peak > 0.0:
        return False, math.nan, math.nan, math.nan
    scale = np.ones(6)
    for j in range(6):
        sc = np.max(np.abs(base[:, j]))
        if sc > 0.0:
            scale[j] = sc
            base[:, j] /= sc
    # base = Q R: every mass's fit is a 6x4 problem on (R, Q^T y), plus the part of y outside the columns' range.
    q_mat, r_mat = np.linalg.qr(base)
    q_mat = np.ascontiguousarray(q_mat)
    c = np.zeros(6)
    for i in range(n):
        for k in range(6):
            c[k] += q_mat[i, k] * y[i]
    rss_out = 0.0
    for i in range(n):
        r = y[i]
        for k in range(6):
            r -= q_mat[i, k] * c[k]
        rss_out += r * r
    r_mat = np.ascontiguousarray(r_mat)
    theta, d, a = np.empty(4), np.empty(4), np.empty((4, 4))
    m, rhs, z = np.empty((6, 4)), np.empty(4), np.empty(4)
    lo, hi = log_lo, log_hi
    best = 0
    grid = np.empty(_GRID_POINTS)
    rss = np.empty(_GRID_POINTS)
    for stage in range(2):  # coarse over the plausible range, then fine around the best
        for k in range(_GRID_POINTS):
            grid[k] = lo + (hi - lo) * k / (_GRID_POINTS - 1)
            rss[k] = _projected_fit(math.exp(-grid[k]), r_mat, c, scale, theta, d, a, m, rhs, z)
        best = int(np.argmin(rss))
        if stage == 0 and (best == 0 or best == _GRID_POINTS - 1):
            return False, math.nan, math.nan, math.nan  # at the edge of the plausible range: not a minimum
        if stage == 0:
            lo, hi = grid[best - 1], grid[best + 1]
    best = min(max(best, 1), _GRID_POINTS - 2)
    h = grid[1] - grid[0]
    r0, r1, r2 = rss[best - 1], rss[best], rss[best + 1]
    curvature = (r0 - 2.0 * r1 + r2) / (h * h)
    if not curvature > 0.0:
        return False, math.nan, math.nan, math.nan
    log_mass = grid[best] - 0.5 * h * (r2 - r0) / (r0 - 2.0 * r1 + r2)
    rss_min = rss_out + _projected_fit(math.exp(-log_mass), r_mat, c, scale, theta, d, a, m, rhs, z)
    s2 = rss_min / max(n - 5, 1)
    k_c = theta[2]
    if not math.sqrt(rss_min / n) <= fit_tolerance * peak or not k_c > 0.0:
        return False, math.nan, math.nan, math.nan
    v_rel = theta[0] / k_c
    if not (v_rel > 0.0 and math.isfinite(v_rel)):
        return False, math.nan, math.nan, math.nan
    # Covariance of (k_c v_rel, k_c): columns 0 and 2 of the inverse normal matrix (a is equilibrated by d).
    e, c0, c2 = np.zeros(4), np.empty(4), np.empty(4)
    e[0] = 1.0
    ok0 = _solve4(a, e, c0)
    e[0], e[2] = 0.0, 1.0
    ok2 = _solve4(a, e, c2)
    if not (ok0 and ok2):
        return False, math.nan, math.nan, math.nan
    var_a, var_k, cov_ak = s2 * c0[0] / (d[0] * d[0]), s2 * c2[2] / (d[2] * d[2]), s2 * c2[0] / (d[0] * d[2])
    rel2 = var_a / theta[0] ** 2 + var_k / k_c**2 - 2.0 * cov_ak / (theta[0] * k_c)
    # The velocity's error relative to v_II (what the target uses), not to the small v_rel.
    v_ii = v0 + v_rel
    if not v_ii > 0.0:  # object II moving away from the absorber: not the impact the target is for
        return False, math.nan, math.nan, math.nan
    rel_error = max(math.sqrt(2.0 * s2 / curvature), math.sqrt(max(rel2, 0.0)) * v_rel / v_ii)
    if not rel_error <= max_rel_error:
        return False, math.nan, math.nan, math.nan
    return True, math.exp(log_mass), v_ii, rel_error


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
    ``max_rel_error``. Compiled (numba): 10-30 us for a contact of 10-150 steps.
    """
    lo, hi = mass_range_kg
    if not 0.0 < lo < hi:
        raise ValueError(f"mass_range_kg must be (low, high) kg with 0 < low < high, got {mass_range_kg!r}")
    ok, mass, velocity, rel_error = _fit_contact(np.ascontiguousarray(samples, dtype=np.float64), fit_tolerance,
                                                 math.log(lo), math.log(hi), max_rel_error)
    return (mass, velocity, rel_error) if ok else None


def compile_fits() -> None:
    """Compile both fits now (or load them from numba's cache), so the first contact does not pay for it."""
    fit_object_model(np.eye(4), np.zeros(4))
    _fit_contact(np.zeros((8, 6)), 0.05, 0.0, 1.0, 0.05)
