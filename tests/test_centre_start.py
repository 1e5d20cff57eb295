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

from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator
from uavrl.envs.sb3_vecenv import UAVVecEnv
from uavrl.tasks.layouts import LayoutPerEpisode
from uavrl.world.grid import HOVER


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
    agent = registry.make_direct("ppo_from_centres", sim, {}, 0)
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
    agent = registry.make_direct(name, sim, {"learning_starts": 0} if name.startswith("dqn") else {}, 0)
    records = []
    agent.plan(2)
    agent.learn(2, records.append)
    assert [r.episode for r in records] == [1, 2] and all(r.steps == 100 for r in records)
    assert agent.env_steps == 200
    ev = small_sim(100)
    run_episode(agent, ev, seed=1)
    assert ev.stats.steps == 100


# -- every episode, every layout, and the hand-over kept ----------------------------------------
def cfg(**over):
    return preset("paper").with_overrides({"uav.battery_steps": 150, "users.n_users": 160, **over})


def pool() -> LayoutPerEpisode:
    """Two layouts with the same number of UAVs, one drawn per episode."""
    sim = LayoutPerEpisode(cfg(), [0, 5])
    assert sim.deployment_of(0).n_uavs == sim.deployment_of(5).n_uavs
    return sim


def recording_policy(monkeypatch, away: bool = False) -> list[int]:
    """Stand in for the network's greedy action; record the step of every call. ``away``: move
    the UAVs off the centres, which the approach must not undo."""
    from uavrl.agents.sb3_agents import SB3Agent

    calls: list[int] = []

    def policy(self, observation, simulator):
        calls.append(simulator.stats.steps)
        if away:
            return np.full(simulator.n_uavs, (simulator.stats.steps - calls[0]) % 2, dtype=np.int64)
        return np.full(simulator.n_uavs, HOVER, dtype=np.int64)

    monkeypatch.setattr(SB3Agent, "act", policy)
    return calls


def arrival_of(layout: int, seed: int = 0) -> int:
    """The step at which the approach hands over on ``layout``, played on its own."""
    sim = Simulator(cfg(), layout, record_trajectory=False)
    sim.reset(seed=seed)
    CentreApproach().play(sim)
    return sim.stats.steps


def test_training_plans_again_for_every_new_layout():
    sim = pool()
    venv = UAVVecEnv(sim, "position", start=CentreApproach().play)
    venv.seed(0)
    venv.reset()
    layouts = set()
    for _ in range(6):
        layouts.add(sim.layout)
        np.testing.assert_array_equal(sim.positions, MECHoverAgent.plan_targets(sim))
        dones = np.zeros(1, dtype=bool)
        while not dones.all():
            _, _, dones, _ = venv.step(np.full(sim.n_uavs, HOVER))
    assert len(layouts) == 2


def test_evaluation_plans_again_for_every_new_layout(monkeypatch):
    calls = recording_policy(monkeypatch)
    agent = registry.make_direct("ppo_from_centres", pool(), {}, 0)
    for layout in (0, 5, 0):
        calls.clear()
        run_episode(agent, Simulator(cfg(), layout, record_trajectory=False), seed=0)
        assert calls[0] == arrival_of(layout)  # handed over at that layout's own arrival


def bare_episode(agent, sim: Simulator, seed: int) -> None:
    """An evaluation loop that never calls ``reset_episode``."""
    sim.reset(seed=seed)
    while not sim.done:
        sim.step(agent.act(agent.observe(sim), sim))


@pytest.mark.parametrize("play", [run_episode, bare_episode], ids=["reset_episode", "no_reset_episode"])
def test_every_evaluation_episode_plays_the_approach(monkeypatch, play):
    calls = recording_policy(monkeypatch)
    sim = Simulator(cfg(), 0, record_trajectory=False)
    agent = registry.make_direct("ppo_from_centres", sim, {}, 0)
    for k in range(3):
        calls.clear()
        play(agent, sim, seed=k)
        assert calls[0] == arrival_of(0, seed=k) > 0  # the policy first asked at the arrival


def test_reset_episode_called_before_the_reset_plans_the_new_layout(monkeypatch):
    calls = recording_policy(monkeypatch)
    sim = pool()
    agent = registry.make_direct("ppo_from_centres", sim, {}, 0)
    for k in range(4):
        agent.reset_episode(sim)  # the wrong order: before the reset, on the last episode's layout
        sim.reset(seed=k)
        calls.clear()
        while not sim.done:
            sim.step(agent.act(agent.observe(sim), sim))
        assert calls[0] == arrival_of(sim.layout, seed=k)


def test_the_policy_keeps_the_uavs_once_handed_over(monkeypatch):
    calls = recording_policy(monkeypatch, away=True)
    sim = Simulator(cfg(), 0, record_trajectory=False)
    agent = registry.make_direct("ppo_from_centres", sim, {}, 0)
    run_episode(agent, sim, seed=0)
    assert calls == list(range(calls[0], 150))


def test_the_agent_trains_with_the_approach():
    sim = Simulator(cfg(), 0, record_trajectory=False)
    agent = registry.make_direct("ppo_from_centres", sim, {}, 0)
    agent.plan(1)
    agent.learn(1)
    # the VecEnv reset the simulator after the episode and played the next one's approach
    np.testing.assert_array_equal(sim.positions, MECHoverAgent.plan_targets(sim))
    assert 0 < sim.stats.steps < 150


def test_episodes_that_end_in_the_approach_are_each_reported_once_and_begun_afresh():
    sim = Simulator(cfg(**{"users.n_users": 20}), 0, record_trajectory=False)
    starts = []
    play = CentreApproach().play

    def start(s: Simulator) -> None:
        starts.append(s.stats.steps)
        play(s)

    venv = UAVVecEnv(sim, "position", start=start)
    venv.seed(0)
    first_obs = venv.reset()
    assert sim.done and sim.stats.success  # every UE served inside the approach
    served_at = sim.stats.steps
    for k in range(3):
        _, rewards, dones, infos = venv.step(np.zeros(sim.n_uavs, dtype=np.int64))
        assert dones.all() and not rewards.any()
        assert infos[0]["uavrl_episode"].success and infos[0]["uavrl_episode"].steps == served_at
        assert all(i["TimeLimit.truncated"] is False for i in infos)  # a success: no bootstrap
        np.testing.assert_array_equal(np.stack([i["terminal_observation"] for i in infos]), first_obs)
        assert starts == [0] * (k + 2)  # a new episode, from a fresh reset, after each report


@pytest.mark.parametrize("bad", ["centres", 3, [CentreApproach().play]])
def test_a_start_phase_that_is_not_a_function_is_refused_by_name(bad):
    from uavrl.core.errors import ConfigError

    with pytest.raises(ConfigError, match="^start = .* is not allowed; allowed: None or a function"):
        UAVVecEnv(small_sim(10), "position", start=bad)
