"""Real sensors: noise, bias, quantisation, sampling delay and an accelerometer low-pass.

The ideal observation (``observation.py``) is the true state. With a sensor model, every channel ``j`` (the
nine of ``OBS_FIELDS``, SI units) is measured at the end of each control step as

    m_j = Q_j(s_j + b_j + sigma_j z_j),   z_j ~ N(0, 1) fresh every step,

with ``s_j`` the true value (for the acceleration, channel 2, first passed through a first-order low-pass of
time constant ``tau_a``: ``y <- y + (1 - exp(-dt / tau_a)) (a - y)``, starting at the true value at reset),
``b_j`` a bias drawn once per episode, ``sigma_j`` the noise standard deviation and ``Q_j`` rounding to the
quantisation step ``q_j`` (none for ``q_j = 0``). The observation returned is the measurement of ``k`` control
periods ago (sampling delay; before the ``k``-th step it is the reset measurement), then scaled and clipped
to the observation space as in the ideal case. Only the observation is degraded; ``info`` keeps the truth.

Noise is counter-based: ``z_j`` at step ``n`` of an episode is a fixed function of a 64-bit episode key (drawn
at reset from the env's realism generator, see ``realism.py``), ``n`` and ``j`` (SplitMix64 hashing and
Box-Muller). So it is reproducible from the seed, independent of how many envs share a batch, and the
vector env's throw-away step before a NEXT_STEP autoreset draws nothing that a single env would not.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

from .observation import N_OBS, encode_value
from .physics import kernel as K
from .physics.params import S_T1, S_T2, S_TIME, S_U1, S_V1

ACCEL_CHANNEL = 2
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_TWO_M53 = 2.0**-53


@njit(cache=True, inline="always")
def _mix(z: uint64) -> uint64:
    """SplitMix64 finaliser: a bijective, well-avalanched hash of a 64-bit word."""
    z = (z ^ (z >> uint64(30))) * _M1
    z = (z ^ (z >> uint64(27))) * _M2
    return z ^ (z >> uint64(31))


@njit(cache=True)
def gaussian(key: uint64, counter: int, channel: int) -> float:
    """Standard normal draw number ``counter`` of ``channel`` for episode ``key`` (Box-Muller on two hashes)."""
    c = uint64(counter) * uint64(2 * N_OBS) + uint64(2 * channel)
    h1 = _mix(key + (c + uint64(1)) * _GOLDEN)
    h2 = _mix(key + (c + uint64(2)) * _GOLDEN)
    u1 = (float(h1 >> uint64(11)) + 0.5) * _TWO_M53  # in (0, 1): the log is finite
    u2 = float(h2 >> uint64(11)) * _TWO_M53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, inline="always")
def _true_value(state: np.ndarray, out: np.ndarray, area: np.ndarray, i: int, j: int) -> float:
    if j == 0:
        return state[i, S_U1]
    if j == 1:
        return state[i, S_V1]
    if j == 2:
        return out[i, K.O_ACCEL1]
    if j == 3:
        return out[i, K.O_P1]
    if j == 4:
        return out[i, K.O_P2]
    if j == 5:
        return state[i, S_T1]
    if j == 6:
        return state[i, S_T2]
    if j == 7:
        return area[i]
    return state[i, S_TIME]


@njit(cache=True)
def sense_batch(
    state: np.ndarray,
    out: np.ndarray,
    area: np.ndarray,
    rows: np.ndarray,
    reset: bool,
    accel_alpha: np.ndarray,
    accel_state: np.ndarray,
    std: np.ndarray,
    bias: np.ndarray,
    quant: np.ndarray,
    keys: np.ndarray,
    counter: np.ndarray,
    delay: np.ndarray,
    buf: np.ndarray,
    head: np.ndarray,
    obs: np.ndarray,
) -> None:
    """Measure the listed rows and write their (delayed, scaled, clipped) observations into ``obs``.

    ``reset``: the first measurement of an episode (counter 0, low-pass and delay line start from it).
    """
    length = buf.shape[1]
    meas = np.empty(N_OBS)
    for r in range(rows.shape[0]):
        i = rows[r]
        if reset:
            counter[i] = 0
            head[i] = 0
        else:
            counter[i] += 1
        for j in range(N_OBS):
            s = _true_value(state, out, area, i, j)
            if j == ACCEL_CHANNEL:
                if reset or accel_alpha[i] >= 1.0:
                    accel_state[i] = s
                else:
                    accel_state[i] += accel_alpha[i] * (s - accel_state[i])
                s = accel_state[i]
            if bias[i, j] != 0.0:
                s += bias[i, j]
            if std[i, j] != 0.0:
                s += std[i, j] * gaussian(keys[i], counter[i], j)
            if quant[i, j] > 0.0:
                s = quant[i, j] * math.floor(s / quant[i, j] + 0.5)
            meas[j] = s
        if reset:
            for k in range(length):
                for j in range(N_OBS):
                    buf[i, k, j] = meas[j]
        else:
            h = head[i] + 1
            head[i] = h
            for j in range(N_OBS):
                buf[i, h % length, j] = meas[j]
        src = (head[i] - delay[i] + length) % length
        for j in range(N_OBS):
            obs[i, j] = encode_value(j, buf[i, src, j])


class SensorBatch:
    """The sensor state of ``n`` envs (per-env parameters set at each reset by ``begin_episode``)."""

    def __init__(self, n: int, control_period_s: float, quantization: np.ndarray, max_delay_steps: int) -> None:
        self.n = n
        self.dt = float(control_period_s)
        # Per row: the rows of one batch may use different steps (a realism mix draws a profile per episode).
        self.quant = np.tile(np.asarray(quantization, dtype=np.float64), (n, 1))
        self.accel_alpha = np.ones(n)
        self.accel_state = np.zeros(n)
        self.std = np.zeros((n, N_OBS))
        self.bias = np.zeros((n, N_OBS))
        self.keys = np.zeros(n, dtype=np.uint64)
        self.counter = np.zeros(n, dtype=np.int64)
        self.delay = np.zeros(n, dtype=np.int64)
        self.buf = np.zeros((n, max_delay_steps + 1, N_OBS))
        self.head = np.zeros(n, dtype=np.int64)
        self._all = np.arange(n, dtype=np.int64)

    def begin_episode(self, i: int, std: np.ndarray, bias: np.ndarray, accel_tau_s: float, delay_steps: int,
             key: int) -> None:
        """Per-episode sensor parameters of env ``i`` (the measurement itself comes with ``measure``)."""
        self.std[i] = std
        self.bias[i] = bias
        self.accel_alpha[i] = 1.0 - math.exp(-self.dt / accel_tau_s) if accel_tau_s > 0.0 else 1.0
        self.delay[i] = delay_steps
        self.keys[i] = np.uint64(key)

    def measure(self, state, out, area, obs, row: int | None = None) -> None:
        """Overwrite ``obs`` with the measured observation: every row after a step, or ``row`` at its reset."""
        rows = self._all if row is None else np.array([row], dtype=np.int64)
        sense_batch(state, out, area, rows, row is not None, self.accel_alpha, self.accel_state, self.std,
                    self.bias, self.quant, self.keys, self.counter, self.delay, self.buf, self.head, obs)
