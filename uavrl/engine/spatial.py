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

Where the code is: this module holds the backend and the incremental strategy's step; the index and
the records are :mod:`uavrl.engine.spatial_index`, the kept sums (each target's power, ranges,
totals, the incremental evaluation) :mod:`uavrl.engine.spatial_sums`, the bounds of the pruned
strategy :mod:`uavrl.engine.spatial_pruned`. Their names are importable from here as before.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba
import numpy as np
from numba.typed import List
from numpy.typing import NDArray

from uavrl.core import threads  # noqa: F401  (threads: the fork-safe layer)
from uavrl.core.errors import ConfigError
from uavrl.engine import episode, fast_model, packing
from uavrl.engine.backend import NetworkBackend, read_only
from uavrl.engine.fast_model import TbsUsersModel
from uavrl.engine.spatial_index import (  # noqa: F401  (the backend's records and index, re-exported)
    CHUNK_TARGETS,
    CUTOFF_CELLS,
    EXACT_CELLS,
    SpatialIndex,
    SpatialState,
    build_index,
    cutoff_model,
    far_bound_table,
    morton_codes,
    owned_discs,
    permuted_model,
    target_chunks,
)
from uavrl.engine.spatial_pruned import (  # noqa: F401  (the pruned strategy, re-exported)
    SHARES_PER_THREAD,
    PrunedScratch,
    bracket,
    bucket_uavs,
    cell_far_bounds,
    cell_shares,
    decide_all,
    decide_cells,
    evaluate_pruned,
    prepare_decisions,
    pruned_begin,
    pruned_end,
    pruned_scratch,
    pruned_step,
    pruned_step_parallel,
    rest_bounds,
    served_total,
    square_distances2,
    target_far_bounds,
    uav_cells,
)
from uavrl.engine.spatial_sums import (  # noqa: F401  (the kept sums, re-exported)
    NEAR_THRESHOLD,
    PRUNE_MARGIN,
    add_power,
    add_range,
    evaluate_served,
    fresh_interference,
    interferes,
    power_at,
    rebuild,
    refresh_all,
    refresh_ranges,
)
from uavrl.world.deployment import Deployment
from uavrl.world.grid import N_ACTIONS, AreaMasks, FlightGrid

if TYPE_CHECKING:
    from uavrl.world.hook import WorldChange

REBUILD_EVERY = 1000
"""Steps between two rebuilds of the incremental interference from scratch."""

PARALLEL_TARGETS = 5000
"""Targets from which the pruned evaluation shares its cells out between numba's threads."""

STRATEGIES = ("pruned", "incremental")
"""How the spatial backend decides service (see the module's docstring)."""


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
