"""The spatial backend's kept sums (:mod:`uavrl.engine.spatial`): each target's power from a UAV
node, the interference cutoff, the incremental totals a move updates, the refresh of ranges, loads
and serving powers, a target's interference summed afresh in the fast path's order, and the
incremental strategy's evaluation of service from the kept sums."""

from __future__ import annotations

import math

import numba
import numpy as np

from uavrl.engine import service
from uavrl.radio.models import a2g_power_w

NEAR_THRESHOLD = 1e-6
"""Relative distance of SINR to its threshold below which the interference is summed afresh."""

PRUNE_MARGIN = 1e-9
"""Relative margin by which a partial interference sum must pass a target's limit to rule it out."""


@numba.njit(cache=True, nogil=True, inline="always")  # no call, no reference counting
def power_at(model, ix, iy, iz, t):
    """Power (W) of a UAV at node (ix, iy, iz) at target t (the fast path's value, bit for bit)."""
    p = model.params
    dx = model.targets_xy[t, 0] - ix * p.cell_m
    dy = model.targets_xy[t, 1] - iy * p.cell_m
    dz = model.z_levels_m[iz] - p.ue_height_m
    d2 = dx * dx + dy * dy + dz * dz
    if p.silent_far and d2 > p.coverage2_m2:
        return 0.0  # channel.out_of_range_uavs = "silent"
    if p.use_table:
        ij = model.targets_ij
        return model.power_table[iz, abs(ij[t, 0] - ix), abs(ij[t, 1] - iy)]
    return a2g_power_w(p.a2g, d2, dz)


@numba.njit(cache=True, nogil=True, inline="always")  # no call, no reference counting
def interferes(model, index, ix, iy, t):
    """Whether a UAV at horizontal node (ix, iy) counts in target t's interference (the cutoff)."""
    r = index.params[1]
    if r == np.inf:
        return True
    dx = model.targets_xy[t, 0] - ix * model.params.cell_m
    dy = model.targets_xy[t, 1] - iy * model.params.cell_m
    return dx * dx + dy * dy <= r * r


@numba.njit(cache=True, nogil=True)
def add_range(model, lo, hi, ix, iy, iz, sign, r2, total):
    """Add ``sign`` x the power of a UAV at (ix, iy, iz) to ``total[lo:hi]`` where within sqrt(r2).

    The loop body is written out (no call per target): the table gather, or the formula.
    """
    p = model.params
    xy = model.targets_xy
    ux = ix * p.cell_m
    uy = iy * p.cell_m
    dz = model.z_levels_m[iz] - p.ue_height_m
    dz2 = dz * dz
    silent = p.silent_far  # channel.out_of_range_uavs = "silent": none beyond d_thruav
    if silent and p.coverage2_m2 - dz2 < r2:
        r2 = p.coverage2_m2 - dz2  # horizontal reach of a UAV silent beyond d_thruav (3D)
    check = r2 != np.inf
    if p.use_table:
        plane = model.power_table[iz]
        ij = model.targets_ij
        for t in range(lo, hi):
            if check:
                dx = xy[t, 0] - ux
                dy = xy[t, 1] - uy
                if dx * dx + dy * dy > r2:
                    continue
            total[t] += sign * plane[abs(ij[t, 0] - ix), abs(ij[t, 1] - iy)]
    else:
        for t in range(lo, hi):
            dx = xy[t, 0] - ux
            dy = xy[t, 1] - uy
            h2 = dx * dx + dy * dy
            if check and h2 > r2:
                continue
            total[t] += sign * a2g_power_w(p.a2g, h2 + dz2, dz)


@numba.njit(cache=True, nogil=True)
def add_power(model, index, ix, iy, iz, sign, total):
    """Add ``sign`` x the power of a UAV at (ix, iy, iz) to ``total`` at every target it reaches."""
    r = index.params[1]
    if r == np.inf:
        add_range(model, 0, total.shape[0], ix, iy, iz, sign, np.inf, total)
        return
    cell = index.params[0]
    w = int(math.ceil(r / cell))  # cells within R: 1 for the incremental index (side R)
    cx_n, cy_n = index.n_cells[0], index.n_cells[1]
    cx = int(math.floor((ix * model.params.cell_m - index.origin_m[0]) / cell))
    cy = int(math.floor((iy * model.params.cell_m - index.origin_m[1]) / cell))
    for i in range(max(cx - w, 0), min(cx + w + 1, cx_n)):
        c0 = i * cy_n + max(cy - w, 0)
        c1 = i * cy_n + min(cy + w + 1, cy_n)
        if c1 > c0:  # cells of one row are contiguous in the index
            add_range(model, index.cell_start[c0], index.cell_start[c1], ix, iy, iz, sign, r * r, total)


@numba.njit(cache=True, nogil=True)
def refresh_ranges(model, index, state, moved_only, with_signal):
    """Range (within d_thruav, 3D), load and, ``with_signal``, signal of each UAV's targets at its
    node: every UAV's, or (``moved_only``) those whose ``state.ints[0]`` says they moved. The
    loads go to ``state.ints[2]``; ``state.whole[k]`` records whether all, none or some of UAV k's
    targets are in range.

    Without the signal (the pruned evaluation refreshes it itself, in parallel, in
    :func:`decide_cells`), a UAV's targets are tested one by one only where their disc
    (``index.owned_disc``) is neither wholly within its reach nor wholly beyond it (3D, by a relative
    margin); else the range is written only if the last refresh found otherwise. Every UAV is
    refreshed in this one loop: a compiled call per UAV cost more, in reference counts of the
    arrays it takes, than the tests it spares.
    """
    p = model.params
    pos = state.positions
    disc = index.owned_disc
    xy = model.targets_xy
    for k in range(pos.shape[0]):
        if moved_only and not state.ints[0, k]:
            continue
        ix, iy, iz = pos[k, 0], pos[k, 1], pos[k, 2]
        ux = ix * p.cell_m
        uy = iy * p.cell_m
        dz = model.z_levels_m[iz] - p.ue_height_m
        lo, hi = index.owned_start[k], index.owned_start[k + 1]
        verdict = 0  # +1 the disc is within reach, -1 beyond it, 0 test each target
        if not with_signal:  # the disc's nearest and farthest points, 3D, by a margin on d_thruav^2
            h = math.hypot(ux - disc[k, 0], uy - disc[k, 1])
            near = max(h - disc[k, 2], 0.0)
            if (h + disc[k, 2]) ** 2 + dz * dz <= p.coverage2_m2 * (1.0 - PRUNE_MARGIN):
                verdict = 1
            elif near * near + dz * dz > p.coverage2_m2 * (1.0 + PRUNE_MARGIN):
                verdict = -1
        if verdict != 0:
            if state.whole[k] != verdict:
                for s in range(lo, hi):
                    state.in_range[index.owned[s]] = verdict == 1
                state.whole[k] = verdict
            state.ints[2, k] = hi - lo if verdict == 1 else 0
            continue
        load = 0
        for s in range(lo, hi):
            t = index.owned[s]
            dx = xy[t, 0] - ux
            dy = xy[t, 1] - uy
            inside = dx * dx + dy * dy + dz * dz <= p.coverage2_m2
            state.in_range[t] = inside
            load += inside
            if with_signal:  # out of range: not associated, its signal is never read
                state.signal[t] = power_at(model, ix, iy, iz, t) if inside else 0.0
        state.whole[k] = 1 if load == hi - lo else (-1 if load == 0 else 0)
        state.ints[2, k] = load


@numba.njit(cache=True, nogil=True)
def fresh_interference(model, index, pos, t, o):
    """Target t's interference (W) summed afresh: TBSs, then every other UAV within the cutoff."""
    interference = model.tbs_interference_w[t]
    for k in range(pos.shape[0]):
        if k != o and interferes(model, index, pos[k, 0], pos[k, 1], t):
            interference += power_at(model, pos[k, 0], pos[k, 1], pos[k, 2], t)
    return interference


@numba.njit(cache=True, nogil=True)
def rebuild(model, index, state):
    """Recompute ``total``, ``signal``, ``in_range`` and the loads from scratch."""
    pos = state.positions
    total = state.total
    for t in range(total.shape[0]):
        total[t] = model.tbs_interference_w[t]
    for k in range(pos.shape[0]):
        add_power(model, index, pos[k, 0], pos[k, 1], pos[k, 2], 1.0, total)
    refresh_ranges(model, index, state, False, True)
    state.counter[0] = 0


@numba.njit(cache=True, nogil=True)
def refresh_all(model, index, state):
    """Range, signal and load of every UAV's targets (no totals: the pruned strategy's rebuild)."""
    refresh_ranges(model, index, state, False, True)


@numba.njit(cache=True, nogil=True)
def evaluate_served(model, index, state):
    """M_n and the paper's rewards from the kept sums; returns r_sys."""
    pos = state.positions
    n_uav = pos.shape[0]
    served = state.ints[1]
    associated = state.ints[2]
    rewards = state.floats[:n_uav]
    p = model.params
    noise = p.noise_w
    gamma = np.empty(n_uav)
    service.sinr_thresholds(p.rate_threshold_bps, p.bandwidth_hz, associated, gamma)
    for n in range(n_uav):
        served[n] = 0
    owner = model.target_owner
    for t in range(state.total.shape[0]):
        if not state.in_range[t]:
            continue
        o = owner[t]
        sig = state.signal[t]
        g = gamma[o]
        sinr = sig / (state.total[t] - sig + noise)
        if abs(sinr - g) <= NEAR_THRESHOLD * g:
            sinr = sig / (fresh_interference(model, index, pos, t, o) + noise)
        if sinr >= g:
            served[o] += 1
    return service.paper_rewards(served, model.m_total, rewards)
