"""The template's unit of work: collect, then records. The base class owns the counters and the
budget for every registered learner, batched or not, through chunks, checkpoints and resumes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.agents.base import Agent, Finished
from uavrl.agents.sb3_agents import SB3Agent

from uavrl.core.config import preset
from uavrl.engine.simulator import EpisodeStats, Simulator

SMALL = {"users.n_users": 120, "uav.battery_steps": 6}
# small batches and rollouts where a learner has them (a rollout then finishes several episodes)
FAST = {
    "ppo_batch": {"n_envs": 4, "rollout_steps": 8, "hidden": 8, "update_epochs": 1},
    "mappo_batch": {"n_envs": 4, "rollout_steps": 8, "hidden": 8, "update_epochs": 1},
}


def small_sim() -> Simulator:
    return Simulator(preset("paper").with_overrides(SMALL), 0, record_trajectory=False)


def make(name: str, sim: Simulator) -> Agent:
    return registry.make_direct(name, sim, dict(FAST.get(name, {})), seed=0)


def without_time(records):
    return [
        (r.episode, r.env_steps, r.steps, r.system_reward, tuple(r.uav_rewards), r.success, r.coverage_final)
        for r in records
    ]


@pytest.mark.slow
@pytest.mark.parametrize("name", registry.available())
def test_every_learner_records_exactly_its_budget_through_chunks_and_a_resume(name, tmp_path):
    """5 episodes asked in chunks of 2, 1, 2 give 5 records numbered 1..5 and counters that agree;
    a checkpoint after 3 restored into a fresh agent records what the uninterrupted run does."""
    agent = make(name, small_sim())
    agent.plan(5)
    records = []
    for target in (2, 3):
        agent.learn(target, records.append)
        assert agent.episode == target == len(records)
    resumable = agent.resumable
    if resumable:
        agent.checkpoint(tmp_path / "ckpt")
    agent.learn(5, records.append)
    assert [r.episode for r in records] == [1, 2, 3, 4, 5]
    assert agent.episode == 5
    assert agent.env_steps == sum(r.steps for r in records) == records[-1].env_steps
    assert agent.uav_steps == sum(r.steps * len(r.uav_rewards) for r in records)
    agent.learn(5, records.append)  # the budget is reached: nothing more
    assert len(records) == 5
    if not resumable:
        return
    again = make(name, small_sim())
    again.plan(5)
    again.restore(tmp_path / "ckpt")
    uav_steps = sum(r.steps * len(r.uav_rewards) for r in records[:3])
    assert (again.episode, again.env_steps, again.uav_steps) == (3, records[2].env_steps, uav_steps)
    rest = []
    again.learn(5, rest.append)
    assert [r.episode for r in rest] == [4, 5]
    if not isinstance(agent, SB3Agent):  # a resumed SB3 run is not bit-exact (docs/usage.md)
        assert without_time(rest) == without_time(records[3:])


@pytest.mark.parametrize("name", ["ppo_batch", "mappo"])
def test_a_batched_learner_records_its_budget_and_holds_the_rest(name, tmp_path):
    """B = 4 deployments of 6-step episodes: a rollout finishes episodes 4 at a time, yet 3 asked
    records 3; the 4th, already played, is held and recorded first by the next call (so chunks do
    not change the records), and a checkpoint carries it."""
    params = FAST["ppo_batch"] if name == "ppo_batch" else {"n_envs": 4, "hidden": 8, "update_epochs": 1}
    agent = registry.make_direct(name, small_sim(), params, seed=0)
    records = []
    agent.learn(3, records.append)
    assert [r.episode for r in records] == [1, 2, 3] and agent.episode == 3
    held = agent.counters()["held"]
    assert len(held) >= 1  # the wave of 4 finished together
    agent.checkpoint(tmp_path / "ckpt")
    written = json.loads((tmp_path / "ckpt" / "counters.json").read_text())["held"]
    assert json.dumps(written) == json.dumps(held)  # as text: an epsilon of NaN is not == itself
    agent.learn(4, records.append)
    assert records[3].system_reward == held[0]["system_return"]
    whole = registry.make_direct(name, small_sim(), params, seed=0)
    straight = []
    whole.learn(4, straight.append)
    assert without_time(straight) == without_time(records)


def _experiment(out, episodes, agent):
    from uavrl.experiments.spec import parse_experiment

    budget = {"episodes": episodes, "eval_episodes": 0, "eval_every": 0, "checkpoint_every": 2}
    return parse_experiment(
        {
            "name": "b",
            "output": str(out),
            "seeds": [0],
            "budget": budget,
            "scenarios": [{"name": "p", "overrides": SMALL}],
            "agents": [{"name": agent, "params": FAST.get(agent, {})}],
        }
    )


def _cut(path):
    """episodes.csv without its wall-time column."""
    lines = path.read_text().splitlines()
    at = lines[0].split(",").index("wall_time_s")
    return [",".join(x for i, x in enumerate(line.split(",")) if i != at) for line in lines]


@pytest.mark.slow
@pytest.mark.parametrize("name", registry.available())
def test_every_learner_through_the_runner_agrees_with_its_budget(name, tmp_path, monkeypatch):
    """``uavrl train --episodes 3`` then ``--resume --extend 5`` for every registered agent: the
    rows of episodes.csv, the progress, the commit and run.json all say 3, then 5, numbered 1..5
    (for ppo_batch 3, not one per copy of its batch)."""
    from uavrl.experiments import runner
    from uavrl.experiments.launch import launch

    seen = []

    class Counting(runner.Progress):
        def update(self, n=1, **kw):
            super().update(n, **kw)
            seen.append((self.n, self.total))

    monkeypatch.setattr(runner, "Progress", Counting)
    run = tmp_path / "p" / name / "seed0"
    for episodes, resume in ((3, False), (5, True)):
        seen.clear()
        runs = _experiment(tmp_path, episodes, name).runs(resume=resume)
        launch([dataclasses.replace(r, extend=resume) for r in runs], jobs=1, show_progress=False)
        rows = _cut(run / "episodes.csv")[1:]
        assert [int(r.split(",")[0]) for r in rows] == list(range(1, episodes + 1))
        assert seen and seen[-1] == (episodes, episodes) and max(n for n, _ in seen) == episodes
        assert json.loads((run / "run.json").read_text())["episodes_done"] == episodes
        commit = json.loads((run / "checkpoint" / "commit.json").read_text())
        assert commit["episodes"] == commit["episode_rows"] == episodes


def test_ppo_batch_resumed_and_extended_records_what_a_straight_run_does(tmp_path):
    """A run of 4 extended by --resume to 6 has the rows of a straight run of 6 (its held
    episodes went through the checkpoint)."""
    from uavrl.experiments.launch import launch

    launch(_experiment(tmp_path / "a", 4, "ppo_batch").runs(), jobs=1, show_progress=False)
    extended = [
        dataclasses.replace(r, extend=True) for r in _experiment(tmp_path / "a", 6, "ppo_batch").runs(True)
    ]
    launch(extended, jobs=1, show_progress=False)
    launch(_experiment(tmp_path / "b", 6, "ppo_batch").runs(), jobs=1, show_progress=False)
    tail = ("p", "ppo_batch", "seed0", "episodes.csv")
    assert _cut(tmp_path.joinpath("a", *tail)) == _cut(tmp_path.joinpath("b", *tail))
    assert len(_cut(tmp_path.joinpath("a", *tail))) == 7


def test_step_budgets_stop_at_the_episode_that_reaches_them():
    agent = registry.make_direct("tabular", small_sim(), {}, seed=0)
    n = agent.simulator.n_uavs
    records = []
    agent.learn(100, records.append, joint_steps=14)
    assert agent.env_steps >= 14 > agent.env_steps - records[-1].steps
    before = len(records)
    agent.learn(100, records.append, uav_steps=agent.uav_steps + 2 * 6 * n)
    assert len(records) > before and agent.episode == len(records) < 100
    assert agent.uav_steps == agent.env_steps * n >= records[before - 1].env_steps * n + 2 * 6 * n
    agent.learn(100, records.append, joint_steps=1)  # already reached: nothing
    assert agent.episode == len(records)


def test_held_episodes_survive_json_exactly():
    stats = EpisodeStats(
        steps=5,
        system_return=-0.1,
        uav_returns=np.array([0.1, 1 / 3]),
        coverage=0.5,
        best_coverage=0.7,
        success=True,
    )
    done = Finished(stats, 1e-17, float("nan"))
    back = Finished.from_json(json.loads(json.dumps(done.to_json())))
    assert back.stats.uav_returns.tolist() == [0.1, 1 / 3] and back.tbs_rate_loss == 1e-17
    assert back.stats.system_return == -0.1 and np.isnan(back.epsilon) and back.stats.success
    with pytest.raises(ValueError, match="held episode"):
        Finished.from_json({"steps": 1})
