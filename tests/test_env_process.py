"""Training across a process boundary (``isolation: process``, :mod:`uavrl.agents.env_process`):
the learning-track agent's process never builds a world, and the agent learns exactly what it
learns on the in-process view (the same records, bit for bit, for the same seeds)."""

from __future__ import annotations

import functools
import gc
import io
import os
import pickle
from typing import Any

import numpy as np
import pytest
from uavrl.agents import env_process, registry
from uavrl.agents.env_view import BatchEnvView, EnvView
from uavrl.experiments.runner import training_world

from uavrl.core.errors import ConfigError
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.simulator import Simulator
from uavrl.tasks.layouts import LayoutPerEpisode
from uavrl.tasks.registry import get_task
from uavrl.world.scenario import Scenario

TASK = get_task("paper-voice-v1")
LAYOUT = 777  # a training layout no other test builds
SHORT = {"uav.battery_steps": 40}  # short episodes: the same code paths, a fraction of the time
WORLDS = (Simulator, BatchedSimulator, Scenario, LayoutPerEpisode)


def _worlds() -> int:
    return sum(isinstance(o, WORLDS) for o in gc.get_objects())


def _config() -> Any:
    return TASK.config(0).with_overrides(SHORT)


def _one_layout() -> Any:
    return functools.partial(training_world, _config(), LAYOUT)


def _pool() -> Any:
    return functools.partial(LayoutPerEpisode, _config(), (5, 6, 7))


def _records(name: str, params: dict, build: Any, isolation: str, episodes: int = 3) -> list[tuple]:
    agent, env = registry.make_for_training(name, build, params, 0, isolation)
    assert env_process.is_process_view(env) == (isolation == "process")
    out: list[Any] = []
    agent.plan(episodes)
    agent.learn(episodes, out.append)
    env_process.close(env)
    return [(r.steps, r.system_reward, r.coverage_final, r.coverage_best, tuple(r.uav_rewards)) for r in out]


@pytest.mark.parametrize(
    ("name", "params", "world"),
    [
        ("ppo_batch", {"n_envs": 2, "rollout_steps": 8}, _one_layout),
        ("ppo_batch", {"n_envs": 2, "rollout_steps": 8}, _pool),  # a new layout per episode and copy
        ("dqn_batch", {"n_envs": 2, "learning_starts": 32, "batch_size": 16}, _pool),
        ("tabular", {}, _one_layout),  # its compiled episode runs in the child, the Q-table copied back
    ],
)
def test_a_learner_trains_across_the_boundary_exactly_as_in_the_process(
    name: str, params: dict, world: Any
) -> None:
    in_process = _records(name, params, world(), "frame")
    isolated = _records(name, params, world(), "process")
    assert len(in_process) == 3
    assert isolated == in_process  # every float of every record, not rounded


def test_the_agents_process_never_builds_a_world() -> None:
    gc.collect()
    before = _worlds()
    params = {"n_envs": 2, "rollout_steps": 4}
    agent, env = registry.make_for_training("ppo_batch", _pool(), params, 0, "process")
    agent.plan(1)
    agent.learn(1)
    batch = env.batch(2)  # a second batch: its BatchedSimulator is the child's too
    assert isinstance(batch, BatchEnvView) and env_process.is_process_view(batch)
    batch.reset(seed=1)
    batch.step(np.zeros((2, batch.n_uavs), dtype=np.int64))
    gc.collect()
    assert _worlds() == before
    pid = env_process.child_pid(env)
    assert pid != os.getpid()
    env_process.close(env)
    with pytest.raises(env_process.EnvProcessError):
        env.reset(seed=1)


def test_the_agents_side_unpickles_plain_data_only() -> None:
    """A reply naming a world class (or any class outside the plain data ones) is refused."""
    world = object.__new__(env_process._World)
    for cls in (Simulator, BatchedSimulator, Scenario, os.system):
        data = pickle.dumps(cls)
        with pytest.raises(pickle.UnpicklingError, match="is not sent"):
            env_process._ReplyUnpickler(data, world).load()
    # what the ops do send passes
    sim = training_world(_config(), LAYOUT)
    view = EnvView(lambda: sim)
    for value in (view.reset(seed=2), view.stats, view.view, view.config, view.tbs_rate_loss()):
        buf = io.BytesIO()
        env_process._ReplyPickler(buf, {}).dump((True, value))
        ok, back = env_process._ReplyUnpickler(buf.getvalue(), world).load()
        assert ok and type(back) is type(value)


@pytest.mark.parametrize(
    "bad",
    [
        (np.array([object()], dtype=object),),
        (lambda: None,),
        ({1: 2},),
        (np.zeros(2, dtype=[("a", "<f8")]),),
    ],
)
def test_what_the_agent_sends_is_plain_values_only(bad: tuple) -> None:
    with pytest.raises(TypeError):
        env_process.encode_call(0, "step", bad)


def test_the_child_decodes_plain_values_only() -> None:
    rng = np.random.default_rng(3)
    args = (1, 2.5, "x", None, True, [1, (2, 3)], {"k": np.arange(3, dtype=np.int32)}, np.float32(1.5), rng)
    view, op, back = env_process.decode_call(env_process.encode_call(4, "op", args))
    assert (view, op) == (4, "op")
    assert back[:6] == args[:6]
    assert back[6]["k"].dtype == np.int32 and np.array_equal(back[6]["k"], np.arange(3))
    assert type(back[7]) is np.float32 and back[7] == np.float32(1.5)
    assert back[8].bit_generator.state == rng.bit_generator.state
    forged = env_process.encode_call(0, "op", ({"x": 1},)).replace(b'"$d"', b'"$q"')
    with pytest.raises(ValueError, match="not a plain value"):
        env_process.decode_call(forged)


def test_an_unknown_isolation_is_refused_in_one_line() -> None:
    with pytest.raises(ConfigError, match="isolation"):
        registry.make_for_training("ppo_batch", _one_layout(), {}, 0, "thread")


def test_dynamics_compare_scores_the_learner_behind_the_boundary_with_the_same_rows() -> None:
    """Its learner's evaluation episodes are played on a process view of the training layout: the
    rows a simulator in this process gives, and none of this process's frames holds a world."""
    from uavrl.agents.base import run_episode
    from uavrl.experiments import dynamics_compare as dc

    from tests.test_process_barrier import GRABBERS, Search, _frame_scan

    found = Search()

    class Spy(registry.get("random_walk")):  # a learning-track agent that grabs the stack in act
        def act(self, observation: Any, view: Any) -> Any:
            for grab in GRABBERS.values():
                _frame_scan(grab()[0], found, "evaluation frames")
            return super().act(observation, view)

    registry.register("frame_spy", Spy)
    rows, _ = dc.evaluate_learner("mobile", 0, LAYOUT, "frame_spy", {}, 1, 2)
    assert found.found == [] and len(rows) == 2
    world = functools.partial(Simulator, dc.task_config("mobile", 0), LAYOUT, record_trajectory=False)
    again = registry.make_barred("random_walk", world, {}, 0)
    again.plan(1)
    again.learn(1)
    sim = world()
    for k, row in enumerate(rows):
        run_episode(again, sim, seed=dc.EVAL_SEED_BASE + k)
        assert row == {
            "coverage_final": sim.stats.coverage,
            "service_time": dc.service_time(sim),
            "steps": sim.stats.steps,
        }
