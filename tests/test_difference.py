"""Difference rewards against a brute-force recomputation: for each UAV n, a reference-backend
simulator of the same world without UAV n (and without its cluster's UEs, whom nobody else may
serve) counts the UEs served, S_{-n}; d_n = min(1, (S - S_{-n}) / M_total_n) - 1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.difference import difference_rewards, marginal_counts
from uavrl.engine.simulator import Simulator


def small_sim(seed: int = 0, **over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": 30, "users.n_users": 200, **over})
    return Simulator(cfg, seed, record_trajectory=False)


def served_without(sim: Simulator, n: int) -> int:
    """UEs served with UAV n taken out of the world, by the reference backend."""
    dep = sim.deployment
    keep_uav = np.arange(dep.n_uavs) != n
    if dep.association == "cluster":
        keep_t = dep.target_owner != n
        owner = dep.target_owner[keep_t]
        owner = owner - (owner > n)
    else:
        keep_t = np.ones(dep.n_targets, dtype=bool)
        owner = dep.target_owner
    smaller = dataclasses.replace(
        dep,
        target_users=dep.target_users[keep_t],
        target_owner=owner,
        target_group=dep.target_group[keep_t],
        area_xy_m=dep.area_xy_m[keep_uav],
        area_radius_m=dep.area_radius_m[keep_uav],
        m_total=dep.m_total[keep_uav],
        uav_region=dep.uav_region[keep_uav],
    )
    other = Simulator(sim.config, deployment=smaller, backend="reference", record_trajectory=False)
    other.reset(seed=0)
    other.set_positions(sim.positions[keep_uav])
    return int(other.served.sum())


@pytest.mark.parametrize("over", [{}, {"clustering.method": "region"}])
def test_difference_rewards_equal_a_recomputation_without_each_uav(over):
    """Checked every 10th step of a random walk and at the first steps where some UAV's credit is
    not its own M_n (its interference cost the others UEs), so both cases are recomputed."""
    sim = small_sim(**over)
    sim.reset(seed=1)
    rng = np.random.default_rng(0)
    interference_checks = 0
    for step in range(150):
        if sim.done:
            sim.reset(seed=step)
        sim.step(rng.integers(0, 7, sim.n_uavs))
        got = np.empty(sim.n_uavs)
        marginal_counts(sim.backend.state.model, sim.backend.state.positions, got)
        interference = bool((got != sim.served).any())
        if step % 10 != 0 and not (interference and interference_checks < 2):
            continue
        interference_checks += interference
        total = int(sim.served.sum())
        want = np.array([total - served_without(sim, n) for n in range(sim.n_uavs)], dtype=np.float64)
        np.testing.assert_array_equal(got, want)
        m = np.maximum(sim.deployment.m_total, 1.0)
        np.testing.assert_allclose(difference_rewards(sim), np.minimum(1.0, want / m) - 1.0)
    assert interference_checks > 0  # some credit was not M_n, and was recomputed


def test_batched_difference_rewards_use_the_state_each_step_reached():
    cfg = small_sim().config
    batch = BatchedSimulator.layouts([0, 1, 2], cfg)
    batch.reset(seed=5)
    rng = np.random.default_rng(2)
    ended = 0
    for _ in range(35):  # past the 30-step episode: the copies restart, their last state counts
        res = batch.step(rng.integers(0, 7, (batch.n_envs, batch.n_uavs)))
        got = batch.difference_rewards(res)
        batch.sync_rows()
        for b, sim in enumerate(batch.simulators):
            n = sim.n_uavs
            pos = res.final_positions[b, :n] if res.done[b] else sim.positions
            ref = Simulator(sim.config, deployment=sim.deployment, backend="fast", record_trajectory=False)
            ref.reset(seed=0)
            ref.set_positions(pos)
            np.testing.assert_allclose(got[b, :n], difference_rewards(ref))
            assert not got[b, n:].any()
        ended += int(res.done.sum())
    assert ended > 0
