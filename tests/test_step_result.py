"""Simulator.step's result, field by field, against the backend's state after the step and the
episode's counters: each array a copy of its own (a later step does not change it)."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator


def test_each_field_of_a_step_result_is_the_backends_after_that_step():
    # 1,200 UEs: some associated UEs go unserved, so served and associated differ
    cfg = preset("paper").with_overrides({"uav.battery_steps": 6, "users.n_users": 1200})
    sim = Simulator(cfg, 0, record_trajectory=False)
    sim.reset(seed=3)
    rng = np.random.default_rng(0)
    results = []
    while not sim.done:
        before = sim.positions.copy()
        res = sim.step(rng.integers(0, 7, sim.n_uavs))
        b = sim.backend
        np.testing.assert_array_equal(res.rewards, b.rewards)
        np.testing.assert_array_equal(res.served, b.served)
        np.testing.assert_array_equal(res.associated, b.associated)
        np.testing.assert_array_equal(res.moved, np.any(sim.positions != before, axis=1))
        assert res.moved.dtype == np.bool_ and res.served.dtype == res.associated.dtype == np.int64
        assert res.system_reward == pytest.approx(float(np.sum(res.rewards)), abs=1e-12)
        assert type(res.terminated) is bool and type(res.truncated) is bool
        results.append((res, res.served.copy(), res.associated.copy()))
    assert results[-1][0].truncated != results[-1][0].terminated and len(results) <= 6
    assert not results[0][0].truncated and not results[0][0].terminated
    assert any(not np.array_equal(r.served, r.associated) for r, _, _ in results)  # told apart
    for res, served, associated in results:  # copies: later steps left them as they were
        np.testing.assert_array_equal(res.served, served)
        np.testing.assert_array_equal(res.associated, associated)
