"""``uavrl bench --batched``'s shared-record kernel timing runs on the batch's current kernel
arguments (it once indexed them by an older layout and failed on every run)."""

from __future__ import annotations

import numpy as np
from uavrl.experiments import bench_batched

from uavrl.core.config import preset
from uavrl.engine.batched import BatchedSimulator


def test_shared_record_timing_steps_the_batch_kernel_and_moves_the_uavs() -> None:
    config = preset("paper").with_overrides({"users.n_users": 60})
    batch = BatchedSimulator.copies(4, config)
    batch.reset(seed=0)
    start = np.array(batch._states[0][0], copy=True)
    rng = np.random.default_rng(0)
    n = batch.simulators[0].n_uavs
    actions = rng.integers(1, 5, size=(3, 4, n)).astype(np.int64)
    rates = bench_batched._batch_rates(batch, actions, [1], 1, shared_record=True)
    assert set(rates) == {1} and rates[1] > 0.0
    assert not np.array_equal(batch._states[0][0], start)  # the kernel stepped copy 0's UAVs
