"""The ``ego_fine`` observation: ``ego`` plus what a UAV needs to place itself within about 100 m.

The ``ego`` map's cells are 2 ``uav.coverage_m`` / 5 wide (480 m on ``paper``), while the
planner's placements lie a median 332 m from their area's centre: a policy on ``ego`` alone cannot
see the placement it should learn, nor which UEs it serves itself. ``ego_fine`` keeps the 71
``ego`` features (:mod:`uavrl.engine.ego`, unchanged, first) and adds, all in [-1, 1]
(``EGO_FINE_FEATURES`` = 294 in all):

- 71-76: three centroids, (dx, dy) from the UAV in metres over ``uav.coverage_m``, clipped; (0, 0)
  where the set is empty: (71-72) its own cluster's UEs (with ``clustering.method = region``: the
  UEs associated with it now), (73-74) the UEs it serves now, (75-76) its own cluster's UEs not
  served now (region: every unserved UE, as ``ego``'s map channel 0);
- 77-101: the coarse ``EGO_K`` x ``EGO_K`` map of ``ego`` (same cells, same border rule) of the UEs
  it serves now, count per cell over max(M_total_n, 1), clipped to 1;
- 102-293: a fine ``EGO_FINE_K`` x ``EGO_FINE_K`` map (x-major, channel-major) centred on the UAV,
  spanning ``uav.coverage_m`` / 3 either side (8 cells of 100 m on ``paper``); three channels:
  (0) its own cluster's UEs not served now (region: every unserved UE), (1) the UEs it serves now,
  (2) UEs another UAV serves now that are in its own range (3D distance <= ``uav.coverage_m``),
  the UEs it could take over; counts per cell over max(M_total_n, 1), clipped to 1. A UE beyond
  the fine window is not counted there (the coarse map and the centroids say where it lies).

Computed by one compiled kernel per deployment from the same per-target service as ``ego``
(:func:`uavrl.engine.ego.served_targets_at`, evaluated once for both parts);
:func:`uavrl.engine.ego_batches.ego_batch` runs it over a batch; :func:`ego_fine_reference` is its
numpy twin for the reference backend.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine.ego import (
    EGO_FEATURES,
    EGO_K,
    ego_reference,
    ego_rows,
    observe_with,
    served_targets_at,
)

EGO_FINE_K = 8  # cells per side of the fine map
EGO_FINE_SPAN = 1.0 / 3.0  # the fine map spans this fraction of uav.coverage_m either side
EGO_FINE_CENTROIDS = EGO_FEATURES  # first of the 6 centroid features
EGO_FINE_SERVED = EGO_FEATURES + 6  # first cell of the coarse map of the UAV's own served UEs
EGO_FINE_MAP = EGO_FINE_SERVED + EGO_K * EGO_K  # first cell of the fine map
EGO_FINE_FEATURES = EGO_FINE_MAP + 3 * EGO_FINE_K * EGO_FINE_K


@numba.njit(cache=True, nogil=True)
def ego_fine_rows(model, pos, static, out, owner, served):
    """Write the features past ``ego``'s (``out[a, EGO_FEATURES:]``) of every UAV a from each
    target's serving UAV ``owner`` (-1: none) and ``served`` flag; ``static`` :func:`ego_static`."""
    n = pos.shape[0]
    n_t = model.targets_xy.shape[0]
    p = model.params
    cell = p.cell_m
    half = static[0]
    cluster = static[5] != 0.0
    k_map = EGO_K
    map_cell = 2.0 * half / k_map
    k_fine = EGO_FINE_K
    fine_half = half * EGO_FINE_SPAN
    fine_cell = 2.0 * fine_half / k_fine
    sums = np.zeros((3, 3))  # per set: count, sum dx, sum dy
    for a in range(n):
        row = out[a]
        row[EGO_FEATURES:] = 0.0
        x = pos[a, 0] * cell
        y = pos[a, 1] * cell
        dz = model.z_levels_m[pos[a, 2]] - p.ue_height_m
        m_tot = max(model.m_total[a], 1.0)
        sums[:, :] = 0.0
        for t in range(n_t):
            dx = model.targets_xy[t, 0] - x
            dy = model.targets_xy[t, 1] - y
            own = (model.target_owner[t] == a) if cluster else (owner[t] == a)
            unserved_mine = (not served[t]) and ((model.target_owner[t] == a) if cluster else True)
            mine_served = served[t] and owner[t] == a
            if own:
                sums[0, 0] += 1.0
                sums[0, 1] += dx
                sums[0, 2] += dy
            if mine_served:
                sums[1, 0] += 1.0
                sums[1, 1] += dx
                sums[1, 2] += dy
                i = min(max(int(np.floor((dx + half) / map_cell)), 0), k_map - 1)
                j = min(max(int(np.floor((dy + half) / map_cell)), 0), k_map - 1)
                row[EGO_FINE_SERVED + i * k_map + j] += 1.0
            if unserved_mine:
                sums[2, 0] += 1.0
                sums[2, 1] += dx
                sums[2, 2] += dy
            ch = -1
            if unserved_mine:
                ch = 0
            elif mine_served:
                ch = 1
            elif served[t] and dx * dx + dy * dy + dz * dz <= p.coverage2_m2:
                ch = 2
            if ch < 0:
                continue
            fi = np.floor((dx + fine_half) / fine_cell)
            fj = np.floor((dy + fine_half) / fine_cell)
            if fi < 0 or fj < 0 or fi >= k_fine or fj >= k_fine:
                continue
            row[EGO_FINE_MAP + (ch * k_fine + int(fi)) * k_fine + int(fj)] += 1.0
        for s in range(3):
            if sums[s, 0] > 0:
                row[EGO_FINE_CENTROIDS + 2 * s] = min(1.0, max(-1.0, sums[s, 1] / sums[s, 0] / half))
                row[EGO_FINE_CENTROIDS + 2 * s + 1] = min(1.0, max(-1.0, sums[s, 2] / sums[s, 0] / half))
        for c in range(EGO_FINE_SERVED, EGO_FINE_FEATURES):
            row[c] = min(row[c] / m_tot, 1.0)


@numba.njit(cache=True, nogil=True)
def ego_fine_kernel(model, pos, acc, areas, static, out):
    """Write the (N, EGO_FINE_FEATURES) ``ego_fine`` observation of one deployment into ``out[:N]``
    (the arguments as :func:`uavrl.engine.ego.ego_kernel`'s)."""
    n_t = model.targets_xy.shape[0]
    owner = np.empty(n_t, dtype=np.int64)
    served = np.empty(n_t, dtype=np.bool_)
    served_targets_at(model, pos, owner, served)
    ego_rows(model, pos, acc, areas, static, out, owner, served)
    ego_fine_rows(model, pos, static, out, owner, served)


def ego_fine_observation(sim: Any) -> NDArray[np.float32]:
    """(N, EGO_FINE_FEATURES) the ``ego_fine`` observation of ``sim`` now (the fast backend's)."""
    return observe_with(sim, ego_fine_kernel, EGO_FINE_FEATURES)


def ego_fine_reference(sim: Any, owner: NDArray[np.int64], served: NDArray[np.bool_]) -> NDArray[np.float32]:
    """The ``ego_fine`` observation in numpy from each target's serving UAV ``owner`` (-1: none)
    and whether it is ``served`` (:func:`uavrl.engine.observation.target_service`)."""
    n, dep, cfg = sim.n_uavs, sim.deployment, sim.config
    half = cfg.uav.coverage_m
    xyz = sim.positions_m()
    m_tot = np.maximum(dep.m_total, 1.0)
    uav = np.arange(n)[:, None]
    rel = dep.targets_xy_m[None, :, :] - xyz[:, None, :2]  # (N, T, 2) m
    if dep.association == "cluster":
        own = dep.target_owner[None, :] == uav
        unserved_mine = own & ~served[None, :]
    else:
        own = owner[None, :] == uav
        unserved_mine = np.broadcast_to(~served[None, :], own.shape)
    mine_served = served[None, :] & (owner[None, :] == uav)
    dz = xyz[:, 2] - cfg.users.height_m
    in_range = (rel**2).sum(axis=2) + dz[:, None] ** 2 <= half**2
    taken = served[None, :] & (owner[None, :] != uav) & in_range & ~unserved_mine
    centroids = np.zeros((n, 6))
    for s, group in enumerate((own, mine_served, unserved_mine)):
        count = group.sum(axis=1)
        total = (rel * group[:, :, None]).sum(axis=1)
        has = count > 0
        centroids[has, 2 * s : 2 * s + 2] = total[has] / count[has, None] / half
    k = EGO_K
    idx = np.clip(np.floor((rel + half) / (2.0 * half / k)), 0, k - 1).astype(np.int64)
    flat = (uav * k + idx[:, :, 0]) * k + idx[:, :, 1]
    coarse = np.bincount(flat[mine_served], minlength=n * k * k).reshape(n, k * k)
    kf = EGO_FINE_K
    fine_half = half * EGO_FINE_SPAN
    fidx = np.floor((rel + fine_half) / (2.0 * fine_half / kf)).astype(np.int64)
    inside = ((fidx >= 0) & (fidx < kf)).all(axis=2)
    fine = np.zeros((n, 3 * kf * kf))
    for ch, group in enumerate((unserved_mine, mine_served & ~unserved_mine, taken)):
        pick = group & inside
        ff = (uav * 3 * kf + ch * kf + fidx[:, :, 0]) * kf + fidx[:, :, 1]
        fine += np.bincount(ff[pick], minlength=n * 3 * kf * kf).reshape(n, 3 * kf * kf)
    counts = np.minimum(np.concatenate([coarse, fine], axis=1) / m_tot[:, None], 1.0)
    extra = np.concatenate([np.clip(centroids, -1.0, 1.0), counts], axis=1)
    return np.concatenate([ego_reference(sim, owner, served), extra.astype(np.float32)], axis=1)
