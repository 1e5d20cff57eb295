"""The learner studies (``learner_results``, ``time_to_score``, ``pool_ablation``) score a
learning-track agent in the evaluation worker: the study's process never builds its evaluation
worlds, so no frame, local or object the agent's code could reach while it trains or acts leads to
them, and the scores are those of the same episodes played in this process."""

from __future__ import annotations

import functools
import gc

import pytest
from uavrl.agents import registry
from uavrl.experiments.board.references import single_layout_sim
from uavrl.experiments.learner_results import EvalLayouts, score

from uavrl.engine.simulator import Simulator
from uavrl.tasks.registry import get_task, make_simulator

TASK = get_task("paper-voice-v1")
LAYOUTS = [int(L) for L in TASK.eval_layouts[:2]]


def _simulators() -> int:
    return sum(isinstance(o, Simulator) for o in gc.get_objects())


def _agent(name: str) -> object:
    world = functools.partial(make_simulator, TASK, layout=TASK.train_layouts[0], seed=0)
    return registry.make_barred(name, world, {}, 0)


@pytest.mark.parametrize("name", ["ppo_batch", "random_walk"])
def test_a_learning_agent_is_scored_in_the_worker_with_the_in_process_scores(name: str) -> None:
    agent = _agent(name)
    before = _simulators()
    with EvalLayouts(TASK, LAYOUTS, 0, agent) as where:
        assert where._sims is None  # nothing of the evaluation layouts in this process
        isolated = score(agent, TASK, where)
        assert _simulators() == before
    again = _agent(name)  # the same untrained policy (its seed), played here
    in_process = score(again, TASK, {L: single_layout_sim(TASK, L, 0) for L in LAYOUTS})
    assert sorted(isolated) == LAYOUTS
    assert isolated == in_process


def test_a_planning_agent_is_scored_in_this_process() -> None:
    agent = registry.make("mec_hover", single_layout_sim(TASK, LAYOUTS[0], 0), {}, 0)
    with EvalLayouts(TASK, LAYOUTS, 0, agent) as where:
        assert sorted(where._sims) == LAYOUTS and where._worker is None
        got = score(agent, TASK, where)
    assert got == score(agent, TASK, {L: single_layout_sim(TASK, L, 0) for L in LAYOUTS})
