"""The ``ego`` observation: what one UAV can sense around itself, the same size on every layout.

A policy shared by the UAVs and trained on one layout can act on any other (another number of
UAVs, another area size) only if its input does not grow with either. Every feature here is
relative to the UAV (its own area, the UEs and UAVs around it), in [-1, 1], ``EGO_FEATURES`` in
all (``EGO_K = 5``: 71):

- 0-1: offset of the UAV to its area's centre over the area radius (as ``rich``), clipped;
- 2: altitude level, 2 iz / (L - 1) - 1 (0 with one level);
- 3-4: served and associated fractions M_n / M_total_n, loads / M_total_n (clipped to 1);
- 5: battery left over the full battery; 6: the system's coverage;
- 7: steps since the world last changed (the episode's start in a static world) over
  ``uav.battery_steps``, clipped to 1;
- 8-16: the ``EGO_NEIGHBOURS = 3`` nearest other UAVs, nearest first: (dx, dy, dz) in metres
  over 2 ``uav.coverage_m``, clipped; zero rows past the N - 1 others;
- 17-20: the nearest working TBS and the nearest crashed TBS (the TBS states a UAV can hear of):
  (dx, dy) in metres over 2 ``tbs.coverage_m``, clipped; zeros where there is none;
- 21-: an egocentric K x K map (x-major, channel-major, as ``local``'s) centred on the UAV,
  spanning ``uav.coverage_m`` either side: (0) its own cluster's UEs not served now (every
  unserved UE where ``clustering.method = region``), (1) UEs other UAVs serve now; counts per
  cell over max(M_total_n, 1), clipped to 1; a UE beyond the map counts on the border cell in its
  direction.

Two implementations, tested equal: :func:`ego_reference` (numpy, from the simulator's own
per-target service, :func:`uavrl.engine.observation.target_service`; the reference backend's) and the compiled
:func:`ego_kernel`, which evaluates the per-target service from the UAVs' nodes alone (the
expressions of :func:`uavrl.engine.fast.evaluate_at`), so the batched simulator's stale power rows
are never needed; :func:`uavrl.engine.ego_batches.ego_batch` runs it over every deployment of a batch.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine import episode, service
from uavrl.engine.fast_model import has_backhaul
from uavrl.radio.a2g_shadowing import link_power_w

EGO_K = 5  # cells per side of the egocentric map
EGO_NEIGHBOURS = 3  # nearest other UAVs in the observation
EGO_HEAD = 21  # features before the map
EGO_FEATURES = EGO_HEAD + 2 * EGO_K * EGO_K


def ego_static(sim: Any) -> NDArray[np.float64]:
    """(8 + 3 W,) what the kernel needs of ``sim``'s deployment besides its model: uav.coverage_m,
    tbs.coverage_m, L - 1, battery_steps, the full battery, cluster association (1/0), W, the step
    of the last world change, then (x, y, working) of each of the W TBSs."""
    cfg, dep = sim.config, sim.deployment
    tbs = np.column_stack([dep.scenario.tbs_xy_m, dep.scenario.tbs_working.astype(np.float64)])
    head = [
        cfg.uav.coverage_m,
        cfg.tbs.coverage_m,
        sim.grid.n_levels - 1,
        cfg.uav.battery_steps,
        sim.battery_capacity,
        1.0 if dep.association == "cluster" else 0.0,
        len(tbs),
        float(getattr(sim, "world_changed_step", 0)),
    ]
    return np.concatenate([np.asarray(head, dtype=np.float64), tbs.reshape(-1)])


def ego_areas(sim: Any) -> NDArray[np.float64]:
    """(N, 3) each UAV's area: centre x, y (m) and radius (m, at least one grid cell)."""
    dep = sim.deployment
    return np.column_stack([dep.area_xy_m, np.maximum(dep.area_radius_m, sim.grid.cell_m)])


@numba.njit(cache=True, nogil=True)
def served_targets_at(model, pos, owner, served):
    """Per target: its serving UAV (-1: none in range) and whether it is served now.

    The association and SINR test of :func:`uavrl.engine.fast.evaluate_at`, kept per target
    (``served`` summed per UAV is M_n).
    """
    served_targets_without(model, pos, owner, served, -1)


@numba.njit(cache=True, nogil=True)
def served_targets_without(model, pos, owner, served, skip):
    """:func:`served_targets_at` as if UAV ``skip`` were not there (-1: every UAV flies): it
    serves nobody, interferes with nobody, and (``nearest`` association) its UEs associate with
    the nearest other UAV in range; with cluster association its cluster's UEs have no UAV."""
    n_uav = pos.shape[0]
    n_t = model.targets_xy.shape[0]
    p = model.params
    cell = p.cell_m
    xy = model.targets_xy
    ij = model.targets_ij
    associated = np.zeros(n_uav, dtype=np.int64)
    dz2 = np.empty(n_uav)
    dzs = np.empty(n_uav)
    for k in range(n_uav):
        dzs[k] = model.z_levels_m[pos[k, 2]] - p.ue_height_m
        dz2[k] = dzs[k] * dzs[k]
    for t in range(n_t):
        o = -1
        if p.nearest:
            best = p.coverage2_m2
            for k in range(n_uav):
                if k == skip:
                    continue
                dx = xy[t, 0] - pos[k, 0] * cell
                dy = xy[t, 1] - pos[k, 1] * cell
                d2 = dx * dx + dy * dy + dz2[k]
                if d2 <= best and (o < 0 or d2 < best):
                    best = d2
                    o = k
        else:
            o = model.target_owner[t]
            dx = xy[t, 0] - pos[o, 0] * cell
            dy = xy[t, 1] - pos[o, 1] * cell
            if (skip >= 0 and o == skip) or dx * dx + dy * dy + dz2[o] > p.coverage2_m2:
                o = -1
        owner[t] = o
        if o >= 0:
            associated[o] += 1
    gamma = np.empty(n_uav)
    service.sinr_thresholds(p.rate_threshold_bps, p.bandwidth_hz, associated, gamma)
    signal = np.zeros(n_t)
    interference = model.tbs_interference_w.copy()
    if p.use_table and not p.silent_far:  # the paper's case: table gathers, UAV by UAV (as evaluate_at)
        for k in range(n_uav):
            if k == skip:
                continue
            ix, iy = pos[k, 0], pos[k, 1]
            plane = model.power_table[pos[k, 2]]
            for t in range(n_t):
                if owner[t] < 0:
                    continue
                pw = plane[abs(ij[t, 0] - ix), abs(ij[t, 1] - iy)]
                if owner[t] == k:
                    signal[t] = pw
                else:
                    interference[t] += pw
    else:
        for k in range(n_uav):
            if k == skip:
                continue
            for t in range(n_t):
                if owner[t] < 0:
                    continue
                dx = xy[t, 0] - pos[k, 0] * cell
                dy = xy[t, 1] - pos[k, 1] * cell
                d2 = dx * dx + dy * dy + dz2[k]
                if p.silent_far and d2 > p.coverage2_m2:
                    pw = 0.0
                elif p.use_table:
                    pw = model.power_table[pos[k, 2], abs(ij[t, 0] - pos[k, 0]), abs(ij[t, 1] - pos[k, 1])]
                else:
                    sh = model.shadow
                    pw = link_power_w(
                        p.a2g,
                        sh,
                        sh.offsets,
                        t,
                        ij[t, 0],
                        ij[t, 1],
                        pos[k, 0],
                        pos[k, 1],
                        pos[k, 2],
                        d2,
                        dzs[k],
                    )
                if owner[t] == k:
                    signal[t] = pw
                else:
                    interference[t] += pw
    for t in range(n_t):
        o = owner[t]
        served[t] = (
            o >= 0
            and signal[t] / (interference[t] + p.noise_w) >= gamma[o]
            and has_backhaul(model, pos[o, 0], pos[o, 1], pos[o, 2])
        )


@numba.njit(cache=True, nogil=True)
def _clip(v):
    return min(1.0, max(-1.0, v))


@numba.njit(cache=True, nogil=True)
def ego_kernel(model, pos, acc, areas, static, out):
    """Write the (N, EGO_FEATURES) ``ego`` observation of one deployment into ``out[:N]``.

    ``pos`` (N, 3) the UAVs' nodes, ``acc`` the episode accumulator, ``areas`` :func:`ego_areas`,
    ``static`` :func:`ego_static`.
    """
    n_t = model.targets_xy.shape[0]
    owner = np.empty(n_t, dtype=np.int64)
    served = np.empty(n_t, dtype=np.bool_)
    served_targets_at(model, pos, owner, served)
    ego_rows(model, pos, acc, areas, static, out, owner, served)


@numba.njit(cache=True, nogil=True)
def ego_rows(model, pos, acc, areas, static, out, owner, served):
    """:func:`ego_kernel` from each target's serving UAV ``owner`` and ``served`` flag
    (:func:`served_targets_at`); writes ``out[a, :EGO_FEATURES]`` and zeros the rest of the row."""
    n = pos.shape[0]
    n_t = model.targets_xy.shape[0]
    p = model.params
    cell = p.cell_m
    half = static[0]
    tbs_scale = 2.0 * static[1]
    levels = static[2]
    cluster = static[5] != 0.0
    n_tbs = int(static[6])
    m_served = np.zeros(n, dtype=np.int64)
    m_assoc = np.zeros(n, dtype=np.int64)
    for t in range(n_t):
        if owner[t] >= 0:
            m_assoc[owner[t]] += 1
            m_served[owner[t]] += served[t]  # no branch on the (random) flag
    battery = acc[episode.ACC_BATTERY] / static[4]
    coverage = acc[episode.ACC_COVERAGE]
    since = min((acc[episode.ACC_STEPS] - static[7]) / static[3], 1.0)
    taken = np.empty(n, dtype=np.bool_)
    for a in range(n):
        row = out[a]
        row[:] = 0.0
        x = pos[a, 0] * cell
        y = pos[a, 1] * cell
        z = model.z_levels_m[pos[a, 2]]
        m_tot = max(model.m_total[a], 1.0)
        row[0] = _clip((x - areas[a, 0]) / areas[a, 2])
        row[1] = _clip((y - areas[a, 1]) / areas[a, 2])
        row[2] = 2.0 * pos[a, 2] / levels - 1.0 if levels > 0 else 0.0
        row[3] = min(m_served[a] / m_tot, 1.0)
        row[4] = min(m_assoc[a] / m_tot, 1.0)
        row[5] = _clip(battery)
        row[6] = coverage
        row[7] = _clip(since)
        # the nearest other UAVs, nearest first (ties: the lower index, as a stable sort)
        taken[:] = False
        taken[a] = True
        for j in range(min(EGO_NEIGHBOURS, n - 1)):
            best, pick = np.inf, -1
            for b in range(n):
                if taken[b]:
                    continue
                dx = pos[b, 0] * cell - x
                dy = pos[b, 1] * cell - y
                dz = model.z_levels_m[pos[b, 2]] - z
                d = np.sqrt(dx * dx + dy * dy + dz * dz)
                if d < best:
                    best, pick = d, b
            taken[pick] = True
            row[8 + 3 * j] = _clip((pos[pick, 0] * cell - x) / (2.0 * half))
            row[9 + 3 * j] = _clip((pos[pick, 1] * cell - y) / (2.0 * half))
            row[10 + 3 * j] = _clip((model.z_levels_m[pos[pick, 2]] - z) / (2.0 * half))
        # the nearest working and the nearest crashed TBS
        for state in range(2):
            best, pick = np.inf, -1
            for i in range(n_tbs):
                working = static[8 + 3 * i + 2] != 0.0
                if working != (state == 0):
                    continue
                dx = static[8 + 3 * i] - x
                dy = static[8 + 3 * i + 1] - y
                d = dx * dx + dy * dy
                if d < best:
                    best, pick = d, i
            if pick >= 0:
                row[17 + 2 * state] = _clip((static[8 + 3 * pick] - x) / tbs_scale)
                row[18 + 2 * state] = _clip((static[8 + 3 * pick + 1] - y) / tbs_scale)
    ego_maps(model, pos, half, cluster, out, owner, served)


@numba.njit(cache=True, nogil=True, inline="always")
def _map_index(tx, ty, x, y, half, map_cell):
    """The egocentric map's cell (i k + j, x-major) of a UE at (tx, ty) for a UAV at (x, y), in
    metres; a UE beyond the map lands on the border cell in its direction."""
    top = EGO_K - 1.0
    i = np.floor((tx - x + half) / map_cell)
    i = 0.0 if i < 0.0 else i
    i = top if i > top else i
    j = np.floor((ty - y + half) / map_cell)
    j = 0.0 if j < 0.0 else j
    j = top if j > top else j
    return int(i) * EGO_K + int(j)


@numba.njit(cache=True, nogil=True)
def _map_cells(xs, ys, m, x, y, half, map_cell, idx):
    """``idx[s]`` := :func:`_map_index` of the first ``m`` UEs (a loop without branches: the
    compiler runs it on vector registers)."""
    for s in range(m):
        idx[s] = _map_index(xs[s], ys[s], x, y, half, map_cell)


@numba.njit(cache=True, nogil=True)
def ego_maps(model, pos, half, cluster, out, owner, served):
    """The egocentric maps of every UAV a (``out[a, EGO_HEAD:EGO_FEATURES]``; the rest of the row is
    left as it is) from each target's serving UAV ``owner`` and ``served`` flag.

    Channel 0 counts the UEs not served (with ``cluster`` association only those of a's own
    cluster), channel 1 those another UAV serves; per cell over max(M_total_a, 1), clipped to 1.
    The same counts as a loop over every (UAV, UE) pair with the tests inside it, faster: the
    served and the unserved UEs are first split into two lists (without a branch, the flags are
    random), so the (UAV, UE) loops hold no test that a branch predictor would miss; a UE
    unserved in its cluster is counted once, on its cluster's UAV; and each UAV's counts go into
    4 interleaved histograms, so that neighbouring UEs in one cell do not wait on each other's
    add. Counts are whole numbers, so the order of the adds changes nothing."""
    n = pos.shape[0]
    n_t = model.targets_xy.shape[0]
    kk = EGO_K * EGO_K
    cell = model.params.cell_m
    map_cell = 2.0 * half / EGO_K
    xy = model.targets_xy
    sx, sy, so = np.empty(n_t), np.empty(n_t), np.empty(n_t, dtype=np.int64)
    ux, uy, uo = np.empty(n_t), np.empty(n_t), np.empty(n_t, dtype=np.int64)
    ns = 0
    nu = 0
    for t in range(n_t):  # both lists written, one advanced: no branch on the flag
        s = served[t]
        sx[ns], sy[ns], so[ns] = xy[t, 0], xy[t, 1], owner[t]
        ux[nu], uy[nu], uo[nu] = xy[t, 0], xy[t, 1], model.target_owner[t]
        ns += s
        nu += 1 - s
    idx = np.empty(n_t, dtype=np.int64)
    hist = np.empty((4, 2 * kk), dtype=np.int64)
    counts = np.zeros((n, 2 * kk), dtype=np.int64)
    for a in range(n):
        x = pos[a, 0] * cell
        y = pos[a, 1] * cell
        hist[:, :] = 0
        _map_cells(sx, sy, ns, x, y, half, map_cell, idx)
        for s in range(ns):
            hist[s & 3, kk + idx[s]] += so[s] != a
        if not cluster:
            _map_cells(ux, uy, nu, x, y, half, map_cell, idx)
            for s in range(nu):
                hist[s & 3, idx[s]] += 1
        for c in range(2 * kk):
            counts[a, c] = hist[0, c] + hist[1, c] + hist[2, c] + hist[3, c]
    if cluster:
        for s in range(nu):
            a = uo[s]
            if 0 <= a < n:
                counts[a, _map_index(ux[s], uy[s], pos[a, 0] * cell, pos[a, 1] * cell, half, map_cell)] += 1
    for a in range(n):
        m_tot = max(model.m_total[a], 1.0)
        row = out[a]
        for c in range(2 * kk):
            row[EGO_HEAD + c] = min(counts[a, c] / m_tot, 1.0)


def observe_with(sim: Any, kernel: Any, n_features: int) -> NDArray[np.float32]:
    """(N, ``n_features``) a per-UAV observation ``kernel`` (:func:`ego_kernel`'s signature) of
    ``sim`` now, on the fast backend's state."""
    state = sim.backend.state
    n = sim.n_uavs
    out = np.empty((n, n_features))
    kernel(state.model, state.positions, state.floats[2 * n :], ego_areas(sim), ego_static(sim), out)
    return out.astype(np.float32)


def ego_observation(sim: Any) -> NDArray[np.float32]:
    """(N, EGO_FEATURES) the ``ego`` observation of ``sim`` now, compiled (the fast backend's)."""
    return observe_with(sim, ego_kernel, EGO_FEATURES)


def ego_reference(sim: Any, owner: NDArray[np.int64], served: NDArray[np.bool_]) -> NDArray[np.float32]:
    """The ``ego`` observation in numpy from each target's serving UAV ``owner`` (-1: none) and
    whether it is ``served`` (:func:`uavrl.engine.observation.target_service`)."""
    n, dep, cfg = sim.n_uavs, sim.deployment, sim.config
    half = cfg.uav.coverage_m
    pos = sim.positions
    xyz = sim.positions_m()
    areas = ego_areas(sim)
    m_tot = np.maximum(dep.m_total, 1.0)
    m_served = np.bincount(owner[served], minlength=n)
    m_assoc = np.bincount(owner[owner >= 0], minlength=n)
    levels = sim.grid.n_levels - 1
    steps = sim.stats.steps
    since = (steps - getattr(sim, "world_changed_step", 0)) / cfg.uav.battery_steps
    head = np.zeros((n, EGO_HEAD))
    head[:, 0:2] = (xyz[:, :2] - areas[:, :2]) / areas[:, 2:3]
    head[:, 2] = 2.0 * pos[:, 2] / levels - 1.0 if levels > 0 else 0.0
    head[:, 3] = np.minimum(m_served / m_tot, 1.0)
    head[:, 4] = np.minimum(m_assoc / m_tot, 1.0)
    head[:, 5] = sim.battery / sim.battery_capacity
    head[:, 6] = sim.coverage(m_served)
    head[:, 7] = min(since, 1.0)
    rel = xyz[None, :, :] - xyz[:, None, :]
    dist = np.linalg.norm(rel, axis=2)
    np.fill_diagonal(dist, np.inf)
    order = np.argsort(dist, axis=1, kind="stable")[:, : min(EGO_NEIGHBOURS, n - 1)]
    near = np.zeros((n, EGO_NEIGHBOURS, 3))
    near[:, : order.shape[1]] = np.take_along_axis(rel, order[:, :, None], axis=1)
    head[:, 8:17] = near.reshape(n, -1) / (2.0 * half)
    tbs_xy, working = dep.scenario.tbs_xy_m, dep.scenario.tbs_working
    for col, group in ((17, working), (19, ~working)):
        if group.any():
            d = tbs_xy[group][None, :, :] - xyz[:, None, :2]
            head[:, col : col + 2] = d[np.arange(n), np.argmin((d**2).sum(2), axis=1)] / (
                2.0 * cfg.tbs.coverage_m
            )
    head = np.clip(head, -1.0, 1.0)
    k = EGO_K
    cell = 2.0 * half / k
    rel_t = dep.targets_xy_m[None, :, :] - xyz[:, None, :2]
    idx = np.clip(np.floor((rel_t + half) / cell), 0, k - 1).astype(np.int64)
    uav = np.arange(n)[:, None]
    mine = (
        dep.target_owner[None, :] == uav
        if dep.association == "cluster"
        else np.ones((n, dep.n_targets), bool)
    )
    others = served[None, :] & (owner[None, :] != uav)
    flat = (uav * 2 * k + idx[:, :, 0]) * k + idx[:, :, 1]
    counts = np.bincount(flat[mine & ~served[None, :]], minlength=2 * n * k * k).astype(np.float64)
    counts += np.bincount(flat[others] + k * k, minlength=2 * n * k * k)
    maps = np.minimum(counts.reshape(n, 2 * k * k) / m_tot[:, None], 1.0)
    return np.concatenate([head, maps], axis=1).astype(np.float32)
