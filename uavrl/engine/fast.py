"""The fast path: the simulator step (moves, bounds, collisions, network, reward) in compiled loops.

What makes it fast, against :mod:`uavrl.engine.reference` (the readable reference):

- only the discovered UEs enter the reward, so only they are evaluated every step (the TBS-served
  UEs' rates are computed by the reference when a metric asks for them);
- the working TBSs never move, so their power at every target is summed once;
- a UAV's power at every target is kept in a row that is recomputed only when the UAV moves (a
  hovering or blocked UAV costs nothing);
- when the UEs stand on grid nodes (``users.on_grid``, the paper's grid world), a UAV's power at
  a UE depends only on their offset in nodes (|dix|, |diy|) and the UAV's altitude level, so it is
  tabulated once per deployment (``power_table``, exact: the same expression evaluated once per
  offset) and a moved UAV's row is a gather from that table;
- the rate test ``B / M_b log2(1 + SINR) >= rate_th`` is done as ``SINR >= 2^(rate_th M_b / B) - 1``,
  one power per UAV instead of one logarithm per UE;
- the A2G power is the channel model's compiled formula (:func:`uavrl.radio.models.a2g_power_w`,
  picked by the type of ``FastModel.params.a2g`` when a kernel compiles); the paper's computes
  it in linear units, P = P_t G_t G_r (c / 4 pi f d)^2 10^(-excess / 10), the same expression as
  eq. (13)-(14) without the round trips through dB.

Everything is float64; the results agree with the reference to rounding (tests compare served
counts exactly and SINR to a relative 1e-9 on random scenarios).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine import episode, service
from uavrl.engine import fast_moved as moved_targets
from uavrl.engine.backend import NetworkBackend, read_only
from uavrl.engine.fast_model import (
    TABLE_BUDGET_BYTES,
    FastModel,
    apply_moves,
    build_fast_model,
    build_tbs_users_model,
    cut_backhaul,
    in_area,
    power_row,
    refresh_rows,
    tbs_rate_loss,
    updated_model,
)
from uavrl.engine.packing import entry_point, packed_buffers, unpack, views
from uavrl.radio.a2g_shadowing import link_power_w
from uavrl.world.deployment import Deployment
from uavrl.world.grid import ACTION_DELTAS, HOVER, AreaMasks, FlightGrid

if TYPE_CHECKING:
    from uavrl.world.hook import WorldChange

_DELTAS = ACTION_DELTAS
_HOVER = HOVER


@numba.njit(cache=True, nogil=True)
def associate_targets(model, dist2, owner, associated):
    """Serving UAV of every target (-1: none in range) and every UAV's load M_b."""
    n_uav = dist2.shape[0]
    p = model.params
    nearest = p.nearest
    coverage2 = p.coverage2_m2
    for n in range(n_uav):
        associated[n] = 0
    for t in range(dist2.shape[1]):
        o = -1
        if nearest:  # the nearest UAV in range; ties go to the lowest index, as np.argmin
            best = coverage2
            for k in range(n_uav):
                if dist2[k, t] <= best and (o < 0 or dist2[k, t] < best):
                    best = dist2[k, t]
                    o = k
        else:
            o = model.target_owner[t]
            if dist2[o, t] > coverage2:
                o = -1
        owner[t] = o
        if o >= 0:
            associated[o] += 1


@numba.njit(cache=True, nogil=True)
def target_sinr(model, power, t, o):
    """SINR of target t served by UAV o: every other UAV and every working TBS interferes."""
    interference = model.tbs_interference_w[t]
    for k in range(power.shape[0]):
        if k != o:
            interference += power[k, t]
    return power[o, t] / (interference + model.params.noise_w)


@numba.njit(cache=True, nogil=True)
def evaluate(model, power, dist2, served, associated, rewards, pos):
    """Served and associated UEs per UAV (M_n and load) and the paper's rewards, the UAVs on nodes
    ``pos`` (N, 3) (a UAV without backhaul serves nobody, :func:`cut_backhaul`); returns r_sys."""
    p = model.params
    n_uav = power.shape[0]
    owner = np.empty(power.shape[1], dtype=np.int64)
    associate_targets(model, dist2, owner, associated)
    gamma = np.empty(n_uav)
    service.sinr_thresholds(p.rate_threshold_bps, p.bandwidth_hz, associated, gamma)
    for n in range(n_uav):
        served[n] = 0
    for t in range(power.shape[1]):
        o = owner[t]
        if o >= 0 and target_sinr(model, power, t, o) >= gamma[o]:
            served[o] += 1
    cut_backhaul(model, pos, served)
    return service.paper_rewards(served, model.m_total, rewards)


@numba.njit(cache=True, nogil=True)
def targets_sinr(model, power, dist2, out_owner, out_sinr):
    """Per-target serving UAV and SINR (0 when not associated), for tests and diagnostics."""
    associated = np.empty(power.shape[0], dtype=np.int64)
    associate_targets(model, dist2, out_owner, associated)
    for t in range(power.shape[1]):
        o = out_owner[t]
        out_sinr[t] = target_sinr(model, power, t, o) if o >= 0 else 0.0


@numba.njit(cache=True, nogil=True)
def evaluate_at(model, pos, served, associated, rewards, kept=None):
    """:func:`evaluate` straight from the UAVs' nodes ``pos`` (N, 3), without power rows; returns r_sys.

    ``kept`` (2, T) int64, where given: each target's serving UAV (row 0, -1 for none in range)
    and whether its SINR passes its UAV's threshold (row 1, 1/0; the backhaul condition is the
    UAV's and not in it), so an observation of the same state need not evaluate it again
    (:func:`uavrl.engine.ego_batches.ego_batch`). Omitted, nothing else is done.

    The same expressions in the same order as :func:`power_row` and :func:`evaluate` on fresh
    rows, so M_n, the loads and the rewards are bit-identical. What it saves: the batched step's
    cost is memory latency, one table gather per UAV x target, and a UAV's power is gathered only
    at the associated targets (an unassociated one needs none; about 40% of the paper's targets
    on a random walk). The gathers stay UAV by UAV (one altitude plane of the table at a time),
    which keeps them near each other in memory.

    The state's rows (``power``, ``dist2``) are neither read nor written: after it they are
    stale (:func:`refresh_rows` restores them).
    """
    n_uav = pos.shape[0]
    n_t = model.targets_xy.shape[0]
    p = model.params
    cell = p.cell_m
    coverage2 = p.coverage2_m2
    nearest = p.nearest
    silent = p.silent_far
    use_table = p.use_table
    noise = p.noise_w
    xy = model.targets_xy
    ij = model.targets_ij
    ux = np.empty(n_uav)
    uy = np.empty(n_uav)
    dzs = np.empty(n_uav)
    dz2s = np.empty(n_uav)
    for n in range(n_uav):
        ux[n] = pos[n, 0] * cell
        uy[n] = pos[n, 1] * cell
        dz = model.z_levels_m[pos[n, 2]] - p.ue_height_m
        dzs[n] = dz
        dz2s[n] = dz * dz
        associated[n] = 0
        served[n] = 0
    # association, as associate_targets on the rows' distances; the associated targets packed
    which = np.empty(n_t, dtype=np.int64)
    owner = np.empty(n_t, dtype=np.int64)
    tx = np.empty(n_t, dtype=np.int64)  # the associated targets' nodes, packed
    ty = np.empty(n_t, dtype=np.int64)
    m = 0
    for t in range(n_t):
        o = -1
        if nearest:
            best = coverage2
            for k in range(n_uav):
                dx = xy[t, 0] - ux[k]
                dy = xy[t, 1] - uy[k]
                d2 = dx * dx + dy * dy + dz2s[k]
                if d2 <= best and (o < 0 or d2 < best):
                    best = d2
                    o = k
        else:
            o = model.target_owner[t]
            dx = xy[t, 0] - ux[o]
            dy = xy[t, 1] - uy[o]
            if dx * dx + dy * dy + dz2s[o] > coverage2:
                o = -1
        if kept is not None:
            kept[0, t] = o
            kept[1, t] = 0
        if o >= 0:
            associated[o] += 1
            which[m] = t
            owner[m] = o
            tx[m] = ij[t, 0]
            ty[m] = ij[t, 1]
            m += 1
    # every UAV's power at the associated targets, as power_row writes it, UAV by UAV; each
    # target's interference is summed in target_sinr's order (the TBSs, then k = 0, 1, ...)
    signal = np.empty(m)
    interference = np.empty(m)
    for j in range(m):
        interference[j] = model.tbs_interference_w[which[j]]
    if use_table and not silent:  # the paper's case, branch-free so that the loop vectorises
        for j in range(m):
            o = owner[j]
            signal[j] = model.power_table[pos[o, 2], abs(tx[j] - pos[o, 0]), abs(ty[j] - pos[o, 1])]
        for k in range(n_uav):
            ix, iy = pos[k, 0], pos[k, 1]
            plane = model.power_table[pos[k, 2]]
            for j in range(m):
                pw = plane[abs(tx[j] - ix), abs(ty[j] - iy)]
                interference[j] += 0.0 if owner[j] == k else pw  # x + 0.0 == x: the same sum
    else:  # the formula, or UAVs silent beyond d_thruav: the distance decides
        for k in range(n_uav):
            ix, iy = pos[k, 0], pos[k, 1]
            plane = model.power_table[pos[k, 2] if use_table else 0]
            for j in range(m):
                t = which[j]
                dx = xy[t, 0] - ux[k]
                dy = xy[t, 1] - uy[k]
                d2 = dx * dx + dy * dy + dz2s[k]
                if silent and d2 > coverage2:
                    pw = 0.0
                elif use_table:
                    pw = plane[abs(tx[j] - ix), abs(ty[j] - iy)]
                else:
                    sh = model.shadow
                    pw = link_power_w(
                        p.a2g, sh, sh.offsets, which[j], tx[j], ty[j], ix, iy, pos[k, 2], d2, dzs[k]
                    )
                if owner[j] == k:
                    signal[j] = pw
                else:
                    interference[j] += pw
    gamma = np.empty(n_uav)
    service.sinr_thresholds(p.rate_threshold_bps, p.bandwidth_hz, associated, gamma)
    for j in range(m):  # the rate test, as evaluate
        o = owner[j]
        if signal[j] / (interference[j] + noise) >= gamma[o]:
            served[o] += 1
            if kept is not None:
                kept[1, which[j]] = 1
    cut_backhaul(model, pos, served)
    return service.paper_rewards(served, model.m_total, rewards)


@numba.njit(cache=True, nogil=True)
def step(model, pos, power, dist2, actions, moved, served, associated, rewards):
    """One joint step of the network in place: moves, collisions, rows of the moved UAVs,
    evaluation; returns r_sys. The episode rules are :func:`episode_step`'s."""
    apply_moves(model, pos, actions, moved)
    for n in range(pos.shape[0]):
        if moved[n]:
            power_row(model, pos[n, 0], pos[n, 1], pos[n, 2], power[n], dist2[n])
    return evaluate(model, power, dist2, served, associated, rewards, pos)


@numba.njit(cache=True, nogil=True)
def episode_step(model, pos, power, dist2, actions, ints, floats):
    """:func:`step`, then the episode rules (:func:`uavrl.engine.episode.record`); returns r_sys.

    NaN, changing nothing, for bad actions. The small per-UAV arrays travel packed (each
    argument costs time at every call from Python): ``ints`` rows are moved, served, associated;
    ``floats`` is rewards (N), the UAV returns (N) and the episode accumulator (N_ACC), see
    :func:`unpack`. Whether the step ended the episode is in the accumulator.
    """
    if actions.shape[0] != pos.shape[0]:
        return np.nan  # the caller reports the bad action; nothing has changed
    for a in actions:
        if a < 0 or a >= _DELTAS.shape[0]:
            return np.nan
    moved, served, associated, rewards, uav_returns, acc = unpack(ints, floats)
    r_sys = step(model, pos, power, dist2, actions, moved, served, associated, rewards)
    episode.record(model.targets_xy.shape[0], served, rewards, r_sys, acc, uav_returns, True)
    return r_sys


@numba.njit(cache=True, nogil=True)
def episode_place(model, pos, power, dist2, ints, floats):
    """Recompute every row at ``pos``, evaluate and update the episode (no step); returns r_sys."""
    moved, served, associated, rewards, uav_returns, acc = unpack(ints, floats)
    for n in range(pos.shape[0]):
        moved[n] = 1
    refresh_rows(model, pos, power, dist2)
    r_sys = evaluate(model, power, dist2, served, associated, rewards, pos)
    episode.record(model.targets_xy.shape[0], served, rewards, r_sys, acc, uav_returns, False)
    return r_sys


@numba.njit(cache=True, nogil=True)
def episode_step_at(model, pos, actions, ints, floats, kept=None):
    """:func:`episode_step` with :func:`evaluate_at`: the same outcome, no power rows kept.

    For the batched step, whose cost is the rows' table gathers; after it the state's rows are
    stale (:func:`refresh_rows` brings them back for diagnostics). Actions must be valid.
    ``kept``: :func:`evaluate_at`'s per-target service of the state after the step.
    """
    moved, served, associated, rewards, uav_returns, acc = unpack(ints, floats)
    apply_moves(model, pos, actions, moved)
    r_sys = evaluate_at(model, pos, served, associated, rewards, kept)
    episode.record(model.targets_xy.shape[0], served, rewards, r_sys, acc, uav_returns, True)
    return r_sys


@numba.njit(cache=True, nogil=True)
def episode_place_at(model, pos, ints, floats, kept=None):
    """:func:`episode_place` with :func:`evaluate_at` (the rows are not refreshed); returns r_sys.
    ``kept``: :func:`evaluate_at`'s per-target service at ``pos``."""
    moved, served, associated, rewards, uav_returns, acc = unpack(ints, floats)
    for n in range(pos.shape[0]):
        moved[n] = 1
    r_sys = evaluate_at(model, pos, served, associated, rewards, kept)
    episode.record(model.targets_xy.shape[0], served, rewards, r_sys, acc, uav_returns, False)
    return r_sys


class FastState(NamedTuple):
    """The mutable state of the fast backend, in the form compiled loops take.

    A compiled agent loop (the tabular learner) steps it with :func:`uavrl.engine.loops.step_state`
    and reads it with :func:`~uavrl.engine.loops.state_rewards` and
    :func:`~uavrl.engine.loops.state_over`; the fields are the kernels' arguments.
    With a batch of B deployments every field but ``model`` gains a leading axis B.
    """

    model: FastModel
    positions: NDArray[np.int64]  # (N, 3)
    power: NDArray[np.float64]  # (N, T) W
    dist2: NDArray[np.float64]  # (N, T) m^2
    ints: NDArray[np.int64]  # (3, N) moved, served, associated
    floats: NDArray[np.float64]  # (2 N + N_ACC,) rewards, uav_returns, accumulator


@numba.njit(cache=True, nogil=True)
def served_after_each_action(model, pos, power, dist2, n, out):
    """``out[a]`` = M_n if UAV n alone took action a (others hold), -1 where a is not allowed."""
    n_uav = pos.shape[0]
    saved_p = power[n].copy()
    saved_d = dist2[n].copy()
    x, y, z = pos[n, 0], pos[n, 1], pos[n, 2]
    served = np.empty(n_uav, dtype=np.int64)
    associated = np.empty(n_uav, dtype=np.int64)
    rewards = np.empty(n_uav)
    n_levels = model.z_levels_m.shape[0]
    for a in range(_DELTAS.shape[0]):
        nx = x + _DELTAS[a, 0]
        ny = y + _DELTAS[a, 1]
        nz = z + _DELTAS[a, 2]
        ok = a == _HOVER or (0 <= nz < n_levels and in_area(model, n, nx, ny))
        if ok and a != _HOVER:
            for k in range(n_uav):
                if k != n and pos[k, 0] == nx and pos[k, 1] == ny and pos[k, 2] == nz:
                    ok = False
        if not ok:
            out[a] = -1
            continue
        power_row(model, nx, ny, nz, power[n], dist2[n])
        pos[n, 0], pos[n, 1], pos[n, 2] = nx, ny, nz
        evaluate(model, power, dist2, served, associated, rewards, pos)
        pos[n, 0], pos[n, 1], pos[n, 2] = x, y, z
        out[a] = served[n]
    power[n] = saved_p
    dist2[n] = saved_d


class FastBackend(NetworkBackend):
    """The compiled backend (see the module's docstring for what makes it fast).

    Args:
        deployment, grid, masks: what the simulator plans.
        table_budget_bytes: largest power table built (0: always compute rows from the formula).
        model: the static model of this same deployment, shared instead of built (copies of one
            deployment in a batch share its power table).
    """

    name = "fast"

    def __init__(
        self,
        deployment: Deployment,
        grid: FlightGrid,
        masks: AreaMasks,
        table_budget_bytes: int = TABLE_BUDGET_BYTES,
        model: FastModel | None = None,
    ) -> None:
        n, t = deployment.n_uavs, deployment.n_targets
        self._grid = grid
        if model is None:
            model = build_fast_model(deployment, grid, masks, table_budget_bytes)
        self.model = model
        self.first_model = model  # the model of the deployment it was built on (copies share it)
        self.tbs_users = build_tbs_users_model(deployment)
        self._tbs_users_of: Deployment | None = None  # a changed world whose model is not built yet
        self._moved: Any = None  # uavrl.engine.fast_moved.MovedTargets, made at the first walk
        ints, floats = packed_buffers(n)
        self._state = FastState(
            model=self.model,
            positions=np.zeros((n, 3), dtype=np.int64),
            power=np.zeros((n, t)),
            dist2=np.zeros((n, t)),
            ints=ints,
            floats=floats,
        )
        s = self._state
        moved, served, associated, rewards, uav_returns, acc = views(ints, floats)
        self.positions = read_only(s.positions)
        self.moved = read_only(moved)
        self.served = read_only(served)
        self.associated = read_only(associated)
        self.rewards = read_only(rewards)
        self.power = read_only(s.power)
        self.accumulator = read_only(acc)
        self.uav_returns = read_only(uav_returns)
        self._acc = acc
        self._uav_returns = uav_returns
        self._step = entry_point(
            episode_step, self.model, s.positions, s.power, s.dist2, np.zeros(n, dtype=np.int64), ints, floats
        )

    def forget_moved(self) -> None:
        """Drop the per-target refresh's cached TBS columns (the targets moved without it)."""
        if self._moved is not None:
            self._moved.forget(None)

    def own_targets(self) -> None:
        """Give the model per-target arrays (and M_total_n) of its own, not shared with copies of
        this deployment: a batch walks them in place (:mod:`uavrl.engine.batch_world`)."""
        m = self.model
        self.model = m._replace(
            targets_xy=m.targets_xy.copy(),
            targets_ij=m.targets_ij.copy(),
            tbs_interference_w=m.tbs_interference_w.copy(),
            target_owner=m.target_owner.copy(),
            m_total=m.m_total.copy(),
        )
        self._state = self._state._replace(model=self.model)

    @property
    def uses_power_table(self) -> bool:
        """Whether power rows are gathered from the power table (UEs on grid nodes, table in budget)."""
        return bool(self.model.params.use_table)

    @property
    def state(self) -> FastState:
        """The state compiled loops step (:func:`uavrl.engine.loops.step_state`); the episode is in it."""
        return self._state

    def reset(self, positions: NDArray[np.int64], battery: float, step_cost: float = 1.0) -> float:
        episode.begin(self._acc, self._uav_returns, float(battery), float(step_cost))
        return self.place(positions)

    def place(self, positions: NDArray[np.int64]) -> float:
        s = self._state
        s.positions[:] = positions
        return episode_place(s.model, s.positions, s.power, s.dist2, s.ints, s.floats)

    def step(self, actions: NDArray[np.int64]) -> float:
        s = self._state
        return self._step(s.model, s.positions, s.power, s.dist2, actions, s.ints, s.floats)

    def evaluate(self, positions: NDArray[np.int64]) -> NDArray[np.int64]:
        n, t = self.power.shape
        power, dist2 = np.zeros((n, t)), np.zeros((n, t))
        served, associated, rewards = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)
        pos = np.ascontiguousarray(positions, dtype=np.int64)
        refresh_rows(self.model, pos, power, dist2)
        evaluate(self.model, power, dist2, served, associated, rewards, pos)
        return served

    def update_world(self, change: WorldChange, masks: AreaMasks) -> None:
        dep = change.deployment
        s = self._state
        moved = moved_targets.moved_only(change)
        if moved is not None:  # only these targets' entries change (uavrl/engine/fast_moved.py)
            if self._moved is None:
                self._moved = moved_targets.MovedTargets(self._grid)
            model = self._moved.model(s.model, dep, masks, change, moved)
        else:
            if self._moved is not None:
                self._moved.forget(change)
            model = updated_model(s.model, dep, self._grid, masks, change)
        self.model = model
        if change.users_moved or change.tbs_changed:
            self._tbs_users_of = dep  # rebuilt when a rate loss is asked for (rarely: once an episode)
        power, dist2 = s.power, s.dist2
        if moved is None and change.targets_changed and power.shape[1] != dep.n_targets:
            power, dist2 = np.zeros((dep.n_uavs, dep.n_targets)), np.zeros((dep.n_uavs, dep.n_targets))
            self.power = read_only(power)
        self._state = s._replace(model=self.model, power=power, dist2=dist2)
        if moved is not None:  # only the moved targets' columns
            if len(moved):
                moved_targets.refresh_columns(self.model, s.positions, power, dist2, moved)
        elif change.users_moved or change.targets_changed:  # a UAV's row is its power at the targets
            refresh_rows(self.model, s.positions, power, dist2)

    def tbs_rate_loss(self, positions: NDArray[np.int64] | None = None) -> dict[str, float]:
        if self._tbs_users_of is not None:
            self.tbs_users = build_tbs_users_model(self._tbs_users_of)
            self._tbs_users_of = None
        pos = self._state.positions if positions is None else np.ascontiguousarray(positions, dtype=np.int64)
        out = np.zeros(3)
        tbs_rate_loss(self.model, self.tbs_users, pos, out)
        return {"mean_loss_fraction": out[0], "sum_rate_loss_bps": out[1], "served_lost": out[2]}

    def target_sinr(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        return target_sinr_now(self._state)

    def served_if_alone(self, n: int) -> NDArray[np.int64]:
        """(7,) M_n if UAV n alone took each action now (-1 where the move is not allowed), in one
        compiled call that recomputes only UAV n's row; the state is left as it was."""
        return served_if_alone(self._state, n)


def served_if_alone(state: FastState, n: int) -> NDArray[np.int64]:
    """(7,) M_n if UAV n alone took each action now (-1 where the move is not allowed).

    For the greedy baseline; ``state`` is left as it was.
    """
    out = np.zeros(ACTION_DELTAS.shape[0], dtype=np.int64)
    served_after_each_action(state.model, state.positions, state.power, state.dist2, n, out)
    return out


def target_sinr_now(state: FastState) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """(T,) serving UAV (-1: none) and SINR of every target at the current positions (for tests)."""
    t = state.power.shape[1]
    owner, sinr = np.zeros(t, dtype=np.int64), np.zeros(t)
    targets_sinr(state.model, state.power, state.dist2, owner, sinr)
    return owner, sinr
