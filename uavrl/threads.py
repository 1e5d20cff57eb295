"""numba's threading layer for the parallel kernels (the batched step, the spatial evaluation).

Unless ``NUMBA_THREADING_LAYER`` says otherwise, importing this module selects numba's
``workqueue`` layer (before the first parallel call; the choice is the process's). It is
fork-safe, where GNU OpenMP (numba's default on Linux) stops any forked child that runs a
parallel kernel (gymnasium's ``AsyncVectorEnv`` forks by default), and on a loaded machine it was
several times faster than OpenMP, whose waiting threads spin. It is not thread-safe: call the
parallel kernels from one Python thread at a time.
"""

from __future__ import annotations

import os

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "workqueue"
