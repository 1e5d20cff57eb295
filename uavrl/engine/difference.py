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

from uavrl.engine.ego import served_targets_at, served_targets_without


@numba.njit(cache=True, nogil=True)
def marginal_counts(model, pos, out):
    """out[n] = S - S_{-n} (UEs) for every UAV n of one deployment at nodes ``pos`` (N, 3)."""
    n = pos.shape[0]
    n_t = model.targets_xy.shape[0]
    owner = np.empty(n_t, dtype=np.int64)
    served = np.empty(n_t, dtype=np.bool_)
    served_targets_at(model, pos, owner, served)
    total = served.sum()
    for k in range(n):
        served_targets_without(model, pos, owner, served, k)
        out[k] = total - served.sum()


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
    state's nodes (``states[b]``, as :func:`uavrl.engine.ego.ego_batch` reads them); the B axis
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
