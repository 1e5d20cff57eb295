"""The learners that begin at the circle centres: the approach is ``mec_hover``'s, step for step, in
training and in evaluation; the policy acts only after every UAV has arrived; an episode that
ends during the approach is still reported to SB3."""

from __future__ import annotations

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.agents.base import run_episode
from uavrl.agents.baselines import MECHoverAgent
from uavrl.agents.centre_start import CentreApproach

from uavrl.config import preset
from uavrl.envs.sb3_vecenv import UAVVecEnv
from uavrl.grid import HOVER
from uavrl.simulator import Simulator


def small_sim(steps: int = 60, **over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160, **over})
    return Simulator(cfg, 0, record_trajectory=True)


def mec_trajectory(steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``mec_hover``'s own episode: the positions after each step, and its targets."""
    sim = small_sim(steps)
    agent = MECHoverAgent(sim, {}, 0)
    run_episode(agent, sim, seed=0)
    return np.array(sim.trajectory), agent.targets


def arrival_step(trajectory: np.ndarray, targets: np.ndarray) -> int:
    """The first recorded position index at which every UAV is at its target."""
    at = (trajectory == targets).all(axis=(1, 2))
    assert at.any(), "the approach must finish inside the episode for this test"
    return int(np.argmax(at))


def test_the_approach_is_mec_hovers_flight_step_for_step():
    traj, targets = mec_trajectory(120)
    sim = small_sim(120)
    sim.reset(seed=0)
    CentreApproach().play(sim)
    arrived = arrival_step(traj, targets)
    assert arrived > 0
    assert sim.stats.steps == arrived  # it stops at arrival, no later
    np.testing.assert_array_equal(np.array(sim.trajectory), traj[: arrived + 1])


def test_evaluation_plays_the_approach_then_the_policy(monkeypatch):
    from uavrl.agents.sb3_agents import SB3Agent

    traj, targets = mec_trajectory(120)
    arrived = arrival_step(traj, targets)
    sim = small_sim(120)
    agent = registry.make("ppo_from_centres", sim, {}, 0)
    calls = []

    def policy(self, observation, simulator):  # stands in for the network's greedy action
        calls.append(simulator.stats.steps)
        return np.full(simulator.n_uavs, HOVER, dtype=np.int64)

    monkeypatch.setattr(SB3Agent, "act", policy)
    run_episode(agent, sim, seed=0)
    # the approach's steps are mec_hover's; the policy is asked from the arrival on, every step
    np.testing.assert_array_equal(np.array(sim.trajectory)[: arrived + 1], traj[: arrived + 1])
    assert calls == list(range(arrived, 120))


def test_training_episodes_begin_at_the_centres_and_count_every_step():
    sim = small_sim(120)
    venv = UAVVecEnv(sim, "position", start=CentreApproach().play)
    venv.seed(0)
    venv.reset()
    targets = MECHoverAgent.plan_targets(sim)
    np.testing.assert_array_equal(sim.positions, targets)  # the learner's first state
    first = sim.stats.steps
    assert 0 < first < 120
    infos = [{}]
    for _ in range(120 - first):
        _, _, dones, infos = venv.step(np.full(sim.n_uavs, HOVER))
    assert dones.all() and infos[0]["uavrl_episode"].steps == 120  # approach steps included
    np.testing.assert_array_equal(sim.positions, targets)  # the next episode began there too


def test_an_episode_that_ends_in_the_start_phase_is_reported_on_the_next_step():
    sim = small_sim(8)

    def fly_to_the_end(s: Simulator) -> None:  # a start phase longer than the battery
        while not s.done:
            s.step(np.full(s.n_uavs, HOVER))

    venv = UAVVecEnv(sim, "position", start=fly_to_the_end)
    venv.seed(0)
    venv.reset()
    assert sim.done
    obs, rewards, dones, infos = venv.step(np.zeros(sim.n_uavs, dtype=np.int64))
    assert dones.all() and not rewards.any()
    assert infos[0]["uavrl_episode"].steps == 8 and infos[0]["TimeLimit.truncated"]
    assert obs.shape == (sim.n_uavs, 3)


@pytest.mark.parametrize("name", ["ppo_from_centres", "dqn_from_centres"])
def test_the_warm_started_agents_train_and_evaluate(name):
    sim = small_sim(100)
    agent = registry.make(name, sim, {"learning_starts": 0} if name.startswith("dqn") else {}, 0)
    records = []
    agent.plan(2)
    agent.learn(2, records.append)
    assert [r.episode for r in records] == [1, 2] and all(r.steps == 100 for r in records)
    assert agent.env_steps == 200
    ev = small_sim(100)
    run_episode(agent, ev, seed=1)
    assert ev.stats.steps == 100
