"""Kill a real training process with SIGKILL mid-run, resume it, and compare with a run that was
never interrupted: the tabular agent ends identical (CSV rows and Q-tables); the SB3 agents
continue from their last checkpoint without a lost or a doubled episode."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def train_cmd(out: Path, agent: str, episodes: int, every: int, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "uavrl.experiments.cli",
        "train",
        "--agent",
        agent,
        "--out",
        str(out),
        "--episodes",
        str(episodes),
        "--checkpoint-every",
        str(every),
        "--eval-episodes",
        "2",
        "--eval-every",
        str(every),
        *extra,
    ]


def rows(path: Path) -> list[dict[str, str]]:
    with open(path) as fh:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(fh)]


def kill_after(cmd: list[str], run_dir: Path, episodes_done: int, timeout: float = 240) -> None:
    """Start ``cmd`` and SIGKILL it once its status reports ``episodes_done`` episodes."""
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    try:
        while time.time() - t0 < timeout:
            status = run_dir / "run.json"
            if status.exists():
                try:
                    done = json.loads(status.read_text()).get("episodes_done", 0)
                except json.JSONDecodeError:
                    done = 0
                if done >= episodes_done:
                    os.kill(proc.pid, signal.SIGKILL)
                    proc.wait()
                    return
            if proc.poll() is not None:
                pytest.fail("the run finished before it could be killed")
            time.sleep(0.02)
        pytest.fail("the run did not reach the kill point")
    finally:
        if proc.poll() is None:
            proc.kill()


TABULAR = ("-o", "uav.battery_steps=100", "-o", "users.n_users=120")
"""100-step episodes on the paper layout with 120 UEs (a tabular step costs little more with 400;
the kill and resume do not depend on the count)."""


@pytest.fixture(scope="module")
def tabular_whole(tmp_path_factory) -> Path:
    """The uninterrupted tabular run both kill points are compared with (trained once a module)."""
    whole = tmp_path_factory.mktemp("tabular") / "whole"
    cmd = train_cmd(whole, "tabular", 400, 100, *TABULAR)
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    return whole


@pytest.mark.xdist_group("tabular-resume")  # one worker trains the uninterrupted run for both
@pytest.mark.parametrize("kill_at", [100, 300])  # after the first of 4 checkpoints, and the third
def test_tabular_killed_and_resumed_equals_uninterrupted(tmp_path, tabular_whole, kill_at):
    extra, whole = TABULAR, tabular_whole
    broken = tmp_path / "broken"
    kill_after(train_cmd(broken, "tabular", 400, 100, *extra), broken, kill_at)
    assert json.loads((broken / "run.json").read_text())["status"] == "running"
    subprocess.run(
        train_cmd(broken, "tabular", 400, 100, *extra, "--resume"), cwd=ROOT, check=True, capture_output=True
    )
    assert json.loads((broken / "run.json").read_text())["status"] == "finished"
    assert rows(broken / "episodes.csv") == rows(whole / "episodes.csv")
    assert rows(broken / "eval.csv") == rows(whole / "eval.csv")
    with np.load(whole / "agent.npz") as a, np.load(broken / "agent.npz") as b:
        assert np.array_equal(a["q"], b["q"])


@pytest.mark.parametrize(
    "agent, battery",
    [
        ("dqn", 20),
        ("ppo", 20),
        ("ppo_from_centres", 120),  # the approach (about 100 steps) then the policy
        ("ppo_from_centres", 20),  # every episode ends inside the approach: SB3 sees no policy step
    ],
)
def test_sb3_killed_and_resumed_loses_and_doubles_no_episode(tmp_path, agent, battery):
    extra = ("-o", f"uav.battery_steps={battery}")
    run = tmp_path / agent
    kill_after(train_cmd(run, agent, 60, 10, *extra), run, 20)
    subprocess.run(
        train_cmd(run, agent, 60, 10, *extra, "--resume"), cwd=ROOT, check=True, capture_output=True
    )
    episodes = [int(r["episode"]) for r in rows(run / "episodes.csv")]
    assert episodes == list(range(1, 61))
    env_steps = [int(r["env_steps"]) for r in rows(run / "episodes.csv")]
    assert env_steps == [battery * e for e in range(1, 61)]
    assert json.loads((run / "run.json").read_text())["status"] == "finished"


@pytest.mark.parametrize("kill_at", [13, 30])  # inside a generation of 8, and at its end plus some
def test_cem_placement_killed_and_resumed_equals_uninterrupted(tmp_path, kill_at):
    extra = ("-o", "uav.battery_steps=40", "-p", "population=8")
    whole = tmp_path / "whole"
    subprocess.run(
        train_cmd(whole, "cem_placement", 48, 5, *extra), cwd=ROOT, check=True, capture_output=True
    )
    broken = tmp_path / "broken"
    kill_after(train_cmd(broken, "cem_placement", 48, 5, *extra), broken, kill_at)
    subprocess.run(
        train_cmd(broken, "cem_placement", 48, 5, *extra, "--resume"),
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    assert json.loads((broken / "run.json").read_text())["status"] == "finished"
    assert rows(broken / "episodes.csv") == rows(whole / "episodes.csv")
    assert rows(broken / "eval.csv") == rows(whole / "eval.csv")
    with np.load(whole / "agent.npz") as a, np.load(broken / "agent.npz") as b:
        assert all(np.array_equal(a[k], b[k]) for k in ("mean", "best", "best_fitness"))
