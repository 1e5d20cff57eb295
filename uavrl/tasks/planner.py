"""The reference planner: a privileged offline search for the best joint placement of one layout.

What it is for: a task's score needs an upper reference (1 = the planner), so that an agent's gap to
the best known placement is measured, not guessed. The planner knows everything an agent does not
(every UE's position, the channel, the other UAVs) and searches offline, on the fast evaluation
(:func:`uavrl.engine.fast.evaluate`, the one every step uses).

The search, :func:`plan`:

1. start from the circle centres: every UAV on the node nearest its area's centre, at the level
   that serves the most (the ``mec_hover`` baseline's targets), so the result is never worse;
2. coordinate ascent: UAV by UAV, try every node of its area on a lattice (every ``coarse``
   nodes in x, y and altitude levels; 1, every node, where the area is small), then every node and every
   level in a window around the best of those, with the other UAVs where they are; move it to the
   best if that serves strictly more UEs in total (ties: the higher r_sys); sweep until a sweep
   improves nothing;
3. restarts: move a third of the UAVs of the best placement (even restarts) or all of them (odd
   ones) to random nodes of their areas and ascend again; keep the best placement found.

The objective is the number of discovered UEs served (coverage), then r_sys. The score is the
coverage of the best placement found: a lower bound on the optimum, and the reference of a task's
normalised score.

:func:`interference_free_bound` is a cheap upper bound on the optimum (cluster association): each
UAV alone (no other UAV interfering, the TBSs' interference kept) at its best node of its area, by
exhaustive search over every node and level; the sum over UAVs, capped at the number of targets.
Removing interference can only raise a UE's SINR and the UAV's load does not depend on the others,
so no joint placement serves more. It is loose where the clusters overlap.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.core.guard import check_unsealed
from uavrl.engine import fast, service
from uavrl.engine.fast import FastBackend
from uavrl.engine.fast_model import FastModel, build_fast_model, has_backhaul, power_row, refresh_rows
from uavrl.engine.simulator import Simulator
from uavrl.radio.a2g_shadowing import link_power_w

COARSE_BUDGET = 20_000
"""Most candidates of one UAV's lattice scan when the lattice step is chosen automatically."""


@dataclass(frozen=True)
class Plan:
    """The result of the search on one layout.

    Attributes:
        positions: (N, 3) grid nodes of the best placement found.
        served: UEs served there.
        coverage: served / discovered UEs.
        system_reward: r_sys there.
        start_coverage: coverage at the circle centres (where the search began).
        evaluations: joint placements evaluated.
    """

    positions: NDArray[np.int64]
    served: int
    coverage: float
    system_reward: float
    start_coverage: float
    evaluations: int


@numba.njit(cache=True, nogil=True)
def _occupied(pos, n, x, y, z):
    """Whether a UAV other than n stands on node (x, y, z)."""
    for m in range(pos.shape[0]):
        if m != n and pos[m, 0] == x and pos[m, 1] == y and pos[m, 2] == z:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _evaluate_total(model, power, dist2, served, associated, rewards, pos):
    r_sys = fast.evaluate(model, power, dist2, served, associated, rewards, pos)
    total = 0
    for n in range(served.shape[0]):
        total += served[n]
    return total, r_sys


@numba.njit(cache=True, nogil=True)
def _scan_cluster(model, pos, power, dist2, n, candidates, served):
    """:func:`scan_candidates` for cluster association, in O(targets) per candidate.

    With the other UAVs fixed, their power sum at every target, their loads and their SINR
    thresholds are fixed; only UAV n's row changes. The same sums as :func:`uavrl.engine.fast.evaluate`.
    """
    p = model.params
    n_uav, n_t = power.shape
    owner = model.target_owner
    others = np.zeros(n_t)
    for k in range(n_uav):
        if k != n:
            for t in range(n_t):
                others[t] += power[k, t]
    gamma = np.empty(n_uav)
    in_range = np.zeros(n_t, dtype=np.bool_)
    for k in range(n_uav):
        load = 0
        if k != n:
            for t in range(n_t):
                if owner[t] == k and dist2[k, t] <= p.coverage2_m2:
                    load += 1
                    in_range[t] = True
            gamma[k] = service.sinr_threshold(p.rate_threshold_bps, load, p.bandwidth_hz)
    row_p = np.empty(n_t)
    row_d = np.empty(n_t)
    best_k = -1
    best_s = -1
    best_r = -math.inf
    for c in range(candidates.shape[0]):
        x = candidates[c, 0]
        y = candidates[c, 1]
        z = candidates[c, 2]
        if _occupied(pos, n, x, y, z):
            continue
        power_row(model, x, y, z, row_p, row_d)
        load = 0
        for t in range(n_t):
            if owner[t] == n and row_d[t] <= p.coverage2_m2:
                load += 1
        gamma[n] = service.sinr_threshold(p.rate_threshold_bps, load, p.bandwidth_hz)
        for k in range(n_uav):
            served[k] = 0
        for t in range(n_t):
            o = owner[t]
            if o == n:
                interference = model.tbs_interference_w[t] + others[t]
                if row_d[t] <= p.coverage2_m2 and service.is_served(
                    row_p[t], interference, p.noise_w, gamma[n]
                ):
                    served[n] += 1
            elif in_range[t]:
                interference = model.tbs_interference_w[t] + others[t] - power[o, t] + row_p[t]
                if service.is_served(power[o, t], interference, p.noise_w, gamma[o]):
                    served[o] += 1
        if p.backhaul:  # a UAV without backhaul serves nobody (fast.evaluate's cut_backhaul)
            for k in range(n_uav):
                if k == n:
                    ok = has_backhaul(model, x, y, z)
                else:
                    ok = has_backhaul(model, pos[k, 0], pos[k, 1], pos[k, 2])
                if not ok:
                    served[k] = 0
        total = 0
        r_sys = 0.0
        for k in range(n_uav):
            total += served[k]
            r_sys += service.paper_reward(served[k], model.m_total[k])
        if total > best_s or (total == best_s and r_sys > best_r + 1e-12):
            best_k = c
            best_s = total
            best_r = r_sys
    return best_k, best_s, best_r


@numba.njit(cache=True, nogil=True)
def scan_candidates(model, pos, power, dist2, n, candidates, served, associated, rewards):
    """Best of ``candidates`` ((K, 3) nodes) for UAV n, the others fixed.

    Returns (index of the best candidate, its total served, its r_sys); -1 when every candidate
    collides with another UAV. ``power``/``dist2`` row n is restored before returning.
    """
    if not model.params.nearest:
        return _scan_cluster(model, pos, power, dist2, n, candidates, served)
    saved_p = power[n].copy()
    saved_d = dist2[n].copy()
    best_k = -1
    best_s = -1
    best_r = -math.inf
    for k in range(candidates.shape[0]):
        x = candidates[k, 0]
        y = candidates[k, 1]
        z = candidates[k, 2]
        if _occupied(pos, n, x, y, z):
            continue
        power_row(model, x, y, z, power[n], dist2[n])
        px, py, pz = pos[n, 0], pos[n, 1], pos[n, 2]
        pos[n, 0], pos[n, 1], pos[n, 2] = x, y, z
        s, r = _evaluate_total(model, power, dist2, served, associated, rewards, pos)
        pos[n, 0], pos[n, 1], pos[n, 2] = px, py, pz
        if s > best_s or (s == best_s and r > best_r + 1e-12):
            best_k = k
            best_s = s
            best_r = r
    power[n] = saved_p
    dist2[n] = saved_d
    return best_k, best_s, best_r


@numba.njit(cache=True, nogil=True)
def best_alone(model, n, targets, candidates, dz_of_level):
    """Most of UAV n's own ``targets`` it serves alone from any of ``candidates``.

    Alone: no other UAV interferes; the working TBSs' interference and the noise are kept.
    """
    p = model.params
    cell = p.cell_m
    best = 0
    for k in range(candidates.shape[0]):
        ix = candidates[k, 0]
        iy = candidates[k, 1]
        iz = candidates[k, 2]
        dz = dz_of_level[iz]
        if not has_backhaul(model, ix, iy, iz):  # serves nobody there
            continue
        load = 0
        for i in range(targets.shape[0]):
            t = targets[i]
            dx = model.targets_xy[t, 0] - ix * cell
            dy = model.targets_xy[t, 1] - iy * cell
            if dx * dx + dy * dy + dz * dz <= p.coverage2_m2:
                load += 1
        if load <= best:
            continue
        gamma = service.sinr_threshold(p.rate_threshold_bps, load, p.bandwidth_hz)  # load >= 1 here
        count = 0
        for i in range(targets.shape[0]):
            t = targets[i]
            dx = model.targets_xy[t, 0] - ix * cell
            dy = model.targets_xy[t, 1] - iy * cell
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > p.coverage2_m2:
                continue
            if p.use_table:
                power = model.power_table[
                    iz, abs(model.targets_ij[t, 0] - ix), abs(model.targets_ij[t, 1] - iy)
                ]
            else:
                sh = model.shadow
                ij = model.targets_ij
                power = link_power_w(p.a2g, sh, sh.offsets, t, ij[t, 0], ij[t, 1], ix, iy, iz, d2, dz)
            if service.is_served(power, model.tbs_interference_w[t], p.noise_w, gamma):
                count += 1
        if count > best:
            best = count
    return best


def fast_model(sim: Simulator) -> FastModel:
    """The compiled model of ``sim``'s deployment (built anew when ``sim`` runs another backend)."""
    if isinstance(sim.backend, FastBackend):
        return sim.backend.model
    return build_fast_model(sim.deployment, sim.grid, sim.masks)


def _nodes(cells: NDArray[np.int64], levels: NDArray[np.int64]) -> NDArray[np.int64]:
    """(K * L, 3) every (cell, level) pair."""
    k, n_lev = len(cells), len(levels)
    out = np.empty((k * n_lev, 3), dtype=np.int64)
    out[:, :2] = np.repeat(cells, n_lev, axis=0)
    out[:, 2] = np.tile(levels, k)
    return out


class _Search:
    """The buffers and candidate sets of one layout's search."""

    def __init__(self, sim: Simulator, coarse: int | None, coarse_levels: int, window: int):
        self.sim = sim
        self.model = fast_model(sim)
        n, t = sim.n_uavs, sim.n_targets
        self.power = np.zeros((n, t))
        self.dist2 = np.zeros((n, t))
        self.served = np.zeros(n, dtype=np.int64)
        self.associated = np.zeros(n, dtype=np.int64)
        self.rewards = np.zeros(n)
        self.cells = [sim.masks.cells(k) for k in range(n)]
        levels = np.arange(sim.grid.n_levels, dtype=np.int64)
        self.all_levels = levels
        self.window = window
        if coarse is None:  # the finest lattice within the budget (every node on small areas)
            largest = max(len(c) for c in self.cells)
            coarse, coarse_levels = 1, 1
            while largest / coarse**2 * math.ceil(len(levels) / coarse_levels) > COARSE_BUDGET:
                coarse += 1
                coarse_levels = coarse
        coarse_lv = levels[::coarse_levels]
        if coarse_lv[-1] != levels[-1]:
            coarse_lv = np.append(coarse_lv, levels[-1])
        self.coarse = []
        for c in self.cells:
            keep = (c[:, 0] % coarse == 0) & (c[:, 1] % coarse == 0)
            self.coarse.append(_nodes(c[keep] if keep.any() else c, coarse_lv))
        self.evaluations = 0

    def evaluate(self, pos: NDArray[np.int64]) -> tuple[int, float]:
        refresh_rows(self.model, pos, self.power, self.dist2)
        self.evaluations += 1
        s, r = _evaluate_total(
            self.model, self.power, self.dist2, self.served, self.associated, self.rewards, pos
        )
        return int(s), float(r)

    def _scan(self, pos: NDArray[np.int64], n: int, cands: NDArray[np.int64]) -> tuple[int, int, float]:
        self.evaluations += len(cands)
        k, s, r = scan_candidates(
            self.model, pos, self.power, self.dist2, n, cands, self.served, self.associated, self.rewards
        )
        return int(k), int(s), float(r)

    def local(self, n: int, centre: NDArray[np.int64]) -> NDArray[np.int64]:
        c = self.cells[n]
        near = (np.abs(c[:, 0] - centre[0]) <= self.window) & (np.abs(c[:, 1] - centre[1]) <= self.window)
        return _nodes(c[near], self.all_levels)

    def ascend(
        self, pos: NDArray[np.int64], max_sweeps: int = 20, local_only: bool = False
    ) -> tuple[NDArray[np.int64], int, float]:
        """Coordinate ascent from ``pos``; ``local_only``: the window scans alone (no lattice)."""
        pos = pos.copy()
        best_s, best_r = self.evaluate(pos)
        for _ in range(max_sweeps):
            improved = False
            for n in range(len(pos)):
                if local_only:
                    arounds: tuple[NDArray[np.int64], ...] = (pos[n].copy(),)
                else:
                    k, s, r = self._scan(pos, n, self.coarse[n])
                    arounds = (self.coarse[n][k] if k >= 0 else pos[n], pos[n])
                for around in arounds:
                    cands = self.local(n, around)
                    k2, s2, r2 = self._scan(pos, n, cands)
                    if k2 >= 0 and (s2 > best_s or (s2 == best_s and r2 > best_r + 1e-9)):
                        pos[n] = cands[k2]
                        best_s, best_r = s2, r2
                        improved = True
                refresh_rows(self.model, pos, self.power, self.dist2)
            if not improved:
                break
        return pos, best_s, best_r

    def restart(
        self, best: tuple[NDArray[np.int64], int, float], moved: Iterable[int], rng: np.random.Generator
    ) -> tuple[NDArray[np.int64], int, float]:
        """One random restart from ``best`` (placement, served count, system reward): each UAV of
        ``moved`` on a random node of its area at a random level (unless another UAV is there),
        then the ascent; the better of the two (more served, then a higher reward)."""
        pos, best_s, best_r = best
        trial = pos.copy()
        for k in moved:
            c = self.cells[k]
            ix, iy = c[rng.integers(len(c))]
            node = np.array([ix, iy, rng.integers(self.sim.grid.n_levels)], dtype=np.int64)
            if not (trial == node).all(axis=1).any():
                trial[k] = node
        p2, s2, r2 = self.ascend(trial)
        if s2 > best_s or (s2 == best_s and r2 > best_r + 1e-9):
            return p2, s2, r2
        return best


def inside_areas(sim: Simulator, targets: NDArray[np.int64]) -> NDArray[np.int64]:
    """``targets`` (N, 3 nodes) with every node outside its UAV's (changed) area moved to the
    nearest free node of the area (grid distance, same level)."""
    out = targets.copy()
    for n in range(sim.n_uavs):
        if not sim.masks.allowed(n, int(out[n, 0]), int(out[n, 1])):
            cells = sim.masks.cells(n)
            taken = {tuple(int(v) for v in out[k]) for k in range(sim.n_uavs) if k != n}
            order = np.argsort(np.abs(cells - out[n, :2]).sum(axis=1), kind="stable")
            for i in order:
                node = (int(cells[i, 0]), int(cells[i, 1]), int(out[n, 2]))
                if node not in taken:
                    out[n] = node
                    break
    return out


def centre_nodes(sim: Simulator) -> NDArray[np.int64]:
    """(N, 2) the allowed node nearest each area's centre."""
    out = np.zeros((sim.n_uavs, 2), dtype=np.int64)
    for n in range(sim.n_uavs):
        cells = sim.masks.cells(n)
        d = np.hypot(*(cells * sim.grid.cell_m - sim.deployment.area_xy_m[n]).T)
        out[n] = cells[np.argmin(d)]
    return out


def circle_centres(sim: Simulator) -> NDArray[np.int64]:
    """(N, 3) the circle-centre placement (the ``mec_hover`` baseline's targets): every UAV on
    the node nearest its area's centre, each at the level maximising its M_n."""
    planner = Simulator(scenario=sim.scenario, deployment=sim.deployment, record_trajectory=False)
    targets = np.zeros((sim.n_uavs, 3), dtype=np.int64)
    targets[:, :2] = centre_nodes(sim)
    for _ in range(2):  # two rounds of coordinate ascent are enough to settle
        for n in range(sim.n_uavs):
            best, best_level = -1, 0
            for level in range(sim.grid.n_levels):
                trial = targets.copy()
                trial[n, 2] = level
                served = planner.set_positions(trial).served[n]
                if served > best:
                    best, best_level = served, level
            targets[n, 2] = best_level
    return targets


def plan(
    sim: Simulator,
    restarts: int = 3,
    seed: int = 0,
    coarse: int | None = None,
    coarse_levels: int = 3,
    window: int = 3,
) -> Plan:
    """Search the best joint placement for ``sim``'s deployment (see the module docstring).

    Args:
        sim: a simulator of the layout (its fast model is used; it is not stepped).
        restarts: random restarts after the first ascent.
        seed: seeds the restarts.
        coarse: lattice step of the first scan, in nodes (x and y); None: the smallest step (the
            same in altitude levels) that keeps a scan within ``COARSE_BUDGET`` candidates, so
            small areas are scanned node by node.
        coarse_levels: lattice step of the first scan in altitude levels (with ``coarse`` given).
        window: half-width (nodes) of the fine scan around the lattice's best.
    """
    check_unsealed("the planner")  # a model-reading search: planning track only
    search = _Search(sim, coarse, coarse_levels, window)
    start = circle_centres(sim)
    start_s, _ = search.evaluate(start)
    best_pos, best_s, best_r = search.ascend(start)
    rng = np.random.default_rng(seed)
    n = sim.n_uavs
    best = best_pos, best_s, best_r
    for r in range(restarts):
        # even restarts: a third of the UAVs of the best placement elsewhere; odd ones: every UAV
        moved = rng.choice(n, size=max(1, n // 3), replace=False) if r % 2 == 0 else range(n)
        best = search.restart(best, moved, rng)
    best_pos, best_s, best_r = best
    return Plan(
        positions=best_pos,
        served=best_s,
        coverage=best_s / sim.n_targets,
        system_reward=best_r,
        start_coverage=start_s / sim.n_targets,
        evaluations=search.evaluations,
    )


def interference_free_bound(sim: Simulator) -> float:
    """Upper bound on the coverage of any placement (cluster association; NaN for ``nearest``)."""
    dep = sim.deployment
    if dep.association != "cluster":
        return float("nan")
    levels = np.arange(sim.grid.n_levels, dtype=np.int64)
    dz = sim.grid.z_levels_m - sim.config.users.height_m
    total = 0
    for n in range(sim.n_uavs):
        targets = np.flatnonzero(dep.target_owner == n).astype(np.int64)
        if len(targets) == 0:
            continue
        cands = _nodes(sim.masks.cells(n), levels)
        total += int(best_alone(fast_model(sim), n, targets, cands, dz))
    return min(total, sim.n_targets) / sim.n_targets
