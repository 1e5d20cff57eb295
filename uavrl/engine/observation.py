"""Per-UAV observations, shared by every face (gymnasium, PettingZoo, SB3 VecEnv).

Modes:

- ``position``: exactly the paper's (and the tabular agent's) state s_n = (x_n, y_n, z_n), as the
  UAV's grid node scaled to [0, 1] over the world (ix / (nx - 1), iy / (ny - 1), iz / (L - 1)).
  A one-to-one map of the tabular state, so a network sees no more than a Q-table does. The
  coordinates are absolute, so one network shared by all UAVs can still tell them apart (their
  areas are where they are).
- ``rich``: the position and what a UAV base station can measure of its own cell, in [-1, 1]:
  offset to its area's centre over the area radius (2), its served fraction M_n / M_total_n, its
  associated fraction (UEs in range), the battery left, and the system's coverage. 9 features.
- ``local``: what a network can use to find where to go: the 9 ``rich`` features, then an
  egocentric map, then the nearest other UAVs. 9 + 2 K^2 + 3 J features, all in [-1, 1]
  (``LOCAL_K = 11``, ``NEAREST_UAVS = 3``: 260 features).

  - The map is K x K cells centred on the UAV's horizontal position, x-major (cell [i, j] is
    ``i`` steps along x, ``j`` along y, from the corner at -x, -y), spanning one serving range
    (``uav.coverage_m``) either side, so a cell is 2 coverage_m / K metres wide (218 m on
    ``paper``). Two channels, channel-major: (0) the UAV's own cluster's UEs that are not
    served now, (1) UEs that other UAVs serve now; each a count per cell over the UAV's
    M_total_n, clipped to 1. A UE beyond the map is counted on the border cell in its
    direction, so the UAV always knows which way its unserved UEs lie. Reshape
    ``obs[9 : 9 + 2 K^2]`` to ``(2, K, K)`` for a CNN. With ``clustering.method = region``
    (no clusters: a UE associates with the nearest UAV) channel 0 holds every unserved UE.
  - The nearest J other UAVs, nearest first: (dx, dy, dz) in metres over 2 coverage_m, clipped
    to [-1, 1]; zero rows when there are fewer than J others.

- ``ego``: per-UAV and the same size on every layout and for any number of UAVs (offset to its
  area, altitude, own fractions, battery, coverage, time since the world last changed, nearest
  UAVs and TBSs, a 5 x 5 egocentric map of unserved and otherwise-served UEs), all in [-1, 1]:
  71 features, see :mod:`uavrl.engine.ego`.
- ``ego_fine``: ``ego`` (first, unchanged) plus the centroids of the UAV's own, served and
  unserved UEs, a coarse map of the UEs it serves, and a fine 8 x 8 map (100 m cells on
  ``paper``) of its unserved, its served and the UEs in its range that another UAV serves:
  294 features, see :mod:`uavrl.engine.ego_fine`.

``global_state`` is the centralised critic's input (and the PettingZoo face's ``state()``): every
UAV's position (as in ``position``), served and associated fractions, then the battery left and
the system's coverage: 5 N + 2 features in [0, 1].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from uavrl.core.errors import ConfigError
from uavrl.engine import service
from uavrl.engine.ego import EGO_FEATURES, ego_observation, ego_reference
from uavrl.engine.ego_fine import EGO_FINE_FEATURES, ego_fine_observation, ego_fine_reference
from uavrl.engine.fast import FastBackend
from uavrl.engine.simulator import Simulator
from uavrl.radio import backhaul

OBSERVATION_MODES = ("position", "rich", "local", "ego", "ego_fine")
LOCAL_K = 11  # cells per side of the egocentric map
NEAREST_UAVS = 3  # other UAVs whose relative position a ``local`` observation holds
FEATURES = {
    "position": 3,
    "rich": 9,
    "local": 9 + 2 * LOCAL_K * LOCAL_K + 3 * NEAREST_UAVS,
    "ego": EGO_FEATURES,
    "ego_fine": EGO_FINE_FEATURES,
}


def check_mode(mode: str) -> str:
    """Validate an observation mode name."""
    if mode not in OBSERVATION_MODES:
        raise ConfigError("observation", mode, "one of: " + ", ".join(OBSERVATION_MODES))
    return mode


def observation_bounds(mode: str) -> tuple[float, float]:
    """(low, high) of every feature of ``mode``."""
    return (0.0, 1.0) if check_mode(mode) == "position" else (-1.0, 1.0)


def observe(sim: Simulator, mode: str) -> NDArray[np.float32]:
    """(N, F) observation of every UAV."""
    pos = sim.positions
    position = pos * sim.grid.unit_scale
    if mode == "position":
        return position.astype(np.float32)
    if mode == "local":
        return local_observation(sim)
    if mode == "ego":
        if not isinstance(sim.backend, FastBackend):  # the compiled ego reads the fast state
            return ego_reference(sim, *target_service(sim))
        return ego_observation(sim)
    if mode == "ego_fine":
        if not isinstance(sim.backend, FastBackend):
            return ego_fine_reference(sim, *target_service(sim))
        return ego_fine_observation(sim)
    check_mode(mode)
    return rich_features(sim, pos, sim.served, sim.associated, sim.battery / sim.battery_capacity)


def rich_features(
    sim: Simulator,
    pos: NDArray[np.int64],
    served: NDArray[np.int64],
    associated: NDArray[np.int64],
    battery_left: float,
) -> NDArray[np.float32]:
    """(N, 9) the ``rich`` features at nodes ``pos`` with counts M_n ``served`` and ``associated``
    and the fraction ``battery_left`` of the battery. A UAV whose cluster has no UEs
    (M_total_n = 0, e.g. after an aftershock) has served and associated fractions 0, as in the
    local map (counts over max(M_total_n, 1)), never 0 / 0."""
    g, dep = sim.grid, sim.deployment
    xy = pos[:, :2] * g.cell_m
    radius = np.maximum(dep.area_radius_m, g.cell_m)
    m_total = np.maximum(dep.m_total, 1.0)
    n = len(pos)
    feats = np.column_stack(
        [
            pos * g.unit_scale,
            (xy - dep.area_xy_m) / radius[:, None],
            served / m_total,
            associated / m_total,
            np.full(n, battery_left),
            np.full(n, sim.coverage(served)),
        ]
    )
    return np.clip(feats, -1.0, 1.0).astype(np.float32)


def target_service(sim: Simulator) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """(T,) the UAV each discovered UE associates with (-1: none in range) and whether it is
    served now: the backend's per-target SINR (:meth:`~uavrl.engine.backend.NetworkBackend.target_sinr`)
    against the threshold of its UAV's load (:mod:`uavrl.engine.service`), as the simulator
    counts M_n."""
    owner, sinr = sim.backend.target_sinr()
    load = np.bincount(owner[owner >= 0], minlength=sim.n_uavs)
    ch = sim.config.channel
    gamma = service.sinr_thresholds_np(ch.rate_threshold_bps, load, ch.bandwidth_hz)
    served = (owner >= 0) & (sinr >= gamma[np.maximum(owner, 0)])
    if ch.backhaul_model != "off":  # a UAV without backhaul serves nobody (channel.backhaul_model)
        sc = sim.scenario
        db = backhaul.uav_backhaul_db(sim.config, sc.tbs_xy_m, sc.tbs_working, sim.positions_m())
        served &= (db >= ch.backhaul_threshold_db)[np.maximum(owner, 0)]
    return owner, served


def local_map(sim: Simulator, k: int = LOCAL_K) -> NDArray[np.float32]:
    """(N, 2, K, K) every UAV's egocentric map (see the module docstring): own cluster's
    unserved UEs, UEs served by other UAVs; counts over M_total_n, clipped to 1."""
    n = sim.n_uavs
    dep = sim.deployment
    half = sim.config.uav.coverage_m
    cell = 2.0 * half / k
    owner, served = target_service(sim)
    rel = dep.targets_xy_m[None, :, :] - sim.positions_m()[:, None, :2]  # (N, T, 2) m
    idx = np.clip(np.floor((rel + half) / cell), 0, k - 1).astype(np.int64)  # border cells
    uav = np.arange(n)[:, None]
    if dep.association == "cluster":
        mine = dep.target_owner[None, :] == uav
    else:
        mine = np.ones((n, dep.n_targets), dtype=bool)
    others = served[None, :] & (owner[None, :] != uav)
    flat = (uav * 2 * k + idx[:, :, 0]) * k + idx[:, :, 1]  # (N, T) index of channel 0's cell
    counts = np.bincount(flat[mine & ~served[None, :]], minlength=2 * n * k * k)
    counts += np.bincount(flat[others] + k * k, minlength=2 * n * k * k)
    out = counts.reshape(n, 2, k, k) / np.maximum(dep.m_total, 1.0)[:, None, None, None]
    return np.minimum(out, 1.0).astype(np.float32)


def nearest_uavs(sim: Simulator, j: int = NEAREST_UAVS) -> NDArray[np.float32]:
    """(N, J, 3) offsets (dx, dy, dz) of every UAV's J nearest other UAVs, nearest first, in
    metres over twice the serving range, clipped to [-1, 1]; zero rows past the N - 1 others."""
    n = sim.n_uavs
    pos = sim.positions_m()
    rel = pos[None, :, :] - pos[:, None, :]  # rel[a, b] = b - a
    dist = np.linalg.norm(rel, axis=2)
    np.fill_diagonal(dist, np.inf)
    order = np.argsort(dist, axis=1, kind="stable")[:, : min(j, n - 1)]
    out = np.zeros((n, j, 3))
    out[:, : order.shape[1]] = np.take_along_axis(rel, order[:, :, None], axis=1)
    out /= 2.0 * sim.config.uav.coverage_m
    return np.clip(out, -1.0, 1.0).astype(np.float32)


def local_observation(sim: Simulator) -> NDArray[np.float32]:
    """(N, FEATURES["local"]) the ``local`` observation: rich features, map, nearest UAVs."""
    n = sim.n_uavs
    return np.concatenate(
        [observe(sim, "rich"), local_map(sim).reshape(n, -1), nearest_uavs(sim).reshape(n, -1)], axis=1
    )


def global_state(sim: Simulator) -> NDArray[np.float32]:
    """(5 N + 2,) the global state a centralised critic sees (see the module docstring)."""
    owner, served = target_service(sim)
    n = sim.n_uavs
    m_total = np.maximum(sim.m_total, 1.0)
    served_n = np.bincount(owner[served], minlength=n) / m_total
    associated_n = np.bincount(owner[owner >= 0], minlength=n) / m_total
    parts = [
        (sim.positions * sim.grid.unit_scale).reshape(-1),
        np.minimum(served_n, 1.0),
        np.minimum(associated_n, 1.0),
        # the battery left, clipped: a world priced in joules can overspend on the last step
        [
            min(max(sim.battery / sim.battery_capacity, 0.0), 1.0),
            sim.coverage(np.bincount(owner[served], minlength=n)),
        ],
    ]
    return np.concatenate(parts).astype(np.float32)


def state_size(n_uavs: int) -> int:
    """Length of :func:`global_state` for ``n_uavs`` UAVs."""
    return 5 * n_uavs + 2
