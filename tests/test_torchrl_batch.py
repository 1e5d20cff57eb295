"""The TorchRL face over the batch (the ``marl`` extra; skipped when torchrl is not installed)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl", reason="the marl extra (pip install .[marl]) is not installed: no torchrl")

from torchrl.envs.utils import check_env_specs  # noqa: E402

from uavrl.core.config import preset  # noqa: E402
from uavrl.core.errors import ConfigError  # noqa: E402
from uavrl.engine.observation import global_state, observe  # noqa: E402
from uavrl.engine.simulator import Simulator  # noqa: E402
from uavrl.envs.torchrl_env import GROUP, make_torchrl_batch_env  # noqa: E402

SMALL = {"users.n_users": 120, "uav.battery_steps": 5, "uav.start_mode": "random"}
B = 3


@pytest.mark.parametrize("observation", ["position", "rich"])
def test_the_specs_pass_torchrls_own_checker(observation):
    env = make_torchrl_batch_env(B, overrides=SMALL, observation=observation, seed=0)
    assert env.batch_size == torch.Size([B])
    n = env.batch.n_uavs
    assert env.full_action_spec[GROUP, "action"].shape == (B, n)
    assert env.full_reward_spec[GROUP, "reward"].shape == (B, n, 1)
    check_env_specs(env, seed=0)


def test_a_task_batch_with_its_world_passes_the_checker():
    env = make_torchrl_batch_env(2, task="mobile-v1", observation="rich", seed=1)
    check_env_specs(env, seed=1)
    td = env.rollout(4)
    assert td[GROUP, "observation"].shape[:2] == (2, 4)


def test_b_copies_step_as_b_lone_simulators_through_episode_ends_and_partial_resets():
    """Same actions: every copy's rewards, observations, states and ends equal a lone simulator's;
    the step that ends an episode returns its last observation, and a reset masked to the ended
    copies gives their next episode's first one while the others go on."""
    cfg = preset("paper").with_overrides(SMALL)
    env = make_torchrl_batch_env(B, config=cfg)
    sims = [Simulator(cfg, 0, record_trajectory=False) for _ in range(B)]
    env.set_seed(7)
    td = env.reset()
    for b, sim in enumerate(sims):
        sim.reset(seed=7 + b)
        np.testing.assert_array_equal(td[GROUP, "observation"][b].numpy(), observe(sim, "position"))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(13):
        actions = rng.integers(0, 7, (B, sims[0].n_uavs))
        td[GROUP, "action"] = torch.as_tensor(actions)
        td = env.step(td)
        nxt = td["next"]
        for b, sim in enumerate(sims):
            one = sim.step(actions[b])
            np.testing.assert_allclose(nxt[GROUP, "reward"][b, :, 0].numpy(), one.rewards, rtol=1e-6)
            np.testing.assert_array_equal(nxt[GROUP, "observation"][b].numpy(), observe(sim, "position"))
            np.testing.assert_allclose(nxt["state"][b].numpy(), global_state(sim), rtol=1e-6)
            assert bool(nxt["terminated"][b]) == one.terminated and bool(nxt["truncated"][b]) == one.truncated
            assert bool(nxt["done"][b]) == (one.terminated or one.truncated)
        done = nxt["done"].reshape(B)
        td = env.step_mdp(td)
        if done.any():
            ends += int(done.sum())
            td["_reset"] = done.reshape(B, 1)
            before = td[GROUP, "observation"].clone()
            td = env.reset(td)
            for b, sim in enumerate(sims):
                if done[b]:
                    sim.reset()  # the lone simulator restarts by hand, its generator going on
                    np.testing.assert_array_equal(
                        td[GROUP, "observation"][b].numpy(), observe(sim, "position")
                    )
                else:
                    assert torch.equal(td[GROUP, "observation"][b], before[b])
    assert ends >= 2 * B  # episodes of 5 steps: every copy ended (and restarted) twice


def test_a_masked_reset_restarts_no_copy_whose_episode_goes_on():
    """A mask of none leaves every copy as it is; a mask naming a copy mid-episode (not all) is
    refused in one line; one naming every copy restarts them all."""
    env = make_torchrl_batch_env(B, overrides=SMALL, seed=3)
    td = env.reset()
    td[GROUP, "action"] = torch.zeros((B, env.batch.n_uavs), dtype=torch.int64)
    td = env.step_mdp(env.step(td))
    before = td[GROUP, "observation"].clone()
    td["_reset"] = torch.zeros((B, 1), dtype=torch.bool)
    assert torch.equal(env.reset(td)[GROUP, "observation"], before)
    td["_reset"] = torch.tensor([[True], [False], [False]])
    with pytest.raises(ValueError, match="cannot restart alone"):
        env.reset(td)
    td["_reset"] = torch.ones((B, 1), dtype=torch.bool)
    positions = env.reset(td)[GROUP, "observation"]
    assert not torch.equal(positions, before) and env.batch.simulators[0].stats.steps == 0


def test_a_batch_of_several_uav_counts_is_refused_in_one_line():
    cfg = preset("paper").with_overrides({"users.n_users": 120})
    seeds = [0, 1, 2, 3, 4, 5]
    counts = {Simulator(cfg, s, record_trajectory=False).n_uavs for s in seeds}
    if len(counts) < 2:
        pytest.skip("these layouts happen to share one UAV count")
    with pytest.raises(ConfigError, match="one UAV count"):
        make_torchrl_batch_env(config=cfg, scenario_seeds=seeds)


def test_a_torchrl_collector_gathers_whole_episodes_of_every_copy():
    """TorchRL's own collector (random policy) over the batch: frames of shape (B, T), every copy's
    episodes ending each battery_steps = 5 frames and restarting through the collector's resets."""
    try:
        from torchrl.collectors import Collector  # torchrl >= 0.12
    except ImportError:  # pragma: no cover - earlier torchrl
        from torchrl.collectors import SyncDataCollector as Collector

    env = make_torchrl_batch_env(B, overrides=SMALL, seed=0)
    collector = Collector(env, policy=None, frames_per_batch=B * 10, total_frames=B * 20)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2
    for td in batches:
        assert td.batch_size == torch.Size([B, 10])
        done = td["next", "done"].reshape(B, 10)
        assert done.sum(dim=1).tolist() == [2] * B  # two 5-step episodes per copy
        assert torch.equal(done[:, 4], torch.ones(B, dtype=torch.bool))
