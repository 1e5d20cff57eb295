"""3GPP TR 36.777 (v15.0.0) Annex B: the aerial-UE channel between a terrestrial base station and a
UAV, for UMa-AV, UMi-AV and RMa-AV: LoS probability (Table B-1), path loss (Table B-2) and
shadow-fading standard deviation (Table B-3), each by the UAV's height band.

Below the lowest aerial band (hUT <= 22.5 m for UMa-AV and UMi-AV, <= 10 m for RMa-AV) the annex
sends the reader to TR 38.901's terrestrial formulas, and so does this module
(:mod:`uavrl.radio.tr38901`, the base station at the height of Note 1: 25 m UMa, 10 m UMi, 35 m
RMa unless given). Carriers in GHz, distances and heights in metres, losses in dB; every
function is a numba-compiled scalar function (a kernel calls it as it is); ranges are checked by
:func:`check_av_range` before any of them runs.

Two known errors of public ports are regression-tested (tests/test_tr36777.py): RMa-AV NLoS's
last term is 20 log10(40 pi fc / 3) (the free-space constant 32.44 dB at 1 GHz; written
4 pi it is 20 dB too small), and UMi-AV NLoS keeps its log10(d3D) factor with fc in GHz.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from uavrl.core.errors import ConfigError
from uavrl.radio import tr38901
from uavrl.radio.validity import HINT, require

UMA, UMI, RMA = 0, 1, 2
"""Scenario codes of the compiled functions."""

NOTE1_BS_HEIGHT_M = {UMA: 25.0, UMI: 10.0, RMA: 35.0}
"""Base-station heights the LoS probabilities were derived for (Table B-1 Note 1)."""
MAX_D2D_M = {UMA: 4000.0, UMI: 4000.0, RMA: 10000.0}
"""Largest 2D distance of the aerial formulas (Table B-2 applicability)."""
MAX_HEIGHT_M = 300.0
MIN_HEIGHT_M = 1.5
CARRIER_RANGE_GHZ = (0.5, 6.0)
"""Carriers accepted (GHz). The annex states none; its evaluations ran at 700 MHz and 2 GHz (LTE),
so the sub-6 GHz bands are taken as its range (an interpretation, docs/fidelity.md)."""
_NAMES = {UMA: "UMa-AV", UMI: "UMi-AV", RMA: "RMa-AV"}


def check_av_range(
    scenario: int, h_bs_m: float, h_ut_m: ArrayLike, d2d_m: ArrayLike, fc_ghz: float, *, extrapolate: bool
) -> None:
    """The annex's ranges: UAV height 1.5-300 m, 2D distance <= 4 km (UMa-AV, UMi-AV) or 10 km
    (RMa-AV), the base station at Note 1's height (25 m, 10 m; 10-150 m for RMa as in 38.901),
    carrier in :data:`CARRIER_RANGE_GHZ`. One-line ConfigError outside, unless ``extrapolate``."""
    src = f"TR 36.777 Table B-2, {_NAMES[scenario]}"
    ex = extrapolate
    require(f"UAV height (m) for {_NAMES[scenario]}", h_ut_m, MIN_HEIGHT_M, MAX_HEIGHT_M, src, extrapolate=ex)
    require(
        f"TBS-UAV 2D distance (m) for {_NAMES[scenario]}",
        d2d_m,
        -np.inf,
        MAX_D2D_M[scenario],
        src,
        extrapolate=ex,
    )
    if scenario == UMA and not ex:  # 38.901 UMa's band: h_E = 1 m needs C(d2D, hUT) = 0 (NOTE 1)
        h = np.asarray(h_ut_m, dtype=float).ravel()
        bad = h[(h > tr38901.UMA_H_E_EXACT_MAX_UT_M) & (h <= 22.5)]
        if bad.size:
            raise ConfigError(
                "UAV height (m) for UMa-AV",
                round(float(bad[0]), 3),
                f"1.5 to {tr38901.UMA_H_E_EXACT_MAX_UT_M:g} or above 22.5 (TR 38.901 Table 7.4.1-1 NOTE 1: "
                f"h_E = 1 m needs C = 0); {HINT}",
            )
    lo, hi = CARRIER_RANGE_GHZ
    require(f"channel.carrier_frequency_hz (GHz) for {_NAMES[scenario]}", fc_ghz, lo, hi, src, extrapolate=ex)
    if scenario == RMA:
        require("tbs.height_m for RMa-AV", h_bs_m, 10.0, 150.0, src, extrapolate=ex)
    else:
        h = NOTE1_BS_HEIGHT_M[scenario]
        require(f"tbs.height_m for {_NAMES[scenario]}", h_bs_m, h, h, src, extrapolate=ex)


@njit(cache=True, nogil=True)
def _av_los_probability(d2d_m: float, d1: float, p1: float) -> float:
    if d2d_m <= d1:
        return 1.0
    return d1 / d2d_m + math.exp(-d2d_m / p1) * (1.0 - d1 / d2d_m)


@njit(cache=True, nogil=True)
def los_probability(scenario: int, d2d_m: float, h_ut_m: float) -> float:
    """Pr_LOS of Table B-1 by height band.

    UMa-AV, 22.5 < hUT <= 100 m: p1 = 4300 log10 hUT - 3800, d1 = max(460 log10 hUT - 700, 18);
    above 100 m: 1. UMi-AV, 22.5 < hUT <= 300 m: p1 = 233.98 log10 hUT - 0.95,
    d1 = max(294.05 log10 hUT - 432.94, 18). RMa-AV, 10 < hUT <= 40 m:
    p1 = max(15021 log10 hUT - 16053, 1000), d1 = max(1350.8 log10 hUT - 1602, 18); above 40 m: 1.
    Pr = 1 for d2D <= d1, else d1/d2D + exp(-d2D/p1)(1 - d1/d2D).
    """
    lg = math.log10(h_ut_m)
    if scenario == UMA:
        if h_ut_m <= 22.5:
            return tr38901.uma_los_probability(d2d_m, h_ut_m)
        if h_ut_m > 100.0:
            return 1.0
        return _av_los_probability(d2d_m, max(460.0 * lg - 700.0, 18.0), 4300.0 * lg - 3800.0)
    if scenario == UMI:
        if h_ut_m <= 22.5:
            return tr38901.umi_los_probability(d2d_m, h_ut_m)
        return _av_los_probability(d2d_m, max(294.05 * lg - 432.94, 18.0), 233.98 * lg - 0.95)
    if h_ut_m <= 10.0:
        return tr38901.rma_los_probability(d2d_m)
    if h_ut_m > 40.0:
        return 1.0
    return _av_los_probability(d2d_m, max(1350.8 * lg - 1602.0, 18.0), max(15021.0 * lg - 16053.0, 1000.0))


@njit(cache=True, nogil=True)
def free_space_db(d3d_m: float, fc_ghz: float) -> float:
    """PL' = 20 log10(40 pi d3D fc / 3): free space with fc in GHz (Table B-2 Note 3) (dB)."""
    return 20.0 * math.log10(40.0 * math.pi * d3d_m * fc_ghz / 3.0)


@njit(cache=True, nogil=True)
def path_loss_los_db(scenario: int, d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """LoS path loss of Table B-2 (dB).

    UMa-AV (hUT > 22.5 m): 28 + 22 log10 d3D + 20 log10 fc (no breakpoint, Note 1).
    UMi-AV (hUT > 22.5 m): max(PL', 30.9 + (22.25 - 0.5 log10 hUT) log10 d3D + 20 log10 fc).
    RMa-AV (hUT > 10 m): max(23.9 - 1.8 log10 hUT, 20) log10 d3D + 20 log10(40 pi fc / 3).
    """
    d3d = tr38901.distance_3d_m(d2d_m, h_bs_m, h_ut_m)
    lg = math.log10(h_ut_m)
    if scenario == UMA:
        if h_ut_m <= 22.5:
            return tr38901.uma_los_db(max(d2d_m, 10.0), h_bs_m, h_ut_m, fc_ghz)
        return 28.0 + 22.0 * math.log10(d3d) + 20.0 * math.log10(fc_ghz)
    if scenario == UMI:
        if h_ut_m <= 22.5:
            return tr38901.umi_los_db(max(d2d_m, 10.0), h_bs_m, h_ut_m, fc_ghz)
        return max(
            free_space_db(d3d, fc_ghz),
            30.9 + (22.25 - 0.5 * lg) * math.log10(d3d) + 20.0 * math.log10(fc_ghz),
        )
    if h_ut_m <= 10.0:
        return tr38901.rma_los_db(
            max(d2d_m, 10.0), h_bs_m, h_ut_m, fc_ghz, tr38901.RMA_DEFAULT_BUILDING_HEIGHT_M
        )
    return max(23.9 - 1.8 * lg, 20.0) * math.log10(d3d) + 20.0 * math.log10(40.0 * math.pi * fc_ghz / 3.0)


@njit(cache=True, nogil=True)
def path_loss_nlos_db(scenario: int, d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """NLoS path loss of Table B-2 (dB).

    UMa-AV (22.5 < hUT <= 100 m): -17.5 + (46 - 7 log10 hUT) log10 d3D + 20 log10(40 pi fc / 3).
    UMi-AV (hUT > 22.5 m): max(PL_UMi-AV-LOS, 32.4 + (43.2 - 7.6 log10 hUT) log10 d3D + 20 log10 fc).
    RMa-AV (hUT > 10 m): max(PL_RMa-AV-LOS, -12 + (35 - 5.3 log10 hUT) log10 d3D + 20 log10(40 pi fc / 3)).
    Above the band where Pr_LOS = 1 (UMa-AV > 100 m, RMa-AV > 40 m) the formula is extended as
    written; it never weighs in there, since the link is LoS.
    """
    d3d = tr38901.distance_3d_m(d2d_m, h_bs_m, h_ut_m)
    lg = math.log10(h_ut_m)
    if scenario == UMA:
        if h_ut_m <= 22.5:
            return tr38901.uma_nlos_db(max(d2d_m, 10.0), h_bs_m, h_ut_m, fc_ghz)
        return -17.5 + (46.0 - 7.0 * lg) * math.log10(d3d) + 20.0 * math.log10(40.0 * math.pi * fc_ghz / 3.0)
    if scenario == UMI:
        if h_ut_m <= 22.5:
            return tr38901.umi_nlos_db(max(d2d_m, 10.0), h_bs_m, h_ut_m, fc_ghz)
        los = path_loss_los_db(scenario, d2d_m, h_bs_m, h_ut_m, fc_ghz)
        return max(los, 32.4 + (43.2 - 7.6 * lg) * math.log10(d3d) + 20.0 * math.log10(fc_ghz))
    if h_ut_m <= 10.0:
        return tr38901.rma_nlos_db(
            max(d2d_m, 10.0),
            h_bs_m,
            h_ut_m,
            fc_ghz,
            tr38901.RMA_DEFAULT_BUILDING_HEIGHT_M,
            tr38901.RMA_DEFAULT_STREET_WIDTH_M,
        )
    los = path_loss_los_db(scenario, d2d_m, h_bs_m, h_ut_m, fc_ghz)
    return max(
        los, -12.0 + (35.0 - 5.3 * lg) * math.log10(d3d) + 20.0 * math.log10(40.0 * math.pi * fc_ghz / 3.0)
    )


@njit(cache=True, nogil=True)
def sigma_los_db(scenario: int, d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """LoS shadow-fading std of Table B-3 (dB): UMa-AV 4.64 exp(-0.0066 hUT), UMi-AV
    max(5 exp(-0.01 hUT), 2), RMa-AV 4.2 exp(-0.0046 hUT); 38.901's below the aerial bands."""
    if scenario == UMA:
        return tr38901.UMA_SIGMA_LOS_DB if h_ut_m <= 22.5 else 4.64 * math.exp(-0.0066 * h_ut_m)
    if scenario == UMI:
        return tr38901.UMI_SIGMA_LOS_DB if h_ut_m <= 22.5 else max(5.0 * math.exp(-0.01 * h_ut_m), 2.0)
    if h_ut_m <= 10.0:
        return tr38901.rma_sigma_los_db(d2d_m, h_bs_m, h_ut_m, fc_ghz)
    return 4.2 * math.exp(-0.0046 * h_ut_m)


@njit(cache=True, nogil=True)
def sigma_nlos_db(scenario: int, h_ut_m: float) -> float:
    """NLoS shadow-fading std of Table B-3 (dB): UMa-AV 6, UMi-AV 8, RMa-AV 6 (above the
    terrestrial band; 38.901's 6, 7.82, 8 below it)."""
    if scenario == UMA:
        return tr38901.UMA_SIGMA_NLOS_DB if h_ut_m <= 22.5 else 6.0
    if scenario == UMI:
        return tr38901.UMI_SIGMA_NLOS_DB if h_ut_m <= 22.5 else 8.0
    return tr38901.RMA_SIGMA_NLOS_DB if h_ut_m <= 10.0 else 6.0


@njit(cache=True, nogil=True)
def mean_path_loss_db(scenario: int, d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """Pr_LOS PL_LOS + (1 - Pr_LOS) PL_NLOS (dB): the LoS-probability-weighted mean in dB, the same
    averaging as Al-Hourani's eq. (13) (no random LoS state, no shadowing)."""
    p = los_probability(scenario, d2d_m, h_ut_m)
    los = path_loss_los_db(scenario, d2d_m, h_bs_m, h_ut_m, fc_ghz)
    if p >= 1.0:
        return los
    return p * los + (1.0 - p) * path_loss_nlos_db(scenario, d2d_m, h_bs_m, h_ut_m, fc_ghz)
