"""The compiled model of one deployment: what the fast and spatial backends, the batch and the
planner read, and the kernels that need nothing but it (moves, power rows, the TBS users' rate loss).

The model (:class:`FastModel`) is a tuple of arrays and scalars in the form numba's kernels take:
the discovered UEs (targets), the working TBSs' interference at them, the UAVs' areas and the
channel's parameters. When the UEs stand on grid nodes (``users.on_grid``, the paper's grid
world), a UAV's power at a UE depends only on their offset in nodes (|dix|, |diy|) and the UAV's
altitude level, so it is tabulated once per deployment (``power_table``, exact: the same
expression evaluated once per offset) and a moved UAV's row is a gather from that table.

The A2G power is the channel model's compiled formula (:func:`uavrl.radio.models.a2g_power_w`,
picked by the type of ``FastParams.a2g`` when a kernel compiles). Everything is float64.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.radio import a2g_shadowing, backhaul, channel
from uavrl.radio import models as channel_models
from uavrl.radio.a2g_shadowing import A2GShadow, link_power_w
from uavrl.radio.links import tbs_power_w
from uavrl.radio.models import a2g_power_w
from uavrl.world.deployment import Deployment
from uavrl.world.grid import ACTION_DELTAS, HOVER, AreaMasks, FlightGrid

if TYPE_CHECKING:
    from uavrl.world.hook import WorldChange


class FastParams(NamedTuple):
    """The scalars of one deployment that the kernels read, by name (numba types each field)."""

    coverage2_m2: float  # d_thruav^2 (m^2)
    ue_height_m: float  # h_m (m)
    cell_m: float  # grid cell (m)
    noise_w: float  # noise power (W)
    bandwidth_hz: float  # B_b (Hz)
    rate_threshold_bps: float  # rate_th (bit/s)
    nearest: bool  # association by the nearest UAV in range (the ablation)
    use_table: bool  # rows are gathered from power_table
    silent_far: bool  # a UAV is silent beyond d_thruav (channel.out_of_range_uavs)
    a2g: Any  # the A2G model's parameter record (uavrl.radio.models), e.g. AlHouraniRecord
    backhaul: bool  # a UAV serves only where backhaul_ok holds (channel.backhaul_model)
    backhaul_x0: int  # grid node of backhaul_ok[:, 0, 0]
    backhaul_y0: int


class FastModel(NamedTuple):
    """Static arrays of one deployment, in the form the compiled kernels take.

    Few fields on purpose: every field costs time each time Python calls a kernel.
    """

    params: FastParams  # the scalars, by name
    targets_xy: NDArray[np.float64]  # (T, 2) m
    targets_ij: NDArray[np.int64]  # (T, 2) grid node of each target (meaningful when on grid)
    target_owner: NDArray[np.int64]  # (T,) UAV of each target's cluster, -1 in "nearest" mode
    tbs_interference_w: NDArray[np.float64]  # (T,) sum of the working TBSs' power at each target
    m_total: NDArray[np.float64]  # (N,) M_total_n
    z_levels_m: NDArray[np.float64]  # (L,)
    area_box: NDArray[np.int64]  # (N, 4) origin x, origin y, size x, size y of each area mask
    area_mask: NDArray[np.bool_]  # (N, BX, BY)
    power_table: NDArray[np.float64]  # (L, DX + 1, DY + 1) power (W) at node offset |dix|, |diy|
    shadow: A2GShadow  # the layout's A2G shadowing (channel.a2g_shadowing; off: a2g_shadowing.OFF)
    backhaul_ok: NDArray[np.bool_]  # (L, BX, BY) the UAV's TBS backhaul is good enough at that node


TABLE_BUDGET_BYTES = 512 * 2**20
"""Largest power table built; above it (very fine grids) rows are computed directly."""


def build_fast_model(
    deployment: Deployment,
    grid: FlightGrid,
    masks: AreaMasks,
    table_budget_bytes: int = TABLE_BUDGET_BYTES,
) -> FastModel:
    """Precompute the static part of the network for ``deployment``."""
    cfg = deployment.scenario.config
    ch = cfg.channel
    targets = deployment.targets_xy_m
    tbs = tbs_power_w(deployment.scenario)[:, deployment.target_users]
    noise_dbm = channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz)
    on_grid, ij = target_nodes(targets, grid)
    reach = table_reach(ij, masks)
    table_bytes = 8 * grid.n_levels * (reach[0] + 1) * (reach[1] + 1)
    shadow = a2g_shadowing.layout_shadow(deployment.scenario, grid.z_levels_m, deployment.target_users)
    # a shadowed link's power depends on where the UAV and the UE are, not on their offset alone
    use_table = on_grid and table_bytes <= table_budget_bytes and not shadow.on
    params = FastParams(
        coverage2_m2=float(cfg.uav.coverage_m) ** 2,
        ue_height_m=float(cfg.users.height_m),
        cell_m=float(grid.cell_m),
        noise_w=float(channel.dbm_to_watt(noise_dbm)),
        bandwidth_hz=float(ch.bandwidth_hz),
        rate_threshold_bps=float(ch.rate_threshold_bps),
        nearest=deployment.association == "nearest",
        use_table=bool(use_table),
        silent_far=ch.out_of_range_uavs == "silent",
        a2g=channel_models.a2g_model(cfg).record(cfg),
        backhaul=False,
        backhaul_x0=0,
        backhaul_y0=0,
    )
    model = FastModel(
        params=params,
        targets_xy=np.ascontiguousarray(targets, dtype=np.float64),
        targets_ij=ij,
        target_owner=deployment.target_owner.astype(np.int64),
        tbs_interference_w=tbs.sum(axis=0),
        m_total=deployment.m_total.astype(np.float64),
        z_levels_m=grid.z_levels_m.astype(np.float64),
        area_box=np.concatenate([masks.origin, masks.size], axis=1).astype(np.int64),
        area_mask=masks.mask,
        power_table=np.zeros((1, 1, 1)),
        shadow=shadow,
        backhaul_ok=np.ones((1, 1, 1), dtype=np.bool_),
    )
    if ch.backhaul_model != "off":
        model = with_backhaul(model, deployment, grid, masks)
    if use_table:
        model = model._replace(power_table=shared_power_table(model, grid, reach, table_budget_bytes))
    return model


def with_backhaul(model: FastModel, deployment: Deployment, grid: FlightGrid, masks: AreaMasks) -> FastModel:
    """``model`` with the backhaul condition's table over the box of every UAV's area: True where a
    UAV's backhaul (:func:`uavrl.radio.backhaul.node_backhaul_db`) reaches
    ``channel.backhaul_threshold_db``."""
    cfg = deployment.scenario.config
    lo = masks.origin.min(axis=0)
    hi = (masks.origin + masks.size).max(axis=0)
    sc = deployment.scenario
    db = backhaul.node_backhaul_db(
        cfg,
        sc.tbs_xy_m,
        sc.tbs_working,
        (int(lo[0]), int(lo[1])),
        (int(hi[0] - lo[0]), int(hi[1] - lo[1])),
        grid.z_levels_m,
    )
    params = model.params._replace(backhaul=True, backhaul_x0=int(lo[0]), backhaul_y0=int(lo[1]))
    return model._replace(params=params, backhaul_ok=db >= cfg.channel.backhaul_threshold_db)


@numba.njit(cache=True, nogil=True)
def has_backhaul(model, ix, iy, iz):
    """Whether a UAV on node (ix, iy, iz) may serve (always, with the backhaul condition off)."""
    p = model.params
    if not p.backhaul:
        return True
    i = ix - p.backhaul_x0
    j = iy - p.backhaul_y0
    ok = model.backhaul_ok
    if i < 0 or j < 0 or i >= ok.shape[1] or j >= ok.shape[2]:
        return False
    return ok[iz, i, j]


@numba.njit(cache=True, nogil=True)
def cut_backhaul(model, pos, served):
    """served[n] = 0 for every UAV n whose node has no backhaul (the condition off: nothing)."""
    if not model.params.backhaul:
        return
    for n in range(pos.shape[0]):
        if not has_backhaul(model, pos[n, 0], pos[n, 1], pos[n, 2]):
            served[n] = 0


_TABLES: dict[bytes, NDArray[np.float64]] = {}

_TABLES_KEPT = 4


def shared_power_table(
    model: FastModel, grid: FlightGrid, reach: list[int], budget_bytes: int
) -> NDArray[np.float64]:
    """The power table for ``model``'s channel and grid, built once and shared (read-only).

    A table depends only on the parameters and the altitude levels, not on the layout, so every
    simulator with the same ones (a new UE layout per episode, a world whose areas grow) uses the
    same array (never written after it is filled). It is built for the whole world's offsets when
    that fits ``budget_bytes``, else for ``reach``; the last few are kept.
    """
    p = model.params
    key = (type(p.a2g).__name__, tuple(p.a2g), p.cell_m, p.ue_height_m)
    key_bytes = repr(key).encode() + model.z_levels_m.tobytes()
    table = _TABLES.get(key_bytes)
    if table is not None and table.shape[1] > reach[0] and table.shape[2] > reach[1]:
        return table
    world = (grid.nx, grid.ny)
    if 8 * grid.n_levels * world[0] * world[1] <= budget_bytes:
        shape = (grid.n_levels, max(world[0], reach[0] + 1), max(world[1], reach[1] + 1))
    else:
        shape = (grid.n_levels, reach[0] + 1, reach[1] + 1)
    table = np.empty(shape)
    fill_power_table(model, table)
    _TABLES.pop(key_bytes, None)
    _TABLES[key_bytes] = table
    while len(_TABLES) > _TABLES_KEPT:
        _TABLES.pop(next(iter(_TABLES)))
    return table


def target_nodes(targets_xy_m: NDArray[np.float64], grid: FlightGrid) -> tuple[bool, NDArray[np.int64]]:
    """Whether every target stands on a grid node, and each target's nearest node (T, 2)."""
    node = targets_xy_m / grid.cell_m
    on_grid = bool(np.all(np.abs(node - np.round(node)) < 1e-9))
    return on_grid, np.round(node).astype(np.int64).reshape(-1, 2)


def table_reach(ij: NDArray[np.int64], masks: AreaMasks) -> list[int]:
    """The largest |dix| and |diy| between a target node and a node of any UAV's area box."""
    if len(ij) == 0:
        return [0, 0]
    lo, hi = masks.origin, masks.origin + masks.size - 1
    return [
        int(max(np.abs(ij[:, None, k] - lo[None, :, k]).max(), np.abs(ij[:, None, k] - hi[None, :, k]).max()))
        for k in (0, 1)
    ]


def updated_model(
    model: FastModel, deployment: Deployment, grid: FlightGrid, masks: AreaMasks, change: WorldChange
) -> FastModel:
    """``model`` for a changed world: only the fields the change invalidates are recomputed.

    The power table depends on the channel and the grid only, so it is kept; it stays in use
    while every target stands on a node within its offsets, else rows come from the formula.
    """
    fields = {}
    params = model.params
    if change.users_moved or change.targets_changed or change.areas_changed:
        targets = np.ascontiguousarray(deployment.targets_xy_m, dtype=np.float64).reshape(-1, 2)
        on_grid, ij = target_nodes(targets, grid)
        reach = table_reach(ij, masks)
        table = model.power_table
        fits = table.shape[1] > reach[0] and table.shape[2] > reach[1] and table.shape[0] == grid.n_levels
        params = params._replace(use_table=bool(on_grid and fits and table.size > 1 and not model.shadow.on))
        fields.update(targets_xy=targets, targets_ij=ij)
    if change.users_moved or change.targets_changed or change.tbs_changed:
        # the TBSs' power at the targets only (a scenario holding just them), not at every UE
        sc = deployment.scenario
        only = dataclasses.replace(sc, users_xy_m=sc.users_xy_m[deployment.target_users])
        tbs = tbs_power_w(only)
        fields["tbs_interference_w"] = tbs.sum(axis=0)
    if change.targets_changed:
        fields.update(
            target_owner=deployment.target_owner.astype(np.int64),
            m_total=deployment.m_total.astype(np.float64),
            shadow=a2g_shadowing.with_targets(model.shadow, deployment.scenario, deployment.target_users),
        )
        params = params._replace(nearest=deployment.association == "nearest")
    if change.areas_changed:
        fields.update(
            area_box=np.concatenate([masks.origin, masks.size], axis=1).astype(np.int64),
            area_mask=masks.mask,
        )
    return model._replace(params=params, **fields)


_DELTAS = ACTION_DELTAS

_HOVER = HOVER


@numba.njit(cache=True, nogil=True)
def fill_power_table(model, table):
    """table[iz, i, j] = power at node offset (i, j) from a UAV on altitude level iz."""
    p = model.params
    cell = p.cell_m
    for iz in range(table.shape[0]):
        dz = model.z_levels_m[iz] - p.ue_height_m
        for i in range(table.shape[1]):
            dx = i * cell
            for j in range(table.shape[2]):
                dy = j * cell
                table[iz, i, j] = a2g_power_w(p.a2g, dx * dx + dy * dy + dz * dz, dz)


@numba.njit(cache=True, nogil=True)
def power_row(model, ix, iy, iz, out_power, out_dist2):
    """A2G power (W) and squared 3D distance (m^2) from a UAV at node (ix, iy, iz) to every target."""
    p = model.params
    ux = ix * p.cell_m
    uy = iy * p.cell_m
    dz = model.z_levels_m[iz] - p.ue_height_m
    dz2 = dz * dz
    xy = model.targets_xy
    ij = model.targets_ij
    for t in range(xy.shape[0]):
        dx = xy[t, 0] - ux
        dy = xy[t, 1] - uy
        out_dist2[t] = dx * dx + dy * dy + dz2
    if p.use_table:
        plane = model.power_table[iz]
        for t in range(xy.shape[0]):
            out_power[t] = plane[abs(ij[t, 0] - ix), abs(ij[t, 1] - iy)]
    else:
        sh = model.shadow
        for t in range(xy.shape[0]):
            out_power[t] = link_power_w(
                p.a2g, sh, sh.offsets, t, ij[t, 0], ij[t, 1], ix, iy, iz, out_dist2[t], dz
            )
    if p.silent_far:  # beyond d_thruav a UAV neither serves nor interferes
        for t in range(xy.shape[0]):
            if out_dist2[t] > p.coverage2_m2:
                out_power[t] = 0.0


@numba.njit(cache=True, nogil=True)
def in_area(model, n, ix, iy):
    """Whether horizontal node (ix, iy) lies in UAV n's area."""
    box = model.area_box
    lx = ix - box[n, 0]
    ly = iy - box[n, 1]
    if lx < 0 or ly < 0 or lx >= box[n, 2] or ly >= box[n, 3]:
        return False
    return model.area_mask[n, lx, ly]


@numba.njit(cache=True, nogil=True)
def apply_moves(model, pos, actions, moved):
    """Move every UAV one node by its action, in index order, in place.

    A move that leaves the UAV's area or the altitude bounds is replaced by hovering. A UAV whose
    target node is held by a UAV that has already moved this step, or by one still to move,
    hovers (the later UAV stays: the paper's collision rule). ``moved[n]`` tells who moved.
    """
    n_uav = pos.shape[0]
    n_levels = model.z_levels_m.shape[0]
    for n in range(n_uav):
        a = actions[n]
        nx = pos[n, 0] + _DELTAS[a, 0]
        ny = pos[n, 1] + _DELTAS[a, 1]
        nz = pos[n, 2] + _DELTAS[a, 2]
        moved[n] = 0
        if a == _HOVER or nz < 0 or nz >= n_levels or not in_area(model, n, nx, ny):
            continue
        blocked = False
        for k in range(n_uav):
            if k != n and pos[k, 0] == nx and pos[k, 1] == ny and pos[k, 2] == nz:
                blocked = True
                break
        if blocked:
            continue
        pos[n, 0] = nx
        pos[n, 1] = ny
        pos[n, 2] = nz
        moved[n] = 1


@numba.njit(cache=True, nogil=True)
def refresh_rows(model, pos, power, dist2):
    """Recompute every UAV's power and distance row (after a reset)."""
    for n in range(pos.shape[0]):
        power_row(model, pos[n, 0], pos[n, 1], pos[n, 2], power[n], dist2[n])


class TbsUsersModel(NamedTuple):
    """The UEs that working TBSs serve, for the rate loss the UAVs cause them.

    Their association never changes and the TBSs never move, so everything but the UAVs'
    interference is computed once.
    """

    xy: NDArray[np.float64]  # (U, 2) m
    signal_w: NDArray[np.float64]  # (U,) power of the serving TBS
    tbs_interference_w: NDArray[np.float64]  # (U,) power of the other working TBSs
    load: NDArray[np.float64]  # (U,) M_b of the serving TBS
    rate_without_bps: NDArray[np.float64]  # (U,) rate with every UAV off
    ij: NDArray[np.int64]  # (U, 2) nearest grid node of each UE (for the A2G shadowing)
    shadow_offsets: NDArray[np.int64]  # (U, 3) their A2G field offsets ((0, 3) when off)


def build_tbs_users_model(deployment: Deployment) -> TbsUsersModel:
    """Precompute the static part of the TBS-served UEs' rates."""
    sc = deployment.scenario
    ch = sc.config.channel
    serving = sc.serving_tbs()
    users = np.flatnonzero(serving >= 0)
    power = tbs_power_w(deployment.scenario)[:, users]  # (J, U)
    j = serving[users]
    signal = power[j, np.arange(len(users))]
    others = power.sum(axis=0) - signal
    load = np.bincount(j, minlength=sc.n_tbs)[j].astype(float)
    noise = float(channel.dbm_to_watt(channel.noise_power_dbm(ch.noise_psd_dbm_per_hz, ch.bandwidth_hz)))
    rate0 = channel.shannon_rate_bps(ch.bandwidth_hz, load, signal / (others + noise))
    cell = float(sc.config.uav.grid_cell_m)
    if sc.config.channel.a2g_shadowing == "off":
        offsets = np.zeros((0, 3), dtype=np.int64)
    else:
        offsets = np.ascontiguousarray(a2g_shadowing.layout_draw(sc)[2][users])
    return TbsUsersModel(
        xy=np.ascontiguousarray(sc.users_xy_m[users]),
        signal_w=signal,
        tbs_interference_w=others,
        load=load,
        rate_without_bps=rate0,
        ij=np.round(sc.users_xy_m[users] / cell).astype(np.int64).reshape(-1, 2),
        shadow_offsets=offsets,
    )


@numba.njit(cache=True, nogil=True)
def tbs_rate_loss(model, users, pos, out):
    """Rate loss of the TBS-served UEs with the UAVs at ``pos``.

    ``out`` gets (mean of 1 - rate / rate_without, sum of rate_without - rate in bit/s, number of
    UEs pushed below rate_th).
    """
    p = model.params
    n_u = users.xy.shape[0]
    mean_loss = 0.0
    sum_loss = 0.0
    lost = 0.0
    for u in range(n_u):
        interference = users.tbs_interference_w[u]
        for n in range(pos.shape[0]):
            dx = users.xy[u, 0] - pos[n, 0] * p.cell_m
            dy = users.xy[u, 1] - pos[n, 1] * p.cell_m
            dz = model.z_levels_m[pos[n, 2]] - p.ue_height_m
            d2 = dx * dx + dy * dy + dz * dz
            if not p.silent_far or d2 <= p.coverage2_m2:
                interference += link_power_w(
                    p.a2g,
                    model.shadow,
                    users.shadow_offsets,
                    u,
                    users.ij[u, 0],
                    users.ij[u, 1],
                    pos[n, 0],
                    pos[n, 1],
                    pos[n, 2],
                    d2,
                    dz,
                )
        sinr = users.signal_w[u] / (interference + p.noise_w)
        rate = p.bandwidth_hz / users.load[u] * math.log2(1.0 + sinr)
        r0 = users.rate_without_bps[u]
        mean_loss += 1.0 - rate / max(r0, 1e-300)
        sum_loss += r0 - rate
        if r0 >= p.rate_threshold_bps and rate < p.rate_threshold_bps:
            lost += 1.0
    out[0] = mean_loss / n_u if n_u else 0.0
    out[1] = sum_loss
    out[2] = lost
