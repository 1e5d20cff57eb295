"""The ``ego`` and ``ego_fine`` observations of every deployment of a batch, in one compiled loop.

:func:`ego_batch` writes :func:`uavrl.engine.ego.ego_kernel`'s rows, or with ``fine``
:func:`uavrl.engine.ego_fine.ego_fine_kernel`'s, for each deployment b into ``out[b]``. One source
serves both (they were the same loop with another kernel). The kernel is chosen by a flag, not
passed in: a numba function made by a factory closing over the kernel compiles, but its on-disk
cache is never hit again (the closure's dispatcher pickles differently in every process, so each
process recompiled it and added another entry to the cache).

Both observations start from each target's serving UAV and whether it is served
(:func:`uavrl.engine.ego.served_targets_at`), an evaluation of the network as costly as the
batched step's own. The batched step keeps its evaluation per target
(:func:`uavrl.engine.batched.step_batch`'s ``kept``), so a copy whose state is still the one the
step left reads it from there; the others (a copy restarted or changed outside the kernel) are
evaluated here. The two give the same rows bit for bit (the same comparisons of the same sums).
"""

from __future__ import annotations

import numba
import numpy as np

from uavrl.engine.ego import ego_rows, served_targets_at
from uavrl.engine.ego_fine import ego_fine_rows
from uavrl.engine.fast_model import has_backhaul


@numba.njit(cache=True, nogil=True)
def served_from_kept(model, pos, kept, owner, served):
    """:func:`uavrl.engine.ego.served_targets_at` from the step's ``kept`` (2, T): row 0 the
    serving UAV, row 1 whether the SINR passed; a target is served where it passed and its UAV's
    node has backhaul (as the step's served counts and ``served_targets_at`` have it)."""
    n = pos.shape[0]
    backhaul = np.empty(n, dtype=np.bool_)
    for k in range(n):
        backhaul[k] = has_backhaul(model, pos[k, 0], pos[k, 1], pos[k, 2])
    for t in range(owner.shape[0]):
        o = kept[0, t]
        owner[t] = o
        served[t] = o >= 0 and kept[1, t] != 0 and backhaul[o]


@numba.njit(parallel=True, cache=True, nogil=True)
def ego_batch(models, states, areas, statics, out, n_chunks, fine, kept, kept_ok):
    """The (B, N_max, F) ``ego`` observation (``fine``: ``ego_fine``) of every deployment b of a
    batch into ``out[b]``, the B axis over ``n_chunks`` contiguous shares (numba's threads);
    ``states[b]`` = (nodes, ..., floats), the UAVs' accumulated throughput after their 2N floats.
    ``kept[b]``, where ``kept_ok[b]``: the per-target service of b's state now, kept by the
    batched step (otherwise b's state is evaluated here)."""
    n_env = len(states)
    n_chunks = max(1, min(n_chunks, n_env))
    for c in numba.prange(n_chunks):
        for b in range(c * n_env // n_chunks, (c + 1) * n_env // n_chunks):
            pos, _, fl = states[b]
            n = pos.shape[0]
            model = models[b]
            n_t = model.targets_xy.shape[0]
            owner = np.empty(n_t, dtype=np.int64)
            served = np.empty(n_t, dtype=np.bool_)
            if kept_ok[b]:
                served_from_kept(model, pos, kept[b], owner, served)
            else:
                served_targets_at(model, pos, owner, served)
            ego_rows(model, pos, fl[2 * n :], areas[b], statics[b], out[b], owner, served)
            out[b, n:] = 0.0  # padding rows (``out`` may be the caller's reused buffer)
            if fine:
                ego_fine_rows(model, pos, statics[b], out[b], owner, served)
