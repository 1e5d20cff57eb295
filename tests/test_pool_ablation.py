"""The training-pool ablation scores held-back pool layouts only and refuses bad input in one line."""

from __future__ import annotations

import subprocess
import sys

from uavrl.experiments.pool_ablation import run

from uavrl.tasks.registry import get_task, held_out_split


def test_the_ablation_trains_on_the_pool_less_the_validation_layouts():
    small = {"n_envs": 9, "rollout_steps": 4, "hidden": 8, "update_epochs": 1, "minibatches": 1}
    out = run("paper-voice-v1", "ppo_batch", {**small, "observation": "ego_fine"}, 1, 1, 1)
    split = held_out_split(get_task("paper-voice-v1"))
    assert out["validation"] == list(split.train_pool)[-1:]
    assert out["train"] == list(split.train_pool)[:-1]
    assert not set(out["validation"]) & set(split.eval_layouts)
    assert len(out["curve"]) == 1 and 0.0 <= out["curve"][0]["mean"] <= 1.0


def test_a_bad_parameter_is_one_line_and_exit_2():
    cmd = [
        sys.executable,
        "-m",
        "uavrl.experiments.pool_ablation",
        "--task",
        "paper-voice-v1",
        "-p",
        "observation=x",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 2 and "observation" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
