"""The ``ego_fine`` observation: its extra channels against a loop over the UEs, its numpy twin,
the batch's compiled call, and the ``ego`` features it starts with unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.ego import EGO_FEATURES, EGO_K, ego_observation
from uavrl.engine.ego_fine import (
    EGO_FINE_FEATURES,
    EGO_FINE_K,
    EGO_FINE_MAP,
    EGO_FINE_SERVED,
    ego_fine_observation,
    ego_fine_reference,
)
from uavrl.engine.observation import FEATURES, observe, target_service
from uavrl.engine.simulator import Simulator


def small_sim(steps: int = 40, seed: int = 0, **over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160, **over})
    return Simulator(cfg, seed, record_trajectory=False)


def brute_force(sim: Simulator) -> np.ndarray:
    """The extra features, UAV by UAV and UE by UE, from the module docstring's definitions."""
    owner, served = target_service(sim)
    dep, half = sim.deployment, sim.config.uav.coverage_m
    h_ue = sim.config.users.height_m
    cluster = dep.association == "cluster"
    coarse_cell = 2 * half / EGO_K
    fine_half = half / 3.0
    fine_cell = 2 * fine_half / EGO_FINE_K
    rows = []
    for a in range(sim.n_uavs):
        x, y, z = sim.positions_m()[a]
        sets: list[list[tuple[float, float]]] = [[], [], []]
        coarse = np.zeros((EGO_K, EGO_K))
        fine = np.zeros((3, EGO_FINE_K, EGO_FINE_K))
        for t, (tx, ty) in enumerate(dep.targets_xy_m):
            dx, dy = tx - x, ty - y
            own = dep.target_owner[t] == a if cluster else owner[t] == a
            unserved_mine = not served[t] and (dep.target_owner[t] == a if cluster else True)
            mine = bool(served[t]) and owner[t] == a
            if own:
                sets[0].append((dx, dy))
            if mine:
                sets[1].append((dx, dy))
                i = min(max(int(np.floor((dx + half) / coarse_cell)), 0), EGO_K - 1)
                j = min(max(int(np.floor((dy + half) / coarse_cell)), 0), EGO_K - 1)
                coarse[i, j] += 1
            if unserved_mine:
                sets[2].append((dx, dy))
            in_range = np.sqrt(dx * dx + dy * dy + (z - h_ue) ** 2) <= half
            ch = 0 if unserved_mine else 1 if mine else 2 if served[t] and in_range else None
            fi, fj = np.floor((dx + fine_half) / fine_cell), np.floor((dy + fine_half) / fine_cell)
            if ch is not None and 0 <= fi < EGO_FINE_K and 0 <= fj < EGO_FINE_K:
                fine[ch, int(fi), int(fj)] += 1
        cents = []
        for group in sets:
            c = np.mean(group, axis=0) / half if group else np.zeros(2)
            cents.extend(np.clip(c, -1, 1))
        m = max(dep.m_total[a], 1.0)
        counts = np.minimum(np.concatenate([coarse.ravel(), fine.ravel()]) / m, 1)
        rows.append(np.concatenate([cents, counts]))
    return np.array(rows)


@pytest.mark.parametrize("over", [{}, {"clustering.method": "region"}])
def test_ego_fine_equals_a_loop_over_the_ues_and_keeps_ego(over):
    sim = small_sim(**over)
    sim.reset(seed=0)
    rng = np.random.default_rng(0)
    checked_fine = 0
    for step in range(25):
        sim.step(rng.integers(0, 7, sim.n_uavs))
        if step % 6 != 5:
            continue
        obs = ego_fine_observation(sim)
        assert obs.shape == (sim.n_uavs, EGO_FINE_FEATURES) == (sim.n_uavs, FEATURES["ego_fine"])
        assert obs.min() >= -1.0 and obs.max() <= 1.0
        np.testing.assert_array_equal(obs[:, :EGO_FEATURES], ego_observation(sim))
        np.testing.assert_allclose(obs[:, EGO_FEATURES:], brute_force(sim), atol=1e-6)
        np.testing.assert_allclose(obs, ego_fine_reference(sim, *target_service(sim)), atol=1e-6)
        checked_fine += int(obs[:, EGO_FINE_MAP:].any(axis=1).sum())
        assert obs[:, EGO_FINE_SERVED:EGO_FINE_MAP].any()  # some UAV serves someone
    assert checked_fine > 0  # the fine window held UEs at some check, so it was tested


def test_observe_gives_ego_fine_on_both_backends():
    fast = small_sim()
    ref = Simulator(deployment=fast.deployment, backend="reference", record_trajectory=False)
    for sim in (fast, ref):
        sim.reset(seed=4)
    rng = np.random.default_rng(3)
    for _ in range(5):
        a = rng.integers(0, 7, fast.n_uavs)
        fast.step(a)
        ref.step(a)
    np.testing.assert_allclose(observe(fast, "ego_fine"), observe(ref, "ego_fine"), atol=1e-5)


def test_batched_ego_fine_equals_each_simulator_alone_and_ego_is_unchanged():
    batch = BatchedSimulator.layouts([0, 1, 2], small_sim().config)
    batch.reset(seed=5)
    rng = np.random.default_rng(2)
    for _ in range(9):
        batch.step(rng.integers(0, 7, (batch.n_envs, batch.n_uavs)))
    got = batch.observations("ego_fine")
    coarse = batch.observations("ego")
    batch.sync_rows()
    for b, sim in enumerate(batch.simulators):
        n = sim.n_uavs
        np.testing.assert_array_equal(got[b, :n], ego_fine_observation(sim))
        np.testing.assert_array_equal(got[b, :n, :EGO_FEATURES], coarse[b, :n])
        assert not got[b, n:].any()
