"""A learner that refuses a task ends its runs with the reason, and the page's cell says why."""

from __future__ import annotations

import json

import pytest
from uavrl.experiments.board import page
from uavrl.experiments.board.runs import RESULT_FILE, cell_runs, execute, finished

from uavrl.tasks.registry import get_task, held_out_split


def test_a_learner_that_refuses_the_task_ends_its_run_with_the_reason(tmp_path) -> None:
    task = get_task("generalize-v1")
    split = held_out_split(task)  # generalize-v1 is on the paper track: the study protocol
    spec = cell_runs(task, "ppo_batch", list(split.eval_layouts[:1]), "uav_steps", (100,),
                     {"n_envs": 4, "gamma": 2.0}, "ppo_batch", split)[0]  # fmt: skip
    result = execute(spec, tmp_path)
    assert set(result) == {"spec_key", "failed"} and result["spec_key"] == spec.key()
    assert "gamma = 2.0" in result["failed"] and "\n" not in result["failed"]
    assert finished(spec, tmp_path) == result  # a finished run: a resumed sweep does not retry it
    assert json.loads((spec.directory(tmp_path) / RESULT_FILE).read_text()) == result


@pytest.mark.slow
def test_a_batch_smaller_than_the_pool_trains_with_a_layout_per_episode(tmp_path) -> None:
    """A pool of 19 layouts and 4 copies: each copy draws a layout at every reset (it was refused),
    and the run records every layout the copies played, all of the pool, none held out."""
    task = get_task("generalize-v1")
    split = held_out_split(task)  # generalize-v1 is on the paper track: the study protocol
    assert len(split.train_pool) > 4
    params = {"n_envs": 4, "rollout_steps": 8, "minibatches": 1}
    spec = cell_runs(task, "ppo_batch", list(split.eval_layouts[:1]), "uav_steps", (100,), params,
                     "ppo_batch", split)[0]  # fmt: skip
    result = execute(spec, tmp_path)
    assert "failed" not in result
    assert result["train_layouts_from"] == "batch copies"
    assert result["train_batches"] == [{"copies": 4, "layouts": "per_episode"}]
    seen = set(result["train_layouts_seen"])
    assert seen <= set(split.train_pool) and not seen & (set(task.eval_layouts) | set(split.eval_layouts))
    assert len(seen) > 1  # four copies drawing from 19 layouts (one would be the lone view's)


def test_the_page_lists_each_failed_cell_with_its_reason() -> None:
    tasks = [get_task("generalize-v1"), get_task("paper-voice-v1")]
    failed = {"generalize-v1": {"ppo_batch": ["agents.ppo_batch.n_envs = 32 is not allowed"] * 3}}
    lines = page._failed(tasks, failed)
    assert (
        lines[-1]
        == "- `generalize-v1` ppo_batch: 3 run(s) failed: agents.ppo_batch.n_envs = 32 is not allowed"
    )
    assert page._failed(tasks, {}) == []
