"""The compiled episode step's calling convention: packed per-UAV buffers and direct entry points.

Each argument costs time at every call from Python into a kernel, so the small per-UAV arrays of
an episode travel packed: ``ints`` (3, N) rows are moved, served, associated; ``floats`` is the
rewards (N), the UAV returns (N) and the episode accumulator (:data:`uavrl.engine.episode.N_ACC`).
The fast and spatial backends and the batch share this layout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl.engine import episode


@numba.njit(cache=True, nogil=True)
def unpack(ints, floats):
    """Views (moved, served, associated, rewards, uav_returns, acc) of the packed buffers."""
    n = ints.shape[1]
    return ints[0], ints[1], ints[2], floats[:n], floats[n : 2 * n], floats[2 * n :]


def packed_buffers(n_uavs: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Zeroed ``ints`` (3, N) and ``floats`` (2 N + N_ACC) for :func:`episode_step`."""
    return np.zeros((3, n_uavs), dtype=np.int64), np.zeros(2 * n_uavs + episode.N_ACC)


def entry_point(kernel: Any, *example_args: Any) -> Callable[..., Any]:
    """The compiled entry of ``kernel`` for the types of ``example_args``.

    Calling it skips numba's dispatcher, whose type resolution of a FastModel (a tuple of arrays)
    costs about 2 us a call, as much as a sixth of a step. Arguments must keep those types.
    """
    sig = tuple(numba.typeof(a) for a in example_args)
    kernel.compile(sig)
    return kernel.overloads[sig].entry_point


def views(ints: NDArray[np.int64], floats: NDArray[np.float64]) -> tuple[NDArray, ...]:
    """:func:`unpack` from Python: (moved, served, associated, rewards, uav_returns, acc) views."""
    return unpack.py_func(ints, floats)


@numba.njit(cache=True, nogil=True)
def _set_item(items, k, item):
    items[k] = item


def _fingerprint(value: object) -> object:
    """What numba's type of ``value`` depends on (dtype, dimensions, layout, flags; recursively
    through tuples), cheap to take from Python."""
    if isinstance(value, np.ndarray):
        f = value.flags
        layout = "C" if f.c_contiguous else "F" if f.f_contiguous else "A"  # as numba names it
        return (value.dtype.str, value.ndim, layout, f.writeable, f.aligned)
    if isinstance(value, tuple):
        return (type(value), tuple(_fingerprint(v) for v in value))
    if isinstance(value, int):  # numba types a Python int by its range
        return (type(value), -(2**63) <= value < 2**63)
    return type(value)


class ListSetter:
    """``items[k] = item`` for a numba typed list of tuples of arrays, without numba's type
    resolution of the item (which for a world tuple of 27 arrays costs a few hundred us a call, more
    than a copy's step): an item shaped like the example goes through the compiled entry point, any
    other through the list's own ``__setitem__`` (which converts or refuses it)."""

    def __init__(self, items, example: tuple) -> None:
        self._items = items
        self._print = _fingerprint(example)
        self._entry = entry_point(_set_item, items, 0, example)

    def __call__(self, k: int, item: tuple) -> None:
        if _fingerprint(item) == self._print:
            self._entry(self._items, k, item)
        else:
            self._items[k] = item
