"""ppo_batch's ``macro_stride``: a stride-k move flies its one-node move for k engine steps, only
the free steps are PPO samples, the semi-MDP advantage is the option's discounted reward plus the
value where the next decision is taken, and with the option off every number is as before."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch
from uavrl.agents import registry
from uavrl.agents.macro_moves import N_MACRO_ACTIONS, N_PRIMITIVE, Commitments, macro_gae, primitive
from uavrl.agents.ppo_batch import masked_gae

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator
from uavrl.world.grid import BACK, DOWN, FRONT, HOVER, LEFT, RIGHT, UP

FAST = {"n_envs": 3, "rollout_steps": 12, "hidden": 8, "update_epochs": 1, "minibatches": 2}


def small_sim(steps: int = 12, seed: int = 0) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160})
    return Simulator(cfg, seed, record_trajectory=False)


def test_the_two_stride_actions_map_to_the_simulators_moves():
    got = primitive(torch.arange(N_MACRO_ACTIONS)).tolist()
    assert got == [FRONT, BACK, LEFT, RIGHT, UP, DOWN, HOVER, FRONT, BACK, LEFT, RIGHT, UP, DOWN]


def test_a_stride_move_is_forced_for_k_steps_then_the_uav_decides_again():
    """Two UAVs, stride 3, by hand: UAV 0 picks the stride-3 RIGHT at step 0 and flies RIGHT at
    steps 0-2 whatever is chosen for it meanwhile; UAV 1 takes one-node actions throughout."""
    c = Commitments(3, (2,))
    right3, up3 = N_PRIMITIVE + RIGHT, N_PRIMITIVE + UP
    chosen = [(right3, LEFT), (HOVER, right3), (up3, HOVER), (LEFT, FRONT), (HOVER, HOVER)]
    want_exec = [(RIGHT, LEFT), (RIGHT, RIGHT), (RIGHT, RIGHT), (LEFT, RIGHT), (HOVER, HOVER)]
    want_free = [(True, True), (False, True), (False, False), (True, False), (True, True)]
    for ch, ex, fr in zip(chosen, want_exec, want_free, strict=True):
        executed, free = c.step(torch.tensor(ch))
        assert tuple(executed.tolist()) == ex
        assert tuple(free.tolist()) == fr
    c.step(torch.tensor([up3, up3]))
    c.clear(torch.tensor(True))  # the episode ended: both free again
    assert c.free().all()


def brute_force_smdp_advantages(r, v, v_last, done, free, free_last, gamma, lam):
    """Per UAV, by decisions: a free step t's advantage is the discounted reward until the next
    free step t' (or the episode's end, or the rollout's end), plus gamma^(t'-t) (V(t') + lam A(t'))
    when the episode goes on, minus V(t); lists, no tensors."""
    T = len(r)
    free_at = [*free, free_last]
    value_at = [*v, v_last]
    adv = [0.0] * (T + 1)
    for t in reversed(range(T)):
        ret, disc, j, ended = 0.0, 1.0, t, False
        while True:
            ret += disc * r[j]
            disc *= gamma
            if done[j]:
                ended = True
                break
            j += 1
            if j == T or free_at[j]:
                break
        tail = 0.0 if ended else disc * (value_at[j] + (lam * adv[j] if j < T else 0.0))
        adv[t] = ret + tail - v[t]
    return adv[:T]


def test_macro_gae_is_the_semi_mdp_advantage_computed_by_decisions():
    gen = np.random.default_rng(4)
    T, U = 23, 5
    r, v = gen.normal(size=(T, U)), gen.normal(size=(T, U))
    v_last = gen.normal(size=U)
    done = (gen.random((T, U)) < 0.1).astype(float)
    free = (gen.random((T, U)) < 0.4).astype(float)
    free[0] = 1.0
    free[1:][done[:-1] > 0] = 1.0  # a new episode starts free
    free_last = (gen.random(U) < 0.5).astype(float)
    got = macro_gae(
        *(torch.tensor(x, dtype=torch.float64) for x in (r, v, v_last, done, free, free_last)), 0.9, 0.8
    ).numpy()
    for u in range(U):
        want = brute_force_smdp_advantages(
            r[:, u], v[:, u], v_last[u], done[:, u], free[:, u], free_last[u], 0.9, 0.8
        )
        free_rows = free[:, u] > 0  # only the decisions' advantages are used (and defined)
        np.testing.assert_allclose(got[free_rows, u], np.asarray(want)[free_rows], rtol=1e-12, atol=1e-12)


def test_macro_gae_with_every_step_free_is_plain_gae():
    gen = np.random.default_rng(1)
    r, v, nv = (torch.tensor(gen.normal(size=s)) for s in ((9, 4), (9, 4), (4,)))
    done = torch.tensor((gen.random((9, 4)) < 0.2).astype(float))
    ones = torch.ones((9, 4), dtype=torch.float64)
    got = macro_gae(r, v, nv, done, ones, ones[0], 0.99, 0.95)
    torch.testing.assert_close(got, masked_gae(r, v, nv, done, 0.99, 0.95), rtol=1e-12, atol=1e-12)


def test_a_rollout_flies_each_stride_move_for_k_steps_and_counts_every_engine_step():
    k = 4
    agent = registry.make_direct("ppo_batch", small_sim(steps=10), {**FAST, "macro_stride": k}, 3)
    agent.learn(3)
    assert agent.actor[-1].out_features == N_MACRO_ACTIONS
    buf = agent.buf
    actions, free, dones = buf["actions"], buf["free"].bool(), buf["dones"].bool()
    assert free.float().mean() < 1.0  # some commitments were drawn
    T = actions.shape[0]
    for b in range(actions.shape[1]):
        for n in range(actions.shape[2]):
            t = 0
            while t < T:
                assert free[t, b, n]
                if actions[t, b, n] >= N_PRIMITIVE:
                    for j in range(t + 1, min(t + k, T)):
                        if dones[j - 1, b, n]:
                            break
                        assert not free[j, b, n]
                    t = t + 1
                    while t < T and not free[t, b, n]:
                        t += 1
                else:
                    t += 1
    # the budget counts engine steps: 3 episodes of 10 steps of 7 UAVs, as without the option
    assert (agent.episode, agent.env_steps, agent.uav_steps) == (3, 30, 210)


def test_greedy_acting_keeps_a_commitment_until_it_is_flown_and_a_reset_clears_it():
    sim = small_sim()
    agent = registry.make_direct("ppo_batch", sim, {**FAST, "macro_stride": 3}, 0)
    assert not agent.pure_act  # evaluation then plays one episode at a time
    sim.reset(seed=0)
    obs = agent.observe(sim)

    def prefer(action):
        with torch.no_grad():
            agent.actor[-1].bias.zero_()
            agent.actor[-1].bias[action] = 100.0

    prefer(N_PRIMITIVE + LEFT)
    agent.reset_episode(sim)
    assert (agent.act(obs, sim) == LEFT).all()
    prefer(HOVER)
    assert (agent.act(obs, sim) == LEFT).all()
    assert (agent.act(obs, sim) == LEFT).all()
    assert (agent.act(obs, sim) == HOVER).all()  # k = 3 steps flown: the network decides again
    prefer(N_PRIMITIVE + BACK)
    assert (agent.act(obs, sim) == BACK).all()
    agent.reset_episode(sim)
    prefer(HOVER)
    assert (agent.act(obs, sim) == HOVER).all()


def test_only_the_free_steps_are_samples_of_the_update(monkeypatch):
    agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, "macro_stride": 5}, 2)
    seen = []
    original = agent._policy

    def counting(obs, actor=None):
        if torch.is_grad_enabled():  # the update's calls (the rollout's run without a graph)
            seen.append(obs.shape[0])
        return original(obs, actor)

    monkeypatch.setattr(agent, "_policy", counting)
    agent.learn(1)
    n_free = int(agent.buf["free"].sum())
    assert n_free < agent.buf["free"].numel()
    assert sum(seen) == n_free  # one epoch over the free rows, each once


def test_a_macro_run_resumes_exactly(tmp_path):
    params = {**FAST, "macro_stride": 3}
    whole = registry.make_direct("ppo_batch", small_sim(steps=7), params, 2)
    whole.learn(6)
    part = registry.make_direct("ppo_batch", small_sim(steps=7), params, 2)
    part.learn(3)
    assert not part.commit.free().all()  # a commitment in flight at the checkpoint
    part.checkpoint(tmp_path / "ckpt")
    resumed = registry.make_direct("ppo_batch", small_sim(steps=7), params, 2)
    resumed.restore(tmp_path / "ckpt")
    resumed.learn(6)
    assert (resumed.episode, resumed.updates) == (whole.episode, whole.updates)
    for a, b in zip(whole.actor.state_dict().values(), resumed.actor.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_a_macro_policy_file_is_refused_by_a_one_stride_agent(tmp_path):
    agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, "macro_stride": 4}, 0)
    agent.save(tmp_path / "agent.pt")
    plain = registry.make_direct("ppo_batch", small_sim(), FAST, 0)
    with pytest.raises(ConfigError, match="agent file"):
        plain.load(tmp_path / "agent.pt")


@pytest.mark.parametrize("stride", [1, 65, -2, 2.5])
def test_a_bad_stride_names_the_field_in_one_line(stride):
    with pytest.raises(ConfigError, match="agents.ppo_batch.macro_stride") as err:
        registry.make_direct("ppo_batch", small_sim(), {"macro_stride": stride}, 0)
    assert "\n" not in str(err.value)


# sha256 of a short run's weights, episode records (wall-clock left out) and a greedy action,
# measured on the code before macro_stride existed (torch 2.13.0 on CPU): the option's code paths
# change no default number.
BEFORE = {
    "default": "a31c9b0f5b2e2859197b410f03929d8d1ebd6e1f94a4939c9204d4528217e606",
    "central": "ccea74810ff98deafdd806aa798a5fc5dce70436cab5aadb67a06984e70b70ad",
    "pipeline": "06db32a8865f1d5a421b96a5332863cc89e17d68df3915b051c425af91c89ea6",
    "centre_prior": "5af46169767d7efb59d8edfee757cda62f2f22eec821f5299f552f9437bbeaf5",
}
OPTIONS = {"default": {}, "central": {"critic": "central"}, "pipeline": {"pipeline": True}}
OPTIONS["centre_prior"] = {"centre_prior": 3.0}


@pytest.mark.skipif(torch.__version__.split("+")[0] != "2.13.0", reason="hashes measured on torch 2.13.0")
@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_with_the_option_off_a_short_run_hashes_as_before_it(name):
    sim = small_sim()
    agent = registry.make_direct("ppo_batch", sim, {**FAST, **OPTIONS[name]}, 3)
    records = []
    agent.learn(9, on_episode=lambda r: records.append(repr({**vars(r), "wall_time_s": 0})))
    h = hashlib.sha256()
    for net in (agent.actor, agent.critic):
        for key, value in net.state_dict().items():
            h.update(key.encode())
            h.update(value.numpy().tobytes())
    for record in records:
        h.update(record.encode())
    sim.reset(seed=5)
    h.update(agent.act(agent.observe(sim), sim).tobytes())
    assert h.hexdigest() == BEFORE[name]
