"""``observations_into``: a batch's observations written straight into the caller's buffer (a
learner's rollout buffer), equal bit for bit to what ``observations`` lends, on layouts of
different UAV counts (padding rows zeroed over whatever the buffer held), in every mode; through
the training barrier's view too, which hands the world only a plain ndarray of the agent's and
lends nothing back; bad buffers refused in one line."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.agents.env_view import BatchEnvView

from tests.test_ppo_batch import small_sim
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.observation import FEATURES


def _stepped(seed: int = 5) -> BatchedSimulator:
    batch = BatchedSimulator.layouts([0, 1, 2], small_sim().config)  # 3 layouts, their own UAV counts
    batch.reset(seed=seed)
    rng = np.random.default_rng(2)
    for _ in range(7):
        batch.step(rng.integers(0, 7, (batch.n_envs, batch.n_uavs)))
    return batch


@pytest.mark.parametrize("mode", ["ego", "ego_fine", "position", "rich"])
def test_the_buffer_holds_what_observations_lends_bit_for_bit(mode):
    batch = _stepped()
    assert len(set(batch.n_uavs_each.tolist())) > 1  # padding rows exist
    want = batch.observations(mode)
    out = np.full((batch.n_envs, batch.n_uavs, FEATURES[mode]), 7.0, dtype=np.float32)  # stale contents
    batch.observations_into(mode, out)
    np.testing.assert_array_equal(out, want)
    for b, n in enumerate(batch.n_uavs_each):
        assert not out[b, n:].any()
    out[...] = -3.0  # the world kept nothing of the caller's array
    np.testing.assert_array_equal(batch.observations(mode), want)


def test_a_slice_of_a_rollout_buffer_is_written_in_place():
    batch = _stepped()
    buf = np.zeros((4, batch.n_envs, batch.n_uavs, FEATURES["ego"]), dtype=np.float32)
    batch.observations_into("ego", buf[2])
    np.testing.assert_array_equal(buf[2], batch.observations("ego"))
    assert not buf[[0, 1, 3]].any()


@pytest.mark.parametrize(
    "make",
    [
        lambda s: np.zeros(s, dtype=np.float64),  # another dtype
        lambda s: np.zeros((s[0], s[1], s[2] + 1), dtype=np.float32),  # another shape
        lambda s: np.zeros((s[2], s[1], s[0]), dtype=np.float32).T,  # not C-contiguous
        lambda s: np.ma.zeros(s, dtype=np.float32),  # an ndarray subclass
        lambda s: np.zeros(s, dtype=np.float32).tolist(),  # not an array
    ],
)
def test_a_bad_buffer_is_refused_in_one_line(make):
    batch = _stepped()
    shape = (batch.n_envs, batch.n_uavs, FEATURES["ego"])
    with pytest.raises(ValueError, match=r"^out = .* is not allowed; allowed: ") as err:
        batch.observations_into("ego", make(shape))
    assert "\n" not in str(err.value)
    ro = np.zeros(shape, dtype=np.float32)
    ro.setflags(write=False)
    with pytest.raises(ValueError, match="not allowed"):
        batch.observations_into("ego", ro)


def test_through_the_barrier_the_agents_array_is_written_and_a_subclass_refused():
    view = BatchEnvView(functools.partial(BatchedSimulator.layouts, [0, 1, 2], small_sim().config))
    view.reset(seed=5)
    rng = np.random.default_rng(2)
    for _ in range(4):
        view.step(rng.integers(0, 7, (view.n_envs, view.n_uavs)))
    out = np.zeros((view.n_envs, view.n_uavs, FEATURES["ego"]), dtype=np.float32)
    assert view.observations_into("ego", out) is None  # nothing of the world handed back
    np.testing.assert_array_equal(out, view.observations("ego"))

    class Spy(np.ndarray):  # its hooks would run the agent's code inside the world's call
        pass

    with pytest.raises(ValueError, match=r"^out = a Spy is not allowed; allowed: a numpy.ndarray$"):
        view.observations_into("ego", np.zeros_like(out).view(Spy))


def test_a_world_in_another_process_fills_the_agents_array_too():
    """With ``isolation: process`` the world lives in a child: writing into its own copy of the
    agent's array would leave the agent's buffer stale, so the view copies what the child lends."""
    from uavrl.agents import env_process

    from tests.test_env_process import _one_layout

    agent, env = registry.make_for_training("ppo_batch", _one_layout(), {"n_envs": 2}, 0, "process")
    try:
        batch = env.batch(2)
        batch.reset(seed=3)
        batch.step(np.zeros((batch.n_envs, batch.n_uavs), dtype=np.int64))
        out = np.full((batch.n_envs, batch.n_uavs, FEATURES["ego"]), 9.0, dtype=np.float32)
        batch.observations_into("ego", out)
        np.testing.assert_array_equal(out, batch.observations("ego"))
    finally:
        env_process.close(env)
