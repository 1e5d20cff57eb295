"""Channel models: pure, vectorised numpy functions (paper section III).

Every function takes numpy arrays or scalars and broadcasts. Units are in the argument names:
``_m`` metres, ``_hz`` Hz, ``_deg`` degrees, ``_db`` dB, ``_dbm`` dBm, ``_w`` watts, ``_bps``
bit/s. Distances are floored at ``min_distance_m`` (a far-field guard) so that every valid input
gives a finite output, a UAV straight above a UE and a UE at a TBS's foot included.

These are the equations, one function each; the channel models built from them (the paper's
A2G model, the two-ray G2G model), each with its parameter record and, for A2G, its compiled
formula for the fast path, are in :mod:`uavrl.radio.models`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

SPEED_OF_LIGHT_MPS = 299_792_458.0
"""c, the speed of light in vacuum (m/s)."""

FREE_SPACE_IMPEDANCE_OHM = 120.0 * np.pi
"""eta, the impedance of free space as used with the sqrt(30 P G) field-strength formula (ohm)."""

DEFAULT_MIN_DISTANCE_M = 1.0

Array = NDArray[np.float64]


def wavelength_m(frequency_hz: ArrayLike) -> Array:
    """Wavelength lambda = c / f (m)."""
    return SPEED_OF_LIGHT_MPS / np.asarray(frequency_hz, dtype=float)


def db_to_linear(value_db: ArrayLike) -> Array:
    """10^(x/10): a value in dB as a linear ratio (dBm: in mW)."""
    return np.power(10.0, np.asarray(value_db, dtype=float) / 10.0)


def linear_to_db(value: ArrayLike) -> Array:
    """10 log10(x) (dB)."""
    return 10.0 * np.log10(np.asarray(value, dtype=float))


def watt_to_dbm(power_w: ArrayLike) -> Array:
    """Power in dBm from watts."""
    return linear_to_db(power_w) + 30.0


def dbm_to_watt(power_dbm: ArrayLike) -> Array:
    """Power in watts from dBm."""
    return db_to_linear(np.asarray(power_dbm, dtype=float) - 30.0)


def distance_3d_m(
    dx_m: ArrayLike, dy_m: ArrayLike, dz_m: ArrayLike, min_distance_m: float = DEFAULT_MIN_DISTANCE_M
) -> Array:
    """Eq. (4): sqrt(dx^2 + dy^2 + dz^2) (m), floored at ``min_distance_m``."""
    dx, dy, dz = (np.asarray(v, dtype=float) for v in (dx_m, dy_m, dz_m))
    return np.maximum(np.sqrt(dx * dx + dy * dy + dz * dz), min_distance_m)


def elevation_angle_deg(height_diff_m: ArrayLike, distance_m: ArrayLike) -> Array:
    """Elevation angle theta = arcsin(dh / d) in DEGREES (eq. 11, with the altitude for y).

    ``distance_m`` is the 3D distance (m, >= ``height_diff_m``, m); the ratio is clipped to [0, 1] so
    rounding can never produce NaN. A UAV straight above a UE gives 90 degrees.
    """
    ratio = np.clip(np.asarray(height_diff_m, dtype=float) / np.asarray(distance_m, dtype=float), 0, 1)
    return np.degrees(np.arcsin(ratio))


def los_probability(elevation_deg: ArrayLike, a: float, b: float) -> Array:
    """Eq. (11): P_LoS = 1 / (1 + a exp(-b (theta - a))), theta in degrees (Al-Hourani 2014)."""
    theta = np.asarray(elevation_deg, dtype=float)
    return 1.0 / (1.0 + a * np.exp(-b * (theta - a)))


def free_space_path_loss_db(
    distance_m: ArrayLike, frequency_hz: float, min_distance_m: float = DEFAULT_MIN_DISTANCE_M
) -> Array:
    """Free-space path loss 20 log10(4 pi f d / c) (dB)."""
    d = np.maximum(np.asarray(distance_m, dtype=float), min_distance_m)
    return 20.0 * np.log10(4.0 * np.pi * frequency_hz * d / SPEED_OF_LIGHT_MPS)


def a2g_path_loss_db(
    distance_m: ArrayLike,
    elevation_deg: ArrayLike,
    frequency_hz: float,
    a: float,
    b: float,
    eta_los_db: float,
    eta_nlos_db: float,
    min_distance_m: float = DEFAULT_MIN_DISTANCE_M,
) -> Array:
    """Eq. (13): mean A2G path loss FSPL + P_LoS eta_LoS + (1 - P_LoS) eta_NLoS (dB)."""
    p_los = los_probability(elevation_deg, a, b)
    excess = p_los * eta_los_db + (1.0 - p_los) * eta_nlos_db
    return free_space_path_loss_db(distance_m, frequency_hz, min_distance_m) + excess


def received_power_dbm(
    tx_power_dbm: ArrayLike, path_loss_db: ArrayLike, tx_gain: float = 1.0, rx_gain: float = 1.0
) -> Array:
    """Eq. (14): P_r = 10 log10 P_t + 10 log10 G_t G_r - L (dBm)."""
    gains_db = 10.0 * np.log10(tx_gain * rx_gain)
    return np.asarray(tx_power_dbm, dtype=float) + gains_db - np.asarray(path_loss_db, dtype=float)


def effective_aperture_m2(wavelength: ArrayLike, rx_gain: float = 1.0) -> Array:
    """Effective receiving area A_r = lambda^2 G_r / (4 pi) (m^2)."""
    lam = np.asarray(wavelength, dtype=float)
    return lam * lam * rx_gain / (4.0 * np.pi)


def two_ray_field_strength_v_per_m(
    tx_power_w: float,
    tx_gain: float,
    tx_height_m: ArrayLike,
    rx_height_m: ArrayLike,
    wavelength: float,
    distance_m: ArrayLike,
    min_distance_m: float = DEFAULT_MIN_DISTANCE_M,
) -> Array:
    """Eq. (7): |E| = 4 pi h_t h_r sqrt(30 P_t G_t) / (lambda d^2) (V/m), the two-ray ground field."""
    d = np.maximum(np.asarray(distance_m, dtype=float), min_distance_m)
    ht = np.asarray(tx_height_m, dtype=float)
    hr = np.asarray(rx_height_m, dtype=float)
    return 4.0 * np.pi * ht * hr * np.sqrt(30.0 * tx_power_w * tx_gain) / (wavelength * d * d)


def two_ray_received_power_w(
    tx_power_w: float,
    tx_gain: float,
    rx_gain: float,
    tx_height_m: ArrayLike,
    rx_height_m: ArrayLike,
    frequency_hz: float,
    distance_m: ArrayLike,
    min_distance_m: float = DEFAULT_MIN_DISTANCE_M,
) -> Array:
    """Eq. (6): P_r = |E|^2 / eta * A_r (W), the two-ray ground power of a TBS link.

    It equals the textbook closed form P_t G_t G_r h_t^2 h_r^2 / d^4 at every distance (below the
    crossover distance it exceeds free space; ``channel.g2g_model = two_ray_crossover`` caps it).
    """
    lam = float(wavelength_m(frequency_hz))
    field = two_ray_field_strength_v_per_m(
        tx_power_w, tx_gain, tx_height_m, rx_height_m, lam, distance_m, min_distance_m
    )
    return field * field / FREE_SPACE_IMPEDANCE_OHM * effective_aperture_m2(lam, rx_gain)


def free_space_received_power_w(
    tx_power_w: float,
    tx_gain: float,
    rx_gain: float,
    frequency_hz: float,
    distance_m: ArrayLike,
    min_distance_m: float = DEFAULT_MIN_DISTANCE_M,
) -> Array:
    """Friis: P_r = P_t G_t G_r (lambda / 4 pi d)^2 (W)."""
    lam = float(wavelength_m(frequency_hz))
    d = np.maximum(np.asarray(distance_m, dtype=float), min_distance_m)
    return tx_power_w * tx_gain * rx_gain * (lam / (4.0 * np.pi * d)) ** 2


def crossover_distance_m(tx_height_m: float, rx_height_m: float, frequency_hz: float) -> float:
    """Two-ray crossover distance 4 pi h_t h_r / lambda (m)."""
    return float(4.0 * np.pi * tx_height_m * rx_height_m / wavelength_m(frequency_hz))


def noise_power_dbm(noise_psd_dbm_per_hz: float, bandwidth_hz: float) -> float:
    """Thermal noise power N_0 + 10 log10 B (dBm)."""
    return float(noise_psd_dbm_per_hz + 10.0 * np.log10(bandwidth_hz))


def sinr_linear(signal_w: ArrayLike, interference_w: ArrayLike, noise_w: float) -> Array:
    """Eq. (15): SINR = P_e / (P_i + P_noise) (linear), the powers in W."""
    return np.asarray(signal_w, dtype=float) / (np.asarray(interference_w, dtype=float) + noise_w)


def shannon_rate_bps(bandwidth_hz: float, users_sharing: ArrayLike, sinr: ArrayLike) -> Array:
    """Eq. (16): rate = B_b / M_b log2(1 + SINR) (bit/s); ``users_sharing`` is M_b >= 1."""
    m = np.maximum(np.asarray(users_sharing, dtype=float), 1.0)
    return bandwidth_hz / m * np.log2(1.0 + np.asarray(sinr, dtype=float))
