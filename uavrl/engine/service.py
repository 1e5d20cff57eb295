"""The service rule, written once: when a UE is served, and what the UAVs earn for it.

A UE associated with a transmitter that serves M_b UEs shares its bandwidth B_b with them and
gets the rate (eq. 16)

    rate = B_b / M_b log2(1 + SINR)   (bit/s),

and it is served when rate >= rate_th. Since the rate grows with the SINR, that is the same as

    SINR >= gamma(M_b) = 2^(rate_th M_b / B_b) - 1,

one power per transmitter instead of one logarithm per UE (the compiled backends' form; the
readable reference takes the rate form). A transmitter with no UE has the threshold of M_b = 1.
UAV n's reward (eq. 22) from M_n, the UEs it serves, out of M_total_n, its cluster's UEs:

    r_n = 0 if M_n >= M_total_n, else M_n / M_total_n - 1   (in [-1, 0]),

so r_n = min(1, M_n / M_total_n) - 1, and r_sys = sum_n r_n (eq. 24).

Every function comes twice: a compiled scalar (numba, inlined into the kernels of the fast and
spatial backends and the planner) and a numpy twin over arrays (the reference backend, the
observations), with the same expression, so the two agree bit for bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from uavrl.radio import channel


# ----------------------------------------------------------------------------- compiled scalars
@numba.njit(cache=True, nogil=True, inline="always")
def sinr_threshold(rate_threshold_bps, load, bandwidth_hz):
    """gamma = 2^(rate_th max(M_b, 1) / B_b) - 1: the least SINR (linear) served at load ``load``
    (M_b), rate_th in bit/s, B_b in Hz."""
    return 2.0 ** (rate_threshold_bps * max(load, 1) / bandwidth_hz) - 1.0


@numba.njit(cache=True, nogil=True, inline="always")
def shared_rate(bandwidth_hz, load, sinr):
    """Eq. (16) for one UE: B_b / max(M_b, 1) log2(1 + SINR) (bit/s)."""
    return bandwidth_hz / max(load, 1.0) * math.log2(1.0 + sinr)


@numba.njit(cache=True, nogil=True, inline="always")
def is_served(signal_w, interference_w, noise_w, gamma):
    """Whether a UE with this signal, interference and noise (W) passes threshold ``gamma``."""
    return signal_w / (interference_w + noise_w) >= gamma


@numba.njit(cache=True, nogil=True, inline="always")
def paper_reward(served, m_total):
    """Eq. (22): r_n = 0 if M_n >= M_total_n, else M_n / M_total_n - 1."""
    if served >= m_total:
        return 0.0
    return served / m_total - 1.0


@numba.njit(cache=True, nogil=True, inline="always")
def sinr_thresholds(rate_threshold_bps, bandwidth_hz, associated, gamma):
    """gamma[n] = :func:`sinr_threshold` at every transmitter's load ``associated[n]``, in place."""
    for n in range(associated.shape[0]):
        gamma[n] = sinr_threshold(rate_threshold_bps, associated[n], bandwidth_hz)


@numba.njit(cache=True, nogil=True, inline="always")
def paper_rewards(served, m_total, rewards):
    """rewards[n] = :func:`paper_reward` of every UAV, in place; returns r_sys = sum_n r_n."""
    r_sys = 0.0
    for n in range(served.shape[0]):
        rewards[n] = paper_reward(served[n], m_total[n])
        r_sys += rewards[n]
    return r_sys


# ----------------------------------------------------------------------------- numpy twins
def sinr_thresholds_np(
    rate_threshold_bps: float, loads: ArrayLike, bandwidth_hz: float
) -> NDArray[np.float64]:
    """:func:`sinr_threshold` over an array of loads M_b (SINR, linear; rate in bit/s, bandwidth in Hz)."""
    return 2.0 ** (rate_threshold_bps * np.maximum(loads, 1) / bandwidth_hz) - 1.0


def shared_rates(bandwidth_hz: float, loads: ArrayLike, sinr: ArrayLike) -> NDArray[np.float64]:
    """:func:`shared_rate` over arrays: B_b / max(M_b, 1) log2(1 + SINR) (bit/s)."""
    return channel.shannon_rate_bps(bandwidth_hz, loads, sinr)


def served_by_rate(rate_bps: ArrayLike, rate_threshold_bps: float) -> NDArray[np.bool_]:
    """Whether each rate (bit/s) reaches rate_th: the rate form of the test."""
    return np.asarray(rate_bps) >= rate_threshold_bps


def served_by_sinr(
    sinr: ArrayLike, loads: ArrayLike, rate_threshold_bps: float, bandwidth_hz: float
) -> NDArray[np.bool_]:
    """Whether each SINR (linear) passes the threshold of its transmitter's load M_b (the threshold
    form; rate threshold in bit/s, bandwidth in Hz)."""
    return np.asarray(sinr) >= sinr_thresholds_np(rate_threshold_bps, loads, bandwidth_hz)


def paper_rewards_np(m_served: ArrayLike, m_total: ArrayLike) -> NDArray[np.float64]:
    """Eq. (22) over arrays: r_n = 0 if M_n >= M_total_n, else M_n / M_total_n - 1 (in [-1, 0])."""
    m_served = np.asarray(m_served, dtype=float)
    m_total = np.asarray(m_total, dtype=float)
    ratio = np.divide(m_served, m_total, out=np.ones_like(m_served), where=m_total > 0)  # M_total = 0: r = 0
    return np.where(m_served >= m_total, 0.0, ratio - 1.0)
