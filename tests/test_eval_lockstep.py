"""The evaluation worker's faster paths give the very records of the plain one-at-a-time loop.

Reference: each layout's simulator built in this process and played episode after episode with
the agent's greedy action on the observation and the full :class:`TaskView` of the moment (what
the worker's protocol promises). Against it: :func:`evaluate_isolated` in its in-order mode (the
view's unchanging arrays sent only when they change), in lockstep over the layouts (agents with
``pure_act``), and a second evaluation through the same worker (its simulators built once, reset
with each episode's seed). On a static task and on a dynamic one (mobile UEs, so the reset seed
changes the episode).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.agents.base import Agent, EpisodeRecord
from uavrl.agents.view import TaskView
from uavrl.experiments.eval_worker import EvalWorker, IsolationError, evaluate_isolated

from uavrl.engine.observation import observe
from uavrl.engine.simulator import Simulator
from uavrl.tasks.registry import get_task, make_simulator
from uavrl.world.scenario import make_scenario

SEEDS = [1_000_000, 1_000_001]


class ViewReader(Agent):
    """A pure agent whose action reads the observation and every part of the view."""

    name = "view_reader"
    pure_act = True
    observation_mode = "ego"

    def act(self, observation: Any, view: Any) -> np.ndarray:
        m = view.masks
        key = (
            float(np.asarray(observation, dtype=np.float64).sum())
            + 3.0 * int(m.mask.sum())
            + 5.0 * int(m.origin.sum() + m.size.sum())
            + 7.0 * float(view.grid.cell_m + view.grid.z_levels_m.sum())
            + 11.0 * int(view.positions.sum())
            + 13.0 * view.step
        )
        rng = np.random.default_rng(int(abs(key) * 1000) % 2**32)
        return rng.integers(0, view.n_actions, view.n_uavs)


def _row(r: EpisodeRecord) -> tuple:
    return (r.steps, r.system_reward, r.coverage_final, r.coverage_best, r.success, tuple(r.uav_rewards))


def _reference(agent: Agent, config: Any, layouts: list[int], seeds: list[int]) -> list[list[tuple]]:
    out = []
    for layout in layouts:
        sim = Simulator(scenario=make_scenario(config, layout), record_trajectory=False)
        rows = []
        for seed in seeds:
            sim.reset(seed=seed)
            agent.reset_episode(TaskView.of(sim))
            while not sim.done:
                sim.step(np.asarray(agent.act(observe(sim, agent.observation_mode), TaskView.of(sim))))
            rows.append(_row(EpisodeRecord.from_simulator(sim, 1, sim.stats.steps, 0.0)))
        out.append(rows)
    return out


def _rows(result: Any) -> list[list[tuple]]:
    return [[_row(r) for r in recs] for recs in result.records]


@pytest.mark.parametrize("task_id", ["paper-voice-v1", "mobile-v1"])
def test_lockstep_in_order_and_a_shared_worker_give_the_reference_records(task_id: str) -> None:
    task = get_task(task_id)
    layouts = list(task.eval_layouts[:2])
    train = make_simulator(task, layout=task.train_layouts[0], seed=0)
    config = task.config(0)
    agents = [ViewReader(train, {}, 0), registry.make_direct("ppo_batch", train, {}, 0)]
    with EvalWorker() as worker:
        for agent in agents:
            want = _reference(agent, config, layouts, SEEDS)
            assert agent.pure_act
            first = _rows(evaluate_isolated(agent, config, layouts, 2, SEEDS, worker))
            again = _rows(evaluate_isolated(agent, config, layouts, 2, SEEDS, worker))
            agent.pure_act = False  # the same agent, one episode at a time
            in_order = _rows(evaluate_isolated(agent, config, layouts, 2, SEEDS, worker))
            assert first == want and again == want and in_order == want


def test_a_lockstep_round_out_of_order_is_refused() -> None:
    task = get_task("paper-voice-v1")
    config = task.config(0)
    with EvalWorker() as worker:
        start = {"op": "start", "config": config.to_dict(), "episodes": 1, "episode_seeds": SEEDS[:1]}
        worker.call({**start, "mode": "ego", "layouts": [task.eval_layouts[0]], "lockstep": True})
        with pytest.raises(IsolationError, match="out of order"):
            worker.call({"op": "reset_round", "round": 1})
