"""The spatial backend's pruned strategy (:mod:`uavrl.engine.spatial`): service decided by bounds
of the interference (the near UAVs' partial sums, the far UAVs' ring bounds, a cell's target
chunks bounded whole) and summed in full only where the bounds cannot tell; serial, or the cells
shared out between numba's threads in one compiled call a step."""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.core import threads  # noqa: F401  (threads: the fork-safe layer)
from uavrl.engine import episode, fast_model, service
from uavrl.engine.spatial_index import SpatialIndex
from uavrl.engine.spatial_sums import PRUNE_MARGIN, fresh_interference, interferes, power_at, refresh_ranges
from uavrl.world.grid import N_ACTIONS

SHARES_PER_THREAD = 8
"""Shares of the cells per numba thread in the parallel pruned step, each thread's interleaved over
the area: the work per cell differs (a served target's bounds cost more), and one share of the
targets per thread left one thread waiting for the other."""


class PrunedScratch(NamedTuple):
    """Scratch of the pruned evaluation (see :func:`pruned_scratch`)."""

    cells: NDArray[np.int64]  # (N, 2) every UAV's index cell, clamped
    gamma: NDArray[np.float64]  # (N,) SINR thresholds
    verdicts: NDArray[np.int64]  # (T,) 1 served, 0 not
    uav_start: NDArray[np.int64]  # (CX * CY + 1,) CSR over uav_order: UAVs of cell c
    uav_order: NDArray[np.int64]  # (N,) UAVs grouped by cell
    counts: NDArray[np.int64]  # (S, N) served counts of each thread's share
    shares: NDArray[np.int64]  # (S + 1,) the shares' cell ranges
    share_order: NDArray[np.int64]  # (S,) share of each parallel iteration (interleaved)


@numba.njit(cache=True, nogil=True)
def uav_cells(model, index, pos, cells):
    """Index cell (x, y) of every UAV's node, clamped into the grid of cells (``cells`` (N, 2))."""
    side = index.params[0]
    for k in range(pos.shape[0]):
        cx = int(math.floor((pos[k, 0] * model.params.cell_m - index.origin_m[0]) / side))
        cy = int(math.floor((pos[k, 1] * model.params.cell_m - index.origin_m[1]) / side))
        cells[k, 0] = min(max(cx, 0), index.n_cells[0] - 1)
        cells[k, 1] = min(max(cy, 0), index.n_cells[1] - 1)


@numba.njit(cache=True, nogil=True)
def bucket_uavs(index, cells, uav_start, uav_order):
    """CSR of the UAVs by (clamped) cell: UAVs of cell c are ``uav_order[uav_start[c]:uav_start[c + 1]]``
    (``uav_start`` (CX * CY + 1,), ``uav_order`` (N,)), in increasing UAV order."""
    cy_n = index.n_cells[1]
    n_c = uav_start.shape[0] - 1
    for c in range(n_c + 1):
        uav_start[c] = 0
    for k in range(cells.shape[0]):
        uav_start[cells[k, 0] * cy_n + cells[k, 1] + 1] += 1
    for c in range(n_c):
        uav_start[c + 1] += uav_start[c]
    for k in range(cells.shape[0]):  # place k at its cell's cursor (uav_start[c] moves on) ...
        c = cells[k, 0] * cy_n + cells[k, 1]
        uav_order[uav_start[c]] = k
        uav_start[c] += 1
    for c in range(n_c, 0, -1):  # ... so each cursor ended at the next cell's start: shift back
        uav_start[c] = uav_start[c - 1]
    uav_start[0] = 0


@numba.njit(cache=True, nogil=True, inline="always")
def square_distances2(ux, uy, x0, y0, x1, y1):
    """(m^2) squared horizontal distance from (ux, uy) to the nearest point and to the farthest
    corner of the square [x0, x1] x [y0, y1]."""
    dx = max(x0 - ux, 0.0, ux - x1)
    dy = max(y0 - uy, 0.0, uy - y1)
    fx = max(abs(ux - x0), abs(ux - x1))
    fy = max(abs(uy - y0), abs(uy - y1))
    return dx * dx + dy * dy, fx * fx + fy * fy


@numba.njit(cache=True, nogil=True, inline="always")
def bracket(partial, upper, lower, limit, bound):
    """1 served, 0 not, -1 open: the interference lies in [partial + lower, partial + upper] and
    a target is served iff it is at most ``limit`` (``bound``: the limit with the margin)."""
    if (partial + upper) * (1.0 + PRUNE_MARGIN) <= limit:
        return 1
    if partial + lower > bound:
        return 0
    return -1


@numba.njit(cache=True, nogil=True)
def cell_far_bounds(model, pos, is_near, x0, y0, x1, y1, far):
    """Upper and lower bounds (W) of the summed power of every UAV not near, at any target of the
    cell [x0, x1) x [y0, y1) (m): each at its ring's bound (:func:`far_bound_table`) for the cell's
    nearest point and its farthest corner, one ring of slack each way (as :func:`target_far_bounds`)."""
    p = model.params
    rings = far.shape[2]
    cell2 = p.cell_m * p.cell_m
    up, low = 0.0, 0.0
    for k in range(pos.shape[0]):
        if is_near[k]:
            continue
        h_lo2, h_hi2 = square_distances2(pos[k, 0] * p.cell_m, pos[k, 1] * p.cell_m, x0, y0, x1, y1)
        heard_low, heard_up = True, True
        if p.silent_far:  # silent beyond d_thruav: heard at none, some or all of the cell
            dz = model.z_levels_m[pos[k, 2]] - p.ue_height_m
            heard_low = h_hi2 + dz * dz < p.coverage2_m2 * (1.0 - PRUNE_MARGIN)
            heard_up = h_lo2 + dz * dz <= p.coverage2_m2 * (1.0 + PRUNE_MARGIN)
        if heard_up:
            up += far[0, pos[k, 2], min(max(int(math.sqrt(h_lo2 / cell2)) - 1, 0), rings - 1)]
        if heard_low:
            low += far[1, pos[k, 2], min(int(math.sqrt(h_hi2 / cell2)) + 1, rings - 1)]
    return up, low


@numba.njit(cache=True, nogil=True)
def target_far_bounds(model, pos, is_near, o, t, far):
    """Upper and lower bounds (W) of the summed power at target t of every UAV not near and not
    its own (o), each at its ring's bound, one ring of slack each way against rounding."""
    p = model.params
    rings = far.shape[2]
    cell2 = p.cell_m * p.cell_m
    ij = model.targets_ij
    up, low = 0.0, 0.0
    for k in range(pos.shape[0]):
        if k == o or is_near[k]:
            continue
        da = ij[t, 0] - pos[k, 0]
        db = ij[t, 1] - pos[k, 1]
        r = int(math.sqrt(da * da + db * db))
        heard_low, heard_up = True, True
        if p.silent_far:  # a UAV beyond d_thruav adds exactly 0 (the table does not know)
            dz = model.z_levels_m[pos[k, 2]] - p.ue_height_m
            d2 = (da * da + db * db) * cell2 + dz * dz
            heard_low = d2 < p.coverage2_m2 * (1.0 - PRUNE_MARGIN)  # surely heard
            heard_up = d2 <= p.coverage2_m2 * (1.0 + PRUNE_MARGIN)  # perhaps heard
        if heard_up:
            up += far[0, pos[k, 2], min(max(r - 1, 0), rings - 1)]
        if heard_low:
            low += far[1, pos[k, 2], min(r + 1, rings - 1)]
    return up, low


@numba.njit(cache=True, nogil=True)
def rest_bounds(key2, iz, n, far, cell2, rest):
    """``rest[m]`` (W) >= the summed power of UAVs m..n - 1 of a cell's list at any target of the
    cell: each at its ring's upper bound (:func:`far_bound_table`) for ``key2[m]``, its squared
    distance (m^2) to the cell's nearest point, one ring of slack (``iz``: its altitude level;
    ``cell2``: the grid's cell side squared, m^2). ``rest[n]`` = 0."""
    rings = far.shape[2]
    rest[n] = 0.0
    for m in range(n - 1, -1, -1):
        ring = min(max(int(math.sqrt(key2[m] / cell2)) - 1, 0), rings - 1)
        rest[m] = rest[m + 1] + far[0, iz[m], ring]


@numba.njit(cache=True, nogil=True)
def decide_cells(model, index, state, gamma, uav_start, uav_order, c_lo, c_hi, verdicts, served):
    """``verdicts[t]`` = 1 if target t of cells c_lo..c_hi - 1 is served, else 0, added into
    ``served[owner]`` (see :func:`evaluate_pruned`). The signal of a target whose UAV moved
    (``state.ints[0]``) is refreshed here. Every target is decided in this one loop: a call per
    target cost four times the work it does.

    The UAVs near a cell come from the buckets (:func:`bucket_uavs`) of the cells around it: those
    whose distance to the cell's square is at most the index's near radius (the cutoff R, or
    d_thruav without one), nearest first. With a cutoff that is every UAV within R of any of its
    targets (those within R of all of it need no test per target); without one it includes every
    in-range target's serving UAV, and each UAV not near is bounded over the whole cell by its
    rings (nearest and farthest points of the square) before it is bounded per target.

    With a cutoff and a power table, a cell's targets are taken chunk by chunk (``index.chunk_*``:
    one UAV o's targets in a compact box, :func:`target_chunks`). Over the box, o's power is at most
    its ring's upper bound at the box's nearest point, and each near UAV's at least its ring's lower
    bound at the farthest corner (if within R of the whole box) and at most its upper bound at the
    nearest point (if within R of some of it). When the least interference (the chunk's least TBS
    term, noise and the lower bounds) passes the largest limit (o's bound over gamma_o) by
    PRUNE_MARGIN, no target of the chunk is served: it is decided without a term per target, and
    its signal, if o moved, is left unknown (NaN) until a later step needs it. Else each target's
    exact partial sum, in the cell's order over the UAVs that reach the box, is bracketed after
    every term by the chunk's bounds of the UAVs not yet summed (:func:`bracket`), and the whole
    sum decides where the brackets do not close. At 20,000 targets x 128 UAVs, R = 2 km, about two
    thirds of the targets were decided by their chunk's bounds, and a step ran 1.5-1.7x as fast as
    the per-target loop below, ``SpatialBackend(chunks=False)``, in three runs of ``uavrl bench
    --batched``'s large deployment (which times both). The chunk's code is written out here, not
    called: a call per chunk, with its reference counts of the shared arrays, made the step on two
    threads slower than on one.
    """
    pos = state.positions
    moved = state.ints[0]
    signal = state.signal
    in_range = state.in_range
    n_uav = pos.shape[0]
    p = model.params
    noise = p.noise_w
    owner = model.target_owner
    cx_n, cy_n = index.n_cells[0], index.n_cells[1]
    side = index.params[0]
    r_cut = index.params[1]
    cutoff = r_cut != np.inf
    r2 = r_cut * r_cut
    near_m = index.params[2]  # the cutoff if there is one
    near2 = near_m * near_m
    reach = int(math.ceil(near_m / side))  # cells of UAVs that can be near
    near = np.empty(n_uav, dtype=np.int64)
    near_key = np.empty(n_uav)
    near_all = np.empty(n_uav, dtype=np.bool_)  # within R of the whole cell: no test per target
    near_ix = np.empty(n_uav, dtype=np.int64)
    near_iy = np.empty(n_uav, dtype=np.int64)
    near_iz = np.empty(n_uav, dtype=np.int64)
    near_base = np.empty(n_uav, dtype=np.int64)  # its altitude's plane in the flat table
    is_near = np.zeros(n_uav, dtype=np.bool_)
    near_at = np.zeros(n_uav, dtype=np.int64)  # a near UAV's place in the cell's list
    rest_up = np.zeros(n_uav + 1)  # with a cutoff: upper bound of the near UAVs' sum from place m on
    gather = p.use_table and not p.silent_far  # power_at is then one table entry
    flat = model.power_table.reshape(-1)
    row = model.power_table.shape[2]
    plane = model.power_table.shape[1] * row
    tbs = model.tbs_interference_w
    ij = model.targets_ij
    far = index.far_bound
    rings = far.shape[2]
    cell2 = p.cell_m * p.cell_m
    screen = (
        gather and cutoff and rings > 0 and index.chunk_owner.shape[0] > 0
    )  # chunks bounded as a whole, then target by target
    chunk_start, cell_chunk, chunk_owner = index.chunk_start, index.cell_chunk, index.chunk_owner
    chunk_box, chunk_tbs = index.chunk_box, index.chunk_tbs
    c_low = np.zeros(n_uav)  # per near UAV, over a chunk's box: its power's lower bound (W) ...
    c_up = np.zeros(n_uav)  # ... its upper bound (W) ...
    c_use = np.zeros(n_uav, dtype=np.int64)  # ... and 2 within R of all of it, 1 of some, 0 none
    rest_low = np.zeros(n_uav + 1)  # the sums of the bounds of the UAVs after each
    rest_hi = np.zeros(n_uav + 1)
    listed = np.zeros(n_uav, dtype=np.int64)  # the near UAVs that reach the chunk, in the cell's order
    inv_gamma = np.empty(n_uav)  # limits by a product: the margins cover its rounding
    for k in range(n_uav):
        inv_gamma[k] = 1.0 / gamma[k] if gamma[k] > 0.0 else 0.0
    for c in range(c_lo, c_hi):
        lo, hi = index.cell_start[c], index.cell_start[c + 1]
        if hi == lo:
            continue
        i, j = c // cy_n, c % cy_n
        x0 = index.origin_m[0] + i * side
        y0 = index.origin_m[1] + j * side
        x1, y1 = x0 + side, y0 + side
        n_near = 0
        for ii in range(max(i - reach, 0), min(i + reach + 1, cx_n)):
            for s in range(
                uav_start[ii * cy_n + max(j - reach, 0)], uav_start[ii * cy_n + min(j + reach + 1, cy_n)]
            ):
                k = uav_order[s]  # cells of one row are contiguous in the buckets
                key, corner = square_distances2(pos[k, 0] * p.cell_m, pos[k, 1] * p.cell_m, x0, y0, x1, y1)
                if key > near2 * (1.0 + PRUNE_MARGIN):
                    continue  # farther than the near radius from every point of the cell
                whole = not cutoff or corner <= r2 * (1.0 - PRUNE_MARGIN)  # within R of all of it
                m = n_near  # insertion by distance
                while m > 0 and near_key[m - 1] > key:
                    near[m] = near[m - 1]
                    near_key[m] = near_key[m - 1]
                    near_all[m] = near_all[m - 1]
                    m -= 1
                near[m] = k
                near_key[m] = key
                near_all[m] = whole
                n_near += 1
                is_near[k] = True
        for m in range(n_near):
            k = near[m]
            near_ix[m], near_iy[m], near_iz[m] = pos[k, 0], pos[k, 1], pos[k, 2]
            near_base[m] = pos[k, 2] * plane
            near_at[k] = m
        if screen:  # chunk by chunk: bounded as a whole, then each target against the chunk's bounds
            for ch in range(cell_chunk[c], cell_chunk[c + 1]):
                o = chunk_owner[ch]
                g = gamma[o]
                t_lo, t_hi = chunk_start[ch], chunk_start[ch + 1]
                bx0, by0, bx1, by1 = chunk_box[ch, 0], chunk_box[ch, 1], chunk_box[ch, 2], chunk_box[ch, 3]
                # o's power at any target of the box is at most its ring's bound at the nearest point
                h2, _ = square_distances2(pos[o, 0] * p.cell_m, pos[o, 1] * p.cell_m, bx0, by0, bx1, by1)
                bound = far[0, pos[o, 2], min(max(int(math.sqrt(h2 / cell2)) - 1, 0), rings - 1)]
                bound *= inv_gamma[o] * (1.0 + PRUNE_MARGIN)  # the largest limit of a target of it
                low = chunk_tbs[ch] + noise  # the least interference plus noise at a target of it
                dead = g > 0.0 and low > bound
                q = 0
                while not dead and q < n_near:  # each near UAV's bounds over the box
                    c_low[q], c_up[q], c_use[q] = 0.0, 0.0, 0
                    if near[q] != o:
                        key2, corner2 = square_distances2(
                            near_ix[q] * p.cell_m, near_iy[q] * p.cell_m, bx0, by0, bx1, by1
                        )
                        if corner2 <= r2 * (1.0 - PRUNE_MARGIN):  # within R of every target of it
                            c_use[q] = 2
                            c_low[q] = far[1, near_iz[q], min(int(math.sqrt(corner2 / cell2)) + 1, rings - 1)]
                            low += c_low[q]
                            dead = g > 0.0 and low > bound
                        elif key2 <= r2 * (1.0 + PRUNE_MARGIN):  # within R of some
                            c_use[q] = 1
                        if c_use[q] > 0:
                            c_up[q] = far[
                                0, near_iz[q], min(max(int(math.sqrt(key2 / cell2)) - 1, 0), rings - 1)
                            ]
                    q += 1
                if dead:  # no target of the chunk can be served
                    verdicts[t_lo:t_hi] = 0
                    if moved[o]:  # its signal is not refreshed: unknown until a target of it needs it
                        signal[t_lo:t_hi] = np.nan
                    continue
                lower, upper, n_list = 0.0, 0.0, 0  # the bounds' sums over the UAVs after each
                for q in range(n_near - 1, -1, -1):
                    if c_use[q] > 0:
                        rest_low[q + 1], rest_hi[q + 1] = lower, upper
                        lower += c_low[q]
                        upper += c_up[q]
                        n_list += 1
                m = n_list
                for q in range(n_near - 1, -1, -1):
                    if c_use[q] > 0:
                        m -= 1
                        listed[m] = q
                for t in range(t_lo, t_hi):
                    if not in_range[t]:
                        verdicts[t] = 0
                        continue
                    ti, tj = ij[t, 0], ij[t, 1]
                    if moved[o] or signal[t] != signal[t]:  # its UAV moved, or its signal is unknown
                        signal[t] = flat[pos[o, 2] * plane + abs(ti - pos[o, 0]) * row + abs(tj - pos[o, 1])]
                    sig = signal[t]
                    verdict = -1
                    if g > 0.0 and sig > 0.0:
                        limit = sig * inv_gamma[o]
                        t_bound = limit * (1.0 + PRUNE_MARGIN)
                        partial = tbs[t] + noise
                        verdict = bracket(partial, upper, lower, limit, t_bound)
                        m = 0
                        while verdict < 0 and m < n_list:  # its exact sum, bracketed by the rest's bounds
                            q = listed[m]
                            if c_use[q] == 2 or interferes(model, index, near_ix[q], near_iy[q], t):
                                partial += flat[
                                    near_base[q] + abs(ti - near_ix[q]) * row + abs(tj - near_iy[q])
                                ]
                            verdict = bracket(partial, rest_hi[q + 1], rest_low[q + 1], limit, t_bound)
                            m += 1
                        if verdict < 0:  # every UAV within R of t summed: partial is the interference
                            verdict = bracket(partial, 0.0, 0.0, limit, t_bound)
                    if verdict < 0:  # summed afresh, in the fast path's order
                        verdict = 1 if sig / (fresh_interference(model, index, pos, t, o) + noise) >= g else 0
                    verdicts[t] = verdict
                    served[o] += verdict
            for m in range(n_near):
                is_near[near[m]] = False
            continue
        upper_exit = cutoff and rings > 0  # served once the sum so far plus the rest's bound is within
        if upper_exit:
            rest_bounds(near_key, near_iz, n_near, far, cell2, rest_up)
        cell_up, cell_low = 0.0, 0.0  # every UAV not near at its ring's bound over the whole cell
        undecided = 0  # targets of the cell that the near sum left open (the bounds wait for two)
        for t in range(lo, hi):
            if not in_range[t]:
                verdicts[t] = 0
                continue
            o = owner[t]
            ti, tj = ij[t, 0], ij[t, 1]
            stale = moved[o] or signal[t] != signal[t]  # its UAV moved (or the signal is unknown)
            if stale and gather:  # the signal at its UAV's node (as power_at)
                signal[t] = flat[pos[o, 2] * plane + abs(ti - pos[o, 0]) * row + abs(tj - pos[o, 1])]
            elif stale:
                signal[t] = power_at(model, pos[o, 0], pos[o, 1], pos[o, 2], t)
            sig = signal[t]
            g = gamma[o]
            verdict = -1  # +1 served, 0 not, -1 the bounds cannot tell
            if g > 0.0 and sig > 0.0:
                limit = sig * inv_gamma[o]  # served iff interference + noise <= limit
                bound = limit * (1.0 + PRUNE_MARGIN)
                partial = tbs[t] + noise
                if partial > bound:
                    verdict = 0
                own = near_at[o] if is_near[o] else -1  # its own UAV's place (near when in range)
                q = 0
                while verdict < 0 and q < n_near:  # the lower bound, nearest first
                    if q != own and (near_all[q] or interferes(model, index, near_ix[q], near_iy[q], t)):
                        if gather:  # power_at's entry, from a flat view (power_at here: a 25% slower step)
                            partial += flat[near_base[q] + abs(ti - near_ix[q]) * row + abs(tj - near_iy[q])]
                        else:
                            partial += power_at(model, near_ix[q], near_iy[q], near_iz[q], t)
                        if partial > bound:
                            verdict = 0
                        elif upper_exit and q > own:  # its own UAV passed: the rest at their bounds
                            verdict = bracket(partial, rest_up[q + 1], 0.0, limit, bound)
                    q += 1
                if verdict < 0 and cutoff:  # every UAV within R of t is near: partial is the sum
                    verdict = bracket(partial, 0.0, 0.0, limit, bound)
                elif verdict < 0 and rings > 0:  # the others at their rings' bounds
                    if is_near[o]:  # over the whole cell, computed at its second open target
                        undecided += 1  # (one alone is bounded as cheaply by its own rings)
                        if undecided == 2:
                            cell_up, cell_low = cell_far_bounds(model, pos, is_near, x0, y0, x1, y1, far)
                        if undecided >= 2:
                            verdict = bracket(partial, cell_up, cell_low, limit, bound)
                    if verdict < 0:  # for the target alone
                        upper, lower = target_far_bounds(model, pos, is_near, o, t, far)
                        verdict = bracket(partial, upper, lower, limit, bound)
            if verdict < 0:  # summed afresh, in the fast path's order
                verdict = 1 if sig / (fresh_interference(model, index, pos, t, o) + noise) >= g else 0
            verdicts[t] = verdict
            served[o] += verdict
        for m in range(n_near):
            is_near[near[m]] = False


@numba.njit(cache=True, nogil=True)
def cell_shares(index, n_shares):
    """Cell ranges with about equal numbers of targets: bounds (n_shares + 1,) over the cells."""
    n_cells = index.cell_start.shape[0] - 1
    n_t = index.cell_start[n_cells]
    bounds = np.empty(n_shares + 1, dtype=np.int64)
    bounds[0] = 0
    c = 0
    for s in range(1, n_shares):
        while c < n_cells and index.cell_start[c] < s * n_t // n_shares:
            c += 1
        bounds[s] = c
    bounds[n_shares] = n_cells
    return bounds


def pruned_scratch(index: SpatialIndex, n_uavs: int, n_targets: int, n_threads: int) -> PrunedScratch:
    """Scratch of the pruned evaluation for ``n_threads`` threads (their cell ranges included).

    One share of the cells on one thread; else SHARES_PER_THREAD per thread, interleaved: the
    workqueue and OpenMP layers hand each thread a block of consecutive parallel iterations, and
    iteration i of block b takes share i * n_threads + b, so that each thread's shares lie all over
    the area (another schedule changes only the balance: every share is decided once).
    """
    n_cells = int(index.cell_start.shape[0] - 1)
    n_threads = max(1, int(n_threads))
    per = SHARES_PER_THREAD if n_threads > 1 else 1
    n_shares = n_threads * per
    i = np.arange(n_shares)
    return PrunedScratch(
        cells=np.zeros((n_uavs, 2), dtype=np.int64),
        gamma=np.zeros(n_uavs),
        verdicts=np.zeros(n_targets, dtype=np.int64),
        uav_start=np.zeros(n_cells + 1, dtype=np.int64),
        uav_order=np.zeros(n_uavs, dtype=np.int64),
        counts=np.zeros((n_shares, n_uavs), dtype=np.int64),
        shares=cell_shares(index, n_shares),
        share_order=((i % per) * n_threads + i // per).astype(np.int64),
    )


@numba.njit(cache=True, nogil=True)
def pruned_begin(model, index, state, scratch, actions, stepping):
    """The step before the decisions: moves (``stepping``; else every UAV counts as moved), the
    moved UAVs' ranges and loads, the thresholds, the UAVs' cells and buckets; the served counts
    zeroed. Returns False, changing nothing, for invalid actions.
    """
    pos = state.positions
    n = pos.shape[0]
    moved = state.ints[0]
    if stepping:
        if actions.shape[0] != n:
            return False
        for a in actions:
            if a < 0 or a >= N_ACTIONS:
                return False
        fast_model.apply_moves(model, pos, actions, moved)
    else:
        for k in range(n):
            moved[k] = 1
    refresh_ranges(model, index, state, True, False)
    prepare_decisions(model, index, state, scratch)
    return True


@numba.njit(cache=True, nogil=True)
def prepare_decisions(model, index, state, scratch):
    """Thresholds from the loads, the UAVs' cells and buckets, the served counts zeroed."""
    p = model.params
    service.sinr_thresholds(p.rate_threshold_bps, p.bandwidth_hz, state.ints[2], scratch.gamma)
    uav_cells(model, index, state.positions, scratch.cells)
    bucket_uavs(index, scratch.cells, scratch.uav_start, scratch.uav_order)
    scratch.counts[:] = 0


@numba.njit(cache=True, nogil=True)
def served_total(model, state, scratch):
    """M_n, the sum of the shares' counts, and the paper's rewards; returns r_sys."""
    n_uav = state.positions.shape[0]
    served = state.ints[1]
    for n in range(n_uav):
        served[n] = 0
        for c in range(scratch.counts.shape[0]):
            served[n] += scratch.counts[c, n]
    return service.paper_rewards(served, model.m_total, state.floats[:n_uav])


@numba.njit(cache=True, nogil=True)
def pruned_end(model, state, scratch, stepping):
    """The step after the decisions: M_n, rewards and the episode's rules; returns r_sys."""
    n = state.positions.shape[0]
    r_sys = served_total(model, state, scratch)
    fl = state.floats
    t = scratch.verdicts.shape[0]
    episode.record(t, state.ints[1], fl[:n], r_sys, fl[2 * n :], fl[n : 2 * n], stepping)
    return r_sys


@numba.njit(cache=True, nogil=True)
def decide_all(model, index, state, scratch):
    """Every cell decided on the calling thread, into the first share's counts."""
    n_cells = index.cell_start.shape[0] - 1
    sc = scratch
    decide_cells(
        model, index, state, sc.gamma, sc.uav_start, sc.uav_order, 0, n_cells, sc.verdicts, sc.counts[0]
    )


@numba.njit(cache=True, nogil=True)
def evaluate_pruned(model, index, state, scratch):
    """M_n and the paper's rewards, deciding most targets by bounds; returns r_sys.

    Target t, in range of its UAV o at power S, is served when S / (I + noise) >= gamma_o, I the
    fast path's interference (the TBSs, then every other UAV in index order; within the cutoff
    if one is set). The UAVs near t's cell, nearest first, interfere most: their partial sum is
    a lower bound of I (any subset of the UAVs gives one; the cells only make it fast), so once
    it passes S / gamma_o - noise by a relative margin of PRUNE_MARGIN, t is not served whatever
    the others add. With a cutoff every UAV within R of t is near, so the partial sum is I. Without
    one, where the model has a power table, the near UAVs' sum plus every other UAV at the upper
    (lower) bound of its ring (:func:`far_bound_table`) bounds I from above (below): within the
    limit (past it) by the same margin, t is served (not served). Only where the bounds cannot
    tell is I summed afresh in the fast path's order, and the fast path's test decides: the served
    counts are the fast path's exactly.

    Reads ``signal``, ``in_range`` and the loads (refreshes the signal of the moved UAVs'
    targets), never ``total``. ``scratch`` (:func:`pruned_scratch`). This is the serial
    evaluation; :class:`SpatialBackend` shares the cells out between numba's threads on large
    deployments (:func:`pruned_step_parallel`; each target is decided alone, so the outcome does
    not depend on the thread count).
    """
    prepare_decisions(model, index, state, scratch)
    decide_all(model, index, state, scratch)
    return served_total(model, state, scratch)


@numba.njit(cache=True, nogil=True)
def pruned_step(model, index, state, scratch, actions, stepping):
    """One joint step (``stepping``) or a placement, on the calling thread; returns r_sys, or NaN
    (changing nothing) for invalid actions."""
    if not pruned_begin(model, index, state, scratch, actions, stepping):
        return np.nan
    decide_all(model, index, state, scratch)
    return pruned_end(model, state, scratch, stepping)


@numba.njit(parallel=True, cache=True, nogil=True)
def pruned_step_parallel(bundle, actions, stepping):
    """:func:`pruned_step` with the decisions shared out: the cell ranges ``scratch.shares[c]``..
    ``[c + 1]`` (SHARES_PER_THREAD per thread, in ``scratch.share_order``), each counting into its
    own row of ``scratch.counts``.

    ``bundle`` is a typed list holding (model, index, state, scratch): numba's parallel loops take
    records of records only inside a list. Called from Python (a compiled caller of a parallel
    loop cannot be cached on disk): one call a step.
    """
    model, index, state, scratch = bundle[0]
    if not pruned_begin(model, index, state, scratch, actions, stepping):
        return np.nan
    for i in numba.prange(scratch.share_order.shape[0]):
        m, ix, st, sc = bundle[0]
        c = sc.share_order[i]
        decide_cells(
            m,
            ix,
            st,
            sc.gamma,
            sc.uav_start,
            sc.uav_order,
            sc.shares[c],
            sc.shares[c + 1],
            sc.verdicts,
            sc.counts[c],
        )
    return pruned_end(model, state, scratch, stepping)
