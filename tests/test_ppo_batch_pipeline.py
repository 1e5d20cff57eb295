"""ppo_batch's pipelined rollout (``pipeline: true``): the rollout of the next iteration on a second
thread beside the update. Checked: the data it collects carries the log-probabilities and values of
the weights it acted with (the weights before the update beside it), so the PPO ratio is exact;
a run is deterministic for a seed (its exact resume is the pipelined case of test_ppo_batch.py's
resume test); an error on the rollout's thread reaches the caller; and it learns on a small task."""

from __future__ import annotations

import copy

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
    update: its stored log-probabilities are those networks' on its own observations and actions
    (recomputed here in one call on a copy of the old weights), and the update changed the live
    weights. Its values and bootstrap value, computed at the next step on the update's thread, are
    the old critic's, equal to one call per step (as the rollout once made them)."""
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
    torch.testing.assert_close(pending["logp"], want_logp, atol=1e-6, rtol=0)
    assert any(not torch.equal(q, w) for q, w in zip(agent.actor.parameters(), before_actor, strict=True))
    # its values come on the update's thread at the next step, from the critic that collected it
    # (the old weights, not the live ones): one step at a time, as the rollout once computed them
    last = agent._last_obs[agent._pending].clone()
    obs = pending["obs"].clone()
    old_critic = copy.deepcopy(critic_net)  # the old weights (the behaviour copy moves on)
    data = agent._pending
    agent.collect()  # its update, with its values computed beside the fourth rollout
    assert agent._pending != data
    trained = agent.buffers[data]
    with torch.no_grad():
        per_step = torch.stack(
            [agent._value(agent._critic_input(o), old_critic).squeeze(-1) for o in trained["obs"]]
        )
        bootstrap = agent._value(agent._critic_input(last), old_critic).squeeze(-1)
    assert torch.equal(trained["obs"], obs)
    # (one call over 5 x 3 x 7 rows against 3 x 7 a step: at so few rows a step the matrix
    # products' kernels may round differently, by float32's last bit)
    torch.testing.assert_close(trained["values"], per_step, atol=1e-6, rtol=0)
    torch.testing.assert_close(trained["next_value"], bootstrap, atol=1e-6, rtol=0)
    assert torch.equal(agent.buffers[1 - data]["obs"][0], last)  # where the next rollout began
    with torch.no_grad():
        live = agent._value(agent._critic_input(trained["obs"])).squeeze(-1)
    assert not torch.equal(trained["values"], live)  # (the live critic has been updated since)


@pytest.mark.parametrize(
    "extra", [{"pipeline": False}, {"pipeline": False, "critic": "central", "precision": "bf16"}]
)
def test_the_values_computed_after_the_rollout_equal_one_critic_call_per_step(extra):
    """Without the pipeline the critic's values of a rollout come in one call after it, before the
    update: the values of one call per step on the critic that collected it."""
    agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, **extra}, 5)
    agent.plan(100)
    agent.collect()
    critic = copy.deepcopy(agent.critic)  # the weights the next rollout acts and is valued with
    agent._rollout()
    with torch.no_grad():
        want = torch.stack(
            [agent._value(agent._critic_input(o), critic).squeeze(-1) for o in agent.buf["obs"]]
        )
    agent._fill_values(agent.buf)
    torch.testing.assert_close(agent.buf["values"], want, atol=1e-6, rtol=0)
    assert want.abs().sum() > 0


@pytest.mark.parametrize("extra", [{}, {"critic": "central"}, {"precision": "bf16"}])
def test_at_the_studies_batch_one_value_call_is_bit_identical_to_one_a_step(extra):
    """At the batch the studies train with (32 copies of 8 UAVs, 32 steps, 64 hidden units), the one
    call over the rollout gives the per-step calls' values bit for bit, so moving the critic out of
    the rollout changed no training run's numbers there."""
    sim = Simulator(preset("paper").with_overrides({"uav.battery_steps": 12}), 0, record_trajectory=False)
    agent = registry.make_direct("ppo_batch", sim, {"n_envs": 32, **extra}, 0)
    agent.plan(100)
    agent._start()
    gen = torch.Generator().manual_seed(1)
    buf = agent.buf
    buf["obs"][...] = torch.rand(buf["obs"].shape, generator=gen) * 2 - 1
    assert buf["obs"].shape[:3] == (32, 32, 8)
    with torch.no_grad():
        want = torch.stack([agent._value(agent._critic_input(o)).squeeze(-1) for o in buf["obs"]])
    agent._fill_values(buf)
    assert torch.equal(buf["values"], want)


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


def test_rollout_threads_sets_the_rollouts_numba_threads_and_changes_no_number():
    """``rollout_threads: 1``: the pipelined rollout's thread runs numba on 1 thread (the caller's
    count unchanged), and the run's weights and episodes equal the default's bit for bit."""
    import numba

    runs = []
    for k in (0, 1):
        agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, "rollout_threads": k}, 5)
        seen = []
        rollout = agent._rollout

        def counted(*args, _rollout=rollout, _seen=seen, **kwargs):
            _seen.append(numba.get_num_threads())
            return _rollout(*args, **kwargs)

        agent._rollout = counted
        records = []
        before = numba.get_num_threads()
        agent.learn(6, records.append)
        assert numba.get_num_threads() == before
        assert len(seen) > 2 and set(seen[1:]) == ({1} if k == 1 else {before})
        runs.append((_weights(agent), [r.system_reward for r in records], agent.env_steps))
    for a, b in zip(runs[0][0], runs[1][0], strict=True):
        np.testing.assert_array_equal(a, b)
    assert runs[0][1:] == runs[1][1:]


@pytest.mark.parametrize("k", [1, 2])
def test_rollout_threads_without_the_pipeline_is_refused_in_one_line(k):
    """Only the pipelined rollout reads ``rollout_threads``: a count without ``pipeline: true``
    would change nothing, so it is refused naming the field, the value and what is allowed."""
    from uavrl.core.errors import ConfigError

    with pytest.raises(ConfigError, match=rf"rollout_threads = {k} .*0 unless pipeline: true"):
        registry.make_direct("ppo_batch", small_sim(), {**FAST, "pipeline": False, "rollout_threads": k}, 0)
