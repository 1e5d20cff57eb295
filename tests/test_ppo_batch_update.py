"""ppo_batch's update against the readable one it replaced: the same weights bit for bit.

The update was reworked for speed (no row gather when every UAV is real, one gather of the
observation for the actor and the local critic, the gradients dropped without the optimiser's
profiling wrapper); what it computes must not move. ``reference_update`` is the update as it was
written before, kept here as the definition; both run from the same agent state on the same
rollouts, with and without padding rows, for the local and the central critic, in float32 and
bfloat16.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn
from uavrl.agents import registry

from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator

FAST = {"n_envs": 3, "rollout_steps": 5, "hidden": 8, "update_epochs": 2, "minibatches": 3}


def reference_update(agent, advantages: torch.Tensor, returns: torch.Tensor) -> None:
    """The clipped-PPO update as first written: every column gathered by the real UAVs' rows,
    the critic's input gathered apart from the actor's, ``optimizer.zero_grad()``."""
    p, buf = agent.params, agent.buf
    real = agent.mask.expand(buf["actions"].shape).reshape(-1).nonzero().squeeze(1)
    obs = buf["obs"].reshape(-1, agent.n_features)
    critic_in = agent._critic_input(buf["obs"]).reshape(obs.shape[0], -1)
    flat = [
        x.reshape(-1).index_select(0, real)
        for x in (buf["actions"], buf["logp"], advantages, returns, buf["values"])
    ]
    obs, critic_in = obs.index_select(0, real), critic_in.index_select(0, real)
    actions, old_logp, adv_all, ret_all, old_values_all = flat
    size = obs.shape[0]
    mb = max(size // int(p["minibatches"]), 1)
    clip = float(p["clip_coef"])
    for _ in range(int(p["update_epochs"])):
        order = torch.randperm(size, generator=agent.generator)
        for start in range(0, size, mb):
            idx = order[start : start + mb]
            logp_all = torch.log_softmax(agent._policy(obs.index_select(0, idx)), dim=1)
            logp = logp_all.gather(1, actions.index_select(0, idx)[:, None]).squeeze(1)
            entropy = -(logp_all.exp() * logp_all).sum(dim=1).mean()
            ratio = (logp - old_logp.index_select(0, idx)).exp()
            adv = adv_all.index_select(0, idx)
            if len(idx) > 1:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip)).mean()
            value = agent._value(critic_in.index_select(0, idx)).squeeze(1)
            old_values, ret = old_values_all.index_select(0, idx), ret_all.index_select(0, idx)
            v_clipped = old_values + (value - old_values).clamp(-clip, clip)
            value_loss = 0.5 * torch.max((value - ret) ** 2, (v_clipped - ret) ** 2).mean()
            loss = policy_loss - float(p["ent_coef"]) * entropy + float(p["vf_coef"]) * value_loss
            agent.optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.params_list, float(p["max_grad_norm"]))
            agent.optimizer.step()


def _agent(params: dict, padded: bool):
    cfg = preset("paper").with_overrides({"uav.battery_steps": 12, "users.n_users": 160})
    agent = registry.make_direct("ppo_batch", Simulator(cfg, 0, record_trajectory=False), params, 5)
    agent.plan(100)  # the learning rate's annealing horizon
    agent._start()
    if padded:  # as a pool of layouts with fewer UAVs in some copies: their last rows are padding
        agent.mask[0, -3:] = False
        agent.mask[2, -1:] = False
        agent.n_real = agent.mask.sum(dim=1, keepdim=True).clamp(min=1)
    return agent


def _weights(agent) -> list[np.ndarray]:
    return [q.detach().numpy().copy() for q in agent.params_list]


@pytest.mark.parametrize(
    ("precision", "critic", "padded"),
    [("fp32", "local", False), ("fp32", "local", True), ("fp32", "central", True), ("bf16", "local", True)],
)
def test_the_update_equals_the_reference_bit_for_bit(precision, critic, padded):
    params = {**FAST, "critic": critic, "precision": precision}
    fast, ref = _agent(params, padded), _agent(params, padded)
    ref._update = lambda adv, ret: reference_update(ref, adv, ret)  # type: ignore[method-assign]
    first = _weights(fast)
    for agent in (fast, ref):
        for _ in range(3):  # three rollouts and updates: the second and third act on updated weights
            agent.collect()
    for a, b in zip(_weights(fast), _weights(ref), strict=True):
        np.testing.assert_array_equal(a, b)
    assert all(not np.array_equal(a, b) for a, b in zip(first, _weights(fast), strict=True))  # it learned
