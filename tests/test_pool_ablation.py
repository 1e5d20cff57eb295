"""The training-pool ablation scores held-back pool layouts only and refuses bad input in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest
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


ABLATION = {
    "task": "generalize-v1",
    "agent": "ppo_batch",
    "params": {"centre_prior": 3.0},
    "seed": 0,
    "train": [0, 4],
    "validation": [47, 48],
    "circle": 0.7,
    "curve": [
        {"episodes": 160, "uav_transitions": 384000, "train_s": 80.4, "mean": 0.6925, "minus_circle": -0.007},
        {"episodes": 320, "uav_transitions": 768000, "train_s": 160.0, "mean": 0.71, "minus_circle": 0.01},
    ],
    "command": "python -m uavrl.experiments.pool_ablation --task generalize-v1 --episodes 320",
}


def test_render_writes_the_page_of_an_ablation_file(tmp_path):
    import json

    from uavrl.experiments.pool_ablation import main

    src, md = tmp_path / "a.json", tmp_path / "a.md"
    src.write_text(json.dumps(ABLATION))
    assert main(["--task", "generalize-v1", "--render", str(src), "--md", str(md)]) == 0
    text = md.read_text()
    assert f"Written by `{ABLATION['command']}`" in text
    assert "| 160 | 384,000 | 80 | 0.693 | -0.007 |" in text
    assert "| 320 | 768,000 | 160 | 0.710 | +0.010 |" in text
    assert "[47, 48]" in text and "(mean 0.700)" in text


def test_render_refuses_another_task_a_foreign_file_and_a_missing_page(tmp_path):
    import json

    import pytest
    from uavrl.experiments.pool_ablation import main

    from uavrl.core.errors import ConfigError, FileError

    src, md = tmp_path / "a.json", tmp_path / "a.md"
    src.write_text(json.dumps(ABLATION))
    with pytest.raises(ConfigError, match="--task"):
        main(["--task", "paper-voice-v1", "--render", str(src), "--md", str(md)])
    with pytest.raises(ConfigError, match="--render"):
        main(["--task", "generalize-v1", "--render", str(src)])
    foreign = [{"episodes": "x"}], [], {}  # a row without numbers, no row (an empty table), not a list
    for text in ("{", *(json.dumps({**ABLATION, "curve": c}) for c in foreign), "[1, 2]"):
        src.write_text(text)
        with pytest.raises(FileError, match="--render"):
            main(["--task", "generalize-v1", "--render", str(src), "--md", str(md)])
    assert not md.exists()


def test_the_difference_to_the_circle_centres_has_both_cis_on_a_hand_computed_case(tmp_path):
    """Three held-back layouts, one seed: differences 0, +0.03, +0.06. Each CI resamples three
    values with replacement; all three draws fall on one layout with probability 1/27 (3.7%,
    above 2.5%), so both 95% percentile intervals are exactly [min, max] = [0, +0.06]; the mean is
    +0.03 and two of the three layouts are above the circle centres."""
    import json

    from uavrl.experiments.pool_ablation import difference_cis, main

    circle = {"47": 0.70, "48": 0.60, "49": 0.50}
    row = {**ABLATION["curve"][1], "layouts": {"47": 0.70, "48": 0.63, "49": 0.56}}
    pairs, two = difference_cis(row, circle)
    for d in (pairs, two):
        assert d["mean"] == pytest.approx(0.03)
        assert (d["low"], d["high"]) == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.06))
        assert (d["wins"], d["n"]) == (2, 3)
    assert two["layouts"] == 3
    # a record written before the per-layout values were kept has no CI, and its page is as before
    assert difference_cis(ABLATION["curve"][1], circle) is None
    record = {**ABLATION, "validation": [47, 48, 49], "circle_layouts": circle, "curve": [row]}
    src, md = tmp_path / "a.json", tmp_path / "a.md"
    src.write_text(json.dumps(record))
    assert main(["--task", "generalize-v1", "--render", str(src), "--md", str(md)]) == 0
    assert (
        "| 320 | 768,000 | 160 | 0.710 | +0.010 | [+0.000, +0.060] | [+0.000, +0.060] | 2/3 |"
        in md.read_text()
    )
