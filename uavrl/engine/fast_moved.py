"""The fast backend's refresh when only some targets moved (walking users): their entries only.

A :class:`~uavrl.world.hook.WorldChange` that names ``moved_targets`` (the same targets as before, some
of them elsewhere; the areas unchanged) invalidates, in :class:`uavrl.engine.fast.FastBackend`'s
model and state, only those targets' entries: their positions and grid nodes, the TBSs'
interference at them and their column of every UAV's power and distance rows (plus the owners
and M_total_n where membership changed). :func:`uavrl.engine.fast_model.updated_model` recomputes every
target instead; both give the same floats (tests/test_dynamics.py holds them equal bit for bit):

- the power and distance columns are :func:`uavrl.engine.fast_model.power_row`'s sums, column by column;
- the TBS interference is the sum over the TBSs of a (J, T) array of every TBS's power at every
  target, kept here with the moved targets' columns replaced, so the sum runs over the same
  array :func:`uavrl.engine.fast_model.updated_model` sums (a sum over a subset of columns can differ in
  the last bits where J >= 9).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine.fast_model import table_reach, target_nodes
from uavrl.radio.a2g_shadowing import link_power_w
from uavrl.radio.links import tbs_power_w
from uavrl.world.deployment import Deployment
from uavrl.world.grid import AreaMasks, FlightGrid
from uavrl.world.hook import WorldChange

if TYPE_CHECKING:
    from uavrl.engine.fast_model import FastModel


def moved_only(change: WorldChange) -> NDArray[np.int64] | None:
    """The moved targets when they are all ``change`` invalidates (None: more changed)."""
    if change.moved_targets is None or change.areas_changed or change.tbs_changed:
        return None
    return np.asarray(change.moved_targets, dtype=np.int64)


def tbs_power_at_targets(
    deployment: Deployment, which: NDArray[np.int64] | None = None
) -> NDArray[np.float64]:
    """(J, T) every TBS's power at the targets (``which``: those only, (J, K)) (W)."""
    sc = deployment.scenario
    users = deployment.target_users if which is None else deployment.target_users[which]
    only = dataclasses.replace(sc, users_xy_m=sc.users_xy_m[users])
    return tbs_power_w(only)


class MovedTargets:
    """The caches of one fast backend's per-target refresh (see the module docstring)."""

    def __init__(self, grid: FlightGrid) -> None:
        self.grid = grid
        self.columns: NDArray[np.float64] | None = None  # (J, T) W

    def forget(self, change: WorldChange) -> None:
        """A change of another kind: the TBS columns are rebuilt at the next walk."""
        self.columns = None

    def model(
        self,
        model: FastModel,
        deployment: Deployment,
        masks: AreaMasks,
        change: WorldChange,
        moved: NDArray[np.int64],
    ) -> FastModel:
        """:func:`uavrl.engine.fast_model.updated_model` where only the targets ``moved`` moved."""
        fields: dict[str, Any] = {}
        params = model.params
        if self.columns is None or self.columns.shape[1] != deployment.n_targets:
            self.columns = tbs_power_at_targets(deployment)
        if len(moved):
            targets = model.targets_xy.copy()
            targets[moved] = deployment.targets_xy_m[moved]
            on_grid, ij_moved = target_nodes(targets[moved], self.grid)
            ij = model.targets_ij.copy()
            ij[moved] = ij_moved
            table = model.power_table
            if params.use_table:  # every other target is on a node within the table
                lo, hi = masks.origin, masks.origin + masks.size - 1  # table_reach's, in O(K + N)
                reach = [
                    int(max(ij_moved[:, k].max() - lo[:, k].min(), hi[:, k].max() - ij_moved[:, k].min()))
                    for k in (0, 1)
                ]
                fits = table.shape[1] > reach[0] and table.shape[2] > reach[1]
            else:
                on_grid, _ = target_nodes(targets, self.grid)
                reach = table_reach(ij, masks)
                fits = (
                    table.shape[1] > reach[0]
                    and table.shape[2] > reach[1]
                    and table.shape[0] == self.grid.n_levels
                )
            params = params._replace(use_table=bool(on_grid and fits and table.size > 1))
            fields.update(targets_xy=targets, targets_ij=ij)
            self.columns[:, moved] = tbs_power_at_targets(deployment, moved)
            fields["tbs_interference_w"] = self.columns.sum(axis=0)
        if change.targets_changed:  # the same targets, other owners (membership followed them)
            fields.update(
                target_owner=deployment.target_owner.astype(np.int64),
                m_total=deployment.m_total.astype(np.float64),
            )
        return model._replace(params=params, **fields)


@numba.njit(cache=True, nogil=True)
def refresh_columns(model, pos, power, dist2, targets):
    """Recompute the entries of ``targets`` in every UAV's power and distance row (the sums of
    :func:`uavrl.engine.fast_model.power_row`, column by column)."""
    p = model.params
    xy = model.targets_xy
    ij = model.targets_ij
    for n in range(pos.shape[0]):
        ix, iy, iz = pos[n, 0], pos[n, 1], pos[n, 2]
        ux = ix * p.cell_m
        uy = iy * p.cell_m
        dz = model.z_levels_m[iz] - p.ue_height_m
        dz2 = dz * dz
        for k in range(targets.shape[0]):
            t = targets[k]
            dx = xy[t, 0] - ux
            dy = xy[t, 1] - uy
            d2 = dx * dx + dy * dy + dz2
            dist2[n, t] = d2
            if p.use_table:
                power[n, t] = model.power_table[iz, abs(ij[t, 0] - ix), abs(ij[t, 1] - iy)]
            else:
                sh = model.shadow
                power[n, t] = link_power_w(p.a2g, sh, sh.offsets, t, ij[t, 0], ij[t, 1], ix, iy, iz, d2, dz)
            if p.silent_far and d2 > p.coverage2_m2:
                power[n, t] = 0.0
