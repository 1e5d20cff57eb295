"""VDN (agents/vdn.py): its TD target against a loop written out by hand, determinism per seed on
CPU, checkpoint/resume equal to an uninterrupted run, files without pickles, bad hyperparameters."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from uavrl.agents import registry
from uavrl.agents.base import run_episode

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator

FAST = {"hidden": 16, "batch_size": 8, "learning_starts": 8, "train_freq": 2, "target_update": 5}


def small_sim(steps: int = 12) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160})
    return Simulator(cfg, 0, record_trajectory=False)


def _train(episodes: int, seed: int = 0, **params):
    agent = registry.make_direct("vdn", small_sim(), {**FAST, **params}, seed)
    agent.plan(4)
    records = []
    agent.learn(episodes, records.append)
    return agent, records


def _weights(agent) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in [*agent.q.parameters(), *agent.q_target.parameters()]]


def test_the_joint_target_is_the_sum_of_each_uavs_double_dqn_value():
    agent, _ = _train(2, seed=3)
    assert agent.gradient_steps > 0 and agent.filled == 24
    idx = torch.arange(6)
    next_obs = agent._inputs(agent.buffer["next_obs"][idx])
    rewards = agent.buffer["rewards"][idx]
    terminal = torch.tensor([False, True, False, False, True, False])
    got = agent.joint_target(rewards, next_obs, terminal).numpy()
    gamma = agent.params["gamma"]
    for b in range(6):
        total = 0.0
        for n in range(agent.n):
            x = next_obs[b, n]
            with torch.no_grad():
                a = int(agent.q(x).argmax())
                total += float(agent.q_target(x)[a])
        expected = float(rewards[b]) + (0.0 if terminal[b] else gamma * total)
        assert got[b] == pytest.approx(expected, rel=1e-5, abs=1e-6)
    # the reward stored is r_sys / N: a team reward in [-1, 0]
    assert float(agent.buffer["rewards"][: agent.filled].min()) >= -1.0
    assert float(agent.buffer["rewards"][: agent.filled].max()) <= 0.0


def test_vdn_is_deterministic_per_seed_on_cpu():
    a, ra = _train(3, seed=5)
    b, rb = _train(3, seed=5)
    for x, y in zip(_weights(a), _weights(b)):
        np.testing.assert_array_equal(x, y)
    assert [r.system_reward for r in ra] == [r.system_reward for r in rb]
    c, _ = _train(3, seed=6)
    assert any(not np.array_equal(x, y) for x, y in zip(_weights(a), _weights(c)))


def test_vdn_resume_equals_an_uninterrupted_run(tmp_path):
    full, rec_full = _train(4, seed=2)
    part, rec_part = _train(2, seed=2)
    part.checkpoint(tmp_path / "ckpt")
    resumed = registry.make_direct("vdn", small_sim(), FAST, 2)
    resumed.plan(4)
    resumed.restore(tmp_path / "ckpt")
    rec_rest = []
    resumed.learn(4, rec_rest.append)
    assert [r.episode for r in rec_rest] == [3, 4]
    assert [r.system_reward for r in rec_part + rec_rest] == [r.system_reward for r in rec_full]
    assert [r.epsilon for r in rec_part + rec_rest] == [r.epsilon for r in rec_full]
    for x, y in zip(_weights(full), _weights(resumed)):
        np.testing.assert_array_equal(x, y)
    torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)  # tensors and containers only
    small = registry.make_direct("vdn", small_sim(), {**FAST, "buffer_size": 10}, 2)
    with pytest.raises(ConfigError, match="checkpoint"):
        small.restore(tmp_path / "ckpt")


def test_vdn_saves_and_loads_the_greedy_network(tmp_path):
    agent, _ = _train(2, seed=1)
    run_episode(agent, agent.simulator, seed=7)
    first = agent.simulator.stats.system_return
    agent.save(tmp_path / "agent.pt")
    other = registry.make_direct("vdn", small_sim(), FAST, 9)
    other.load(tmp_path / "agent.pt")
    run_episode(other, other.simulator, seed=7)
    assert other.simulator.stats.system_return == first
    wrong = registry.make_direct("vdn", small_sim(), {**FAST, "observation": "local"}, 0)
    with pytest.raises(ConfigError, match="agent file"):
        wrong.load(tmp_path / "agent.pt")


def test_exploration_decays_linearly_to_its_floor_over_its_fraction_of_the_budget():
    agent = registry.make_direct("vdn", small_sim(), {**FAST, "exploration_fraction": 0.5}, 0)
    agent.plan(10)  # 10 episodes x 12 steps: the decay ends at 60 joint steps
    assert agent.epsilon_at(0) == 1.0
    assert agent.epsilon_at(30) == pytest.approx(1.0 + 0.5 * (0.05 - 1.0))
    assert agent.epsilon_at(60) == pytest.approx(0.05)
    assert agent.epsilon_at(1000) == pytest.approx(0.05)
    unplanned = registry.make_direct("vdn", small_sim(), {**FAST, "exploration_fraction": 0.5}, 0)
    unplanned.learn(2)  # no plan(): the budget is learn's target, 2 episodes of 12 steps
    assert unplanned.epsilon_at(6) == pytest.approx(1.0 + 0.5 * (0.05 - 1.0))


@pytest.mark.parametrize(
    "params, field",
    [
        ({"gamma": 1.5}, "gamma"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"buffer_size": 0}, "buffer_size"),
        ({"batch_size": 2.5}, "batch_size"),
        ({"train_freq": 0}, "train_freq"),
        ({"target_update": -1}, "target_update"),
        ({"exploration_fraction": 0.0}, "exploration_fraction"),
        ({"epsilon_end": 2.0}, "epsilon_end"),
        ({"hidden": "big"}, "hidden"),
        ({"observation": "pixels"}, "observation"),
        ({"device": "tpu"}, "device"),
        ({"torch_threads": 0}, "torch_threads"),
        ({"epsilon": 0.1}, "epsilon"),  # not a key of VDN
    ],
)
def test_vdn_bad_hyperparameters_name_the_field(params, field):
    with pytest.raises(ConfigError, match=f"agents.vdn.{field}"):
        registry.make_direct("vdn", small_sim(), params, 0)
