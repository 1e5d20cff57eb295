"""The TBS-to-UE link by TR 38.901 (UMa, UMi-Street Canyon, RMa), as G2G models of the registry
(``channel.g2g_model: tr38901_uma | tr38901_umi | tr38901_rma``).

A TBS at ``tbs.height_m`` and a UE at ``users.height_m``: the received power is
P_t G_t G_r / PL with PL the LoS-probability-weighted mean path loss in dB (the averaging of
Al-Hourani's eq. 13, so that the paper's deterministic service rule is kept) plus, where
``channel.shadowing`` is on, the layout's shadow fading (:mod:`uavrl.radio.shadowing`).
The 2D distance is floored at 10 m, where the standard's tables begin (a UE at a mast's foot
gets the 10 m value, as every distance is floored at ``channel.min_distance_m``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from uavrl.core.errors import ConfigError
from uavrl.radio import channel, shadowing, tr38901
from uavrl.radio.validity import require

if TYPE_CHECKING:
    from uavrl.core.config import Config
    from uavrl.world.scenario import Scenario

UMA, UMI, RMA = 0, 1, 2
SCENARIO_NAMES = {UMA: "UMa", UMI: "UMi-Street Canyon", RMA: "RMa"}
MIN_D2D_M = 10.0
"""The tables' smallest 2D distance (m); shorter ones are floored here."""
MAX_D2D_M = 5000.0
"""Largest 2D distance of the NLoS formulas (m), which the LoS-weighted mean always needs."""


class TR38901Record(NamedTuple):
    """Parameters of a TR 38.901 TBS-UE link."""

    tx_power_w: float  # P_t of a TBS (W)
    tx_gain: float  # G_t (linear)
    rx_gain: float  # G_r (linear)
    h_bs_m: float  # TBS antenna height (m)
    h_ut_m: float  # UE antenna height (m)
    fc_ghz: float  # carrier (GHz)
    scenario: int  # UMA, UMI or RMA
    building_height_m: float  # RMa's h (m)
    street_width_m: float  # RMa's W (m)
    extrapolate: bool  # channel.outside_validity == extrapolate


@njit(cache=True, nogil=True)
def los_probability(scenario: int, d2d_m: float, h_ut_m: float) -> float:
    """Pr_LOS of Table 7.4.2-1 for the scenario at 2D distance ``d2d_m`` (m) and UE height ``h_ut_m`` (m)."""
    if scenario == UMA:
        return tr38901.uma_los_probability(d2d_m, h_ut_m)
    if scenario == UMI:
        return tr38901.umi_los_probability(d2d_m, h_ut_m)
    return tr38901.rma_los_probability(d2d_m)


@njit(cache=True, nogil=True)
def path_loss_db(
    scenario: int, los: bool, d2d_m: float, r_h_bs: float, r_h_ut: float, fc: float, h: float, w: float
) -> float:
    """PL_LOS or PL_NLOS of Table 7.4.1-1 for the scenario (dB)."""
    if scenario == UMA:
        return (
            tr38901.uma_los_db(d2d_m, r_h_bs, r_h_ut, fc)
            if los
            else tr38901.uma_nlos_db(d2d_m, r_h_bs, r_h_ut, fc)
        )
    if scenario == UMI:
        return (
            tr38901.umi_los_db(d2d_m, r_h_bs, r_h_ut, fc)
            if los
            else tr38901.umi_nlos_db(d2d_m, r_h_bs, r_h_ut, fc)
        )
    return (
        tr38901.rma_los_db(d2d_m, r_h_bs, r_h_ut, fc, h)
        if los
        else tr38901.rma_nlos_db(d2d_m, r_h_bs, r_h_ut, fc, h, w)
    )


@njit(cache=True, nogil=True)
def mean_path_loss_db(
    scenario: int, d2d_m: float, h_bs: float, h_ut: float, fc: float, h: float, w: float
) -> float:
    """Pr_LOS PL_LOS + (1 - Pr_LOS) PL_NLOS (dB); for UMa above 13 m, also averaged over NOTE 1's
    h_E (:func:`uavrl.radio.tr38901.uma_mean_over_h_e_db`)."""
    if scenario == UMA and h_ut > tr38901.UMA_H_E_EXACT_MAX_UT_M:
        return tr38901.uma_mean_over_h_e_db(d2d_m, h_bs, h_ut, fc)
    p = los_probability(scenario, d2d_m, h_ut)
    los = path_loss_db(scenario, True, d2d_m, h_bs, h_ut, fc, h, w)
    if p >= 1.0:
        return los
    return p * los + (1.0 - p) * path_loss_db(scenario, False, d2d_m, h_bs, h_ut, fc, h, w)


@njit(cache=True, nogil=True)
def _mean_path_loss_array(scenario, d2d, h_bs, h_ut, fc, h, w, out):  # noqa: ANN001, ANN202
    for i in range(d2d.size):
        out[i] = mean_path_loss_db(scenario, max(d2d[i], MIN_D2D_M), h_bs, h_ut, fc, h, w)


def d2d_m(record: TR38901Record, distance_m: ArrayLike) -> NDArray[np.float64]:
    """The 2D TBS-UE distance from the 3D one (m), not floored."""
    d = np.asarray(distance_m, dtype=float)
    dh = record.h_bs_m - record.h_ut_m
    return np.sqrt(np.maximum(d * d - dh * dh, 0.0))


def check_ranges(record: TR38901Record, d2d: ArrayLike, name: str) -> None:
    """The ranges of Table 7.4.1-1 (heights, carrier, 2D distance); one-line ConfigError outside."""
    s = record.scenario
    src = f"TR 38.901 Table 7.4.1-1, {SCENARIO_NAMES[s]}"
    ex = record.extrapolate
    fc_hi = 30.0 if s == RMA else 100.0
    require(f"channel.carrier_frequency_hz (GHz) for {name}", record.fc_ghz, 0.5, fc_hi, src, extrapolate=ex)
    if s == RMA:
        require(f"tbs.height_m for {name}", record.h_bs_m, 10.0, 150.0, src, extrapolate=ex)
        require(f"users.height_m for {name}", record.h_ut_m, 1.0, 10.0, src, extrapolate=ex)
        require(
            f"channel.rma_building_height_m for {name}",
            record.building_height_m,
            5.0,
            50.0,
            src,
            extrapolate=ex,
        )
        require(
            f"channel.rma_street_width_m for {name}", record.street_width_m, 5.0, 50.0, src, extrapolate=ex
        )
    else:
        h_bs = 25.0 if s == UMA else 10.0
        require(f"tbs.height_m for {name}", record.h_bs_m, h_bs, h_bs, src, extrapolate=ex)
        # UMa above 13 m: NOTE 1's h_E (averaged in the mean, drawn per link in a layout's draw)
        require(f"users.height_m for {name}", record.h_ut_m, 1.5, 22.5, src, extrapolate=ex)
    require(f"TBS-UE 2D distance (m) of {name}", d2d, -np.inf, MAX_D2D_M, src, extrapolate=ex)


def mean_path_loss_array_db(record: TR38901Record, d2d: ArrayLike) -> NDArray[np.float64]:
    """The LoS-weighted mean path loss (dB) at 2D distances ``d2d`` (m, any shape; floored at 10 m)."""
    arr = np.ascontiguousarray(np.asarray(d2d, dtype=float))
    out = np.empty(arr.size)
    r = record
    _mean_path_loss_array(
        r.scenario, arr.ravel(), r.h_bs_m, r.h_ut_m, r.fc_ghz, r.building_height_m, r.street_width_m, out
    )
    return out.reshape(arr.shape)


def received_power_dbm(
    record: TR38901Record, distance_m: ArrayLike, name: str = "tr38901"
) -> NDArray[np.float64]:
    """P_t + G_t + G_r - PL (dBm) at 3D TBS-UE distances ``distance_m`` (m), ranges checked."""
    d2d = d2d_m(record, distance_m)
    check_ranges(record, d2d, name)
    gains_db = 10.0 * math.log10(record.tx_gain * record.rx_gain)
    return channel.watt_to_dbm(record.tx_power_w) + gains_db - mean_path_loss_array_db(record, d2d)


def record_from_config(cfg: Config, scenario: int) -> TR38901Record:
    """The record of ``scenario`` for a config."""
    ch = cfg.channel
    return TR38901Record(
        tx_power_w=float(cfg.tbs.tx_power_w),
        tx_gain=float(ch.tx_gain),
        rx_gain=float(ch.rx_gain),
        h_bs_m=float(cfg.tbs.height_m),
        h_ut_m=float(cfg.users.height_m),
        fc_ghz=float(ch.carrier_frequency_hz) / 1e9,
        scenario=scenario,
        building_height_m=float(ch.rma_building_height_m),
        street_width_m=float(ch.rma_street_width_m),
        extrapolate=ch.outside_validity == "extrapolate",
    )


# ----------------------------------------------------------------------------- drawn per layout
_SCENARIO_KEYS = {UMA: "uma", UMI: "umi", RMA: "rma"}


@njit(cache=True, nogil=True)
def _drawn_array(scenario, d2d, u, z_los, z_nlos, h_bs, h_ut, fc, h, w, h_e, out):  # noqa: ANN001, ANN202
    for i in range(d2d.size):
        d = max(d2d[i], MIN_D2D_M)
        if scenario == UMA and h_e[i] != tr38901.UMA_H_E_M:  # NOTE 1's draw (UEs above 13 m)
            if u[i] < los_probability(scenario, d, h_ut):
                pl = tr38901.uma_los_he_db(d, h_bs, h_ut, fc, h_e[i])
                out[i] = pl + tr38901.UMA_SIGMA_LOS_DB * z_los[i]
            else:
                pl = tr38901.uma_nlos_he_db(d, h_bs, h_ut, fc, h_e[i])
                out[i] = pl + tr38901.UMA_SIGMA_NLOS_DB * z_nlos[i]
            continue
        if u[i] < los_probability(scenario, d, h_ut):
            if scenario == RMA:
                sigma = tr38901.rma_sigma_los_db(d, h_bs, h_ut, fc)
            else:
                sigma = tr38901.UMA_SIGMA_LOS_DB if scenario == UMA else tr38901.UMI_SIGMA_LOS_DB
            out[i] = path_loss_db(scenario, True, d, h_bs, h_ut, fc, h, w) + sigma * z_los[i]
        else:
            if scenario == UMA:
                sigma = tr38901.UMA_SIGMA_NLOS_DB
            elif scenario == UMI:
                sigma = tr38901.UMI_SIGMA_NLOS_DB
            else:
                sigma = tr38901.RMA_SIGMA_NLOS_DB
            out[i] = path_loss_db(scenario, False, d, h_bs, h_ut, fc, h, w) + sigma * z_nlos[i]


def layout_path_loss_db(
    record: TR38901Record, scenario: Scenario, name: str = "tr38901"
) -> NDArray[np.float64]:
    """(J, M) path loss of every TBS-UE link with the layout's LoS states and shadowing (dB).

    A link is LoS where Phi(z_state) < Pr_LOS(d2D) (TR 38.901 7.6.3.3: a spatially consistent
    uniform number against the LoS probability), its loss is PL of that state plus sigma_SF of
    that state times the layout's shadowing field at the UE; one set of fields per TBS
    (:mod:`uavrl.radio.shadowing`), drawn from the layout's seed.
    """
    d2d = d2d_m(record, scenario.tbs_distance_m())
    check_ranges(record, d2d, name)
    key = _SCENARIO_KEYS[record.scenario]
    n_tbs = scenario.n_tbs
    state = shadowing.world_fields(scenario, 1, n_tbs, shadowing.LOS_STATE_CORRELATION_M[key])
    sf_los = shadowing.world_fields(scenario, 2, n_tbs, shadowing.SF_CORRELATION_M[key][0])
    sf_nlos = shadowing.world_fields(scenario, 3, n_tbs, shadowing.SF_CORRELATION_M[key][1])
    users = scenario.users_xy_m
    out = np.empty_like(d2d)
    r = record
    h_e = layout_h_e_m(record, scenario, d2d)
    for j in range(n_tbs):
        u = shadowing.standard_normal_cdf(state.at(j, users))
        _drawn_array(
            r.scenario,
            np.ascontiguousarray(d2d[j]),
            u,
            sf_los.at(j, users),
            sf_nlos.at(j, users),
            r.h_bs_m,
            r.h_ut_m,
            r.fc_ghz,
            r.building_height_m,
            r.street_width_m,
            np.ascontiguousarray(h_e[j]),
            out[j],
        )
    return out


H_E_STREAM = 4
"""The tag of the layout's h_E draw (after the LoS state and the two shadowing fields)."""


def layout_h_e_m(record: TR38901Record, scenario: Scenario, d2d: NDArray[np.float64]) -> NDArray[np.float64]:
    """(J, M) UMa's effective environment height h_E of every TBS-UE link (m), drawn per link from
    the layout's seed by TR 38.901 Table 7.4.1-1 NOTE 1: 1 m with probability 1 / (1 + C(d2D, hUT)),
    else uniformly one of {12, 15, ..., hUT - 1.5}. 1 m everywhere outside UMa or at hUT <= 13 m
    (where C = 0), with no draw (so the older layouts' numbers are unchanged)."""
    h_ut = record.h_ut_m
    k = tr38901.uma_h_e_choices(h_ut)
    if record.scenario != UMA or h_ut <= tr38901.UMA_H_E_EXACT_MAX_UT_M or k == 0:
        return np.ones_like(d2d)
    rng = np.random.default_rng([shadowing.layout_seed(scenario), shadowing.SHADOWING_STREAM, H_E_STREAM])
    u = rng.random(d2d.shape)
    pick = rng.integers(0, k, d2d.shape)
    c = np.vectorize(tr38901.uma_environment_c)(np.maximum(d2d, MIN_D2D_M), h_ut)
    return np.where(u < 1.0 / (1.0 + c), tr38901.UMA_H_E_M, 12.0 + 3.0 * pick)


def layout_received_power_dbm(record: object, scenario: Scenario, name: str) -> NDArray[np.float64]:
    """(J, M) received power (dBm) with the layout's LoS states and shadowing
    (``channel.g2g_fading: drawn``); ConfigError for a G2G model other than TR 38.901's."""
    if not isinstance(record, TR38901Record):
        raise ConfigError(
            "channel.g2g_fading",
            "drawn",
            f"mean for channel.g2g_model {name} (drawn needs a tr38901_* model)",
        )
    gains_db = 10.0 * math.log10(record.tx_gain * record.rx_gain)
    return channel.watt_to_dbm(record.tx_power_w) + gains_db - layout_path_loss_db(record, scenario, name)
