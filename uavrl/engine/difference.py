"""Difference rewards: what each UAV adds to the team's service (Wolpert and Tumer's D_n).

With S the number of UEs served now and S_{-n} the number served with UAV n removed (it serves
nobody and interferes with nobody; with ``nearest`` association its UEs take the nearest other UAV
in range, with cluster association its cluster's UEs have no UAV), UAV n's marginal count is
S - S_{-n}: its own M_n less what its interference costs the others. It can be negative (a UAV
whose interference loses the others more UEs than it serves). The reward is

    d_n = min(1, (S - S_{-n}) / max(M_total_n, 1)) - 1,

on the scale of the paper's r_n = min(1, M_n / M_total_n) - 1: d_n = r_n where UAV n interferes
with no one who is served. It costs N + 1 evaluations of the per-target service per step (one with
every UAV, one without each), compiled; :func:`difference_batch` runs it over a batch.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine import service
from uavrl.engine.ego import served_targets_at, served_targets_without
from uavrl.engine.fast_model import has_backhaul
from uavrl.radio.a2g_shadowing import link_power_w


@numba.njit(cache=True, nogil=True)
def link_power(model, pos, k, t):
    """The power (W) UAV k at its node ``pos[k]`` delivers to target t (the expressions of
    :func:`uavrl.engine.ego.served_targets_at`)."""
    p = model.params
    cell = p.cell_m
    ij = model.targets_ij
    dz = model.z_levels_m[pos[k, 2]] - p.ue_height_m
    dx = model.targets_xy[t, 0] - pos[k, 0] * cell
    dy = model.targets_xy[t, 1] - pos[k, 1] * cell
    d2 = dx * dx + dy * dy + dz * dz
    if p.silent_far and d2 > p.coverage2_m2:
        return 0.0
    if p.use_table:
        return model.power_table[pos[k, 2], abs(ij[t, 0] - pos[k, 0]), abs(ij[t, 1] - pos[k, 1])]
    sh = model.shadow
    return link_power_w(p.a2g, sh, sh.offsets, t, ij[t, 0], ij[t, 1], pos[k, 0], pos[k, 1], pos[k, 2], d2, dz)


@numba.njit(cache=True, nogil=True)
def marginal_counts(model, pos, out):
    """out[n] = S - S_{-n} (UEs) for every UAV n of one deployment at nodes ``pos`` (N, 3).

    With ``nearest`` association, removing a UAV moves its UEs to others (their loads and SINR
    thresholds change): one evaluation without each UAV. With cluster association nothing but the
    interference changes for the others' UEs: a served one stays served (less interference), so
    S_{-n} = S - M_n + the others' unserved UEs that reach their threshold without n's power, the
    interference summed again without n in the same order as the full evaluation (the same floats).
    """
    n = pos.shape[0]
    n_t = model.targets_xy.shape[0]
    owner = np.empty(n_t, dtype=np.int64)
    served = np.empty(n_t, dtype=np.bool_)
    served_targets_at(model, pos, owner, served)
    total = served.sum()
    if model.params.nearest:
        for k in range(n):
            served_targets_without(model, pos, owner, served, k)
            out[k] = total - served.sum()
        return
    p = model.params
    m_served = np.zeros(n)
    associated = np.zeros(n, dtype=np.int64)
    for t in range(n_t):
        if owner[t] >= 0:
            associated[owner[t]] += 1
            if served[t]:
                m_served[owner[t]] += 1.0
    gamma = np.empty(n)
    service.sinr_thresholds(p.rate_threshold_bps, p.bandwidth_hz, associated, gamma)
    backhaul = np.empty(n, dtype=np.bool_)
    for k in range(n):
        backhaul[k] = has_backhaul(model, pos[k, 0], pos[k, 1], pos[k, 2])
    candidates = [t for t in range(n_t) if owner[t] >= 0 and not served[t] and backhaul[owner[t]]]
    powers = np.empty((len(candidates), n))
    for c in range(len(candidates)):
        for k in range(n):
            powers[c, k] = link_power(model, pos, k, candidates[c])
    for k in range(n):
        gained = 0
        for c in range(len(candidates)):
            t = candidates[c]
            o = owner[t]
            if o == k:
                continue
            interference = model.tbs_interference_w[t]
            for j in range(n):
                if j != o and j != k:
                    interference += powers[c, j]
            if powers[c, o] / (interference + p.noise_w) >= gamma[o]:
                gained += 1
        out[k] = m_served[k] - gained


@numba.njit(cache=True, nogil=True)
def difference_rewards_at(model, pos, out):
    """out[n] = d_n (see the module docstring) for every UAV n of one deployment at ``pos``."""
    marginal_counts(model, pos, out)
    for k in range(pos.shape[0]):
        out[k] = min(1.0, out[k] / max(model.m_total[k], 1.0)) - 1.0


@numba.njit(parallel=True, cache=True, nogil=True)
def difference_batch(models, states, final_positions, done, out, n_chunks):
    """d_n of every deployment b of a batch into ``out[b, :N_b]`` (B, N_max; padding 0) after a
    step: at the nodes its episode ended on (``final_positions[b]``) where ``done[b]``, else at its
    state's nodes (``states[b]``, as :func:`uavrl.engine.ego_batches.ego_batch` reads them); the B axis
    over ``n_chunks`` contiguous shares."""
    n_env = len(states)
    n_chunks = max(1, min(n_chunks, n_env))
    for c in numba.prange(n_chunks):
        for b in range(c * n_env // n_chunks, (c + 1) * n_env // n_chunks):
            pos = states[b][0]
            n = pos.shape[0]
            if done[b]:
                pos = final_positions[b, :n].copy()
            out[b, :] = 0.0
            difference_rewards_at(models[b], pos, out[b, :n])


def difference_rewards(sim: object) -> NDArray[np.float64]:
    """(N,) d_n of ``sim``'s UAVs now (the fast backend's model)."""
    state = sim.backend.state  # type: ignore[attr-defined]
    out = np.empty(sim.n_uavs)  # type: ignore[attr-defined]
    difference_rewards_at(state.model, state.positions, out)
    return out
