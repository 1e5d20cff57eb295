"""The observation-cost study runs on a tiny batch and refuses a bad size in one line."""

from __future__ import annotations

import subprocess
import sys

from uavrl.experiments.observation_cost import PARTS, measure


def test_observation_cost_times_every_part_against_the_step():
    out = measure("paper-voice-v1", envs=2, steps=2, rounds=1)
    assert set(out["rates"]) == set(PARTS) and all(v > 0 for v in out["rates"].values())
    assert out["ratios"]["step"] == 1.0


def test_a_bad_size_is_one_line_and_exit_2():
    cmd = [sys.executable, "-m", "uavrl.experiments.observation_cost", "--envs", "0"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 2 and "envs" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
