"""The network evaluation (the readable reference): association, interference, SINR, rate, served.

For one joint UAV position this computes, for every UE, the transmitter serving it, its signal,
its interference from every other transmitter, its SINR (eq. 15), its Shannon rate (eq. 16) with
the bandwidth shared by the serving transmitter's UEs, and whether it is served (rate >= rate_th).

Association (section III):
- a UE with cs_m = 1 stays with its nearest working TBS within d_thrbs (eq. 5-6);
- a discovered UE with cs_m = 0 is served by its cluster's UAV when within d_thruav (eq. 9-10);
  in the ``"nearest"`` ablation by the nearest UAV within d_thruav;
- every other transmitter (every UAV, every working TBS) interferes; crashed TBSs are silent.

M_n (UEs served by UAV n) counts its associated UEs at rate >= rate_th; the per-UAV reward is the
paper's r_n = 0 if M_n >= M_total_n else M_n / M_total_n - 1 (eq. 22).

This module is written for reading, not for speed; :mod:`uavrl.engine.fast` is the fast path and is
tested equal to it. :class:`ReferenceBackend` is this evaluation behind the backend interface
(:mod:`uavrl.engine.backend`): it builds and calls nothing of the fast path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from uavrl.engine import episode, service
from uavrl.engine.backend import NetworkBackend, read_only
from uavrl.radio import a2g_shadowing, backhaul, channel
from uavrl.radio import models as channel_models
from uavrl.radio.links import tbs_power_w
from uavrl.world.deployment import Deployment
from uavrl.world.grid import N_ACTIONS, AreaMasks, FlightGrid, reference_moves

if TYPE_CHECKING:
    from uavrl.world.hook import WorldChange


@dataclass(frozen=True)
class NetworkState:
    """The network at one joint UAV position. Transmitters are indexed UAVs first (0..N-1), then
    TBSs (N..N+J-1).

    Attributes:
        power_w: (N+J, M) power each transmitter delivers at each UE (W); 0 for a crashed TBS.
        serving: (M,) serving transmitter of each UE, -1 when none.
        signal_w: (M,) power of the serving transmitter (W), 0 when none.
        interference_w: (M,) power of every other transmitter (W).
        sinr: (M,) SINR (linear), 0 when not associated.
        rate_bps: (M,) Shannon rate (bit/s), 0 when not associated.
        load: (N+J,) M_b, the UEs associated with each transmitter.
        served: (M,) associated and rate >= rate_th.
        uav_served: (N,) M_n.
        uav_total: (N,) M_total_n.
        rewards: (N,) r_n.
    """

    power_w: NDArray[np.float64]
    serving: NDArray[np.int64]
    signal_w: NDArray[np.float64]
    interference_w: NDArray[np.float64]
    sinr: NDArray[np.float64]
    rate_bps: NDArray[np.float64]
    load: NDArray[np.int64]
    served: NDArray[np.bool_]
    uav_served: NDArray[np.int64]
    uav_total: NDArray[np.float64]
    rewards: NDArray[np.float64]

    @property
    def system_reward(self) -> float:
        """Eq. (24): r_sys = sum_n r_n."""
        return float(self.rewards.sum())


def uav_power_w(deployment: Deployment, uav_xyz_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, M) A2G power of every UAV at every UE (W) by ``channel.a2g_model``; 0 beyond d_thruav when
    ``channel.out_of_range_uavs`` is ``silent``."""
    cfg = deployment.scenario.config
    ch = cfg.channel
    users = deployment.scenario.users_xy_m
    uav = np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3)
    dx = users[None, :, 0] - uav[:, None, 0]
    dy = users[None, :, 1] - uav[:, None, 1]
    dz = uav[:, None, 2] - cfg.users.height_m
    model = channel_models.a2g_model(cfg)
    if ch.a2g_shadowing != "off":  # the layout's LoS states and shadowing (uavrl/radio/a2g_shadowing.py)
        loss = a2g_shadowing.path_loss_db(model.record(cfg), deployment.scenario, uav)
        record = model.record(cfg)
        tx_dbm = channel.watt_to_dbm(record.tx_power_w)
        power = channel.dbm_to_watt(channel.received_power_dbm(tx_dbm, loss, record.tx_gain, record.rx_gain))
    else:
        power = model.power_w(model.record(cfg), dx, dy, dz)
    if ch.out_of_range_uavs == "silent":  # a UAV is heard only within d_thruav
        power = np.where(np.sqrt(dx * dx + dy * dy + dz * dz) <= cfg.uav.coverage_m, power, 0.0)
    return power


def uav_distance_m(deployment: Deployment, uav_xyz_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, M) 3D UAV-UE distances (m)."""
    cfg = deployment.scenario.config
    users = deployment.scenario.users_xy_m
    uav = np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3)
    dxy = users[None, :, :] - uav[:, None, :2]
    dz = uav[:, None, 2] - cfg.users.height_m
    return np.sqrt((dxy**2).sum(-1) + dz * dz)


def associate(deployment: Deployment, uav_xyz_m: NDArray[np.float64]) -> NDArray[np.int64]:
    """(M,) serving transmitter of every UE (UAV n -> n, TBS j -> N + j, none -> -1), the UAVs at
    ``uav_xyz_m`` (N, 3; m)."""
    scenario = deployment.scenario
    cfg = scenario.config
    n = deployment.n_uavs
    serving = np.full(scenario.n_users, -1, dtype=np.int64)
    tbs = scenario.serving_tbs()
    serving[tbs >= 0] = n + tbs[tbs >= 0]
    d = uav_distance_m(deployment, uav_xyz_m)[:, deployment.target_users]  # (N, T)
    in_range = d <= cfg.uav.coverage_m
    if deployment.association == "cluster":
        owner = deployment.target_owner
        ok = in_range[owner, np.arange(deployment.n_targets)]
        serving[deployment.target_users[ok]] = owner[ok]
    else:
        d = np.where(in_range, d, np.inf)
        nearest = np.argmin(d, axis=0)
        ok = np.isfinite(d[nearest, np.arange(deployment.n_targets)])
        serving[deployment.target_users[ok]] = nearest[ok]
    return serving


def evaluate_network(
    deployment: Deployment,
    uav_xyz_m: NDArray[np.float64],
    tbs_power: NDArray[np.float64] | None = None,
    include_uavs: bool = True,
) -> NetworkState:
    """Evaluate the network with the UAVs at ``uav_xyz_m`` ((N, 3) metres).

    ``tbs_power`` may pass a precomputed :func:`tbs_power_w`; ``include_uavs=False`` evaluates the
    network as if the UAVs were off (for the rate loss they cause to TBS-served UEs).
    """
    cfg = deployment.scenario.config
    ch = cfg.channel
    n = deployment.n_uavs
    if tbs_power is None:
        tbs_power = tbs_power_w(deployment.scenario)
    if include_uavs:
        power = np.vstack([uav_power_w(deployment, uav_xyz_m), tbs_power])
        serving = associate(deployment, uav_xyz_m)
    else:
        power = np.vstack([np.zeros((n, deployment.scenario.n_users)), tbs_power])
        serving = associate(deployment, uav_xyz_m)
        serving[serving < n] = -1
    m = np.arange(deployment.scenario.n_users)
    has = serving >= 0
    signal = np.where(has, power[np.maximum(serving, 0), m], 0.0)
    others = np.ones_like(power, dtype=bool)
    others[serving[has], m[has]] = False
    interference = (power * others).sum(axis=0)
    noise_w = float(channel.dbm_to_watt(channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz)))
    sinr = np.where(has, channel.sinr_linear(signal, interference, noise_w), 0.0)
    load = np.bincount(serving[has], minlength=len(power)).astype(np.int64)
    rate = np.where(has, service.shared_rates(ch.bandwidth_hz, load[np.maximum(serving, 0)], sinr), 0.0)
    served = has & service.served_by_rate(rate, ch.rate_threshold_bps)
    if include_uavs and ch.backhaul_model != "off":  # a UAV without backhaul serves nobody
        sc = deployment.scenario
        uav = np.asarray(uav_xyz_m, dtype=float).reshape(-1, 3)
        cut = backhaul.uav_backhaul_db(cfg, sc.tbs_xy_m, sc.tbs_working, uav) < ch.backhaul_threshold_db
        served &= ~((serving >= 0) & (serving < n) & cut[np.clip(serving, 0, n - 1)])
    uav_served = np.bincount(serving[served & (serving < n)], minlength=n)[:n].astype(np.int64)
    rewards = service.paper_rewards_np(uav_served, deployment.m_total)
    return NetworkState(
        power_w=power,
        serving=serving,
        signal_w=signal,
        interference_w=interference,
        sinr=sinr,
        rate_bps=rate,
        load=load,
        served=served,
        uav_served=uav_served,
        uav_total=deployment.m_total.copy(),
        rewards=rewards,
    )


def tbs_rate_loss(deployment: Deployment, uav_xyz_m: NDArray[np.float64]) -> dict[str, float]:
    """The rate that UAV interference costs the TBS-served UEs, at one joint position ``uav_xyz_m``
    (N, 3; m).

    Returns ``mean_loss_fraction`` (mean over those UEs of 1 - rate_with / rate_without),
    ``sum_rate_loss_bps`` and ``served_lost`` (UEs pushed below rate_th by the UAVs).
    """
    tbs_power = tbs_power_w(deployment.scenario)
    with_uav = evaluate_network(deployment, uav_xyz_m, tbs_power)
    without = evaluate_network(deployment, uav_xyz_m, tbs_power, include_uavs=False)
    tbs_users = with_uav.serving >= deployment.n_uavs
    if not tbs_users.any():
        return {"mean_loss_fraction": 0.0, "sum_rate_loss_bps": 0.0, "served_lost": 0.0}
    r1, r0 = with_uav.rate_bps[tbs_users], without.rate_bps[tbs_users]
    return {
        "mean_loss_fraction": float(np.mean(1.0 - r1 / np.maximum(r0, 1e-300))),
        "sum_rate_loss_bps": float((r0 - r1).sum()),
        "served_lost": float((without.served[tbs_users] & ~with_uav.served[tbs_users]).sum()),
    }


class ReferenceBackend(NetworkBackend):
    """The readable backend: every evaluation is :func:`evaluate_network` over every UE."""

    name = "reference"

    def __init__(self, deployment: Deployment, grid: FlightGrid, masks: AreaMasks) -> None:
        self.deployment = deployment
        self.grid = grid
        self.masks = masks
        n, t = deployment.n_uavs, deployment.n_targets
        self._tbs_power = tbs_power_w(deployment.scenario)
        self._positions = np.zeros((n, 3), dtype=np.int64)
        self._moved = np.zeros(n, dtype=np.int64)
        self._served = np.zeros(n, dtype=np.int64)
        self._associated = np.zeros(n, dtype=np.int64)
        self._rewards = np.zeros(n)
        self._power = np.zeros((n, t))
        self._acc = episode.new_accumulator()
        self._uav_returns = np.zeros(n)
        self.positions = read_only(self._positions)
        self.moved = read_only(self._moved)
        self.served = read_only(self._served)
        self.associated = read_only(self._associated)
        self.rewards = read_only(self._rewards)
        self.power = read_only(self._power)
        self.accumulator = read_only(self._acc)
        self.uav_returns = read_only(self._uav_returns)

    def reset(self, positions: NDArray[np.int64], battery: float, step_cost: float = 1.0) -> float:
        episode.begin(self._acc, self._uav_returns, float(battery), float(step_cost))
        return self.place(positions)

    def place(self, positions: NDArray[np.int64]) -> float:
        self._positions[:] = positions
        self._moved[:] = 1
        return self._evaluate(count_step=False)

    def step(self, actions: NDArray[np.int64]) -> float:
        n = self.deployment.n_uavs
        if actions.shape != (n,) or not ((actions >= 0) & (actions < N_ACTIONS)).all():
            return float("nan")
        new, moved = reference_moves(self._positions, actions, self.masks, self.grid.n_levels)
        self._positions[:] = new
        self._moved[:] = moved
        return self._evaluate(count_step=True)

    def evaluate(self, positions: NDArray[np.int64]) -> NDArray[np.int64]:
        return evaluate_network(self.deployment, self.grid.position_m(positions), self._tbs_power).uav_served

    def update_world(self, change: WorldChange, masks: AreaMasks) -> None:
        # the reference caches only the TBSs' power (every evaluation starts from scratch)
        self.deployment = change.deployment
        self.masks = masks
        self._tbs_power = tbs_power_w(change.deployment.scenario)
        if change.targets_changed:
            self._power = np.zeros((change.deployment.n_uavs, change.deployment.n_targets))
            self.power = read_only(self._power)

    def tbs_rate_loss(self, positions: NDArray[np.int64] | None = None) -> dict[str, float]:
        pos = self._positions if positions is None else positions
        return tbs_rate_loss(self.deployment, self.grid.position_m(pos))

    def target_sinr(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        dep = self.deployment
        state = evaluate_network(dep, self.grid.position_m(self._positions), self._tbs_power)
        serving = state.serving[dep.target_users]
        uav = (serving >= 0) & (serving < dep.n_uavs)
        return np.where(uav, serving, -1), np.where(uav, state.sinr[dep.target_users], 0.0)

    def _evaluate(self, count_step: bool) -> float:
        dep = self.deployment
        n = dep.n_uavs
        state = evaluate_network(dep, self.grid.position_m(self._positions), self._tbs_power)
        self._served[:] = state.uav_served
        self._associated[:] = state.load[:n]
        self._rewards[:] = state.rewards
        self._power[:] = state.power_w[:n][:, dep.target_users]
        r_sys = state.system_reward
        acc, returns = self._acc, self._uav_returns
        episode.record(dep.n_targets, self._served, self._rewards, r_sys, acc, returns, count_step)
        return r_sys
