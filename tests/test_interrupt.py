"""Ctrl-C (SIGINT) during training: the run stops at the end of its episode, is committed and
checkpointed, run.json says interrupted, and the command says in one line where the checkpoint is
and how to resume; a finished run leaves no lock file behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from uavrl.experiments.cli import main
from uavrl.experiments.lock import LOCK_FILE, RunLock, holder
from uavrl.experiments.runner import read_commit

# 60 UEs on a 100 m grid: the tabular Q table has 13k states, not the paper grid's 1.4M, so each
# checkpoint is small; nothing here depends on the world's size
SMALL = ["-o", "users.n_users=60", "-o", "uav.grid_cell_m=100"]


def _start(argv: list[str], **kw) -> subprocess.Popen:
    env = {**os.environ, "UAVRL_PROGRESS_EVERY_S": "0"}  # a progress line per episode
    return subprocess.Popen(
        [sys.executable, "-m", "uavrl.experiments.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        **kw,
    )


def _wait_for_episodes(proc: subprocess.Popen, episodes: int) -> list[str]:
    """stderr lines until the progress line of ``episodes`` episodes has been written."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if f": {episodes}/" in line and " ep " in line:
            return lines
    raise AssertionError("the run ended before it was interrupted: " + "".join(lines))


@pytest.mark.slow
def test_ctrl_c_checkpoints_the_run_and_says_how_to_resume(tmp_path):
    run = tmp_path / "run"
    argv = ["train", "--agent", "tabular", "--episodes", "100000", "-o", "uav.battery_steps=10"]
    argv += SMALL
    proc = _start([*argv, "--checkpoint-every", "0", "--no-summary", "--out", str(run)])
    _wait_for_episodes(proc, 3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("uavrl train: interrupted: run ") and "checkpoint at" in last
    assert f"resume with: uavrl train --resume {run}" in last
    status = json.loads((run / "run.json").read_text())
    assert status["status"] == "interrupted"
    commit = read_commit(run)  # committed at the interrupt, though checkpoints were off
    assert commit is not None and not commit["finished"] and commit["episodes"] >= 3
    assert commit["checkpoint"] is not None and (run / "checkpoint" / commit["checkpoint"]).is_dir()
    assert status["episodes_done"] == commit["episodes"]
    rows = (run / "episodes.csv").read_text().splitlines()
    assert len(rows) == 1 + commit["episodes"]  # every episode played is recorded, once
    assert not (run / LOCK_FILE).exists()


@pytest.mark.slow
def test_ctrl_c_of_an_experiment_on_two_workers_keeps_every_run_resumable(tmp_path):
    exp = tmp_path / "exp.yaml"
    exp.write_text(
        "name: x\noutput: " + str(tmp_path / "out") + "\nseeds: [0, 1, 2]\n"
        "budget: {episodes: 100000, eval_episodes: 1, eval_every: 0, checkpoint_every: 2}\n"
        "scenarios: [{name: a, preset: paper, overrides: {uav.battery_steps: 10, users.n_users: 60,"
        " uav.grid_cell_m: 100}}]\n"
        "agents: [{name: tabular}]\n"
    )
    proc = _start(["run", str(exp), "--jobs", "2", "--no-summary"], start_new_session=True)
    runs = tmp_path / "out" / "a" / "tabular"
    while not list(runs.glob("seed*/checkpoint/commit.json")):  # a worker has trained 2 episodes
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the parent and its workers
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("uavrl run: interrupted")
    assert f"resume with: uavrl run {exp} --resume" in err
    started = [p for p in runs.iterdir() if (p / "run.json").exists()]
    assert started  # at least one run had begun, and none is left 'running'
    for run in started:
        assert json.loads((run / "run.json").read_text())["status"] == "interrupted"
        assert holder(run) is None and not (run / LOCK_FILE).exists()


def test_a_finished_run_leaves_no_lock_file_and_the_lock_still_refuses_a_second_writer(tmp_path):
    run = tmp_path / "run"
    argv = ["train", "--agent", "random_walk", "--episodes", "2", "--eval-episodes", "1"]
    assert main([*argv, "-o", "uav.battery_steps=10", "--no-summary", "--out", str(run)]) == 0
    assert (run / "run.json").exists() and not (run / LOCK_FILE).exists()
    first = RunLock(run).acquire()
    try:
        assert (run / LOCK_FILE).exists() and holder(run) == str(os.getpid())
    finally:
        first.release(remove=True)
    assert not (run / LOCK_FILE).exists() and holder(run) is None


def test_a_lock_file_removed_after_it_was_opened_is_not_trusted(tmp_path, monkeypatch):
    """A writer that opened the lock file just before its holder removed it locks a file no longer
    at the path: it must open the path again, so two writers never hold locks side by side."""
    from uavrl.experiments import lock as lock_module

    first = RunLock(tmp_path).acquire()
    opened = []
    real_open = os.open

    def open_then_holder_ends(path, *args, **kw):
        fd = real_open(path, *args, **kw)
        if not opened:  # the first open: the holder removes the file and ends right after it
            opened.append(fd)
            first.release(remove=True)
        return fd

    monkeypatch.setattr(lock_module.os, "open", open_then_holder_ends)
    second = RunLock(tmp_path).acquire()
    monkeypatch.undo()
    try:
        assert os.fstat(second.fd).st_ino == os.stat(tmp_path / LOCK_FILE).st_ino
        third = RunLock(tmp_path)
        try:
            third.acquire()
        except Exception as exc:  # noqa: BLE001 - the refusal is the point
            assert "holds its lock" in str(exc)
        else:
            raise AssertionError("a third writer got the lock beside the second")
    finally:
        second.release(remove=True)


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_between_evaluations_leaves_no_worker_traceback(tmp_path):
    """A run keeps one evaluation worker between its evaluations; a terminal's Ctrl-C reaches it
    too (the whole process group), and it must leave the interrupt to the harness: no traceback,
    the run interrupted and resumable as when no worker is open."""
    run = tmp_path / "run"
    argv = ["train", "--agent", "tabular", "--episodes", "100000", "-o", "uav.battery_steps=10"]
    argv += SMALL
    argv += ["--eval-every", "2", "--eval-episodes", "1", "--checkpoint-every", "0", "--no-summary"]
    proc = _start([*argv, "--out", str(run)], start_new_session=True)
    _wait_for_episodes(proc, 5)  # two evaluations played: the worker is open, waiting for the next
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().splitlines()[-1].startswith("uavrl train: interrupted: run ")
    assert json.loads((run / "run.json").read_text())["status"] == "interrupted"
    assert len((run / "eval.csv").read_text().splitlines()) >= 3  # a header and two evaluations
