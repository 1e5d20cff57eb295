"""The TBS-to-UAV link by TR 36.777 Annex B: each UAV's backhaul to the best working TBS.

The paper's UAVs serve UEs with no backhaul in any equation, so this link enters neither the
reward nor the service rule; it is reported (``uavrl scenario --backhaul rma-av``) so that a
deployment can be checked for a UAV that could not reach the core network. Received power
P_t G_t G_r / PL with PL the LoS-probability-weighted mean of Tables B-1 and B-2 (in dB, as the
TBS-UE link of :mod:`uavrl.radio.g2g_3gpp`), SNR over the noise of ``channel.bandwidth_hz``;
ranges checked by :func:`uavrl.radio.tr36777.check_av_range`.

:func:`backhaul_outage` adds the annex's shadowing: the probability that the link from that TBS
falls below an SNR threshold when the LoS state is drawn by Table B-1 and the loss is log-normal
about Table B-2's with Table B-3's height-dependent standard deviation,
P_out = Pr_LOS Phi((thr - SNR_LOS) / sigma_LOS(hUT)) + (1 - Pr_LOS) Phi((thr - SNR_NLOS) / sigma_NLOS).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from uavrl.core.errors import ConfigError
from uavrl.radio import channel, tr36777

if TYPE_CHECKING:
    from uavrl.core.config import Config

SCENARIOS = {"uma-av": tr36777.UMA, "umi-av": tr36777.UMI, "rma-av": tr36777.RMA}


@njit(cache=True, nogil=True)
def _best(scenario, tbs_xy, working, uav, h_bs, fc, out_loss, out_tbs):  # noqa: ANN001, ANN202
    for n in range(uav.shape[0]):
        best, arg = math.inf, -1
        for j in range(tbs_xy.shape[0]):
            if not working[j]:
                continue
            d2d = math.hypot(uav[n, 0] - tbs_xy[j, 0], uav[n, 1] - tbs_xy[j, 1])
            loss = tr36777.mean_path_loss_db(scenario, d2d, h_bs, uav[n, 2], fc)
            if loss < best:
                best, arg = loss, j
        out_loss[n] = best
        out_tbs[n] = arg


@njit(cache=True, nogil=True)
def _normal_cdf(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


@njit(cache=True, nogil=True)
def _outage(scenario, tbs_xy, arg, uav, h_bs, fc, budget_db, threshold_db, out):  # noqa: ANN001, ANN202
    for n in range(uav.shape[0]):
        j = arg[n]
        if j < 0:
            out[n] = 1.0
            continue
        h = uav[n, 2]
        d2d = math.hypot(uav[n, 0] - tbs_xy[j, 0], uav[n, 1] - tbs_xy[j, 1])
        p = tr36777.los_probability(scenario, d2d, h)
        snr_los = budget_db - tr36777.path_loss_los_db(scenario, d2d, h_bs, h, fc)
        s_los = tr36777.sigma_los_db(scenario, d2d, h_bs, h, fc)
        q = p * _normal_cdf((threshold_db - snr_los) / s_los)
        if p < 1.0:
            snr_nlos = budget_db - tr36777.path_loss_nlos_db(scenario, d2d, h_bs, h, fc)
            s_nlos = tr36777.sigma_nlos_db(scenario, h)
            q += (1.0 - p) * _normal_cdf((threshold_db - snr_nlos) / s_nlos)
        out[n] = q


def _budget_db(cfg: Config) -> float:
    """P_t + G_t + G_r - noise over ``channel.bandwidth_hz`` (dB): the SNR at 0 dB path loss."""
    ch = cfg.channel
    noise_dbm = channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz)
    gains_db = 10.0 * math.log10(ch.tx_gain * ch.rx_gain)
    return float(channel.watt_to_dbm(cfg.tbs.tx_power_w)) + gains_db - float(noise_dbm)


def backhaul_outage(
    cfg: Config,
    scenario_name: str,
    tbs_xy_m: ArrayLike,
    tbs_working: ArrayLike,
    uav_xyz_m: ArrayLike,
    threshold_db: float,
) -> NDArray[np.float64]:
    """(N,) probability that each UAV's backhaul from the TBS :func:`backhaul_snr_db` picks is
    below ``threshold_db`` (dB) under the annex's LoS draw (Table B-1) and log-normal shadowing
    with Table B-3's height-dependent sigma (dB); 1 where no TBS works. Arguments as
    :func:`backhaul_snr_db`; ranges checked the same way."""
    if not math.isfinite(threshold_db):
        raise ConfigError("--backhaul-snr-db", threshold_db, "a finite SNR threshold in dB")
    _, arg = backhaul_snr_db(cfg, scenario_name, tbs_xy_m, tbs_working, uav_xyz_m)
    tbs = np.ascontiguousarray(np.asarray(tbs_xy_m, dtype=float).reshape(-1, 2))
    uav = np.ascontiguousarray(np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3))
    out = np.empty(len(uav))
    fc = cfg.channel.carrier_frequency_hz / 1e9
    s = SCENARIOS[scenario_name]
    _outage(s, tbs, arg, uav, float(cfg.tbs.height_m), fc, _budget_db(cfg), float(threshold_db), out)
    return out


def backhaul_snr_db(
    cfg: Config,
    scenario_name: str,
    tbs_xy_m: ArrayLike,
    tbs_working: ArrayLike,
    uav_xyz_m: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """(N,) SNR (dB) of each UAV's backhaul from its best working TBS, and that TBS (-1: none).

    Args:
        cfg: the config (TBS power and height, gains, carrier, bandwidth, noise).
        scenario_name: ``uma-av``, ``umi-av`` or ``rma-av``.
        tbs_xy_m: (J, 2) TBS positions (m).
        tbs_working: (J,) working TBSs.
        uav_xyz_m: (N, 3) UAV positions, z the altitude (m).
    """
    if scenario_name not in SCENARIOS:
        raise ConfigError("--backhaul", scenario_name, "one of: " + ", ".join(SCENARIOS))
    s = SCENARIOS[scenario_name]
    ch = cfg.channel
    tbs = np.ascontiguousarray(np.asarray(tbs_xy_m, dtype=float).reshape(-1, 2))
    working = np.ascontiguousarray(np.asarray(tbs_working, dtype=np.bool_).ravel())
    uav = np.ascontiguousarray(np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3))
    fc = ch.carrier_frequency_hz / 1e9
    d2d = np.hypot(uav[:, None, 0] - tbs[None, working, 0], uav[:, None, 1] - tbs[None, working, 1])
    tr36777.check_av_range(
        s, cfg.tbs.height_m, uav[:, 2], d2d, fc, extrapolate=ch.outside_validity == "extrapolate"
    )
    loss = np.empty(len(uav))
    arg = np.empty(len(uav), dtype=np.int64)
    _best(s, tbs, working, uav, float(cfg.tbs.height_m), fc, loss, arg)
    snr = _budget_db(cfg) - loss
    return np.where(arg >= 0, snr, -np.inf), arg


# ----------------------------------------------------------------------------- the step's service condition
@njit(cache=True, nogil=True)
def _link_db(scenario, tbs_xy, working, x, y, h, h_bs, fc, max_d2d, budget_db, with_interference):  # noqa: ANN001, ANN202
    """SNR (or SINR, the other candidates interfering) of the best candidate TBS at (x, y, h) (dB);
    a candidate works and is within ``max_d2d`` (m); -inf where there is none."""
    best = math.inf
    total = 0.0  # the candidates' received power, relative to P_t G_t G_r (linear)
    for j in range(tbs_xy.shape[0]):
        if not working[j]:
            continue
        d2d = math.hypot(x - tbs_xy[j, 0], y - tbs_xy[j, 1])
        if d2d > max_d2d:
            continue
        loss = tr36777.mean_path_loss_db(scenario, d2d, h_bs, h, fc)
        total += 10.0 ** (-loss / 10.0)
        if loss < best:
            best = loss
    if best == math.inf:
        return -math.inf
    snr = budget_db - best
    if not with_interference:
        return snr
    signal = 10.0 ** (-best / 10.0)
    others = total - signal  # the other candidates, in units of P_t G_t G_r
    noise = 10.0 ** (-budget_db / 10.0)  # the noise in the same units
    return 10.0 * math.log10(signal / (others + noise))


@njit(cache=True, nogil=True)
def _fill(scenario, tbs_xy, working, x0, y0, cell, z_levels, h_bs, fc, max_d2d, budget, inter, out):  # noqa: ANN001, ANN202
    for iz in range(out.shape[0]):
        for i in range(out.shape[1]):
            for j in range(out.shape[2]):
                out[iz, i, j] = _link_db(
                    scenario,
                    tbs_xy,
                    working,
                    (x0 + i) * cell,
                    (y0 + j) * cell,
                    z_levels[iz],
                    h_bs,
                    fc,
                    max_d2d,
                    budget,
                    inter,
                )


def _condition(cfg: Config) -> tuple[int, float, float, bool]:
    """(scenario, carrier GHz, largest 2D distance m, with interference) of ``channel.backhaul_model``."""
    ch = cfg.channel
    s = SCENARIOS[ch.backhaul_model.replace("_", "-")]
    ex = ch.outside_validity == "extrapolate"
    max_d2d = math.inf if ex else tr36777.MAX_D2D_M[s]
    return s, ch.carrier_frequency_hz / 1e9, max_d2d, ch.backhaul_interference == "tbs"


def check_condition(cfg: Config, altitudes_m: ArrayLike) -> None:
    """The annex's ranges for the service condition (UAV heights, TBS height, carrier; a TBS
    beyond Table B-2's 2D range is no candidate, so distances are not refused): one line outside."""
    s, fc, _, _ = _condition(cfg)
    tr36777.check_av_range(
        s, cfg.tbs.height_m, altitudes_m, [0.0], fc, extrapolate=cfg.channel.outside_validity == "extrapolate"
    )


def node_backhaul_db(
    cfg: Config,
    tbs_xy_m: ArrayLike,
    tbs_working: ArrayLike,
    origin: tuple[int, int],
    shape: tuple[int, int],
    z_levels_m: ArrayLike,
) -> NDArray[np.float64]:
    """(L, NX, NY) backhaul SNR (SINR with ``channel.backhaul_interference: tbs``) in dB of a UAV on
    grid node (origin + (i, j), level iz) from its best candidate TBS by ``channel.backhaul_model``
    (TR 36.777 Tables B-1, B-2: the LoS-weighted mean loss); -inf where no TBS is a candidate."""
    s, fc, max_d2d, inter = _condition(cfg)
    levels = np.ascontiguousarray(np.asarray(z_levels_m, dtype=float))
    check_condition(cfg, levels)
    out = np.empty((len(levels), int(shape[0]), int(shape[1])))
    tbs = np.ascontiguousarray(np.asarray(tbs_xy_m, dtype=float).reshape(-1, 2))
    working = np.ascontiguousarray(np.asarray(tbs_working, dtype=np.bool_).ravel())
    cell = float(cfg.uav.grid_cell_m)
    _fill(
        s,
        tbs,
        working,
        int(origin[0]),
        int(origin[1]),
        cell,
        levels,
        float(cfg.tbs.height_m),
        fc,
        max_d2d,
        _budget_db(cfg),
        inter,
        out,
    )
    return out


def uav_backhaul_db(
    cfg: Config, tbs_xy_m: ArrayLike, tbs_working: ArrayLike, uav_xyz_m: ArrayLike
) -> NDArray[np.float64]:
    """(N,) backhaul SNR (or SINR) in dB of UAVs at ``uav_xyz_m`` (m), as :func:`node_backhaul_db`
    (the readable reference's: one call per UAV)."""
    s, fc, max_d2d, inter = _condition(cfg)
    uav = np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3)
    check_condition(cfg, uav[:, 2])
    tbs = np.ascontiguousarray(np.asarray(tbs_xy_m, dtype=float).reshape(-1, 2))
    working = np.ascontiguousarray(np.asarray(tbs_working, dtype=np.bool_).ravel())
    budget = _budget_db(cfg)
    h_bs = float(cfg.tbs.height_m)
    return np.array(
        [
            _link_db(s, tbs, working, float(x), float(y), float(h), h_bs, fc, max_d2d, budget, inter)
            for x, y, h in uav
        ]
    )


# ----------------------------------------------------------------------------- the best link after shadowing
def best_link_outage(
    cfg: Config,
    scenario_name: str,
    tbs_xy_m: ArrayLike,
    tbs_working: ArrayLike,
    uav_xyz_m: ArrayLike,
    threshold_db: float,
) -> NDArray[np.float64]:
    """(N,) probability that every working TBS's link to the UAV is below ``threshold_db`` (dB)
    after the annex's LoS draw and shadowing, i.e. that even the best link after shadowing fails:
    prod_j P_out,j, the links' shadowing independent (no inter-site correlation), each P_out,j as
    :func:`backhaul_outage` computes it for one TBS; 1 where no TBS works."""
    if not math.isfinite(threshold_db):
        raise ConfigError("--backhaul-snr-db", threshold_db, "a finite SNR threshold in dB")
    backhaul_snr_db(cfg, scenario_name, tbs_xy_m, tbs_working, uav_xyz_m)  # the ranges, as the report's
    tbs = np.ascontiguousarray(np.asarray(tbs_xy_m, dtype=float).reshape(-1, 2))
    working = np.asarray(tbs_working, dtype=np.bool_).ravel()
    uav = np.ascontiguousarray(np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3))
    fc = cfg.channel.carrier_frequency_hz / 1e9
    s = SCENARIOS[scenario_name]
    out = np.ones(len(uav))
    one = np.empty(len(uav))
    for j in np.flatnonzero(working):
        arg = np.full(len(uav), j, dtype=np.int64)
        _outage(s, tbs, arg, uav, float(cfg.tbs.height_m), fc, _budget_db(cfg), float(threshold_db), one)
        out *= one
    return out
