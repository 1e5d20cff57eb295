"""A deep copy of a simulator is refused: its compiled step would keep advancing the original."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator


def test_deepcopy_is_refused_and_the_original_is_untouched() -> None:
    sim = Simulator(preset("paper").with_overrides({"users.n_users": 60}), 0, record_trajectory=False)
    sim.reset(seed=0)
    before = np.array(sim.positions, copy=True)
    with pytest.raises(TypeError, match="Simulator.copy"):
        copy.deepcopy(sim)
    assert np.array_equal(sim.positions, before)


def test_copy_is_an_independent_simulator() -> None:
    sim = Simulator(preset("paper").with_overrides({"users.n_users": 60}), 0, record_trajectory=False)
    sim.reset(seed=0)
    twin = sim.copy()
    twin.reset(seed=0)
    start = np.array(sim.positions, copy=True)
    for action in range(1, 5):  # a few moves, so the twin surely leaves its start
        twin.step(np.full(twin.n_uavs, action, dtype=np.int64))
    assert not np.array_equal(twin.positions, start)
    assert np.array_equal(sim.positions, start)
