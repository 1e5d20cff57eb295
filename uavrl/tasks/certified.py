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
the targets it serves, s_n; it holds the placements whose counts s_n all lie in their intervals.
Three facts make a box's value an upper bound on every placement in it:

1. **Alone counts.** c_n(v), the targets n serves from v with no UAV interfering (the TBSs and the
   noise kept), is >= what n serves from v in any placement (interference only lowers a SINR;
   L_n(v) does not depend on the other UAVs). So in a box, UAV n stands on a node with
   c_n(v) >= lo_n: its *eligible* nodes.
2. **Interference floors.** Whatever eligible node UAV m stands on, its power at target j is at
   least floor_m(j) = min over m's eligible nodes of P_m(u, j). The power falls with the distance
   at every level (checked on the model's power table before anything is computed, else no bound
   is given), so the minimum over a set of nodes is at the set's farthest point from j, which is
   a vertex of the set's convex hull. The nodes are grouped in tiles (``TILE`` x ``TILE`` nodes of
   one level); the hull of the eligible tiles' bounding-box corners holds every eligible node, and
   the power at the farthest of its vertices is <= the power at every eligible node (a corner that
   is no node only lowers the floor). Beyond d_thruav a silent UAV puts 0 there, and so does the
   floor.
3. **Per-UAV maxima.** With every other UAV's power replaced by its floor, UAV n serves at most
   F_n = max over its eligible nodes v of #{own j within d_thruav of v :
   P_n(v, j) >= gamma(L_n(v)) (I_tbs(j) + N_0 + sum_(m != n) floor_m(j))}
   (exact, node by node), so s_n <= min(hi_n, F_n), and the box holds no placement when F_n < lo_n.

The box's value is sum_n min(hi_n, F_n). The root box ([0, max_v c_n(v)] for every n) holds every
placement; its value is the interference-free bound (:func:`uavrl.tasks.planner.interference_free_bound`).
A box is split in two by halving one UAV's interval; the two children hold every placement of the
parent, so the largest value over the open boxes stays an upper bound. A box whose intervals are
single counts is *propagated*: UAV n's eligible nodes shrink to those that still serve lo_n
under the floors of the others (any placement of the box keeps its UAVs there, by fact 3 applied
node by node), the floors are recomputed from the smaller sets, and so on until nothing changes
(at most ``PROPAGATION_ROUNDS`` rounds); a propagated point box's value is final. The search pops
the box of largest value first and stops when that box is final, when it is no more than the best
placement found (then that placement is optimal), or at its budget; the answer is the largest
value left open (or the best placement found, when that is larger). A placement is found at every
propagated box (each UAV on its best node there) and evaluated by the simulator's own
evaluation.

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

BOUND_VERSION = 1
"""Bumped whenever the search or its budgets change (invalidates cached bounds)."""
TILE = 4
"""Side of a tile (nodes), the unit the interference floors and the propagation work on."""
SLACK = 1.0 - 1e-9
"""Relative slack of every SINR test, in favour of serving."""
PROPAGATION_ROUNDS = 6
"""Most rounds of one box's propagation."""
MAX_SPLITS = 20_000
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


@numba.njit(cache=True, nogil=True)
def _best_served(model, own, nodes, counts, lo, extra):
    """(most own targets served over the nodes with alone count >= lo, its node index), the
    nodes sorted by alone count, largest first (the scan stops once no node can do better)."""
    best = -1
    arg = -1
    for k in range(nodes.shape[0]):
        c = counts[k]
        if c < lo or c <= best:
            break
        s = _served_from(model, own, nodes[k, 0], nodes[k, 1], nodes[k, 2], extra)
        if s > best:
            best = s
            arg = k
    return best, arg


@numba.njit(cache=True, nogil=True)
def _propagate(model, own, nodes, counts, node_tile, lo, extra, ok_in, ok_out):
    """ok_out[u]: tile u (eligible in ``ok_in``) holds a node serving >= lo under ``extra``.
    Returns the number of nodes evaluated."""
    for u in range(ok_out.shape[0]):
        ok_out[u] = False
    work = 0
    for k in range(nodes.shape[0]):
        if counts[k] < lo:
            break
        u = node_tile[k]
        if ok_out[u] or not ok_in[u]:
            continue
        work += 1
        if _served_from(model, own, nodes[k, 0], nodes[k, 1], nodes[k, 2], extra) >= lo:
            ok_out[u] = True
    return work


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


class _Instance:
    """One layout's nodes, alone counts and tiles."""

    def __init__(self, sim: Simulator, nodes: Sequence[NDArray[np.int64]] | None = None):
        self.sim = sim
        self.model = model = fast_model(sim)
        if sim.deployment.association != "cluster":
            raise ValueError("the certified bound is written for cluster association")
        if not model.params.use_table or not power_falls_with_distance(model):
            raise ValueError("the certified bound needs a tabulated power that falls with the distance")
        self.n, self.t = sim.n_uavs, sim.n_targets
        levels = np.arange(sim.grid.n_levels, dtype=np.int64)
        owner = model.target_owner
        self.own = [np.flatnonzero(owner == k).astype(np.int64) for k in range(self.n)]
        self.nodes, self.counts, self.node_tile, self.tiles = [], [], [], []
        nodes_of = nodes
        for k in range(self.n):
            nodes = _nodes(sim.masks.cells(k), levels) if nodes_of is None else np.asarray(nodes_of[k])
            nodes = np.ascontiguousarray(nodes, dtype=np.int64).reshape(-1, 3)
            counts = np.empty(len(nodes), dtype=np.int64)
            _alone_counts(model, self.own[k], nodes, counts)
            order = np.argsort(-counts, kind="stable")
            nodes, counts = np.ascontiguousarray(nodes[order]), np.ascontiguousarray(counts[order])
            tx, ty = nodes[:, 0] // TILE, nodes[:, 1] // TILE
            key = (nodes[:, 2] * (tx.max() + 1) + tx) * (ty.max() + 1) + ty  # sorted by level first
            keys, tile = np.unique(key, return_inverse=True)
            n_tiles = len(keys)
            x0 = np.full(n_tiles, np.iinfo(np.int64).max)
            y0 = x0.copy()
            x1 = np.full(n_tiles, -1)
            y1 = x1.copy()
            cmax = x1.copy()
            z = np.zeros(n_tiles, dtype=np.int64)
            np.minimum.at(x0, tile, nodes[:, 0])
            np.maximum.at(x1, tile, nodes[:, 0])
            np.minimum.at(y0, tile, nodes[:, 1])
            np.maximum.at(y1, tile, nodes[:, 1])
            np.maximum.at(cmax, tile, counts)
            z[tile] = nodes[:, 2]
            self.nodes.append(nodes)
            self.counts.append(counts)
            self.node_tile.append(np.ascontiguousarray(tile.astype(np.int64)))
            self.tiles.append((x0, x1, y0, y1, z, cmax))
        self.work = 0

    def floor(self, k: int, ok: NDArray[np.bool_]) -> NDArray[np.float64] | None:
        out = np.empty(self.t)
        x0, x1, y0, y1, z, _ = self.tiles[k]
        return out if _floor(self.model, x0, x1, y0, y1, z, ok, out) else None

    def extra(self, floors: NDArray[np.float64], k: int) -> NDArray[np.float64]:
        out = np.zeros(self.t)
        for m in range(self.n):
            if m != k:
                out += floors[m]
        return out

    def best(self, k: int, lo: int, floors: NDArray[np.float64]) -> tuple[int, int]:
        s, arg = _best_served(
            self.model, self.own[k], self.nodes[k], self.counts[k], lo, self.extra(floors, k)
        )
        return int(s), int(arg)


@dataclass
class _Box:
    lo: NDArray[np.int64]
    hi: NDArray[np.int64]
    floors: NDArray[np.float64]
    args: NDArray[np.int64]
    value: int
    final: bool = False


def _value(inst: _Instance, lo, hi, floors) -> _Box | None:
    """The box's value (fact 3) from its floors; None when it holds no placement."""
    hi = hi.copy()
    args = np.zeros(inst.n, dtype=np.int64)
    for k in range(inst.n):
        f, args[k] = inst.best(k, int(lo[k]), floors)
        if f < lo[k]:
            return None
        hi[k] = min(hi[k], f)
    return _Box(lo, hi, floors, args, int(hi.sum()))


def _root(inst: _Instance) -> _Box:
    lo = np.zeros(inst.n, dtype=np.int64)
    hi = np.array([c[0] if len(c) else 0 for c in inst.counts], dtype=np.int64)
    floors = np.zeros((inst.n, inst.t))
    for k in range(inst.n):
        f = inst.floor(k, np.ones(len(inst.tiles[k][0]), dtype=bool))
        floors[k] = f if f is not None else 0.0
    box = _value(inst, lo, hi, floors)
    assert box is not None
    return box


def _split(inst: _Instance, box: _Box) -> list[_Box]:
    """The two children of ``box``: UAV k's interval halved (k: the widest interval)."""
    k = int(np.argmax(box.hi - box.lo))
    mid = (int(box.lo[k]) + int(box.hi[k]) + 1) // 2
    out = []
    for a, b in ((int(box.lo[k]), mid - 1), (mid, int(box.hi[k]))):
        lo, hi = box.lo.copy(), box.hi.copy()
        lo[k], hi[k] = a, b
        floors = box.floors.copy()
        f = inst.floor(k, inst.tiles[k][5] >= a)
        if f is None:
            continue
        floors[k] = f
        child = _value(inst, lo, hi, floors)
        if child is not None:
            out.append(child)
    return out


def _propagate_box(inst: _Instance, box: _Box) -> _Box | None:
    """The point box ``box`` with its eligible tiles shrunk to a fixed point (see the module
    docstring); None when it holds no placement."""
    ok = [inst.tiles[k][5] >= box.lo[k] for k in range(inst.n)]
    floors = box.floors.copy()
    for _ in range(PROPAGATION_ROUNDS):
        changed = False
        for k in range(inst.n):
            new = np.empty_like(ok[k])
            inst.work += _propagate(
                inst.model,
                inst.own[k],
                inst.nodes[k],
                inst.counts[k],
                inst.node_tile[k],
                int(box.lo[k]),
                inst.extra(floors, k),
                ok[k],
                new,
            )
            if not new.any():
                return None
            changed |= bool((new != ok[k]).any())
            ok[k] = new
        for k in range(inst.n):
            f = inst.floor(k, ok[k])
            assert f is not None
            floors[k] = f
        if not changed:
            break
    out = _value(inst, box.lo, box.hi, floors)
    if out is not None:
        out.final = True
    return out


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
        max_splits, max_propagations: the search's budget (boxes split, boxes propagated); the
            result is a bound whatever the budget, a tighter one with more.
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
    while heap and served is None:
        box = heap[0][2]
        if box.value <= max(lower, best_found):
            break  # no open box beats a known placement: that one is optimal
        if box.final:
            served = box.value  # the relaxation's optimum
        elif (box.hi == box.lo).all():
            if props >= max_propagations:
                served, complete = box.value, False
                break
            heapq.heappop(heap)
            props += 1
            out = _propagate_box(inst, box)
            if out is not None:
                pos = np.array([inst.nodes[k][out.args[k]] for k in range(inst.n)], dtype=np.int64)
                if len({tuple(p) for p in pos}) == inst.n:
                    found = int(sim.evaluate_at(pos).sum())
                    if found > best_found:
                        best_found, best_pos = found, pos
                heapq.heappush(heap, (-out.value, next(tie), out))
        elif splits >= max_splits:
            served, complete = box.value, False
        else:
            heapq.heappop(heap)
            splits += 1
            for child in _split(inst, box):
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
