"""A step that scales with density: a spatial index, bounds that decide most targets, and
interference kept incrementally.

:class:`SpatialBackend` is a third :class:`~uavrl.engine.backend.NetworkBackend` (``backend="spatial"``)
for large deployments. Where the fast backend keeps every UAV's power at every target (N x T)
and sums N powers per target at every step, this one has two strategies, both serving exactly as
the fast path.

``strategy="pruned"`` (the default, :func:`evaluate_pruned`) keeps each target's serving power and
range (refreshed for the targets of the UAVs that moved) and decides service by bounds: the UAVs
near a target's cell, nearest first, give a lower bound of its interference that rules most
targets out after one or two terms; with a cutoff they are every UAV within R, so their sum is the
interference: a cell's targets are then bounded first by chunks (one UAV's targets in a compact box,
most ruled out whole), and each target's exact sum is closed from both sides by its chunk's bounds
of the UAVs not yet summed (:func:`decide_cells`); without one, every other UAV at the upper or lower power of
its distance ring (:func:`far_bound_table`), taken first over the whole cell and then for the
target alone, brackets the rest. Only a target the bounds cannot decide (its SINR within a few
per cent of its threshold) has its interference summed in full, in the fast path's order. On large
deployments the cells are shared out between numba's threads in one compiled call a step
(:func:`pruned_step_parallel`).
``uavrl bench --batched`` times both strategies.

``strategy="incremental"`` keeps, per target,

- ``total``: the power of every transmitter at it (the working TBSs' and the UAVs'), updated
  when a UAV moves by subtracting its power from its old node and adding it from its new one;
- ``signal`` and ``in_range``: its serving UAV's power and whether it lies within d_thruav,
  refreshed only for the targets of UAVs that moved (a UAV's targets are its cluster's: an index
  by owner);

and decides served as ``signal / (total - signal + noise) >= gamma(load)``. A step costs the
moved UAVs' power updates plus one pass over the targets, not N powers per target.

Exactness. Without a cutoff the interference is the exact sum; incremental updates drift by
rounding only, and wherever a target's SINR lies within a relative 1e-6 of its threshold the
interference is summed afresh from every UAV in the fast path's order, so the served decision is
the fast path's (tests compare served counts with the reference exactly). ``total`` is rebuilt
from scratch at every episode start and every :data:`REBUILD_EVERY` steps.

The cutoff. With ``channel.interference_range_m = R`` (off by default: the paper's model), a
UAV interferes only at targets within horizontal distance R of it; far UAVs' interference is
dropped (in this radio model it does not fall under the noise: ``uavrl bench --batched`` reports
the SINR and served-count error each R costs). For the incremental strategy the spatial index
(targets bucketed in square cells of side R, sorted by cell) finds the targets a moved UAV
touches in the 3 x 3 cells around its node, so a step costs O(moved UAVs x targets within R +
targets); the pruned one sums, per target, the UAVs within R of its cell (cells of side
R / CUTOFF_CELLS). R must be at least d_thruav (the serving link is never cut).

Targets are held in the index's order (sorted by cell, then by UAV, then in Morton order of their
nodes: the chunks), which also keeps the power-table gathers of one UAV close in memory; results are
per UAV, so the order never shows.
Association must be the paper's (by cluster); the "nearest" ablation needs every UAV per target.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np
from numba.typed import List
from numpy.typing import NDArray

from uavrl.core import threads  # noqa: F401  (threads: the fork-safe layer)
from uavrl.core.errors import ConfigError
from uavrl.engine import episode, fast_model, packing, service
from uavrl.engine.backend import NetworkBackend, read_only
from uavrl.engine.fast_model import FastModel, TbsUsersModel
from uavrl.radio.models import a2g_power_w
from uavrl.world.deployment import Deployment
from uavrl.world.grid import N_ACTIONS, AreaMasks, FlightGrid

if TYPE_CHECKING:
    from uavrl.world.hook import WorldChange

REBUILD_EVERY = 1000
"""Steps between two rebuilds of the incremental interference from scratch."""

NEAR_THRESHOLD = 1e-6
"""Relative distance of SINR to its threshold below which the interference is summed afresh."""

PRUNE_MARGIN = 1e-9
"""Relative margin by which a partial interference sum must pass a target's limit to rule it out."""

PARALLEL_TARGETS = 5000
"""Targets from which the pruned evaluation shares its cells out between numba's threads."""

SHARES_PER_THREAD = 8
"""Shares of the cells per numba thread in the parallel pruned step, each thread's interleaved over
the area: the work per cell differs (a served target's bounds cost more), and one share of the
targets per thread left one thread waiting for the other."""

CUTOFF_CELLS = 2
"""With a cutoff R, the pruned evaluation's index cells have side R / CUTOFF_CELLS: a cell's list
of UAVs (those within R of its square) covers about 1.7 times the disc of radius R (5.4 R^2), against
2.9 times (9 R^2) for the 3 x 3 cells of side R around a target's."""

EXACT_CELLS = 1
"""Without a cutoff, the pruned evaluation's cells have side d_thruav / EXACT_CELLS; its near UAVs
(those within d_thruav of the cell's square) include every in-range target's serving UAV. Smaller cells
tighten the bounds taken over a whole cell but cost more per cell: 1 was the fastest of 1, 2, 3
at 20,000 targets x 128 UAVs (and 2 the fastest of 1, 2, 3, 4 and 8 for CUTOFF_CELLS at R = 2 km)."""

CHUNK_TARGETS = 32
"""With a cutoff, the pruned evaluation groups a cell's targets of one UAV into chunks of at most
this many, in Morton order of their nodes (a compact box each), and bounds each chunk as a whole
before any target of it (:func:`decide_cells`). At 20,000 targets x 128 UAVs, R = 2 km, one thread,
each size timed against 32 in one process, step by step alternated: 16 ran 0.89x as fast, 24 0.98x,
48 and 64 1.04x each, so the size matters little between 24 and 64."""

STRATEGIES = ("pruned", "incremental")
"""How the spatial backend decides service (see the module's docstring)."""


class SpatialIndex(NamedTuple):
    """Targets in cell order, each UAV's targets, and the interference cutoff."""

    order: NDArray[np.int64]  # (T,) deployment index of the target at each position
    cell_start: NDArray[np.int64]  # (CX * CY + 1,) CSR: targets of cell c at cell_start[c]:[c+1]
    n_cells: NDArray[np.int64]  # (2,) CX, CY
    origin_m: NDArray[np.float64]  # (2,) lower corner of cell (0, 0)
    owned_start: NDArray[np.int64]  # (N + 1,) CSR over owned: targets of UAV k
    owned: NDArray[np.int64]  # (T,) target positions grouped by owner
    owned_disc: NDArray[np.float64]  # (N, 3) m: centre x, y and radius of a disc holding UAV k's targets
    params: NDArray[np.float64]  # (3,) cell side (m), cutoff R (m; inf: none), near radius (m)
    far_bound: NDArray[np.float64]  # (2, L, NB) W, see far_bound_table; (2, L, 0) without a table
    chunk_start: NDArray[np.int64]  # (K + 1,) CSR: targets of chunk q at chunk_start[q]:[q + 1]
    cell_chunk: NDArray[np.int64]  # (CX * CY + 1,) CSR: chunks of cell c at cell_chunk[c]:[c + 1]
    chunk_owner: NDArray[np.int64]  # (K,) the one UAV whose targets chunk q holds
    chunk_box: NDArray[np.float64]  # (K, 4) m: x0, y0, x1, y1 of the box of chunk q's targets
    chunk_tbs: NDArray[np.float64]  # (K,) W: the least TBS interference at a target of chunk q


class SpatialState(NamedTuple):
    """The mutable state (every per-target array in the index's order)."""

    positions: NDArray[np.int64]  # (N, 3)
    previous: NDArray[np.int64]  # (N, 3) nodes before the step
    total: NDArray[np.float64]  # (T,) W, every transmitter's power at the target (incremental only)
    signal: NDArray[np.float64]  # (T,) W, the serving UAV's power (where in range; NaN where not
    # known: a chunk whose UAV moved was decided by its bounds alone, see decide_cells)
    in_range: NDArray[np.bool_]  # (T,) within d_thruav of the serving UAV
    whole: NDArray[np.int64]  # (N,) UAV k's targets at its last refresh: 1 all in range, -1 none, 0 some
    # (every refresh with the signal, which follows each new index, sets it for every UAV it refreshes)
    ints: NDArray[np.int64]  # (3, N) moved, served, associated
    floats: NDArray[np.float64]  # (2 N + N_ACC,) rewards, uav_returns, accumulator
    counter: NDArray[np.int64]  # (1,) steps since the last rebuild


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


def build_index(
    model: FastModel,
    n_uavs: int,
    cell_m: float,
    cutoff_m: float,
    near_m: float | None = None,
    far_bound: NDArray[np.float64] | None = None,
    chunk_targets: int = CHUNK_TARGETS,
) -> SpatialIndex:
    """Bucket the targets of ``model`` in square cells of ``cell_m`` metres; sort them by cell, then
    by UAV (owner), then in Morton order of their nodes, and cut each cell's run of one UAV's
    targets into chunks of at most ``chunk_targets`` (:func:`target_chunks`; 0: no chunks, every
    target decided alone).

    ``near_m``: the pruned evaluation's near UAVs of a cell are those within it of the cell's square
    (default: the cutoff, or without one the cell side). ``far_bound``: the model's
    :func:`far_bound_table` if already known (it depends on the power table only).
    """
    if near_m is None:
        near_m = cutoff_m if cutoff_m != np.inf else cell_m
    xy = model.targets_xy
    origin = xy.min(axis=0) if len(xy) else np.zeros(2)
    cells = np.floor((xy - origin) / cell_m).astype(np.int64)
    n_cells = cells.max(axis=0) + 1 if len(xy) else np.ones(2, dtype=np.int64)
    flat = cells[:, 0] * n_cells[1] + cells[:, 1]
    ij = model.targets_ij
    morton = morton_codes(ij - ij.min(axis=0)) if len(ij) else np.zeros(0, dtype=np.int64)
    order = np.lexsort((morton, model.target_owner, flat))
    n_flat = int(n_cells[0] * n_cells[1])
    counts = np.bincount(flat, minlength=n_flat)
    owner = model.target_owner[order]
    owned = np.argsort(owner, kind="stable")
    owned_start = np.concatenate([[0], np.cumsum(np.bincount(owner, minlength=n_uavs))]).astype(np.int64)
    disc = owned_discs(xy[order][owned], owned_start)
    chunks = target_chunks(
        flat[order], owner, xy[order], model.tbs_interference_w[order], n_flat, chunk_targets
    )
    return SpatialIndex(
        order=order.astype(np.int64),
        cell_start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        n_cells=n_cells.astype(np.int64),
        origin_m=origin.astype(np.float64),
        owned_start=owned_start,
        owned=owned.astype(np.int64),
        owned_disc=disc,
        params=np.array([cell_m, cutoff_m, near_m]),
        far_bound=far_bound_table(model) if far_bound is None else far_bound,
        **chunks,
    )


def morton_codes(nodes: NDArray[np.int64]) -> NDArray[np.int64]:
    """(T,) Morton (Z-order) code of each grid node ``nodes`` (T, 2), non-negative and below 2^31:
    the bits of x and y interleaved, so that runs of consecutive codes lie in compact squares."""
    nodes = np.asarray(nodes, dtype=np.uint64)
    if len(nodes) and int(nodes.max()) >= 1 << 31:
        raise ValueError(f"nodes: largest {int(nodes.max())}, allowed below 2^31")

    def spread(v: NDArray[np.uint64]) -> NDArray[np.uint64]:  # bit b of v to bit 2 b
        for shift, mask in ((16, 0x0000FFFF0000FFFF), (8, 0x00FF00FF00FF00FF), (4, 0x0F0F0F0F0F0F0F0F)):
            v = (v | (v << np.uint64(shift))) & np.uint64(mask)
        for shift, mask in ((2, 0x3333333333333333), (1, 0x5555555555555555)):
            v = (v | (v << np.uint64(shift))) & np.uint64(mask)
        return v

    return (spread(nodes[:, 0]) | (spread(nodes[:, 1]) << np.uint64(1))).astype(np.int64)


def target_chunks(
    cell: NDArray[np.int64],
    owner: NDArray[np.int64],
    xy: NDArray[np.float64],
    tbs_w: NDArray[np.float64],
    n_cells: int,
    chunk_targets: int = CHUNK_TARGETS,
) -> dict[str, NDArray]:
    """The chunks of targets sorted by cell and owner (``cell``, ``owner`` (T,), their positions
    ``xy`` (T, 2) m and TBS interference ``tbs_w`` (T,) W): each run of one cell and one owner cut
    into pieces of at most ``chunk_targets`` (0: no chunks at all). Returns the :class:`SpatialIndex` fields
    ``chunk_start``, ``cell_chunk`` (over ``n_cells`` cells), ``chunk_owner``, ``chunk_box`` (the
    box of the chunk's targets, m) and ``chunk_tbs`` (its least TBS interference, W)."""
    if chunk_targets < 0:
        raise ConfigError("chunk_targets", chunk_targets, ">= 0 (0: no chunks)")
    t = len(cell)
    if t == 0 or chunk_targets == 0:
        return {
            "chunk_start": np.zeros(1, dtype=np.int64),
            "cell_chunk": np.zeros(n_cells + 1, dtype=np.int64),
            "chunk_owner": np.zeros(0, dtype=np.int64),
            "chunk_box": np.zeros((0, 4)),
            "chunk_tbs": np.zeros(0),
        }
    run = np.ones(t, dtype=bool)
    run[1:] = (cell[1:] != cell[:-1]) | (owner[1:] != owner[:-1])
    run_start = np.flatnonzero(run)
    within = np.arange(t) - np.repeat(run_start, np.diff(np.append(run_start, t)))
    start = np.flatnonzero(within % chunk_targets == 0)
    return {
        "chunk_start": np.append(start, t).astype(np.int64),
        "cell_chunk": np.searchsorted(cell[start], np.arange(n_cells + 1)).astype(np.int64),
        "chunk_owner": owner[start].astype(np.int64),
        "chunk_box": np.ascontiguousarray(
            np.hstack([np.minimum.reduceat(xy, start, axis=0), np.maximum.reduceat(xy, start, axis=0)])
        ),
        "chunk_tbs": np.minimum.reduceat(tbs_w, start).astype(np.float64),
    }


def owned_discs(xy: NDArray[np.float64], start: NDArray[np.int64]) -> NDArray[np.float64]:
    """(N, 3) m: for the targets ``xy[start[k]:start[k + 1]]`` of each UAV k, the centre of their
    bounding box and the largest distance of one from it (a disc holding them all; 0 where none)."""
    n = len(start) - 1
    disc = np.zeros((n, 3))
    has = np.flatnonzero(np.diff(start) > 0)
    if len(has) == 0:
        return disc
    first = start[has]
    centre = (np.minimum.reduceat(xy, first, axis=0) + np.maximum.reduceat(xy, first, axis=0)) / 2.0
    of = np.repeat(np.arange(len(has)), np.diff(start)[has])
    d = np.sqrt(((xy - centre[of]) ** 2).sum(axis=1))
    disc[has, :2] = centre
    disc[has, 2] = np.maximum.reduceat(d, first)
    return disc


def far_bound_table(model: FastModel) -> NDArray[np.float64]:
    """Bounds (W) on a UAV's power at a target by ring: ``bound[0, iz, r]`` >= every entry of the
    power table at node offset (a, b) with floor(sqrt(a^2 + b^2)) >= r (altitude level iz), and
    ``bound[1, iz, r]`` <= every entry with floor(sqrt(a^2 + b^2)) <= r. A UAV whose offset lies on
    ring r has power within [bound[1, iz, r + 1], bound[0, iz, r - 1]] (one ring of slack each way
    against rounding). (2, L, 0) when the model does not use the table.
    """
    table = model.power_table
    if not model.params.use_table:
        return np.zeros((2, len(model.z_levels_m), 0))
    a = np.arange(table.shape[1])[:, None]
    b = np.arange(table.shape[2])[None, :]
    ring = np.floor(np.sqrt((a * a + b * b).astype(np.float64))).astype(np.int64).ravel()
    n_rings = int(ring.max()) + 1
    upper = np.zeros((table.shape[0], n_rings))
    lower = np.full((table.shape[0], n_rings), np.inf)
    for iz in range(table.shape[0]):
        np.maximum.at(upper[iz], ring, table[iz].ravel())
        np.minimum.at(lower[iz], ring, table[iz].ravel())
    upper = np.maximum.accumulate(upper[:, ::-1], axis=1)[:, ::-1]  # over every ring >= r
    lower = np.minimum.accumulate(lower, axis=1)  # over every ring <= r
    return np.ascontiguousarray(np.stack([upper, lower]))


def cutoff_model(
    deployment: Deployment, grid: FlightGrid, masks: AreaMasks, cutoff_m: float
) -> tuple[FastModel, bool]:
    """The fast model with a power table only as wide as the cutoff (UEs on grid nodes), and
    whether it has that table (else the plain fast model: UEs off the grid, or a cutoff wider
    than the world).

    With a cutoff R every power this backend evaluates is at a horizontal offset within R (the
    serving link is within d_thruav <= R), so the table needs offsets up to R / cell only: a few
    MB that stay in cache, whatever the size of the world.
    """
    model = fast_model.build_fast_model(deployment, grid, masks, table_budget_bytes=0)
    node = model.targets_xy / grid.cell_m
    if not np.all(np.abs(node - np.round(node)) < 1e-9):
        return model, False  # UEs off the grid: the formula
    reach = int(math.ceil(cutoff_m / grid.cell_m)) + 1
    if 8 * grid.n_levels * (reach + 1) ** 2 > fast_model.TABLE_BUDGET_BYTES:
        return fast_model.build_fast_model(deployment, grid, masks), False  # a cutoff wider than the world
    table = np.empty((grid.n_levels, reach + 1, reach + 1))
    fast_model.fill_power_table(model, table)
    return model._replace(params=model.params._replace(use_table=True), power_table=table), True


def permuted_model(model: FastModel, order: NDArray[np.int64]) -> FastModel:
    """``model`` with its targets in ``order``."""
    return model._replace(
        targets_xy=np.ascontiguousarray(model.targets_xy[order]),
        targets_ij=np.ascontiguousarray(model.targets_ij[order]),
        target_owner=np.ascontiguousarray(model.target_owner[order]),
        tbs_interference_w=np.ascontiguousarray(model.tbs_interference_w[order]),
    )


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


@numba.njit(cache=True, nogil=True)
def spatial_place(model, index, state):
    """Rebuild at ``state.positions``, evaluate and update the episode (no step); returns r_sys."""
    n = state.positions.shape[0]
    for k in range(n):
        state.ints[0, k] = 1
    rebuild(model, index, state)
    r_sys = evaluate_served(model, index, state)
    fl = state.floats
    episode.record(state.total.shape[0], state.ints[1], fl[:n], r_sys, fl[2 * n :], fl[n : 2 * n], False)
    return r_sys


@numba.njit(cache=True, nogil=True)
def spatial_step(model, index, state, actions):
    """One joint step: moves, the moved UAVs' power updates, evaluation, the episode rules.

    Returns r_sys, or NaN (changing nothing) for invalid actions.
    """
    pos = state.positions
    n = pos.shape[0]
    if actions.shape[0] != n:
        return np.nan
    for a in actions:
        if a < 0 or a >= N_ACTIONS:
            return np.nan
    prev = state.previous
    for k in range(n):
        for j in range(3):
            prev[k, j] = pos[k, j]
    moved = state.ints[0]
    fast_model.apply_moves(model, pos, actions, moved)
    state.counter[0] += 1
    if state.counter[0] >= REBUILD_EVERY:
        rebuild(model, index, state)
    else:
        for k in range(n):
            if moved[k]:
                add_power(model, index, prev[k, 0], prev[k, 1], prev[k, 2], -1.0, state.total)
                add_power(model, index, pos[k, 0], pos[k, 1], pos[k, 2], 1.0, state.total)
        refresh_ranges(model, index, state, True, True)
    r_sys = evaluate_served(model, index, state)
    fl = state.floats
    episode.record(state.total.shape[0], state.ints[1], fl[:n], r_sys, fl[2 * n :], fl[n : 2 * n], True)
    return r_sys


class SpatialBackend(NetworkBackend):
    """The spatial-index backend (see the module's docstring).

    Args:
        deployment, grid, masks: what the simulator plans.
        interference_range_m: the cutoff R (m); default: ``channel.interference_range_m`` of the
            deployment's config (None: the exact sum).
        strategy: ``"pruned"`` (default: each target's partial sum over the UAVs near it rules it
            out, or its interference is summed afresh) or ``"incremental"`` (every target's total
            kept by the moved UAVs' power updates). Both serve exactly as the fast path.
        chunks: with a cutoff, bound each chunk of targets as a whole before its targets (default;
            see :func:`decide_cells`); False decides target by target, as before the chunks (for
            the benchmark's before row). The served counts are the same either way.
    """

    name = "spatial"

    def __init__(
        self,
        deployment: Deployment,
        grid: FlightGrid,
        masks: AreaMasks,
        interference_range_m: float | None = None,
        strategy: str = "pruned",
        chunks: bool = True,
    ) -> None:
        cfg = deployment.scenario.config
        if strategy not in STRATEGIES:
            raise ConfigError("strategy", strategy, f"one of {', '.join(STRATEGIES)}")
        if not isinstance(chunks, (bool, np.bool_)):
            raise ConfigError("chunks", chunks, "True or False")
        self.strategy = strategy
        self.chunks = bool(chunks)
        if deployment.association != "cluster":
            raise ConfigError("association", deployment.association, "'cluster' for the spatial backend")
        if cfg.channel.a2g_shadowing != "off":  # its bounds take the power to fall with the distance
            raise ConfigError(
                "channel.a2g_shadowing", cfg.channel.a2g_shadowing, "off for the spatial backend (use fast)"
            )
        if cfg.channel.backhaul_model != "off":  # its served counts know no backhaul condition
            raise ConfigError(
                "channel.backhaul_model", cfg.channel.backhaul_model, "off for the spatial backend (use fast)"
            )
        cutoff = (
            interference_range_m if interference_range_m is not None else cfg.channel.interference_range_m
        )
        if cutoff is not None and cutoff < cfg.uav.coverage_m:
            raise ConfigError(
                "channel.interference_range_m", cutoff, f">= uav.coverage_m ({cfg.uav.coverage_m} m) or null"
            )
        self.interference_range_m = cutoff
        n = deployment.n_uavs
        self._grid = grid
        ints, floats = packing.packed_buffers(n)
        self._state = SpatialState(
            positions=np.zeros((n, 3), dtype=np.int64),
            previous=np.zeros((n, 3), dtype=np.int64),
            total=np.zeros(0),
            signal=np.zeros(0),
            in_range=np.zeros(0, dtype=np.bool_),
            whole=np.zeros(n, dtype=np.int64),
            ints=ints,
            floats=floats,
            counter=np.zeros(1, dtype=np.int64),
        )
        self._build(deployment, grid, masks)
        s = self._state
        moved, served, associated, rewards, uav_returns, acc = packing.views(ints, floats)
        self.positions = read_only(s.positions)
        self.moved = read_only(moved)
        self.served = read_only(served)
        self.associated = read_only(associated)
        self.rewards = read_only(rewards)
        self.accumulator = read_only(acc)
        self.uav_returns = read_only(uav_returns)
        self._acc, self._uav_returns = acc, uav_returns
        self._no_actions = np.zeros(0, dtype=np.int64)  # a placement takes none
        actions = np.zeros(n, dtype=np.int64)
        if strategy == "pruned":
            self._step = packing.entry_point(
                pruned_step, self.model, self.index, s, self._scratch, actions, True
            )
        else:
            self._step = packing.entry_point(spatial_step, self.model, self.index, s, actions)

    def _build(
        self, deployment: Deployment, grid: FlightGrid, masks: AreaMasks, change: WorldChange | None = None
    ) -> None:
        """The model (targets in the index's order), the index and the per-target state.

        For a world ``change`` the model is updated, not rebuilt (``fast_model.updated_model``: the
        power table depends on the channel and the grid only), and the table's ring bounds are
        kept:
        rebuilding both made the spatial step where users walk 17-24x slower (``uavrl bench
        --batched`` times the two).
        """
        cutoff = self.interference_range_m
        far = None
        if change is not None:
            before = self._base
            base = fast_model.updated_model(before, deployment, grid, masks, change)
            if self._cutoff_table:  # it holds every offset this backend evaluates (cutoff_model)
                on_grid, _ = fast_model.target_nodes(base.targets_xy, grid)
                base = base._replace(params=base.params._replace(use_table=on_grid))
            if base.params.use_table == before.params.use_table:  # the same table: the same bounds
                far = self.index.far_bound
        elif cutoff is None:
            base, self._cutoff_table = fast_model.build_fast_model(deployment, grid, masks), False
        else:
            base, self._cutoff_table = cutoff_model(deployment, grid, masks, float(cutoff))
        self._base = base
        near = None
        if cutoff is None:
            near = float(deployment.scenario.config.uav.coverage_m)  # a served target's UAV is near
            cell = near / EXACT_CELLS if self.strategy == "pruned" else near
        elif self.strategy == "pruned":
            cell = float(cutoff) / CUTOFF_CELLS  # a cell's near UAVs: those within R of its square
        else:
            cell = float(cutoff)  # add_power then visits the 3 x 3 cells around a UAV
        r = np.inf if cutoff is None else float(cutoff)
        size = CHUNK_TARGETS if self.chunks else 0
        self.index = build_index(base, deployment.n_uavs, cell, r, near, far_bound=far, chunk_targets=size)
        self.model = permuted_model(base, self.index.order)
        self._tbs_users, self._tbs_users_of = None, deployment  # built when a rate loss is asked for
        t = deployment.n_targets
        if self._state.total.shape[0] != t:
            self._state = self._state._replace(
                total=np.zeros(t), signal=np.zeros(t), in_range=np.zeros(t, dtype=np.bool_)
            )
        self._share_scratch(numba.get_num_threads())

    def _share_scratch(self, n_threads: int) -> None:
        """The pruned evaluation's scratch for ``n_threads`` (and the bundle its threads read)."""
        n = self._state.positions.shape[0]
        self._scratch = pruned_scratch(self.index, n, self._state.total.shape[0], n_threads)
        self._bundle = List([(self.model, self.index, self._state, self._scratch)])

    @property
    def power(self) -> NDArray[np.float64]:  # type: ignore[override]
        """(N, T) every UAV's power (W) at every target, in the deployment's order (computed now)."""
        n, t = self._state.positions.shape[0], self._state.total.shape[0]
        power, dist2 = np.zeros((n, t)), np.zeros((n, t))
        params = self.model.params._replace(use_table=False)  # every offset (the table may stop at R)
        fast_model.refresh_rows(self.model._replace(params=params), self._state.positions, power, dist2)
        out = np.empty_like(power)
        out[:, self.index.order] = power
        return read_only(out)

    @property
    def state(self) -> SpatialState:
        """The mutable state (for benchmarks and compiled loops). Under the pruned strategy ``total``
        is not kept, and ``signal`` only where ``in_range`` (and NaN there where a chunk was ruled
        out whole after its UAV moved: unknown until a step needs it)."""
        return self._state

    def reset(self, positions: NDArray[np.int64], battery: float, step_cost: float = 1.0) -> float:
        episode.begin(self._acc, self._uav_returns, float(battery), float(step_cost))
        return self.place(positions)

    @property
    def tbs_users(self) -> TbsUsersModel:
        """The TBS-served UEs' model of the current world (for the rate loss; built on first use)."""
        if self._tbs_users is None:
            self._tbs_users = fast_model.build_tbs_users_model(self._tbs_users_of)
        return self._tbs_users

    def update_world(self, change: WorldChange, masks: AreaMasks) -> None:
        """Update the model and rebuild the index for the changed world (the UAVs stay where
        they are). The pruned strategy refreshes each UAV's targets (range, signal, load) only:
        it never reads the kept totals."""
        self._build(change.deployment, self._grid, masks, change)
        if self.strategy == "pruned":
            refresh_all(self.model, self.index, self._state)
        else:
            rebuild(self.model, self.index, self._state)

    def place(self, positions: NDArray[np.int64]) -> float:
        self._state.positions[:] = positions
        if self.strategy == "pruned":
            return self._pruned(self._no_actions, stepping=False)
        return spatial_place(self.model, self.index, self._state)

    def step(self, actions: NDArray[np.int64]) -> float:
        if self.strategy == "pruned":
            return self._pruned(actions, stepping=True)
        return self._step(self.model, self.index, self._state, actions)

    def _pruned(self, actions: NDArray[np.int64], stepping: bool) -> float:
        """A pruned step or placement: one compiled call, on the calling thread, or on a large
        deployment with more than one numba thread, with the decisions shared out between them."""
        n_threads = numba.get_num_threads()
        if n_threads == 1 or self._scratch.verdicts.shape[0] < PARALLEL_TARGETS:
            if stepping:
                return self._step(self.model, self.index, self._state, self._scratch, actions, True)
            return pruned_step(self.model, self.index, self._state, self._scratch, actions, False)
        if self._scratch.counts.shape[0] != n_threads * SHARES_PER_THREAD:  # the thread count changed
            self._share_scratch(n_threads)
        return pruned_step_parallel(self._bundle, actions, stepping)

    def _fresh_state(self, positions: NDArray[np.int64]) -> SpatialState:
        """A copy of the state at ``positions`` with every sum rebuilt from scratch."""
        s = self._state
        n = s.positions.shape[0]
        ints, floats = packing.packed_buffers(n)
        tmp = s._replace(
            positions=np.ascontiguousarray(positions, dtype=np.int64).copy(),
            total=np.zeros_like(s.total),
            signal=np.zeros_like(s.signal),
            in_range=np.zeros_like(s.in_range),
            whole=np.zeros_like(s.whole),
            ints=ints,
            floats=floats,
            counter=np.zeros(1, dtype=np.int64),
        )
        rebuild(self.model, self.index, tmp)
        return tmp

    def evaluate(self, positions: NDArray[np.int64]) -> NDArray[np.int64]:
        tmp = self._fresh_state(positions)
        if self.strategy == "pruned":
            n, t = tmp.positions.shape[0], tmp.total.shape[0]
            evaluate_pruned(self.model, self.index, tmp, pruned_scratch(self.index, n, t, 1))
        else:
            evaluate_served(self.model, self.index, tmp)
        return tmp.ints[1].copy()

    def tbs_rate_loss(self, positions: NDArray[np.int64] | None = None) -> dict[str, float]:
        """The TBS-served UEs' rate loss (every UAV interferes here, cutoff or not)."""
        pos = self._state.positions if positions is None else np.ascontiguousarray(positions, dtype=np.int64)
        out = np.zeros(3)
        fast_model.tbs_rate_loss(self.model, self.tbs_users, pos, out)
        return {"mean_loss_fraction": out[0], "sum_rate_loss_bps": out[1], "served_lost": out[2]}

    def target_sinr(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """(T,) serving UAV (-1: out of range) and SINR (0 there) of every target, deployment order."""
        s = self._fresh_state(self._state.positions) if self.strategy == "pruned" else self._state
        sig = s.signal
        sinr = np.where(s.in_range, sig / (s.total - sig + self.model.params.noise_w), 0.0)
        owner = np.where(s.in_range, self.model.target_owner, -1)
        out_sinr, out_owner = np.empty_like(sinr), np.empty_like(owner)
        out_sinr[self.index.order] = sinr
        out_owner[self.index.order] = owner
        return out_owner, out_sinr
