"""3GPP TR 38.901 (v16+) section 7.4: path loss (Table 7.4.1-1), LoS probability (Table 7.4.2-1)
and shadow-fading standard deviation for the UMa, UMi-Street Canyon and RMa scenarios.

Every formula is a numba-compiled scalar function of plain floats (``fc_ghz`` the carrier in GHz,
distances and heights in metres, results in dB or a probability), so a compiled kernel can call
it as it is (and Python too: ``uavrl.radio.g2g_3gpp`` loops over arrays with them). Ranges are
not checked here (a kernel cannot raise a readable error): :mod:`uavrl.radio.validity` checks
them where the inputs are known, before any formula runs.

Conventions taken from the standard's notes:
- the breakpoint distances use c = 3.0e8 m/s and the carrier in Hz (NOTE 1, NOTE 5);
- UMa and UMi use the effective heights h' = h - h_E with h_E = 1 m (NOTE 1). For UMa the
  standard draws h_E = 1 m with probability 1 / (1 + C(d2D, hUT)) and otherwise from
  {12, 15, ..., hUT - 1.5}; C(d2D, hUT) = 0 for hUT <= 13 m, so there h_E = 1 m is exact.
  For a UMa UE above :data:`UMA_H_E_EXACT_MAX_UT_M` the TBS-UE link takes the draw
  (:func:`uma_h_e_choices`, the ``*_he_db`` formulas: the mean loss averages over h_E's
  distribution, :func:`uma_mean_over_h_e_db`; the layout's drawn links draw h_E per link,
  :mod:`uavrl.radio.g2g_3gpp`); UMa-AV's terrestrial band (a UAV at 13-22.5 m) is still refused;
- RMa's PL2 is PL1 evaluated at d3D = d_BP, plus 40 log10(d3D / d_BP) (NOTE 5 as Sionna reads it).
"""

from __future__ import annotations

import math

from numba import njit

C_3GPP_MPS = 3.0e8
"""c as TR 38.901 writes it in the breakpoint distances (m/s)."""

UMA_H_E_M = 1.0
"""Effective environment height h_E of UMa and UMi (m), see the module docstring."""

UMA_H_E_EXACT_MAX_UT_M = 13.0
"""Highest UE height (m) at which UMa's C(d2D, hUT) is 0 for every d2D (Table 7.4.1-1 NOTE 1):
h_E = 1 m with probability 1 / (1 + C) = 1, so the fixed h_E is the standard's own value."""


# ----------------------------------------------------------------------------- UMa
@njit(cache=True, nogil=True)
def uma_environment_c(d2d_m: float, h_ut_m: float) -> float:
    """C(d2D, hUT) of Table 7.4.1-1 NOTE 1 (P(h_E = 1 m) = 1 / (1 + C)): 0 for hUT < 13 m, else
    ((hUT - 13) / 10)^1.5 g(d2D), g = 0 up to 18 m and (5/4)(d2D / 100)^3 exp(-d2D / 150) beyond."""
    if h_ut_m < 13.0 or d2d_m <= 18.0:
        return 0.0
    return ((h_ut_m - 13.0) / 10.0) ** 1.5 * 1.25 * (d2d_m / 100.0) ** 3 * math.exp(-d2d_m / 150.0)


@njit(cache=True, nogil=True)
def uma_breakpoint_m(h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """d'_BP = 4 h'_BS h'_UT f_c / c with h' = h - 1 m (NOTE 1; f_c in Hz inside, m out)."""
    return breakpoint_he_m(h_bs_m, h_ut_m, fc_ghz, UMA_H_E_M)


@njit(cache=True, nogil=True)
def breakpoint_he_m(h_bs_m: float, h_ut_m: float, fc_ghz: float, h_e_m: float) -> float:
    """d'_BP = 4 (hBS - h_E)(hUT - h_E) f_c / c (NOTE 1; f_c in Hz inside, m out)."""
    return 4.0 * (h_bs_m - h_e_m) * (h_ut_m - h_e_m) * fc_ghz * 1e9 / C_3GPP_MPS


@njit(cache=True, nogil=True)
def uma_h_e_choices(h_ut_m: float) -> int:
    """How many values {12, 15, ..., hUT - 1.5} (m) NOTE 1's h_E draws from besides 1 m (0 below
    hUT = 13.5 m, where the set is empty and h_E = 1 m)."""
    top = h_ut_m - 1.5
    if top < 12.0:
        return 0
    return int(math.floor((top - 12.0) / 3.0 + 1e-9)) + 1


@njit(cache=True, nogil=True)
def distance_3d_m(d2d_m: float, h_bs_m: float, h_ut_m: float) -> float:
    """d3D = sqrt(d2D^2 + (hBS - hUT)^2) (m) from the 2D distance and the two heights (m)."""
    dh = h_bs_m - h_ut_m
    return math.sqrt(d2d_m * d2d_m + dh * dh)


@njit(cache=True, nogil=True)
def _two_slopes_los_db(
    d2d_m: float,
    h_bs_m: float,
    h_ut_m: float,
    fc_ghz: float,
    a: float,
    b: float,
    c: float,
    e: float,
    h_e_m: float,
) -> float:
    """The UMa and UMi LoS path loss (dB): PL1 = a + b log10 d3D + c log10 fc up to d'_BP, then
    PL2 = a + 40 log10 d3D + c log10 fc - e log10(d'_BP^2 + (hBS - hUT)^2)."""
    dh = h_bs_m - h_ut_m
    d3d = distance_3d_m(d2d_m, h_bs_m, h_ut_m)
    dbp = breakpoint_he_m(h_bs_m, h_ut_m, fc_ghz, h_e_m)
    if d2d_m <= dbp:
        return a + b * math.log10(d3d) + c * math.log10(fc_ghz)
    return a + 40.0 * math.log10(d3d) + c * math.log10(fc_ghz) - e * math.log10(dbp * dbp + dh * dh)


@njit(cache=True, nogil=True)
def _nlos_db(
    los_db: float,
    d2d_m: float,
    h_bs_m: float,
    h_ut_m: float,
    fc_ghz: float,
    a: float,
    b: float,
    c: float,
    e: float,
) -> float:
    """The UMa and UMi NLoS path loss (dB): max(PL_LOS, a + b log10 d3D + c log10 fc - e (hUT - 1.5))."""
    d3d = distance_3d_m(d2d_m, h_bs_m, h_ut_m)
    return max(los_db, a + b * math.log10(d3d) + c * math.log10(fc_ghz) - e * (h_ut_m - 1.5))


@njit(cache=True, nogil=True)
def uma_los_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """PL_UMa-LOS (dB): PL1 = 28 + 22 log10 d3D + 20 log10 fc up to d'_BP, then
    PL2 = 28 + 40 log10 d3D + 20 log10 fc - 9 log10(d'_BP^2 + (hBS - hUT)^2)."""
    return uma_los_he_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, UMA_H_E_M)


@njit(cache=True, nogil=True)
def uma_nlos_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """PL_UMa-NLOS = max(PL_UMa-LOS, 13.54 + 39.08 log10 d3D + 20 log10 fc - 0.6 (hUT - 1.5)) (dB)."""
    return uma_nlos_he_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, UMA_H_E_M)


@njit(cache=True, nogil=True)
def uma_los_he_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float, h_e_m: float) -> float:
    """PL_UMa-LOS (dB) with the effective environment height ``h_e_m`` (m) in d'_BP."""
    return _two_slopes_los_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, 28.0, 22.0, 20.0, 9.0, h_e_m)


@njit(cache=True, nogil=True)
def uma_nlos_he_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float, h_e_m: float) -> float:
    """PL_UMa-NLOS (dB) with the effective environment height ``h_e_m`` (m) in PL_UMa-LOS's d'_BP."""
    los = uma_los_he_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, h_e_m)
    return _nlos_db(los, d2d_m, h_bs_m, h_ut_m, fc_ghz, 13.54, 39.08, 20.0, 0.6)


@njit(cache=True, nogil=True)
def uma_mean_over_h_e_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """The LoS-weighted mean UMa loss (dB) averaged over NOTE 1's h_E: 1 m with probability
    1 / (1 + C(d2D, hUT)), else each of {12, 15, ..., hUT - 1.5} alike (1 m where that set is empty)."""
    p = uma_los_probability(d2d_m, h_ut_m)
    k = uma_h_e_choices(h_ut_m)
    c = uma_environment_c(d2d_m, h_ut_m)
    p1 = 1.0 if k == 0 else 1.0 / (1.0 + c)
    total = 0.0
    for i in range(k + 1):
        h_e = UMA_H_E_M if i == 0 else 12.0 + 3.0 * (i - 1)
        w = p1 if i == 0 else (1.0 - p1) / k
        if w == 0.0:
            continue
        los = uma_los_he_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, h_e)
        loss = los if p >= 1.0 else p * los + (1.0 - p) * uma_nlos_he_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, h_e)
        total += w * loss
    return total


@njit(cache=True, nogil=True)
def uma_los_probability(d2d_m: float, h_ut_m: float) -> float:
    """Pr_LOS of UMa (Table 7.4.2-1): 1 up to 18 m, else
    [18/d + exp(-d/63)(1 - 18/d)] (1 + C'(hUT) 5/4 (d/100)^3 exp(-d/150)),
    C' = 0 for hUT <= 13 m, ((hUT - 13)/10)^1.5 above."""
    if d2d_m <= 18.0:
        return 1.0
    c = 0.0 if h_ut_m <= 13.0 else ((h_ut_m - 13.0) / 10.0) ** 1.5
    base = 18.0 / d2d_m + math.exp(-d2d_m / 63.0) * (1.0 - 18.0 / d2d_m)
    return base * (1.0 + c * 1.25 * (d2d_m / 100.0) ** 3 * math.exp(-d2d_m / 150.0))


UMA_SIGMA_LOS_DB = 4.0
UMA_SIGMA_NLOS_DB = 6.0


# ----------------------------------------------------------------------------- UMi-Street Canyon
@njit(cache=True, nogil=True)
def umi_los_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """PL_UMi-LOS (dB): PL1 = 32.4 + 21 log10 d3D + 20 log10 fc up to d'_BP, then
    PL2 = 32.4 + 40 log10 d3D + 20 log10 fc - 9.5 log10(d'_BP^2 + (hBS - hUT)^2)."""
    return _two_slopes_los_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, 32.4, 21.0, 20.0, 9.5, UMA_H_E_M)


@njit(cache=True, nogil=True)
def umi_nlos_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """PL_UMi-NLOS = max(PL_UMi-LOS, 35.3 log10 d3D + 22.4 + 21.3 log10 fc - 0.3 (hUT - 1.5)) (dB)."""
    los = umi_los_db(d2d_m, h_bs_m, h_ut_m, fc_ghz)
    return _nlos_db(los, d2d_m, h_bs_m, h_ut_m, fc_ghz, 22.4, 35.3, 21.3, 0.3)


@njit(cache=True, nogil=True)
def umi_los_probability(d2d_m: float, h_ut_m: float) -> float:
    """Pr_LOS of UMi (Table 7.4.2-1): 1 up to 18 m, else 18/d + exp(-d/36)(1 - 18/d)."""
    if d2d_m <= 18.0:
        return 1.0
    return 18.0 / d2d_m + math.exp(-d2d_m / 36.0) * (1.0 - 18.0 / d2d_m)


UMI_SIGMA_LOS_DB = 4.0
UMI_SIGMA_NLOS_DB = 7.82


# ----------------------------------------------------------------------------- RMa
RMA_DEFAULT_BUILDING_HEIGHT_M = 5.0
RMA_DEFAULT_STREET_WIDTH_M = 20.0


@njit(cache=True, nogil=True)
def rma_breakpoint_m(h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """d_BP = 2 pi hBS hUT f_c / c (NOTE 5; f_c in Hz inside, actual heights, m out)."""
    return 2.0 * math.pi * h_bs_m * h_ut_m * fc_ghz * 1e9 / C_3GPP_MPS


@njit(cache=True, nogil=True)
def _rma_pl1(d3d: float, fc_ghz: float, h_m: float) -> float:
    a = min(0.03 * h_m**1.72, 10.0)
    b = min(0.044 * h_m**1.72, 14.77)
    return (
        20.0 * math.log10(40.0 * math.pi * d3d * fc_ghz / 3.0)
        + a * math.log10(d3d)
        - b
        + 0.002 * math.log10(h_m) * d3d
    )


@njit(cache=True, nogil=True)
def rma_los_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float, h_m: float) -> float:
    """PL_RMa-LOS (dB): PL1 = 20 log10(40 pi d3D fc / 3) + min(0.03 h^1.72, 10) log10 d3D
    - min(0.044 h^1.72, 14.77) + 0.002 log10(h) d3D up to d_BP, then PL1(d_BP) + 40 log10(d3D / d_BP)."""
    d3d = distance_3d_m(d2d_m, h_bs_m, h_ut_m)
    dbp = rma_breakpoint_m(h_bs_m, h_ut_m, fc_ghz)
    if d2d_m <= dbp:
        return _rma_pl1(d3d, fc_ghz, h_m)
    return _rma_pl1(dbp, fc_ghz, h_m) + 40.0 * math.log10(d3d / dbp)


@njit(cache=True, nogil=True)
def rma_nlos_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float, h_m: float, w_m: float) -> float:
    """PL_RMa-NLOS = max(PL_RMa-LOS, PL'), PL' = 161.04 - 7.1 log10 W + 7.5 log10 h
    - (24.37 - 3.7 (h/hBS)^2) log10 hBS + (43.42 - 3.1 log10 hBS)(log10 d3D - 3) + 20 log10 fc
    - (3.2 (log10(11.75 hUT))^2 - 4.97) (dB)."""
    d3d = distance_3d_m(d2d_m, h_bs_m, h_ut_m)
    lg_bs = math.log10(h_bs_m)
    nlos = (
        161.04
        - 7.1 * math.log10(w_m)
        + 7.5 * math.log10(h_m)
        - (24.37 - 3.7 * (h_m / h_bs_m) ** 2) * lg_bs
        + (43.42 - 3.1 * lg_bs) * (math.log10(d3d) - 3.0)
        + 20.0 * math.log10(fc_ghz)
        - (3.2 * math.log10(11.75 * h_ut_m) ** 2 - 4.97)
    )
    return max(rma_los_db(d2d_m, h_bs_m, h_ut_m, fc_ghz, h_m), nlos)


@njit(cache=True, nogil=True)
def rma_los_probability(d2d_m: float) -> float:
    """Pr_LOS of RMa (Table 7.4.2-1): 1 up to 10 m, else exp(-(d - 10) / 1000)."""
    if d2d_m <= 10.0:
        return 1.0
    return math.exp(-(d2d_m - 10.0) / 1000.0)


@njit(cache=True, nogil=True)
def rma_sigma_los_db(d2d_m: float, h_bs_m: float, h_ut_m: float, fc_ghz: float) -> float:
    """Shadow-fading std of RMa LoS: 4 dB below d_BP, 6 dB from it on (dB)."""
    return 4.0 if d2d_m < rma_breakpoint_m(h_bs_m, h_ut_m, fc_ghz) else 6.0


RMA_SIGMA_NLOS_DB = 8.0
