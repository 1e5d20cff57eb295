"""ppo_batch's ``shaping`` option (agents/shaping.py): the potential against distances worked out by
hand, the telescoping sum of potential-based shaping in closed form, and the first rollout's
rewards against a numpy potential written here from the ``ego`` map's definition."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from uavrl.agents import registry
from uavrl.agents.shaping import cell_distances, shaping_term, unserved_potential

from tests.test_ppo_batch_options import FAST, small_sim
from uavrl.core.errors import ConfigError
from uavrl.engine.ego import EGO_FEATURES, EGO_HEAD, EGO_K


def test_cell_distances_are_the_map_cells_distances_from_its_centre_over_a_corners():
    d = cell_distances(5).reshape(5, 5)  # x-major: cell (i, j) at i * 5 + j
    corner = 2.0 * math.sqrt(2.0)
    assert float(d[2, 2]) == 0.0
    for i, j in ((0, 0), (0, 4), (4, 0), (4, 4)):
        assert float(d[i, j]) == pytest.approx(1.0)
    assert float(d[3, 2]) == pytest.approx(1.0 / corner)
    assert float(d[2, 0]) == pytest.approx(2.0 / corner)
    assert float(d[4, 3]) == pytest.approx(math.sqrt(5.0) / corner)
    assert float(cell_distances(3)[0]) == pytest.approx(1.0)  # (-1, -1) over sqrt(2)


def test_the_potential_reads_only_the_maps_unserved_channel():
    obs = torch.zeros((3, EGO_FEATURES))
    obs[0, EGO_HEAD + 0] = 1.0  # all unserved UEs in corner cell (0, 0)
    obs[1, EGO_HEAD + 2 * EGO_K + 3] = 0.5  # half of them one cell from the centre, in (2, 3)
    obs[1, EGO_HEAD + 2 * EGO_K + 2] = 0.25  # a quarter under the UAV: weight 0
    obs[2, EGO_HEAD + EGO_K * EGO_K + 0] = 1.0  # channel 1 (others' UEs): not counted
    obs[2, :EGO_HEAD] = 0.7  # nor the head features
    got = unserved_potential(obs)
    torch.testing.assert_close(got, torch.tensor([-1.0, -0.5 / (2.0 * math.sqrt(2.0)), 0.0]))


def numpy_potential(obs: np.ndarray) -> np.ndarray:
    """Phi written from the definition: cell (i, j) of the 5 x 5 map at distance
    sqrt((i - 2)^2 + (j - 2)^2) cells, over 2 sqrt(2)."""
    out = np.zeros(obs.shape[:-1])
    for i in range(5):
        for j in range(5):
            w = math.hypot(i - 2, j - 2) / (2.0 * math.sqrt(2.0))
            out -= obs[..., 21 + 5 * i + j] * w
    return out


def test_an_episodes_discounted_shaping_is_minus_the_first_potential():
    """Ng et al.: with Phi 0 at the end, sum_t gamma^t (gamma Phi(o_t+1) - Phi(o_t)) = -Phi(o_0)."""
    gen = torch.Generator().manual_seed(4)
    steps, gamma, coef = 9, 0.97, 2.5
    obs = torch.rand((steps + 1, 4, EGO_FEATURES), generator=gen)
    done = torch.zeros((steps, 4))
    done[-1] = 1.0  # the last step ends the episode; obs[steps] is the next episode's first
    total = torch.zeros(4)
    for t in range(steps):
        total += gamma**t * shaping_term(obs[t], obs[t + 1], done[t], gamma, coef)
    first = numpy_potential(obs[0].numpy().astype(np.float64))
    np.testing.assert_allclose(total.numpy(), -coef * first, rtol=1e-5, atol=1e-5)


def rollout(params: dict) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    agent = registry.make_direct("ppo_batch", small_sim(steps=8), {**FAST, **params}, 3)
    agent.learn(1)  # one rollout of 12 steps over 8-step episodes (an end inside it), one update
    return {k: v.clone() for k, v in agent.buf.items()}, agent._obs.clone()


def test_the_rollouts_rewards_gain_exactly_the_shaping_term():
    plain, _ = rollout({})
    shaped, last = rollout({"shaping": 0.8})
    torch.testing.assert_close(plain["actions"], shaped["actions"])  # before any update: the same play
    torch.testing.assert_close(plain["obs"], shaped["obs"])
    assert shaped["dones"].sum() > 0  # an episode ended inside the rollout
    obs = plain["obs"].numpy().astype(np.float64)
    following = np.concatenate([obs[1:], last.numpy()[None].astype(np.float64)])
    alive = 1.0 - plain["dones"].numpy()
    want = 0.8 * (0.99 * numpy_potential(following) * alive - numpy_potential(obs))
    got = (shaped["rewards"] - plain["rewards"]).numpy()
    assert np.abs(want).max() > 1e-3  # the term is not trivially 0 here
    np.testing.assert_allclose(got, want, atol=2e-6)


def test_a_negative_shaping_is_refused_in_one_line():
    with pytest.raises(ConfigError, match="agents.ppo_batch.shaping") as err:
        registry.make_direct("ppo_batch", small_sim(), {"shaping": -1.0}, 0)
    assert "\n" not in str(err.value)
