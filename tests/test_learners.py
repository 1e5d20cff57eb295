"""The learners' observations (``local``, the global state) against loops written out by hand,
and MAPPO: determinism per seed on CPU, checkpoint/resume equal to an uninterrupted run, files
without pickles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from agents import registry
from agents.base import run_episode
from uavrl.config import preset
from uavrl.envs.pettingzoo_env import UAVBSParallelEnv
from uavrl.errors import ConfigError
from uavrl.observation import (
    FEATURES,
    LOCAL_K,
    NEAREST_UAVS,
    global_state,
    local_map,
    nearest_uavs,
    observe,
    state_size,
)
from uavrl.simulator import Simulator


def small_sim(steps: int = 12, **over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160, **over})
    return Simulator(cfg, 0, record_trajectory=False)


def _moved(sim: Simulator, steps: int = 15, seed: int = 0) -> Simulator:
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        sim.step(rng.integers(0, 7, sim.n_uavs))
    return sim


@pytest.fixture(scope="module")
def moved_sim() -> Simulator:
    return _moved(small_sim(steps=100))


def test_local_map_matches_a_loop_over_the_ues(moved_sim):
    sim = moved_sim
    dep = sim.deployment
    state = sim.network_state()  # the readable reference evaluation, not the fast path
    k, half = LOCAL_K, sim.config.uav.coverage_m
    cell = 2 * half / k
    expected = np.zeros((sim.n_uavs, 2, k, k))
    pos = sim.positions_m()
    for n in range(sim.n_uavs):
        for t, user in enumerate(dep.target_users):
            serving = int(state.serving[user])
            served = bool(state.served[user]) and 0 <= serving < sim.n_uavs
            i = min(max(math.floor((dep.targets_xy_m[t, 0] - pos[n, 0] + half) / cell), 0), k - 1)
            j = min(max(math.floor((dep.targets_xy_m[t, 1] - pos[n, 1] + half) / cell), 0), k - 1)
            if dep.target_owner[t] == n and not served:
                expected[n, 0, i, j] += 1
            if served and serving != n:
                expected[n, 1, i, j] += 1
        expected[n] = np.minimum(expected[n] / dep.m_total[n], 1.0)
    got = local_map(sim)
    np.testing.assert_allclose(got, expected, atol=1e-6)
    # every unserved UE of a UAV's cluster is on its map (far ones on the border cells), and a
    # cell of channel 0 never holds more than M_total_n, so nothing is clipped away
    unserved = dep.m_total - state.uav_served
    counts = (got[:, 0] * dep.m_total[:, None, None]).sum(axis=(1, 2))
    np.testing.assert_allclose(counts, unserved, atol=1e-4)
    far = np.abs(dep.targets_xy_m[None] - pos[:, None, :2]).max(axis=2) > half
    assert far.any()  # some UEs are off the map, so the border rule is exercised
    assert (got[:, 0] > 0).any() and (got[:, 1] > 0).any()


def test_nearest_uavs_by_hand(moved_sim):
    sim = moved_sim
    pos = sim.positions_m()
    got = nearest_uavs(sim)
    scale = 2 * sim.config.uav.coverage_m
    for n in range(sim.n_uavs):
        others = sorted((float(np.linalg.norm(pos[m] - pos[n])), m) for m in range(sim.n_uavs) if m != n)
        for row, (_, m) in enumerate(others[:NEAREST_UAVS]):
            np.testing.assert_allclose(got[n, row], np.clip((pos[m] - pos[n]) / scale, -1, 1), atol=1e-6)


def test_observation_shapes_and_bounds(moved_sim):
    sim = moved_sim
    n = sim.n_uavs
    assert FEATURES["local"] == 9 + 2 * LOCAL_K**2 + 3 * NEAREST_UAVS == 260
    obs = observe(sim, "local")
    assert obs.shape == (n, 260) and obs.dtype == np.float32
    assert obs.min() >= -1 and obs.max() <= 1
    np.testing.assert_array_equal(obs[:, :9], observe(sim, "rich"))
    grid = obs[:, 9 : 9 + 2 * LOCAL_K**2].reshape(n, 2, LOCAL_K, LOCAL_K)
    np.testing.assert_array_equal(grid, local_map(sim))


def test_global_state_by_hand(moved_sim):
    sim = moved_sim
    n = sim.n_uavs
    s = global_state(sim)
    assert s.shape == (state_size(n),) == (5 * n + 2,)
    state = sim.network_state()
    np.testing.assert_allclose(s[: 3 * n], observe(sim, "position").reshape(-1), atol=1e-6)
    np.testing.assert_allclose(s[3 * n : 4 * n], np.minimum(state.uav_served / sim.m_total, 1), atol=1e-6)
    assert s[-1] == pytest.approx(state.uav_served.sum() / sim.n_targets)
    assert s[-2] == pytest.approx(sim.battery / sim.config.uav.battery_steps)


def test_pettingzoo_state_has_its_space_shape():
    env = UAVBSParallelEnv(observation="local", overrides={"uav.battery_steps": 5})
    env.reset(seed=3)
    s = env.state()
    assert env.state_space.shape == s.shape == (5 * env.sim.n_uavs + 2,)
    assert env.state_space.contains(s)
    obs, *_ = env.step({a: 0 for a in env.agents})
    assert env.observation_space("uav_0").contains(obs["uav_0"])


# -- MAPPO ---------------------------------------------------------------------------------------
FAST = {"hidden": 16, "update_epochs": 2, "minibatches": 2}


def _train(episodes: int, seed: int = 0, **params):
    agent = registry.make("mappo", small_sim(), {**FAST, **params}, seed)
    agent.plan(4)
    records = []
    agent.learn(episodes, records.append)
    return agent, records


def _weights(agent) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in [*agent.actor.parameters(), *agent.critic.parameters()]]


def test_mappo_is_deterministic_per_seed_on_cpu():
    a, ra = _train(2, seed=5)
    b, rb = _train(2, seed=5)
    for x, y in zip(_weights(a), _weights(b)):
        np.testing.assert_array_equal(x, y)
    assert [r.system_reward for r in ra] == [r.system_reward for r in rb]
    c, _ = _train(2, seed=6)
    assert any(not np.array_equal(x, y) for x, y in zip(_weights(a), _weights(c)))


def test_mappo_resume_equals_an_uninterrupted_run(tmp_path):
    full, rec_full = _train(4, seed=2)
    part, rec_part = _train(2, seed=2)
    part.checkpoint(tmp_path / "ckpt")
    resumed = registry.make("mappo", small_sim(), FAST, 2)
    resumed.plan(4)
    resumed.restore(tmp_path / "ckpt")
    rec_rest = []
    resumed.learn(4, rec_rest.append)
    assert [r.episode for r in rec_rest] == [3, 4]
    assert [r.system_reward for r in rec_part + rec_rest] == [r.system_reward for r in rec_full]
    assert rec_rest[-1].env_steps == rec_full[-1].env_steps
    for x, y in zip(_weights(full), _weights(resumed)):
        np.testing.assert_array_equal(x, y)
    # the files hold tensors and plain containers only: they load with weights_only=True
    torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)


def test_mappo_saves_and_loads_the_greedy_actor(tmp_path):
    agent, _ = _train(1, seed=1)
    sim = agent.simulator
    run_episode(agent, sim, seed=7)
    first = sim.stats.system_return
    agent.save(tmp_path / "agent.pt")
    other = registry.make("mappo", small_sim(), FAST, 9)
    other.load(tmp_path / "agent.pt")
    run_episode(other, other.simulator, seed=7)
    assert other.simulator.stats.system_return == first
    wrong = registry.make("mappo", small_sim(), {**FAST, "observation": "rich"}, 0)
    with pytest.raises(ConfigError, match="agent file"):
        wrong.load(tmp_path / "agent.pt")


@pytest.mark.parametrize(
    "params, field",
    [({"gamma": 1.5}, "gamma"), ({"reward": "mine"}, "reward"), ({"device": "tpu"}, "device")],
)
def test_mappo_bad_hyperparameters_name_the_field(params, field):
    with pytest.raises(ConfigError, match=f"agents.mappo.{field}"):
        registry.make("mappo", small_sim(), params, 0)
