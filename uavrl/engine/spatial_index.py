"""The spatial backend's records and index (:mod:`uavrl.engine.spatial`): the targets bucketed in
square cells and sorted by cell, then by UAV, then in Morton order of their nodes (the chunks);
each UAV's targets and the disc that holds them; the table of far-UAV power bounds; the model cut
and permuted into the index's order; the mutable state both strategies step."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from uavrl.core.errors import ConfigError
from uavrl.engine import fast_model
from uavrl.engine.fast_model import FastModel
from uavrl.world.deployment import Deployment
from uavrl.world.grid import AreaMasks, FlightGrid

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
    """The fast model with a power table only as wide as the cutoff ``cutoff_m`` (m; UEs on grid nodes), and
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
