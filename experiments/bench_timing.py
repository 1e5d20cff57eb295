"""The step-rate timer the benchmarks share (``uavrl bench``, its channel and dynamics sections)."""

from __future__ import annotations

import time

import numpy as np

from uavrl.engine.simulator import Simulator


def steps_per_s(sim: Simulator, actions: np.ndarray) -> float:
    """Joint steps per second (1/s) of ``sim.step`` over the rows of ``actions`` (T, N), from a reset
    with seed 0; an episode that ends is reset (unseeded) on the clock."""
    sim.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        sim.step(a)
        if sim.done:
            sim.reset()
    return len(actions) / (time.perf_counter() - t0)
