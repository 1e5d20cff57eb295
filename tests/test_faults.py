"""Faults on real processes: a SIGKILL in the checkpoint gap, a write failure mid-run, a second
writer, a killed ``uavrl run --jobs 2``, a resume with changed parameters.

Each ends with every episode recorded exactly once, or with a clear refusal, and nothing marked
finished that is not. The test-only hook ``UAVRL_TEST_FAULT`` stops the process at the worst
moment: after the agent's checkpoint is written and before the commit that makes it count.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from uavrl.experiments.cli import main
from uavrl.experiments.lock import holder

ROOT = Path(__file__).resolve().parents[1]
EXTRA = ("-o", "uav.battery_steps=20")


def cli(*args: str, fault: str | None = None, check: bool = False) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("UAVRL_TEST_FAULT", None)
    if fault:
        env["UAVRL_TEST_FAULT"] = fault
    proc = subprocess.run(
        [sys.executable, "-m", "uavrl.experiments.cli", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def train(
    out: Path, *extra: str, fault: str | None = None, check: bool = False
) -> subprocess.CompletedProcess:
    return cli(
        "train", "--agent", "tabular", "--out", str(out), "--episodes", "300", "--checkpoint-every", "100",
        "--eval-every", "100", "--eval-episodes", "2", *EXTRA, *extra, fault=fault, check=check,
    )  # fmt: skip


def rows(path: Path) -> list[dict[str, str]]:
    with open(path) as fh:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(fh)]


def status(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())


def commit(run: Path) -> dict:
    return json.loads((run / "checkpoint" / "commit.json").read_text())


def one_line_error(proc: subprocess.CompletedProcess | str) -> str:
    """The one error line (progress lines, written to stderr off a terminal, are not errors)."""
    err = proc if isinstance(proc, str) else proc.stderr
    lines = [x for x in err.strip().splitlines() if ": error: " in x]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def in_process(capsys, *args: str) -> tuple[int, str]:
    """``uavrl ARGS`` in this process (no fault hook): its exit status and stderr. The faults
    need real processes; the refusals and resumes after them do not."""
    capsys.readouterr()
    try:
        code = main(list(args))
    except SystemExit as exc:  # argparse
        code = exc.code
    return code, capsys.readouterr().err


TRAIN_ARGS = (
    "train", "--agent", "tabular", "--episodes", "300", "--checkpoint-every", "100",
    "--eval-every", "100", "--eval-episodes", "2", *EXTRA,
)  # fmt: skip


@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("whole") / "run"
    train(run, check=True)
    return run


@pytest.mark.parametrize("gap", [200, 300])
def test_a_kill_in_the_checkpoint_gap_resumes_with_every_episode_once(tmp_path, capsys, whole, gap):
    run = tmp_path / "run"
    proc = train(run, fault=f"kill-in-checkpoint-gap:{gap}")
    assert proc.returncode == -signal.SIGKILL
    # the agent's new checkpoint is on disk, but the commit still names the previous one
    assert (run / "checkpoint" / f"{gap:09d}").exists()
    assert commit(run)["episodes"] == gap - 100 and not commit(run)["finished"]
    assert status(run)["status"] == "running"
    assert len(rows(run / "episodes.csv")) == gap  # rows written after the commit: dropped on resume
    # a resume that changes a parameter is refused, naming the field, and changes nothing
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    code, err = in_process(capsys, *TRAIN_ARGS, "--out", str(run), "--resume", "-p", "gamma=0.5")
    assert code == 2 and "agents.tabular.gamma = 0.5" in one_line_error(err)
    code, err = in_process(capsys, "train", "--resume", str(run), "--seed", "3")
    assert code == 2 and "seed = 3" in one_line_error(err)
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    # the resume reads everything from the run's own spec
    assert in_process(capsys, "train", "--resume", str(run))[0] == 0
    assert status(run)["status"] == "finished" and commit(run)["finished"]
    assert rows(run / "episodes.csv") == rows(whole / "episodes.csv")
    assert [int(r["episode"]) for r in rows(run / "episodes.csv")] == list(range(1, 301))
    assert rows(run / "eval.csv") == rows(whole / "eval.csv")
    assert (run / "agent.npz").read_bytes() != b""
    assert sorted(p.name for p in (run / "checkpoint").iterdir()) == ["000000300", "commit.json"]


def test_a_write_failure_stops_the_run_with_status_1_never_finished(tmp_path, capsys, whole):
    run = tmp_path / "run"
    proc = train(run, fault="fail-write:200")
    assert proc.returncode == 1
    line = one_line_error(proc)
    assert "stopped" in line and "No space left on device" in line and "--resume" in line
    assert status(run)["status"] == "failed"
    assert commit(run)["episodes"] == 100 and not commit(run)["finished"]
    code, err = in_process(capsys, *TRAIN_ARGS, "--out", str(run))  # without --resume: refused, kept
    assert code == 2 and "--resume" in one_line_error(err)
    assert in_process(capsys, *TRAIN_ARGS, "--out", str(run), "--resume")[0] == 0
    assert status(run)["status"] == "finished"
    assert rows(run / "episodes.csv") == rows(whole / "episodes.csv")


def test_a_second_writer_is_refused_naming_the_pid_that_holds_the_run(tmp_path, whole):
    run = tmp_path / "run"
    env = dict(os.environ, UAVRL_TEST_FAULT="pause-in-checkpoint-gap:100")
    first = subprocess.Popen(
        [sys.executable, "-m", "uavrl.experiments.cli", "train", "--agent", "tabular", "--out", str(run),
         "--episodes", "300", "--checkpoint-every", "100", "--eval-every", "100", "--eval-episodes", "2",
         *EXTRA],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.time() + 240
        while holder(run) != str(first.pid) or not (run / "checkpoint" / "000000100").exists():
            assert first.poll() is None and time.time() < deadline
            time.sleep(0.05)
        # the first writer is stopped (SIGSTOP) in its checkpoint gap, holding the lock
        for args in (["--resume"], ["--overwrite"], []):
            second = train(run, *args)
            assert second.returncode == 2
            line = one_line_error(second)
            assert f"PID {first.pid} holds its lock" in line, line
        os.kill(first.pid, signal.SIGCONT)
        assert first.wait(timeout=240) == 0, first.stderr.read()
    finally:
        if first.poll() is None:
            first.kill()
    assert status(run)["status"] == "finished"
    assert rows(run / "episodes.csv") == rows(whole / "episodes.csv")
    assert holder(run) is None


EXPERIMENT = """name: killed
output: {out}
seeds: [0, 1]
budget: {{episodes: 400, eval_episodes: 2, eval_every: 100, checkpoint_every: 100}}
scenarios: [{{name: p, overrides: {{uav.battery_steps: 20}}}}]
agents: [tabular]
"""


def test_killing_run_jobs_2_kills_its_workers_and_the_resume_records_every_episode_once(tmp_path):
    out = tmp_path / "out"
    exp = tmp_path / "exp.yaml"
    exp.write_text(EXPERIMENT.format(out=out))
    runs = [out / "p" / "tabular" / f"seed{s}" for s in (0, 1)]
    env = dict(os.environ, UAVRL_TEST_FAULT="pause-in-checkpoint-gap:200")
    env.pop("PYTHONSAFEPATH", None)
    parent = subprocess.Popen(
        [sys.executable, "-m", "uavrl.experiments.cli", "run", str(exp), "--jobs", "2", "--no-summary"],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.time() + 300
        while not all((r / "checkpoint" / "000000200").exists() for r in runs):
            assert parent.poll() is None and time.time() < deadline
            time.sleep(0.05)
        workers = [int(holder(r)) for r in runs]
        assert parent.pid not in workers
        parent.kill()  # SIGKILL: the parent cannot tell its workers
        parent.wait()
        for pid in workers:  # the stopped workers still die (SIGKILL needs no SIGCONT)
            deadline = time.time() + 30
            while any(holder(r) is not None for r in runs):
                assert time.time() < deadline, f"worker {pid} outlived its parent"
                time.sleep(0.05)
    finally:
        if parent.poll() is None:
            parent.kill()
    for r in runs:
        assert commit(r)["episodes"] == 100 and status(r)["status"] == "running"
    resumed = cli("run", "--resume", str(out), "--jobs", "2", "--no-summary")
    assert resumed.returncode == 0, resumed.stderr
    for r in runs:
        assert status(r)["status"] == "finished" and commit(r)["finished"]
        assert [int(x["episode"]) for x in rows(r / "episodes.csv")] == list(range(1, 401))
        assert sorted({int(x["train_episode"]) for x in rows(r / "eval.csv")}) == [100, 200, 300, 400]


def tensorboard_steps(log_dir: Path) -> tuple[dict[str, list[int]], int]:
    """Steps per tag as TensorBoard shows them (a SessionLog START at step s drops every step >= s
    written before it), and how many raw duplicates the files hold."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    shown: dict[str, list[int]] = {}
    raw: dict[str, list[int]] = {}
    for path in sorted(log_dir.glob("events.out.tfevents.*")):
        for event in EventFileLoader(str(path)).Load():
            if event.HasField("session_log") and event.session_log.status == event.session_log.START:
                shown = {t: [s for s in steps if s < event.step] for t, steps in shown.items()}
            for value in event.summary.value:
                shown.setdefault(value.tag, []).append(event.step)
                raw.setdefault(value.tag, []).append(event.step)
    duplicates = sum(len(s) - len(set(s)) for s in raw.values())
    return shown, duplicates


def test_tensorboard_axes_continue_without_duplicates_after_a_kill_sb3s_own_included(tmp_path):
    run = tmp_path / "dqn"
    args = ["train", "--agent", "dqn", "--out", str(run), "--episodes", "6", "--checkpoint-every", "2"]
    args += ["--eval-every", "2", "--eval-episodes", "1", "-o", "uav.battery_steps=10"]
    assert cli(*args, fault="kill-in-checkpoint-gap:4").returncode == -signal.SIGKILL
    cli(*args, "--resume", check=True)
    assert [int(r["episode"]) for r in rows(run / "episodes.csv")] == list(range(1, 7))
    for log_dir, tag in ((run / "tb", "episode/system_reward"), (run / "tb" / "sb3", None)):
        shown, duplicates = tensorboard_steps(log_dir)
        assert duplicates > 0  # the killed run wrote steps that the resume wrote again ...
        assert shown, log_dir
        for name, steps in shown.items():  # ... and TensorBoard shows each step once
            assert steps == sorted(set(steps)), (log_dir, name, steps)
        if tag:
            assert shown[tag] == list(range(1, 7))


@pytest.mark.parametrize("damage", ["", "{", '{"status": "running"}', '{"status": "finished"}'])
def test_resume_of_a_finished_run_rewrites_a_lost_or_edited_status_from_its_commit(tmp_path, whole, damage):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(whole, run)
    before = status(whole)
    (run / "run.json").write_text(damage)
    csvs = {p.name: p.read_bytes() for p in run.glob("*.csv")}
    cli("train", "--resume", str(run), check=True)
    after = status(run)
    assert after["status"] == "finished" and after["episodes_done"] == commit(run)["episodes"] == 300
    for key in ("agent", "seed", "episodes_planned", "n_uavs", "scenario"):
        assert after[key] == before[key], key
    assert {p.name: p.read_bytes() for p in run.glob("*.csv")} == csvs  # nothing retrained
