"""The ``ego`` and ``ego_fine`` observations of every deployment of a batch, in one compiled loop.

:func:`ego_batch` runs :func:`uavrl.engine.ego.ego_kernel`, or with ``fine``
:func:`uavrl.engine.ego_fine.ego_fine_kernel`, on each deployment b into ``out[b]``. One source
serves both (they were the same loop with another kernel). The kernel is chosen by a flag, not
passed in: a numba function made by a factory closing over the kernel compiles, but its on-disk
cache is never hit again (the closure's dispatcher pickles differently in every process, so each
process recompiled it and added another entry to the cache).
"""

from __future__ import annotations

import numba

from uavrl.engine.ego import ego_kernel
from uavrl.engine.ego_fine import ego_fine_kernel


@numba.njit(parallel=True, cache=True, nogil=True)
def ego_batch(models, states, areas, statics, out, n_chunks, fine):
    """The (B, N_max, F) ``ego`` observation (``fine``: ``ego_fine``) of every deployment b of a
    batch into ``out[b]``, the B axis over ``n_chunks`` contiguous shares (numba's threads);
    ``states[b]`` = (nodes, ..., floats), the UAVs' accumulated throughput after their 2N floats."""
    n_env = len(states)
    n_chunks = max(1, min(n_chunks, n_env))
    for c in numba.prange(n_chunks):
        for b in range(c * n_env // n_chunks, (c + 1) * n_env // n_chunks):
            pos, _, fl = states[b]
            n = pos.shape[0]
            if fine:
                ego_fine_kernel(models[b], pos, fl[2 * n :], areas[b], statics[b], out[b])
            else:
                ego_kernel(models[b], pos, fl[2 * n :], areas[b], statics[b], out[b])
