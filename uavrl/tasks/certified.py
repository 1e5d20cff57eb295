"""A certified upper bound on the coverage of the best joint placement (static world, cluster association).

The problem. UAV n stands on a node v_n of its area A_n (every allowed (x, y) node, every altitude
level). Target j of UAV n's cluster is served when it is within d_thruav of v_n and (eq. 15-16)

    P_n(v_n, j) >= gamma(L_n(v_n)) (I_tbs(j) + N_0 + sum_(m != n) P_m(v_m, j)),

where L_n(v) is the number of n's targets within d_thruav of v (its load), gamma(L) =
2^(rate_th L / B) - 1 (:func:`uavrl.engine.service.sinr_threshold`), P_m(u, j) the A2G power of a
UAV at u at target j (W) and I_tbs(j) the working TBSs' power there. The coverage is the number of
served targets over T. The planner's search finds a good placement (a lower bound); this module
proves an upper bound on every placement.

The bound is a branch and bound over *boxes*. A box gives every UAV n an interval [lo_n, hi_n] of
the targets it serves, s_n, and a set of *tiles* (``TILE`` x ``TILE`` nodes of one level) it
stands in; it holds the placements whose counts s_n all lie in their intervals and whose UAVs all
stand in their tiles. Three facts make a box's value an upper bound on every placement in it:

1. **Alone counts.** c_n(v), the targets n serves from v with no UAV interfering (the TBSs and the
   noise kept), is >= what n serves from v in any placement (interference only lowers a SINR;
   L_n(v) does not depend on the other UAVs). So in a box, UAV n stands on a node of its tiles
   with c_n(v) >= lo_n: its *eligible* nodes.
2. **Interference floors.** Whatever eligible node UAV m stands on, its power at target j is at
   least floor_m(j) = min over m's eligible nodes of P_m(u, j). The power falls with the distance
   at every level (checked on the model's power table before anything is computed, else no bound
   is given), so the minimum over a set of nodes is at the set's farthest point from j, which is
   a vertex of the set's convex hull. The hull of the box's tiles' bounding-box corners holds
   every eligible node, and the power at the farthest of its vertices is <= the power at every
   eligible node (a corner that is no node only lowers the floor). Beyond d_thruav a silent UAV
   puts 0 there, and so does the floor.
3. **Per-UAV maxima.** With every other UAV's power replaced by its floor, UAV n serves at most
   F_n = max over its eligible nodes v of #{own j within d_thruav of v :
   P_n(v, j) >= gamma(L_n(v)) (I_tbs(j) + N_0 + sum_(m != n) floor_m(j))}
   (exact: node by node, the nodes skipped only where a tile's or a block's upper bound says
   none of theirs can do better), so s_n <= min(hi_n, F_n), and the box holds no placement when
   F_n < lo_n.

A tile's (or a block of ``BLOCK`` x ``BLOCK`` tiles') upper bound on what any of its nodes
serves under given floors: a node is no nearer to a target than the tile's box, so its power
there is at most the power at the box's nearest node offset, it is in range only if the box's
nearest point is, and its load is >= the tile's least load, so its threshold >= gamma of it; and
the count is <= the tile's best alone count. A tile of UAV n whose bound is below lo_n holds no
node of a placement of the box and is dropped (the *filter*, ``FILTER_ROUNDS`` rounds, the
floors recomputed from the smaller sets).

The box's value is sum_n min(hi_n, F_n). The root box ([0, max_v c_n(v)] and every tile, for
every n) holds every placement; its value is the interference-free bound
(:func:`uavrl.tasks.planner.interference_free_bound`). A box is split in two by halving one
UAV's interval (the widest) or by cutting one UAV's tiles in two along the axis (x, y or height)
where they spread most (the UAV whose tiles spread most: *spatial branching*, which tightens the
floors where the counts do not pin a UAV down, e.g. where almost every node serves almost every
target alone); both splits are tried and the one whose larger child value is least is kept. The
two children hold every placement of the parent, so the largest value over the open boxes stays
an upper bound. A box whose intervals are single counts is *propagated*: UAV n's tiles shrink to
those holding a node that still serves lo_n under the floors of the others (any placement of the
box keeps its UAVs there, by fact 3 applied node by node), the floors are recomputed from the
smaller sets, and so on until nothing changes (at most ``PROPAGATION_ROUNDS`` rounds). The
search pops the box of largest value first and stops when nothing is left to split (a
propagated point box on one tile per UAV), when that box is no more than the best placement
found (then that placement is optimal), or at its budget; the answer is the largest value left
open (or the best placement found, when that is larger). A placement is found at every box
(each UAV on its best node there) and evaluated by the simulator's own evaluation.

Two UAVs on one node are allowed here (a relaxation: it can only raise the bound). Every SINR test
is made with a relative slack of 1e-9 in favour of serving, so rounding can only raise the bound.
Tested against exhaustive search on small instances (``tests/test_certified_bound.py``).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine import service
from uavrl.engine.simulator import Simulator
from uavrl.tasks.planner import _nodes, fast_model

BOUND_VERSION = 2
"""Bumped whenever the search or its budgets change (invalidates cached bounds)."""
TILE = 4
"""Most nodes on a side of a tile, the unit the interference floors, the filters and the splits
work on."""
TILE_SPAN_M = 80.0
"""Widest side of a tile (m): on a coarse grid a tile has fewer nodes (one node above 80 m), so
the spatial splits reach single nodes, where a point box's value is the placement's own count."""
SPATIAL_TRIED = 1
"""Spatial splits tried at each box (beside the count split), for the UAVs whose tiles spread most."""
BLOCK = 4
"""Side of a block (tiles): the tiles' upper bounds are computed only in blocks whose own bound
can matter."""
SLACK = 1.0 - 1e-9
"""Relative slack of every SINR test, in favour of serving."""
PROPAGATION_ROUNDS = 6
"""Most rounds of a point box's propagation (tiles filtered node by node)."""
FILTER_ROUNDS = 1
"""Most rounds of the other boxes' filter (by the tiles' upper bounds only)."""
MAX_SPLITS = 150
"""Default budget: boxes split."""
MAX_PROPAGATIONS = 150
"""Default budget: boxes propagated."""


@dataclass(frozen=True)
class CoverageBound:
    """What :func:`coverage_bound` proved.

    Attributes:
        served: an upper bound on the targets any placement serves.
        coverage: ``served`` / targets (a coverage fraction).
        interference_free: the root box's value (each UAV alone; the interference-free bound).
        found: the most targets served by a placement found on the way (a lower bound, evaluated by
            the simulator), and ``positions`` that placement ((N, 3) nodes).
        optimal: whether the search proved ``found`` optimal (``served == found``).
        splits: boxes split; propagations: boxes propagated.
        complete: whether the search ended before its budget (the value is then the relaxation's
            own optimum; with False it is still a bound, a looser one).
    """

    served: int
    coverage: float
    interference_free: int
    found: int
    positions: NDArray[np.int64]
    optimal: bool
    splits: int
    propagations: int
    complete: bool


@numba.njit(cache=True, nogil=True)
def _served_from(model, own, ix, iy, iz, extra):
    """Own targets (indices ``own``) UAV-at-(ix, iy, iz) serves with ``extra`` (W) added to each
    target's interference (the simulator's expressions; the SINR test with :data:`SLACK`)."""
    p = model.params
    cell = p.cell_m
    dz = model.z_levels_m[iz] - p.ue_height_m
    dz2 = dz * dz
    load = 0
    for i in range(own.shape[0]):
        t = own[i]
        dx = model.targets_xy[t, 0] - ix * cell
        dy = model.targets_xy[t, 1] - iy * cell
        if dx * dx + dy * dy + dz2 <= p.coverage2_m2:
            load += 1
    if load == 0:
        return 0
    gamma = service.sinr_threshold(p.rate_threshold_bps, load, p.bandwidth_hz)
    plane = model.power_table[iz]
    count = 0
    for i in range(own.shape[0]):
        t = own[i]
        dx = model.targets_xy[t, 0] - ix * cell
        dy = model.targets_xy[t, 1] - iy * cell
        if dx * dx + dy * dy + dz2 > p.coverage2_m2:
            continue
        power = plane[abs(model.targets_ij[t, 0] - ix), abs(model.targets_ij[t, 1] - iy)]
        if power >= gamma * (model.tbs_interference_w[t] + extra[t] + p.noise_w) * SLACK:
            count += 1
    return count


@numba.njit(cache=True, nogil=True)
def _alone_counts(model, own, nodes, out):
    """out[k] = c_n(nodes[k]): own targets served with no UAV interfering."""
    extra = np.zeros(model.targets_xy.shape[0])
    for k in range(nodes.shape[0]):
        out[k] = _served_from(model, own, nodes[k, 0], nodes[k, 1], nodes[k, 2], extra)


@numba.njit(cache=True, nogil=True, inline="always")
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@numba.njit(cache=True, nogil=True)
def _floor(model, tx0, tx1, ty0, ty1, tz, ok, out):
    """out[t] = a lower bound on the power (W) at target t of a UAV on any node of its eligible
    tiles (``ok``; tiles sorted by level): the power at the farthest vertex of the hull of the
    tiles' corners, per level, the least over the levels. Returns False when no tile is eligible."""
    p = model.params
    cell = p.cell_m
    nt = model.targets_xy.shape[0]
    for t in range(nt):
        out[t] = np.inf
    nu = tx0.shape[0]
    px = np.empty(4 * nu, dtype=np.int64)
    py = np.empty(4 * nu, dtype=np.int64)
    hx = np.empty(8 * nu + 2, dtype=np.int64)
    hy = np.empty(8 * nu + 2, dtype=np.int64)
    any_ok = False
    start = 0
    while start < nu:
        z = tz[start]
        end = start
        while end < nu and tz[end] == z:
            end += 1
        m = 0
        for u in range(start, end):
            if ok[u]:
                px[m] = tx0[u]
                py[m] = ty0[u]
                px[m + 1] = tx0[u]
                py[m + 1] = ty1[u]
                px[m + 2] = tx1[u]
                py[m + 2] = ty0[u]
                px[m + 3] = tx1[u]
                py[m + 3] = ty1[u]
                m += 4
        if m > 0:
            any_ok = True
            order = np.argsort(px[:m] * (1 << 24) + py[:m])
            h = 0  # Andrew's monotone chain: the lower hull, then the upper
            for q in range(m):
                i = order[q]
                while h >= 2 and _cross(hx[h - 2], hy[h - 2], hx[h - 1], hy[h - 1], px[i], py[i]) <= 0:
                    h -= 1
                hx[h] = px[i]
                hy[h] = py[i]
                h += 1
            lower = h + 1
            for q in range(m - 2, -1, -1):
                i = order[q]
                while h >= lower and _cross(hx[h - 2], hy[h - 2], hx[h - 1], hy[h - 1], px[i], py[i]) <= 0:
                    h -= 1
                hx[h] = px[i]
                hy[h] = py[i]
                h += 1
            if h > 1:
                h -= 1  # the last point repeats the first
            plane = model.power_table[z]
            dz = model.z_levels_m[z] - p.ue_height_m
            for t in range(nt):
                ix = model.targets_ij[t, 0]
                iy = model.targets_ij[t, 1]
                far = -1
                far_d = -1
                for q in range(h):
                    d = (hx[q] - ix) * (hx[q] - ix) + (hy[q] - iy) * (hy[q] - iy)
                    if d > far_d:
                        far_d = d
                        far = q
                power = plane[abs(hx[far] - ix), abs(hy[far] - iy)]
                if p.silent_far:
                    dx = model.targets_xy[t, 0] - hx[far] * cell
                    dy = model.targets_xy[t, 1] - hy[far] * cell
                    if dx * dx + dy * dy + dz * dz > p.coverage2_m2:
                        power = 0.0
                if power < out[t]:
                    out[t] = power
        start = end
    return any_ok


TIE_RTOL = 1e-12
"""Largest relative spread of the power over offsets at one distance (rounding), far below
:data:`SLACK`'s, which absorbs it."""


def power_falls_with_distance(model: Any) -> bool:
    """Whether the power table falls (never rises) with the horizontal offset at every level:
    what the interference floors' farthest-point argument needs. Offsets at one distance (e.g.
    (0, 5) and (3, 4)) must hold one power (to :data:`TIE_RTOL`), since the floor may take either
    for the other; each distance's least power must be >= the next distance's largest."""
    table = model.power_table
    i, j = np.meshgrid(np.arange(table.shape[1]), np.arange(table.shape[2]), indexing="ij")
    d2 = (i * i + j * j).ravel()
    order = np.argsort(d2, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(d2[order]) > 0])
    for z in range(table.shape[0]):
        v = table[z].ravel()[order]
        high, low = np.maximum.reduceat(v, starts), np.minimum.reduceat(v, starts)
        if np.any(high[1:] > low[:-1]) or np.any(high - low > TIE_RTOL * np.abs(high)):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _box_upper(model, own, geo, u, extra, need):
    """min(need, >= the own targets any node of box ``u`` of ``geo`` (rows x0, x1, y0, y1, level, least
    load, best alone count) serves with ``extra`` (W) added to each target's interference.

    Every node of the box is no nearer to a target than the box's nearest point (so its power
    there is at most the power at that offset, the power falling with the distance), is in range
    only if that point is, and has a load >= the box's least load (so a threshold >= gamma of it);
    the count is also <= the box's best alone count. The count stops at ``need``)."""
    p = model.params
    cell = p.cell_m
    x0, x1, y0, y1, z = geo[u, 0], geo[u, 1], geo[u, 2], geo[u, 3], geo[u, 4]
    gamma = service.sinr_threshold(p.rate_threshold_bps, max(geo[u, 5], 1), p.bandwidth_hz)
    dz = model.z_levels_m[z] - p.ue_height_m
    dz2 = dz * dz
    plane = model.power_table[z]
    c = 0
    for i in range(own.shape[0]):
        t = own[i]
        tx = model.targets_xy[t, 0]
        ty = model.targets_xy[t, 1]
        dx = tx - min(max(tx, x0 * cell), x1 * cell)
        dy = ty - min(max(ty, y0 * cell), y1 * cell)
        if dx * dx + dy * dy + dz2 > p.coverage2_m2:
            continue
        ix = model.targets_ij[t, 0]
        iy = model.targets_ij[t, 1]
        ox = x0 - ix if ix < x0 else (ix - x1 if ix > x1 else 0)
        oy = y0 - iy if iy < y0 else (iy - y1 if iy > y1 else 0)
        if plane[ox, oy] >= gamma * (model.tbs_interference_w[t] + extra[t] + p.noise_w) * SLACK:
            c += 1
            if c >= need:
                break
    return min(c, geo[u, 6])


@numba.njit(cache=True, nogil=True)
def _block_uppers(model, own, tgeo, bgeo, block_start, block_tiles, ok, lo, extra, need):
    """Per block: -1 when none of its tiles is in ``ok`` with a best alone count >= lo, else
    :func:`_box_upper` of the block's box."""
    out = np.full(bgeo.shape[0], -1, dtype=np.int64)
    for b in range(bgeo.shape[0]):
        live = False
        for r in range(block_start[b], block_start[b + 1]):
            u = block_tiles[r]
            if ok[u] and tgeo[u, 6] >= lo:
                live = True
                break
        if live:
            out[b] = _box_upper(model, own, bgeo, b, extra, need)
    return out


@numba.njit(cache=True, nogil=True)
def _tile_uppers(model, own, tgeo, block_start, block_tiles, ok, lo, extra, b, need):
    """(tiles of block b, their :func:`_box_upper`; -1 for a tile not in ``ok`` or with every
    alone count below lo)."""
    tiles = block_tiles[block_start[b] : block_start[b + 1]]
    up = np.full(tiles.shape[0], -1, dtype=np.int64)
    for i in range(tiles.shape[0]):
        u = tiles[i]
        if ok[u] and tgeo[u, 6] >= lo:
            up[i] = _box_upper(model, own, tgeo, u, extra, need)
    return tiles, up


@numba.njit(cache=True, nogil=True)
def _best_in_tiles(
    model, own, nodes, counts, tgeo, tile_start, tile_nodes, bgeo, block_start, block_tiles, ok, lo, extra
):
    """(most own targets served under ``extra`` over the nodes with alone count >= lo in the
    tiles of ``ok``, its node index; -1, -1 when none): blocks, then their tiles, by upper bound,
    largest first, and a tile's nodes by alone count (every scan stops once nothing left can do
    better), so the maximum is exact."""
    big = own.shape[0] + 1
    bup = _block_uppers(model, own, tgeo, bgeo, block_start, block_tiles, ok, lo, extra, big)
    border = np.argsort(-bup)
    best = -1
    arg = -1
    for q in range(border.shape[0]):
        b = border[q]
        if bup[b] <= best or bup[b] < lo or bup[b] < 0:
            break
        tiles, up = _tile_uppers(model, own, tgeo, block_start, block_tiles, ok, lo, extra, b, big)
        torder = np.argsort(-up)
        for w in range(torder.shape[0]):
            i = torder[w]
            if up[i] <= best or up[i] < lo or up[i] < 0:
                break
            u = tiles[i]
            for r in range(tile_start[u], tile_start[u + 1]):
                k = tile_nodes[r]
                c = counts[k]
                if c < lo or c <= best:
                    break
                s = _served_from(model, own, nodes[k, 0], nodes[k, 1], nodes[k, 2], extra)
                if s > best:
                    best = s
                    arg = k
    return best, arg


@numba.njit(cache=True, nogil=True)
def _filter_tiles(
    model,
    own,
    nodes,
    counts,
    tgeo,
    tile_start,
    tile_nodes,
    bgeo,
    block_start,
    block_tiles,
    ok,
    lo,
    extra,
    exact,
    out,
):
    """out[u]: tile u of ``ok`` may hold a node serving >= lo under ``extra``: its upper bound
    (and its block's) is >= lo and, with ``exact``, one of its nodes with alone count >= lo does
    serve lo. Returns the nodes evaluated."""
    for u in range(out.shape[0]):
        out[u] = ok[u] and lo <= 0
    if lo <= 0:
        return 0
    work = 0
    bup = _block_uppers(model, own, tgeo, bgeo, block_start, block_tiles, ok, lo, extra, lo)
    for b in range(bgeo.shape[0]):
        if bup[b] < lo:
            continue
        tiles, up = _tile_uppers(model, own, tgeo, block_start, block_tiles, ok, lo, extra, b, lo)
        for i in range(tiles.shape[0]):
            if up[i] < lo:
                continue
            u = tiles[i]
            if not exact:
                out[u] = True
                continue
            for r in range(tile_start[u], tile_start[u + 1]):
                k = tile_nodes[r]
                if counts[k] < lo:
                    break
                work += 1
                if _served_from(model, own, nodes[k, 0], nodes[k, 1], nodes[k, 2], extra) >= lo:
                    out[u] = True
                    break
    return work


@numba.njit(cache=True, nogil=True)
def _loads(model, own, nodes, out):
    """out[k] = L_n(nodes[k]): own targets within d_thruav of the node."""
    p = model.params
    cell = p.cell_m
    for k in range(nodes.shape[0]):
        dz = model.z_levels_m[nodes[k, 2]] - p.ue_height_m
        load = 0
        for i in range(own.shape[0]):
            t = own[i]
            dx = model.targets_xy[t, 0] - nodes[k, 0] * cell
            dy = model.targets_xy[t, 1] - nodes[k, 1] * cell
            if dx * dx + dy * dy + dz * dz <= p.coverage2_m2:
                load += 1
        out[k] = load


class _Instance:
    """One layout's nodes, alone counts, loads and tiles."""

    def __init__(self, sim: Simulator, nodes: Sequence[NDArray[np.int64]] | None = None):
        self.sim = sim
        self.model = model = fast_model(sim)
        if sim.deployment.association != "cluster":
            raise ValueError("the certified bound is written for cluster association")
        if not model.params.use_table or not power_falls_with_distance(model):
            raise ValueError("the certified bound needs a tabulated power that falls with the distance")
        self.n, self.t = sim.n_uavs, sim.n_targets
        self.side = max(1, min(TILE, int(TILE_SPAN_M // sim.grid.cell_m)))
        levels = np.arange(sim.grid.n_levels, dtype=np.int64)
        owner = model.target_owner
        self.own = [np.flatnonzero(owner == k).astype(np.int64) for k in range(self.n)]
        self.nodes, self.counts, self.node_tile, self.tiles = [], [], [], []
        self.tgeo, self.tile_start, self.tile_nodes, self.centres = [], [], [], []
        self.bgeo, self.block_start, self.block_tiles = [], [], []
        nodes_of = nodes
        for k in range(self.n):
            nodes = _nodes(sim.masks.cells(k), levels) if nodes_of is None else np.asarray(nodes_of[k])
            nodes = np.ascontiguousarray(nodes, dtype=np.int64).reshape(-1, 3)
            counts = np.empty(len(nodes), dtype=np.int64)
            _alone_counts(model, self.own[k], nodes, counts)
            order = np.argsort(-counts, kind="stable")
            nodes, counts = np.ascontiguousarray(nodes[order]), np.ascontiguousarray(counts[order])
            loads = np.empty(len(nodes), dtype=np.int64)
            _loads(model, self.own[k], nodes, loads)
            tx, ty = nodes[:, 0] // self.side, nodes[:, 1] // self.side
            key = (nodes[:, 2] * (tx.max() + 1) + tx) * (ty.max() + 1) + ty  # sorted by level first
            keys, tile = np.unique(key, return_inverse=True)
            tile = tile.astype(np.int64).reshape(-1)
            n_tiles = len(keys)
            x0 = np.full(n_tiles, np.iinfo(np.int64).max)
            y0 = x0.copy()
            lmin = x0.copy()
            x1 = np.full(n_tiles, -1)
            y1 = x1.copy()
            cmax = x1.copy()
            z = np.zeros(n_tiles, dtype=np.int64)
            np.minimum.at(x0, tile, nodes[:, 0])
            np.maximum.at(x1, tile, nodes[:, 0])
            np.minimum.at(y0, tile, nodes[:, 1])
            np.maximum.at(y1, tile, nodes[:, 1])
            np.maximum.at(cmax, tile, counts)
            np.minimum.at(lmin, tile, loads)
            z[tile] = nodes[:, 2]
            by_tile = np.argsort(tile, kind="stable")  # a tile's nodes keep the count order
            self.nodes.append(nodes)
            self.counts.append(counts)
            self.node_tile.append(np.ascontiguousarray(tile))
            self.tiles.append((x0, x1, y0, y1, z, cmax))
            tgeo = np.column_stack([x0, x1, y0, y1, z, lmin, cmax]).astype(np.int64)
            self.tgeo.append(tgeo)
            self.tile_nodes.append(np.ascontiguousarray(by_tile.astype(np.int64)))
            self.tile_start.append(np.searchsorted(tile[by_tile], np.arange(n_tiles + 1)).astype(np.int64))
            self._blocks(tgeo)
            cell = sim.grid.cell_m
            self.centres.append(
                np.column_stack([(x0 + x1) * (cell / 2), (y0 + y1) * (cell / 2), model.z_levels_m[z]])
            )
        self.work = 0

    def _blocks(self, tgeo: NDArray[np.int64]) -> None:
        """Group the tiles in blocks of BLOCK x BLOCK tiles of one level (box: the union)."""
        bx, by = tgeo[:, 0] // (self.side * BLOCK), tgeo[:, 2] // (self.side * BLOCK)
        key = (tgeo[:, 4] * (bx.max() + 1) + bx) * (by.max() + 1) + by
        keys, block = np.unique(key, return_inverse=True)
        block = block.reshape(-1)
        nb = len(keys)
        geo = np.zeros((nb, 7), dtype=np.int64)
        geo[:, [0, 2, 5]] = np.iinfo(np.int64).max
        geo[:, [1, 3, 6]] = -1
        for col, fn in ((0, np.minimum), (1, np.maximum), (2, np.minimum), (3, np.maximum)):
            fn.at(geo[:, col], block, tgeo[:, col])
        np.minimum.at(geo[:, 5], block, tgeo[:, 5])
        np.maximum.at(geo[:, 6], block, tgeo[:, 6])
        geo[block, 4] = tgeo[:, 4]
        order = np.argsort(block, kind="stable")
        self.bgeo.append(geo)
        self.block_tiles.append(np.ascontiguousarray(order.astype(np.int64)))
        self.block_start.append(np.searchsorted(block[order], np.arange(nb + 1)).astype(np.int64))

    def _geometry(self, k: int) -> tuple[Any, ...]:
        return (
            self.nodes[k],
            self.counts[k],
            self.tgeo[k],
            self.tile_start[k],
            self.tile_nodes[k],
            self.bgeo[k],
            self.block_start[k],
            self.block_tiles[k],
        )

    def floor(self, k: int, ok: NDArray[np.bool_]) -> NDArray[np.float64] | None:
        out = np.empty(self.t)
        x0, x1, y0, y1, z, _ = self.tiles[k]
        return out if _floor(self.model, x0, x1, y0, y1, z, ok, out) else None

    def best(self, k: int, lo: int, ok: NDArray[np.bool_], extra: NDArray[np.float64]) -> tuple[int, int]:
        """(F_k: most targets UAV k serves from a node of ``ok`` with alone count >= lo under
        ``extra``, that node's index)."""
        s, arg = _best_in_tiles(self.model, self.own[k], *self._geometry(k), ok, lo, extra)
        return int(s), int(arg)

    def filter(
        self, k: int, lo: int, ok: NDArray[np.bool_], extra: NDArray[np.float64], exact: bool
    ) -> NDArray[np.bool_]:
        """The tiles of ``ok`` that may hold UAV k serving >= lo under ``extra``."""
        out = np.empty(len(ok), dtype=np.bool_)
        self.work += _filter_tiles(self.model, self.own[k], *self._geometry(k), ok, lo, extra, exact, out)
        return out


@dataclass
class _Box:
    """The placements whose UAV n serves lo[n]..hi[n] targets from a node of its tiles ``ok[n]``
    (kept packed, as bits; the floors are computed again from them)."""

    lo: NDArray[np.int64]
    hi: NDArray[np.int64]
    bits: list[NDArray[np.uint8]]
    args: NDArray[np.int64]
    value: int
    exact: bool

    def ok(self, inst: _Instance) -> list[NDArray[np.bool_]]:
        return [np.unpackbits(b, count=len(inst.tiles[k][0])).astype(bool) for k, b in enumerate(self.bits)]


def _evaluate(
    inst: _Instance,
    lo: NDArray[np.int64],
    hi: NDArray[np.int64],
    ok: list[NDArray[np.bool_]],
    floors: NDArray[np.float64],
    exact: bool,
) -> _Box | None:
    """The box (lo, hi, ok) with its tiles filtered and its value (module docstring); None when it
    holds no placement. ``floors`` (N, T) are the floors of ``ok`` (updated in place). ``exact``:
    filter the tiles node by node (else by the tiles' upper bounds only)."""
    ok = list(ok)
    total = floors.sum(axis=0)
    for _ in range(PROPAGATION_ROUNDS if exact else FILTER_ROUNDS):
        changed = False
        for k in range(inst.n):
            extra = total - floors[k]
            if lo[k] <= 0:
                continue  # every tile may hold a node serving 0
            new = inst.filter(k, int(lo[k]), ok[k], extra, exact)
            if not new.any():
                return None
            if (new != ok[k]).any():
                changed = True
                ok[k] = new
                f = inst.floor(k, new)
                assert f is not None
                total += f - floors[k]
                floors[k] = f
        if not changed:
            break
    hi = hi.copy()
    args = np.zeros(inst.n, dtype=np.int64)
    for k in range(inst.n):
        extra = total - floors[k]
        f, args[k] = inst.best(k, int(lo[k]), ok[k], extra)
        if f < lo[k]:
            return None
        hi[k] = min(hi[k], f)
    return _Box(lo.copy(), hi, [np.packbits(m) for m in ok], args, int(hi.sum()), exact)


def _floors(inst: _Instance, ok: list[NDArray[np.bool_]]) -> NDArray[np.float64]:
    floors = np.zeros((inst.n, inst.t))
    for k in range(inst.n):
        f = inst.floor(k, ok[k])
        floors[k] = f if f is not None else 0.0
    return floors


def _root(inst: _Instance) -> _Box:
    lo = np.zeros(inst.n, dtype=np.int64)
    hi = np.array([c[0] if len(c) else 0 for c in inst.counts], dtype=np.int64)
    ok = [np.ones(len(inst.tiles[k][0]), dtype=bool) for k in range(inst.n)]
    box = _evaluate(inst, lo, hi, ok, _floors(inst, ok), exact=False)
    assert box is not None
    return box


def _halves(inst: _Instance, box: _Box, ok: list[NDArray[np.bool_]]) -> list[tuple[Any, ...]]:
    """Splits of ``box`` into two boxes that hold all its placements, the ones tried: the widest
    interval halved, and the tiles of the ``SPATIAL_TRIED`` UAVs whose tiles spread most cut in two
    along their axis (x, y or height, metres) of largest spread."""
    out = []
    width = box.hi - box.lo
    if width.max() > 0:
        k = int(np.argmax(width))
        mid = (int(box.lo[k]) + int(box.hi[k]) + 1) // 2
        top = ok[k] & (inst.tiles[k][5] >= mid)
        out.append((k, ((int(box.lo[k]), mid - 1, ok[k]), (mid, int(box.hi[k]), top))))
    spread = []
    for k in range(inst.n):
        where = np.flatnonzero(ok[k])
        if len(where) > 1:
            c = inst.centres[k][where]
            extent = c.max(axis=0) - c.min(axis=0)
            spread.append((-float(extent.max()), k, where, c, int(np.argmax(extent))))
    for _, k, where, c, axis in sorted(spread, key=lambda e: (e[0], e[1]))[:SPATIAL_TRIED]:
        order = where[np.argsort(c[:, axis], kind="stable")]
        a, b = np.zeros_like(ok[k]), np.zeros_like(ok[k])
        a[order[: len(order) // 2]] = True
        b[order[len(order) // 2 :]] = True
        lo, hi = int(box.lo[k]), int(box.hi[k])
        out.append((k, ((lo, hi, a), (lo, hi, b))))
    return out


def _children(inst: _Instance, box: _Box) -> list[_Box] | None:
    """The children of the split whose larger child value is least (each split tried: strong
    branching); None when no split is left (a point box on one tile per UAV)."""
    ok = box.ok(inst)
    floors = _floors(inst, ok)
    best, best_key = None, None
    for k, parts in _halves(inst, box, ok):
        kids = []
        for a, b, mask in parts:
            lo, hi = box.lo.copy(), box.hi.copy()
            lo[k], hi[k] = a, b
            child_ok = list(ok)
            child_ok[k] = mask
            child_floors = floors.copy()
            f = inst.floor(k, mask)
            if f is None:
                continue
            child_floors[k] = f
            child = _evaluate(inst, lo, hi, child_ok, child_floors, exact=bool((lo == hi).all()))
            if child is not None:
                kids.append(child)
        key = (max((c.value for c in kids), default=-1), sum(c.value for c in kids))
        if best_key is None or key < best_key:
            best, best_key = kids, key
    return best


def coverage_bound(
    sim: Simulator,
    max_splits: int = MAX_SPLITS,
    max_propagations: int = MAX_PROPAGATIONS,
    known: int = 0,
    nodes: Sequence[NDArray[np.int64]] | None = None,
) -> CoverageBound:
    """An upper bound on the coverage of every placement of ``sim``'s layout (module docstring).

    Args:
        sim: a simulator of the layout (not stepped).
        max_splits, max_propagations: the search's budget (boxes split, point boxes filtered node
            by node); the result is a bound whatever the budget, a tighter one with more.
        known: targets served by a placement known beforehand (e.g. the planner's): the search
            stops as soon as no open box can beat it; 0: none.
        nodes: the nodes each UAV may occupy ((K_n, 3) grid nodes per UAV); None: every node of
            its area at every level (the task's placements).

    Raises ValueError for ``nearest`` association or a power that does not fall with distance.
    """
    inst = _Instance(sim, nodes)
    root = _root(inst)
    best_found, best_pos = 0, np.zeros((inst.n, 3), dtype=np.int64)
    lower = max(int(known), 0)
    tie = itertools.count()
    heap = [(-root.value, next(tie), root)]
    splits = props = 0
    complete = True
    served = None

    def found(box: _Box) -> None:
        nonlocal best_found, best_pos
        pos = np.array([inst.nodes[k][box.args[k]] for k in range(inst.n)], dtype=np.int64)
        if len({tuple(p) for p in pos}) == inst.n:
            value = int(sim.evaluate_at(pos).sum())
            if value > best_found:
                best_found, best_pos = value, pos

    found(root)
    while heap and served is None:
        box = heap[0][2]
        if box.value <= max(lower, best_found):
            break  # no open box beats a known placement: that one is optimal
        point = bool((box.hi == box.lo).all())
        if point and not box.exact:
            if props >= max_propagations:
                served, complete = box.value, False
                break
            heapq.heappop(heap)
            props += 1
            ok = box.ok(inst)
            out = _evaluate(inst, box.lo, box.hi, ok, _floors(inst, ok), exact=True)
            if out is not None:
                found(out)
                heapq.heappush(heap, (-out.value, next(tie), out))
            continue
        if splits >= max_splits:
            served, complete = box.value, False
            break
        kids = _children(inst, box)
        if kids is None:
            served = box.value  # nothing left to split: the relaxation's optimum
            break
        heapq.heappop(heap)
        splits += 1
        for child in kids:
            found(child)
            heapq.heappush(heap, (-child.value, next(tie), child))
    if served is None:  # every open box is at most a known placement (or none is left)
        served = max(lower, best_found)
    return CoverageBound(
        served=int(served),
        coverage=served / max(inst.t, 1),
        interference_free=root.value,
        found=best_found,
        positions=best_pos,
        optimal=served == best_found,
        splits=splits,
        propagations=props,
        complete=complete,
    )


def coverage_bound_or_nan(sim: Simulator, **kwargs: Any) -> float:
    """:func:`coverage_bound`'s coverage, NaN where it gives none (``nearest`` association)."""
    try:
        return coverage_bound(sim, **kwargs).coverage
    except ValueError:
        return math.nan
