"""A learner that refuses a task ends its runs with the reason, and the page's cell says why."""

from __future__ import annotations

import json

from uavrl.experiments.board import page
from uavrl.experiments.board.runs import RESULT_FILE, cell_runs, execute, finished

from uavrl.tasks.registry import get_task, standard_split


def test_a_learner_that_refuses_the_task_ends_its_run_with_the_reason(tmp_path) -> None:
    task = get_task("generalize-v1")
    split = standard_split(task)  # a pool of 19 layouts: a batch of 4 copies cannot keep one each
    spec = cell_runs(task, "ppo_batch", list(split.eval_layouts[:1]), "uav_steps", (100,), {"n_envs": 4},
                     "ppo_batch", split)[0]  # fmt: skip
    result = execute(spec, tmp_path)
    assert set(result) == {"spec_key", "failed"} and result["spec_key"] == spec.key()
    assert (
        "n_envs = 4" in result["failed"] and "19 layouts" in result["failed"] and "\n" not in result["failed"]
    )
    assert finished(spec, tmp_path) == result  # a finished run: a resumed sweep does not retry it
    assert json.loads((spec.directory(tmp_path) / RESULT_FILE).read_text()) == result


def test_the_page_lists_each_failed_cell_with_its_reason() -> None:
    tasks = [get_task("generalize-v1"), get_task("paper-voice-v1")]
    failed = {"generalize-v1": {"ppo_batch": ["agents.ppo_batch.n_envs = 32 is not allowed"] * 3}}
    lines = page._failed(tasks, failed)
    assert (
        lines[-1]
        == "- `generalize-v1` ppo_batch: 3 run(s) failed: agents.ppo_batch.n_envs = 32 is not allowed"
    )
    assert page._failed(tasks, {}) == []
