"""ppo_batch's observation and reward options: ``observation: ego_fine`` trains, saves and acts on
its 294 features; ``reward: difference`` and ``reward_mix`` give the rewards their definitions say,
checked on the first rollout (before any update, so every run takes the same actions)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from uavrl.agents import registry

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.ego_fine import EGO_FINE_FEATURES
from uavrl.engine.observation import observe
from uavrl.engine.simulator import Simulator

FAST = {"n_envs": 3, "rollout_steps": 12, "hidden": 8, "update_epochs": 1, "minibatches": 2}


def small_sim(steps: int = 12, seed: int = 0) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160})
    return Simulator(cfg, seed, record_trajectory=False)


def first_rollout(**params) -> dict[str, torch.Tensor]:
    agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, **params}, 3)
    agent.learn(1)  # one rollout of the 3 copies' whole 12-step episodes, then one update
    assert agent.updates == 1
    return {k: v.clone() for k, v in agent.buf.items()}


def test_ego_fine_trains_saves_and_acts_on_its_features(tmp_path):
    agent = registry.make_direct("ppo_batch", small_sim(), {**FAST, "observation": "ego_fine"}, 0)
    agent.learn(3)
    assert agent.buf["obs"].shape[-1] == EGO_FINE_FEATURES
    assert agent.actor[0].in_features == EGO_FINE_FEATURES
    agent.save(tmp_path / "agent.pt")
    other_sim = small_sim(seed=2)  # another layout, another number of UAVs
    other = registry.make_direct("ppo_batch", other_sim, {**FAST, "observation": "ego_fine"}, 1)
    other.load(tmp_path / "agent.pt")
    other_sim.reset(seed=0)
    obs = other.observe(other_sim)
    np.testing.assert_array_equal(obs, observe(other_sim, "ego_fine"))
    assert other.act(obs, other_sim).shape == (other_sim.n_uavs,)
    coarse = registry.make_direct("ppo_batch", small_sim(), FAST, 0)  # an ego policy cannot read it
    with pytest.raises(ConfigError, match="agent file"):
        coarse.load(tmp_path / "agent.pt")


def test_difference_rewards_are_the_own_rewards_less_the_interference_cost():
    """Cluster association: S_{-n} = S - M_n + (UEs the others gain without n's interference), so
    d_n <= r_n, equal where UAV n's interference costs nobody; the same actions in both runs."""
    own, diff = first_rollout(), first_rollout(reward="difference")
    torch.testing.assert_close(own["actions"], diff["actions"])
    assert (diff["rewards"] <= own["rewards"] + 1e-12).all()
    assert (diff["rewards"] == own["rewards"]).float().mean() > 0.5


def test_reward_mix_blends_in_the_teams_mean_reward():
    own, mixed = first_rollout(), first_rollout(reward_mix=0.25)
    team_mean = own["rewards"].sum(dim=-1, keepdim=True) / own["rewards"].shape[-1]  # r_sys / N
    torch.testing.assert_close(mixed["rewards"], 0.75 * own["rewards"] + 0.25 * team_mean)


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"observation": "local"}, "observation"),
        ({"reward": "marginal"}, "reward"),
        ({"reward_mix": 1.5}, "reward_mix"),
    ],
)
def test_bad_options_name_the_field_in_one_line(params, field):
    with pytest.raises(ConfigError, match=f"agents.ppo_batch.{field}") as err:
        registry.make_direct("ppo_batch", small_sim(), params, 0)
    assert "\n" not in str(err.value)
