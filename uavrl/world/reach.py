"""How far a UAV reaches under a config's channel: the geometric limit d_thruav and the rate limit.

A UE is served by a UAV when it is within d_thruav (3D) and its Shannon rate reaches rate_th.
Without interference, a UE alone on its UAV gets ``B log2(1 + SNR)``; with M_b UEs sharing the UAV,
``B / M_b log2(1 + SNR)`` (eq. 16). The horizontal reach at altitude h is therefore the smaller of

- the geometric reach ``sqrt(d_thruav^2 - (h - h_m)^2)`` and
- the largest horizontal distance at which the rate still reaches rate_th (no interference).

Interference from the other UAVs and the TBSs only shortens the rate limit; the table is the best
case, and says which of the two limits binds under a preset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavrl.core.config import Config
from uavrl.radio import channel
from uavrl.radio import models as channel_models


@dataclass(frozen=True)
class Reach:
    """The reach of one UAV at one altitude (m, dB, bit/s).

    Attributes:
        altitude_m: flight altitude.
        geometric_m: sqrt(d_thruav^2 - (h - h_m)^2), horizontal.
        edge_path_loss_db: mean A2G path loss (eq. 13) at the geometric edge.
        edge_snr_db: SNR at the geometric edge, no interference.
        edge_rate_bps: rate of a lone UE at the geometric edge.
        rate_limited_m: largest horizontal distance where ``users_sharing`` UEs still get rate_th
            (``inf`` when that is beyond 50 d_thruav: the rate never binds).
        users_sharing: M_b used for ``rate_limited_m``.
    """

    altitude_m: float
    geometric_m: float
    edge_path_loss_db: float
    edge_snr_db: float
    edge_rate_bps: float
    rate_limited_m: float
    users_sharing: int

    @property
    def reach_m(self) -> float:
        """The binding reach (m): the smaller of the geometric and the rate limit."""
        return min(self.geometric_m, self.rate_limited_m)


def _snr(cfg: Config, horizontal_m: np.ndarray, dz_m: float) -> np.ndarray:
    ch = cfg.channel
    model = channel_models.a2g_model(cfg)
    p = model.power_w(model.record(cfg), horizontal_m, np.zeros_like(horizontal_m), dz_m)
    noise_w = channel.dbm_to_watt(channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz))
    return p / noise_w


def uav_reach(cfg: Config, altitude_m: float, users_sharing: int = 1, resolution_m: float = 1.0) -> Reach:
    """The reach (m) of a UAV at ``altitude_m`` (m) under ``cfg`` (rate limit found on a grid of
    ``resolution_m``, m)."""
    ch = cfg.channel
    dz = altitude_m - cfg.users.height_m
    geometric = float(np.sqrt(max(cfg.uav.coverage_m**2 - dz**2, 0.0)))
    edge = np.array([geometric])
    model = channel_models.a2g_model(cfg)
    loss = model.path_loss_db(model.record(cfg), edge, 0.0, dz)
    snr_edge = _snr(cfg, edge, dz)
    rate_edge = channel.shannon_rate_bps(ch.bandwidth_hz, 1, snr_edge)
    # the rate limit, searched out to well past the geometric edge
    far = np.arange(0.0, max(geometric, cfg.uav.coverage_m) * 50.0 + resolution_m, resolution_m)
    rate = channel.shannon_rate_bps(ch.bandwidth_hz, users_sharing, _snr(cfg, far, dz))
    ok = np.flatnonzero(rate >= ch.rate_threshold_bps)
    if len(ok) and ok[-1] == len(far) - 1:
        limited = float("inf")  # rate_th is met farther than anything a UAV could reach
    else:
        limited = float(far[ok[-1]]) if len(ok) else 0.0
    return Reach(
        altitude_m=float(altitude_m),
        geometric_m=geometric,
        edge_path_loss_db=float(loss[0]),
        edge_snr_db=float(channel.linear_to_db(snr_edge)[0]),
        edge_rate_bps=float(rate_edge[0]),
        rate_limited_m=limited,
        users_sharing=int(users_sharing),
    )


def channel_lines(cfg: Config) -> list[str]:
    """The channel parameters of ``cfg`` in one line each (units in the text)."""
    ch = cfg.channel
    noise_dbm = channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz)
    model = channel_models.a2g_model(cfg)
    return [
        f"A2G channel {model.name}: {model.describe(model.record(cfg))}",
        f"radio: f_c = {ch.carrier_frequency_hz / 1e9:g} GHz, B = {ch.bandwidth_hz / 1e3:g} kHz, N_0 = "
        f"{ch.noise_psd_dbm_per_hz:g} dBm/Hz (noise {noise_dbm:.1f} dBm), UAV P_t = "
        f"{cfg.uav.tx_power_w:g} W, rate_th = {ch.rate_threshold_bps:g} bit/s, "
        f"G2G model {ch.g2g_model}",
    ]
