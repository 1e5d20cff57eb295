"""ppo_batch's pipelined rollout (``pipeline: true``): the rollout of the next iteration on a second
thread beside the update. Checked: the data it collects carries the log-probabilities and values of
the weights it acted with (the weights before the update beside it), so the PPO ratio is exact;
a run is deterministic for a seed (its exact resume is the pipelined case of test_ppo_batch.py's
resume test); an error on the rollout's thread reaches the caller; and it learns on a small task."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from uavrl.agents import registry

from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator

FAST = {"n_envs": 3, "rollout_steps": 5, "hidden": 8, "update_epochs": 2, "minibatches": 2, "pipeline": True}


def small_sim(steps: int = 12) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160})
    return Simulator(cfg, 0, record_trajectory=False)


def _weights(agent) -> list[np.ndarray]:
    return [q.detach().numpy().copy() for q in [*agent.actor.parameters(), *agent.critic.parameters()]]


@pytest.mark.parametrize("extra", [{}, {"critic": "central"}, {"precision": "bf16", "hold": "move"}])
def test_a_pipelined_run_is_deterministic_per_seed(extra):
    runs = []
    for _ in range(2):
        agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, **extra}, 7)
        records = []
        agent.learn(6, records.append)
        runs.append((_weights(agent), [r.system_reward for r in records], agent.env_steps, agent.updates))
    for a, b in zip(runs[0][0], runs[1][0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert runs[0][1:] == runs[1][1:] and runs[0][3] > 1


@pytest.mark.parametrize("critic", ["local", "central"])
def test_the_rollout_beside_an_update_carries_the_log_probabilities_of_the_weights_before_it(critic):
    """The rollout collected during a collect step acted with the weights from before that step's
    update: its stored log-probabilities and values are those networks' on its own observations and
    actions (recomputed here in one call on a copy of the old weights), and the update changed the
    live weights."""
    agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, "critic": critic}, 3)
    agent.plan(100)
    agent.collect()  # the first rollout, its update and the second rollout
    before_actor = [q.detach().clone() for q in agent.actor.parameters()]
    before_critic = [q.detach().clone() for q in agent.critic.parameters()]
    agent.collect()  # the update of the second rollout, the third rollout beside it
    pending = agent.buffers[agent._pending]
    actor, critic_net = agent.behaviour
    with torch.no_grad():
        for q, w in zip(actor.parameters(), before_actor, strict=True):  # a copy of the old weights
            q.copy_(w)
        for q, w in zip(critic_net.parameters(), before_critic, strict=True):
            q.copy_(w)
        logp = torch.log_softmax(agent._policy(pending["obs"], actor), dim=-1)
        want_logp = logp.gather(-1, pending["actions"][..., None]).squeeze(-1)
        want_values = agent._value(agent._critic_input(pending["obs"]), critic_net).squeeze(-1)
    torch.testing.assert_close(pending["logp"], want_logp, atol=1e-6, rtol=0)
    torch.testing.assert_close(pending["values"], want_values, atol=1e-6, rtol=0)
    assert any(not torch.equal(q, w) for q, w in zip(agent.actor.parameters(), before_actor, strict=True))


def test_an_error_on_the_rollouts_thread_reaches_the_caller():
    agent = registry.make_direct("ppo_batch", small_sim(), FAST, 0)
    agent.plan(100)
    agent.collect()

    def broken(*_args, **_kwargs):
        raise RuntimeError("the step failed")

    agent.batch.step = broken
    with pytest.raises(RuntimeError, match="the step failed"):
        agent.collect()


def test_a_pipelined_run_learns_on_a_small_task():
    """192 episodes of 30 steps (16 copies, 10-step rollouts, seed 0): the mean system return of
    the last quarter of the training episodes is above the first quarter's (measured -95.5 ->
    -92.2; without the pipeline -94.8 -> -89.6)."""
    params = {"n_envs": 16, "rollout_steps": 10, "pipeline": True}
    agent = registry.make_direct("ppo_batch", small_sim(steps=30), params, 0)
    records = []
    agent.plan(192)
    agent.learn(192, records.append)
    returns = np.array([r.system_reward for r in records])
    quarter = len(returns) // 4
    first, last = returns[:quarter].mean(), returns[-quarter:].mean()
    assert last > first + 2.0, (first, last)
