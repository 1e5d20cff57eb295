"""The batched DQN and VDN (``agents/dqn_batch.py``): double-DQN targets by hand, the ring's
next observations, learning above a random walk (DQN) and a joint value that follows the team's
return (VDN), determinism, exact resume, files without pickles, a Q-network that acts on another
number of UAVs, one-line errors for bad hyperparameters."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from uavrl.agents import registry
from uavrl.agents.base import run_episode
from uavrl.agents.dqn_batch import td_targets

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.ego import EGO_FEATURES
from uavrl.engine.simulator import Simulator

FAST = {
    "n_envs": 3,
    "hidden": 8,
    "batch_size": 16,
    "learning_starts": 30,
    "target_update": 5,
    "buffer_size": 600,
}


def small_sim(steps: int = 12, seed: int = 0) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160})
    return Simulator(cfg, seed, record_trajectory=False)


def test_double_dqn_targets_by_hand():
    """y = r + gamma (1 - done) Q_target(o', argmax_a Q_online(o', a)), written out per row."""
    online = torch.tensor([[1.0, 5.0, 2.0], [0.0, -1.0, 3.0]])
    target = torch.tensor([[10.0, 20.0, 30.0], [7.0, 8.0, 9.0]])
    rewards, dones = torch.tensor([-0.5, -1.0]), torch.tensor([0.0, 1.0])
    got = td_targets(rewards, dones, online, target, 0.9)
    torch.testing.assert_close(got, torch.tensor([-0.5 + 0.9 * 20.0, -1.0]))


def test_the_ring_holds_each_transitions_next_observation():
    """Slot i's next observation is slot i + 1's: the ego observation the batch gave after the step."""
    agent = registry.make_direct("dqn_batch", small_sim(), {**FAST, "learning_starts": 10**6}, 0)
    agent.learn(1)
    ring, slots = agent.ring, agent.ring["obs"].shape[0]
    assert agent.filled == min(agent.steps, slots - 1) > 2
    np.testing.assert_array_equal(ring["obs"][agent.pos].numpy(), agent.batch.observations("ego"))
    slot, after = agent._sample_slots(50)
    assert torch.all(after == (slot + 1) % slots) and not torch.any(slot == agent.pos)


def _greedy(agent, k: int = 6) -> tuple[float, float]:
    sim = small_sim(steps=60)
    out = []
    for s in range(k):
        run_episode(agent, sim, seed=100 + s)
        out.append((sim.stats.coverage, sim.stats.system_return))
    cover, ret = np.mean(out, axis=0)
    return float(cover), float(ret)


@pytest.mark.slow
def test_dqn_batch_learns_above_a_random_walk():
    """240 episodes of 60 steps on a 160-UE layout: the greedy policy covers more UEs and earns
    a higher system return than a random walk on the same evaluation episodes."""
    walk = _greedy(registry.make_direct("random_walk", small_sim(steps=60), {}, 0))
    params = {"n_envs": 16, "learning_starts": 1000, "exploration_fraction": 0.3}
    agent = registry.make_direct("dqn_batch", small_sim(steps=60), params, 0)
    agent.plan(240)
    agent.learn(240)
    got = _greedy(agent)
    assert got[0] > walk[0] + 0.05 and got[1] > walk[1] + 10, (got, walk)


def _weights(agent) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in [*agent.q.parameters(), *agent.q_target.parameters()]]


@pytest.mark.parametrize("mixer", ["none", "vdn"])
def test_dqn_batch_is_deterministic_per_seed(mixer):
    check_deterministic_per_seed({**FAST, "mixer": mixer})


def check_deterministic_per_seed(params: dict) -> None:
    """Two runs of one seed give the same weights, rewards and step counts (the pipeline's test
    reuses it)."""
    runs = []
    for _ in range(2):
        agent = registry.make_direct("dqn_batch", small_sim(), params, 7)
        records = []
        agent.learn(5, records.append)
        assert agent.gradient_steps > 0
        runs.append((_weights(agent), [r.system_reward for r in records], agent.env_steps))
    for a, b in zip(runs[0][0], runs[1][0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert runs[0][1:] == runs[1][1:] and runs[0][2] > 0


@pytest.mark.parametrize("name", ["dqn_batch", "vdn_batch"])
def test_dqn_batch_resume_equals_an_uninterrupted_run(tmp_path, name):
    """Split at 4 of 8 planned episodes (epsilon decays over the plan, as the harness gives it)."""
    check_resume_equals_uninterrupted(tmp_path, name, FAST)


def check_resume_equals_uninterrupted(tmp_path, name: str, params: dict) -> None:
    """Learn 8 episodes in one go, and 4, a checkpoint, a fresh agent restored from it, then 8:
    the counters, the weights and the replay ring must be the same (the pipeline's test reuses it)."""
    whole = registry.make_direct(name, small_sim(steps=7), params, 2)
    whole.plan(8)
    whole.learn(8)
    part = registry.make_direct(name, small_sim(steps=7), params, 2)
    part.plan(8)
    part.learn(4)
    part.checkpoint(tmp_path / "ckpt")
    resumed = registry.make_direct(name, small_sim(steps=7), params, 2)
    resumed.plan(8)
    resumed.restore(tmp_path / "ckpt")
    resumed.learn(8)
    assert (resumed.episode, resumed.env_steps, resumed.gradient_steps) == (
        whole.episode,
        whole.env_steps,
        whole.gradient_steps,
    )
    for a, b in zip(_weights(whole), _weights(resumed), strict=True):
        np.testing.assert_array_equal(a, b)
    for key in whole.ring:
        torch.testing.assert_close(whole.ring[key], resumed.ring[key], rtol=0, atol=0)
    torch.load(tmp_path / "ckpt" / "state.pt", weights_only=True)  # tensors only


def test_a_saved_q_network_acts_on_another_number_of_uavs(tmp_path):
    agent = registry.make_direct("vdn_batch", small_sim(), FAST, 0)
    agent.learn(3)
    agent.save(tmp_path / "agent.pt")
    torch.load(tmp_path / "agent.pt", weights_only=True)
    other_sim = small_sim(seed=2)  # this layout's clustering needs 9 UAVs, layout 0's 7
    assert (other_sim.n_uavs, agent.simulator.n_uavs) == (9, 7)
    other = registry.make_direct("dqn_batch", other_sim, FAST, 9)
    other.load(tmp_path / "agent.pt")
    other_sim.reset(seed=0)
    obs = other.observe(other_sim)
    assert obs.shape == (9, EGO_FEATURES)
    action = other.act(obs, other_sim)
    with torch.no_grad():
        want = agent.q(torch.as_tensor(obs)).argmax(1).numpy()
    assert action.dtype == np.int64
    np.testing.assert_array_equal(action, want)
    wrong = registry.make_direct("dqn_batch", small_sim(), {**FAST, "hidden": 16}, 0)
    with pytest.raises(ConfigError, match="agent file"):
        wrong.load(tmp_path / "agent.pt")


def test_epsilon_decays_linearly_over_the_planned_episodes():
    agent = registry.make_direct(
        "dqn_batch", small_sim(), {"exploration_fraction": 0.5, "epsilon_end": 0.1}, 0
    )
    agent.plan(100)
    agent._target = 100
    for episode, want in [(0, 1.0), (25, 0.55), (50, 0.1), (90, 0.1)]:
        agent.episode = episode
        assert agent.epsilon() == pytest.approx(want)


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"hidden": 0}, "hidden"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"gamma": 1.5}, "gamma"),
        ({"batch_size": 0}, "batch_size"),
        ({"n_envs": 2.5}, "n_envs"),
        ({"mixer": "qmix"}, "mixer"),
        ({"epsilon_end": 2}, "epsilon_end"),
        ({"no_such": 1}, "no_such"),
    ],
)
def test_bad_hyperparameters_name_the_field_in_one_line(params, field):
    with pytest.raises(ConfigError, match=f"agents.dqn_batch.{field}") as err:
        registry.make_direct("dqn_batch", small_sim(), params, 0)
    assert "\n" not in str(err.value)


def test_every_hyperparameter_has_a_check():
    for name in ("dqn_batch", "vdn_batch"):
        factory = registry.get(name)
        assert set(factory.defaults) == set(factory.param_checks), name


def _joint_value_against_returns(agent, net, gamma: float) -> tuple[float, float]:
    """Correlation and mean absolute difference between ``net``'s joint value Q_tot(o_t, a_t) (the
    sum over each deployment's real UAVs of Q(o_n, a_n)) and the discounted team return G_t that
    followed in the ring (the VDN reward r_sys / N, summed back to each episode's end; slots whose
    episode had not ended before the ring's newest slot are left out)."""
    ring, slots = agent.ring, agent.ring["obs"].shape[0]
    ret = torch.zeros(ring["team"].shape[1])
    ended = torch.zeros_like(ret, dtype=torch.bool)
    q_tot, returns = [], []
    with torch.no_grad():
        for back in range(agent.filled):  # newest complete transition first
            s = (agent.pos - 1 - back) % slots
            ret = ring["team"][s] / agent.n_real.reshape(-1) + gamma * (1.0 - ring["dones"][s]) * ret
            ended |= ring["dones"][s].bool()
            q = net(ring["obs"][s]).gather(-1, ring["actions"][s][..., None]).squeeze(-1)
            q_tot.append((q * agent.mask.to(q.dtype)).sum(dim=-1)[ended])
            returns.append(ret[ended])
    q, g = torch.cat(q_tot), torch.cat(returns)
    return float(torch.corrcoef(torch.stack([q, g]))[0, 1]), float((q - g).abs().mean())


@pytest.mark.slow
def test_vdn_batch_learns_the_joint_value_of_what_its_team_earned():
    """200 episodes of 12 steps: the learned Q_tot of the ring's joint transitions follows the
    discounted team return that came after each of them (computed from the ring's rewards, not by
    the TD update), where the untrained network's did not; an agent that learned nothing (no
    gradient step, a wrong sum over the UAVs, the wrong reward) fails."""
    import copy

    gamma = 0.8
    params = {
        **FAST,
        "n_envs": 4,
        "hidden": 16,
        "batch_size": 32,
        "learning_starts": 200,
        "target_update": 20,
        "buffer_size": 2000,
        "gamma": gamma,
        "learning_rate": 1e-3,
    }
    agent = registry.make_direct("vdn_batch", small_sim(), params, 2)
    untrained = copy.deepcopy(agent.q)
    agent.plan(200)
    agent.learn(200)
    corr, error = _joint_value_against_returns(agent, agent.q, gamma)
    corr0, error0 = _joint_value_against_returns(agent, untrained, gamma)
    assert corr > 0.6 and error < 0.6 * error0, (corr, error, corr0, error0)
