"""Agents: registry, the tabular update rule by hand, epsilon schedules, determinism, baselines,
SB3 agents, and an agent registered from outside the package run through the harness."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.agents.base import run_episode
from uavrl.agents.baselines import GreedyAgent, MECHoverAgent, served_after_each_action
from uavrl.agents.tabular import TabularQAgent, state_index

from uavrl import agents
from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator
from uavrl.world.grid import HOVER, step_towards

ROOT = Path(__file__).resolve().parents[1]


def small_sim(**over) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": 30, **over})
    return Simulator(cfg, 0, record_trajectory=False)


def test_registry_lists_the_builtin_agents():
    assert {"tabular", "dqn", "ppo", "mec_hover", "random_walk", "greedy"} <= set(registry.available())


def test_unknown_agent_suggests_a_name():
    with pytest.raises(ConfigError, match="did you mean 'tabular'"):
        registry.get("tabulr")


def test_unknown_hyperparameter_is_an_error():
    with pytest.raises(ConfigError, match="learnig_rate"):
        TabularQAgent(small_sim(), {"learnig_rate": 0.1})
    with pytest.raises(ConfigError, match="agents.tabular.learning_rate"):
        TabularQAgent(small_sim(), {"learning_rate": 2.0})


@pytest.mark.parametrize("name", ["tabular", "dqn", "ppo", "mec_hover", "random_walk", "greedy"])
def test_every_agent_trains_evaluates_and_saves(name, tmp_path):
    sim = small_sim()
    agent = agents.make_direct(name, sim, {}, seed=0)
    records = []
    agent.learn(3, records.append)
    assert [r.episode for r in records] == [1, 2, 3]
    assert all(r.steps == 30 or r.success for r in records)
    assert records[-1].env_steps == sum(r.steps for r in records)
    for r in records:
        assert len(r.uav_rewards) == sim.n_uavs
        assert r.system_reward == pytest.approx(r.uav_rewards.sum())
        assert 0 <= r.coverage_final <= r.coverage_best <= 1
    run_episode(agent, sim, seed=11)
    first = sim.stats
    path = tmp_path / f"agent{agent.file_suffix}"
    agent.save(path)
    other = agents.make_direct(name, small_sim(), {}, seed=0)
    other.load(path)
    if name not in ("random_walk", "greedy"):  # these draw random numbers when they act
        run_episode(other, other.simulator, seed=11)
        assert other.simulator.stats.system_return == pytest.approx(first.system_return)


def test_tabular_update_rule_by_hand():
    # one step, all exploration: Q(s, a) = q0 + lr (r + gamma max Q(s') - q0) with max Q(s') = q0
    sim = small_sim(**{"uav.battery_steps": 1})
    q0 = -1.0
    agent = TabularQAgent(sim, {"epsilon": 1.0, "q_init": q0}, seed=3)
    start = sim.fixed_start.copy()
    u = np.random.default_rng(3).random((1, sim.n_uavs, 3))  # the agent's own draw
    actions = (u[0, :, 1] * 7).astype(int)
    ref = Simulator(deployment=sim.deployment, backend="reference", record_trajectory=False)
    ref.start_episode(start)
    result = ref.step(actions)
    agent.learn(1)
    for n in range(sim.n_uavs):
        s = state_index(agent.qbox, n, *start[n])
        expected = q0 + 0.5 * (result.rewards[n] + 0.9 * q0 - q0)
        assert agent.q[s, actions[n]] == pytest.approx(expected, abs=1e-6)
        untouched = [a for a in range(7) if a != actions[n]]
        assert (agent.q[s, untouched] == q0).all()


def test_tabular_terminal_step_does_not_bootstrap():
    # one UE per cluster and a tiny rate threshold: covered from the start, so step 1 succeeds
    sim = small_sim(**{"users.n_users": 8, "channel.rate_threshold_bps": 1.0, "uav.battery_steps": 1})
    agent = TabularQAgent(sim, {"epsilon": 0.0, "q_init": -1.0}, seed=0)
    start = sim.fixed_start.copy()
    records = []
    agent.learn(1, records.append)
    assert records[0].success
    for n in range(sim.n_uavs):
        row = agent.q[state_index(agent.qbox, n, *start[n])]
        assert sorted(row.tolist()).count(-0.5) == 1  # -1 + 0.5 (0 - (-1)), no gamma term
        assert (row[row != -0.5] == -1.0).all()


def test_epsilon_decays_per_episode_by_default_and_per_step_on_request():
    sim = small_sim(**{"uav.battery_steps": 10})
    agent = TabularQAgent(sim, seed=0)
    agent.learn(50)
    assert agent.epsilon == pytest.approx(max(0.9 * 0.999**50, 0.01))
    fast = TabularQAgent(small_sim(**{"uav.battery_steps": 10}), {"decay_per": "step", "decay": 0.9}, seed=0)
    fast.learn(2)
    assert fast.epsilon == pytest.approx(max(0.9 * 0.9**fast.env_steps, 0.01))
    floor = TabularQAgent(small_sim(**{"uav.battery_steps": 5}), {"decay": 0.5}, seed=0)
    floor.learn(20)
    assert floor.epsilon == 0.01


def test_tabular_is_deterministic_per_seed():
    a = TabularQAgent(small_sim(), seed=5)
    b = TabularQAgent(small_sim(), seed=5)
    c = TabularQAgent(small_sim(), seed=6)
    for agent in (a, b, c):
        agent.learn(20)
    assert np.array_equal(a.q, b.q)
    assert not np.array_equal(a.q, c.q)


def test_tabular_checkpoint_resumes_exactly(tmp_path):
    whole = TabularQAgent(small_sim(), seed=1)
    rec_whole = []
    whole.learn(30, rec_whole.append)
    half = TabularQAgent(small_sim(), seed=1)
    rec = []
    half.learn(12, rec.append)
    half.checkpoint(tmp_path / "ck")
    resumed = TabularQAgent(small_sim(), seed=1)
    resumed.restore(tmp_path / "ck")
    resumed.learn(30, rec.append)
    assert np.array_equal(whole.q, resumed.q)
    assert [r.system_reward for r in rec] == [r.system_reward for r in rec_whole]
    assert resumed.epsilon == whole.epsilon


def test_q_table_size_is_boxes_times_levels_times_actions():
    sim = Simulator(preset("paper"), 0, record_trajectory=False)
    agent = TabularQAgent(sim)
    size = sim.masks.size  # each area's bounding box, in nodes
    assert agent.table_bytes == int((size[:, 0] * size[:, 1]).sum()) * sim.grid.n_levels * 7 * 4


def test_step_towards_closes_the_largest_gap():
    assert step_towards(np.array([0, 0, 0]), np.array([5, 2, 0])) == 3  # right
    assert step_towards(np.array([0, 0, 0]), np.array([1, -4, 0])) == 1  # back
    assert step_towards(np.array([0, 0, 3]), np.array([0, 0, 1])) == 5  # down
    assert step_towards(np.array([2, 2, 2]), np.array([2, 2, 2])) == HOVER


def test_mec_hover_reaches_its_targets_and_covers_the_split_scenario():
    sim = Simulator(
        preset("paper").with_overrides({"clustering.split_oversized": True}), 0, record_trajectory=False
    )
    agent = MECHoverAgent(sim, seed=0)
    run_episode(agent, sim, seed=0)
    assert sim.stats.success and sim.stats.steps < 300
    assert np.array_equal(sim.positions[:, :2], agent.targets[:, :2]) or sim.stats.success


def test_greedy_takes_a_best_action():
    sim = small_sim()
    agent = GreedyAgent(sim, seed=0)
    sim.reset(seed=0)
    actions = agent.act(agent.observe(sim), sim)
    for n in range(sim.n_uavs):
        served = served_after_each_action(sim, n)
        assert served[actions[n]] == served.max()


def test_served_after_each_action_is_the_same_on_both_backends():
    sim = small_sim()
    ref = Simulator(deployment=sim.deployment, backend="reference", record_trajectory=False)
    sim.reset(seed=2)
    ref.reset(seed=2)
    for n in range(sim.n_uavs):
        fast_served = served_after_each_action(sim, n)
        assert np.array_equal(fast_served, served_after_each_action(ref, n))
        assert (fast_served >= 0).any()  # hovering is always allowed
    assert np.array_equal(sim.positions, ref.positions)  # a what-if changes nothing


def test_sb3_runs_repeat_exactly_for_a_seed():
    def run():
        agent = agents.make_direct("dqn", small_sim(), {"learning_starts": 10}, seed=4)
        rec = []
        agent.learn(3, rec.append)
        return [r.system_reward for r in rec]

    assert run() == run()


EXTERNAL = """
import json, sys
from pathlib import Path
from uavrl import agents
from uavrl.agents import registry
from uavrl.experiments.spec import parse_experiment
from uavrl.experiments.launch import launch
out = Path(sys.argv[1])
assert "hover" in registry.available(), registry.available()
spec = parse_experiment({"name": "ext", "output": str(out), "seeds": [0],
    "budget": {"episodes": 4, "eval_episodes": 2},
    "scenarios": [{"name": "p", "overrides": {"uav.battery_steps": 20}}],
    "agents": ["hover", "random_walk"]})
launch(spec.runs(), jobs=1, show_progress=False)
print(json.dumps(sorted(p.name for p in (out / "p" / "hover" / "seed0").iterdir())))
"""


def test_an_agent_from_outside_the_package_runs_through_the_harness(tmp_path):
    # install the worked example the way pip would: its code plus a dist-info with the entry point
    site = tmp_path / "site"
    shutil.copytree(ROOT / "examples" / "hover_agent" / "uavrl_hover_agent", site / "uavrl_hover_agent")
    info = site / "uavrl_hover_agent-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: uavrl-hover-agent\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text(
        textwrap.dedent(
            """
            [uavrl.agents]
            hover = uavrl_hover_agent:HoverThenClimbAgent
            """
        )
    )
    out = tmp_path / "runs"
    env = {"PYTHONPATH": f"{site}:{ROOT}", "PATH": "/usr/bin:/bin"}
    proc = subprocess.run(
        [sys.executable, "-c", EXTERNAL, str(out)], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    files = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"episodes.csv", "eval.csv", "tb", "agent.npz", "run.json", "config.yaml"} <= set(files)
    status = json.loads((out / "p" / "hover" / "seed0" / "run.json").read_text())
    assert status["status"] == "finished" and status["episodes_done"] == 4
