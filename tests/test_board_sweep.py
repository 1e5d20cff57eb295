"""Leaderboard sweeps: one spec, one run, any launcher; manifests; kill and resume.

Each launcher (the pool, Ray, submitit) is checked through its kills: its resumed sweep must give
the uninterrupted in-process sweep's results and manifests. (That Ray and submitit give the pool's
results for seeded random moves is test_harness's launcher tests, through the same ``map_runs``.)"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from uavrl.experiments.board import manifest, sweep
from uavrl.experiments.board.runs import (
    MANIFEST_FILE,
    RESULT_FILE,
    BoardRun,
    cell_runs,
    execute,
    finished,
)

from uavrl.tasks.registry import get_task

TASK = "paper-1level"


def _specs() -> list[BoardRun]:
    task = get_task(TASK)
    specs = []
    for agent in ("mec_hover", "random_walk"):
        specs += cell_runs(task, agent, task.eval_layouts[:2], "episodes", (1,))
    return specs


def _result_files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob(RESULT_FILE))}


def _untimed_manifests(root: Path) -> dict[str, dict]:
    """Each run's manifest less what was measured (wall-clock, the machine's load)."""
    out = {}
    for p in sorted(root.rglob(MANIFEST_FILE)):
        meta = json.loads(p.read_text())
        assert meta["timing"]["wall_time_s"] > 0 and meta["hardware"]["cores"] >= 1
        out[str(p.relative_to(root))] = {k: v for k, v in meta.items() if k not in ("timing", "hardware")}
    return out


def test_a_spec_round_trips_and_names_its_directory(tmp_path):
    spec = _specs()[0]
    assert BoardRun.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert spec.key() == BoardRun.from_dict(spec.to_dict()).key()
    other = BoardRun.from_dict({**spec.to_dict(), "seed": 1})
    assert other.key() != spec.key() and other.directory(tmp_path) != spec.directory(tmp_path)
    assert spec.directory(tmp_path) == tmp_path / get_task(TASK).id / "mec_hover" / "layout1000-seed0"
    # non-learners get one training episode whatever the budget asked for
    learner_budget = cell_runs(get_task(TASK), "mec_hover", [1000], "uav_steps", (100, 1000))
    assert learner_budget[0].unit == "episodes" and learner_budget[0].budget == (1,)


def test_a_run_ends_with_a_manifest_and_is_read_back_only_when_it_matches(tmp_path):
    spec = _specs()[2]  # random_walk: seeded, so its result is a function of the spec
    result = execute(spec, tmp_path)
    run_dir = spec.directory(tmp_path)
    assert sorted(p.name for p in run_dir.iterdir()) == [MANIFEST_FILE, RESULT_FILE]
    meta = json.loads((run_dir / MANIFEST_FILE).read_text())
    assert meta["spec"] == spec.to_dict() and meta["task"]["hash"] == get_task(TASK).spec_hash()
    assert meta["result_sha256"] == manifest.digest((run_dir / RESULT_FILE).read_text())
    assert set(manifest.LIBRARIES) <= set(meta["libraries"]) and meta["libraries"]["numpy"]
    assert meta["code"]["package"] and meta["hardware"]["cores"] >= 1 and meta["hardware"]["cpu"]
    assert meta["seeds"]["agent"] == spec.seed and len(meta["seeds"]["eval"]) == spec.eval_episodes
    assert finished(spec, tmp_path) == result
    assert result["track"] == "learning"  # random_walk: evaluated through the harness's worker
    assert execute(_specs()[0], tmp_path)["track"] == "planning"  # mec_hover: handed the simulator
    # the same spec again gives the same result, byte for byte
    first = (run_dir / RESULT_FILE).read_bytes()
    execute(spec, tmp_path, resume=False)
    assert (run_dir / RESULT_FILE).read_bytes() == first
    # another spec in that directory, or an edited result, is not this run
    assert finished(BoardRun.from_dict({**spec.to_dict(), "eval_episodes": 2}), tmp_path) is None
    (run_dir / RESULT_FILE).write_text(first.decode().replace("0.", "0.9", 1))
    assert finished(spec, tmp_path) is None
    (run_dir / MANIFEST_FILE).write_text("{")
    assert finished(spec, tmp_path) is None


def test_the_sweep_is_on_disk_before_any_run(tmp_path):
    specs = _specs()
    path = sweep.plan(specs, tmp_path)
    stored = json.loads(path.read_text())["runs"]
    assert [r["key"] for r in stored] == [s.key() for s in specs]
    assert not (tmp_path / sweep.RUNS_DIR).exists()


def test_a_read_only_sweep_runs_nothing_and_refuses_one_not_finished(tmp_path):
    from uavrl.core.errors import ConfigError

    specs = _specs()[:2]  # mec_hover on two layouts
    execute(specs[0], tmp_path / sweep.RUNS_DIR)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with pytest.raises(ConfigError, match="1 of 2 runs not finished"):
        sweep.run(specs, tmp_path, read_only=True, show_progress=False)
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing written
    execute(specs[1], tmp_path / sweep.RUNS_DIR)
    rows = sweep.run(specs, tmp_path, read_only=True, show_progress=False)
    assert [r["spec"] for r in rows] == specs
    assert [r["result"] for r in rows] == [finished(s, tmp_path / sweep.RUNS_DIR) for s in specs]


LAUNCH = {
    "pool": ("--jobs", "2"),  # a worker process beside the driver (one job runs in the driver)
    "ray": ("--launcher", "ray", "--jobs", "1"),
    "submitit": ("--launcher", "submitit", "--submitit-cluster", "local"),
}
RUN = "mec_hover/layout1001-seed0"
"""The run every fault hits (the second of the two)."""


def _driver(out: Path, *extra: str, fault: str | None = None) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("UAVRL_TEST_FAULT", None)
    if fault:
        env["UAVRL_TEST_FAULT"] = fault
    argv = ["leaderboard", "--tasks", TASK, "--agents", "mec_hover", "--layouts", "2"]
    argv += ["--no-sensitivity", "--out", str(out), *extra]
    code = "import sys; from uavrl.experiments.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _body(page: Path) -> str:
    return page.read_text().split("## Provenance")[0]


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (a zombie nobody reaps has)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return True
    return state in ("Z", "X")


def _wait_for(check, seconds: float, what: str) -> None:
    deadline = time.monotonic() + seconds
    while not check():
        assert time.monotonic() < deadline, what
        time.sleep(0.2)


@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> Path:
    """The uninterrupted sweep (in this process, one job)."""
    from uavrl.experiments.leaderboard import run_leaderboard

    out = tmp_path_factory.mktemp("whole")
    run_leaderboard([TASK], ["mec_hover"], out, layouts=2, sensitivity=False, jobs=1)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("launcher", ["pool", pytest.param("ray", marks=pytest.mark.ray), "submitit"])
def test_a_sweep_killed_in_a_worker_and_in_the_driver_resumes_to_the_same_page(tmp_path, whole, launcher):
    """The worst moments: a worker killed with its run's files written and not yet renamed into
    place (its manifest is the last file), the driver killed while a worker sits there, the
    driver killed while it writes the report; each time ``--resume`` gives the uninterrupted
    sweep's runs, once each, and its page."""
    if launcher != "pool":
        pytest.importorskip(launcher)
    tid, args, broken = get_task(TASK).id, LAUNCH[launcher], tmp_path / "broken"
    runs = broken / "runs"
    # 1. a worker SIGKILLed in its commit gap: the driver stops with one line, the run is not there
    first = _driver(broken, *args, fault=f"board-kill:{tid}/{RUN}")
    assert first.wait(timeout=300) == 1
    err = first.stderr.read().decode()
    assert "worker process died" in err and "Traceback" not in err
    staged = {p.name for p in runs.glob("*/*/.*.partial-*")}
    assert staged, "the killed run left its staging folder"
    assert not (runs / tid / RUN).exists()
    # 2. the driver SIGKILLed while a worker stalls in the commit gap of that run
    second = _driver(broken, *args, "--resume", fault=f"board-stall:{tid}/{RUN}")
    try:
        _wait_for(
            lambda: {p.name for p in runs.glob("*/*/.*.partial-*")} - staged or second.poll() is not None,
            240,
            "the resumed run reached its commit gap",
        )
        assert second.poll() is None
        (partial,) = [p for p in runs.glob("*/*/.*.partial-*") if p.name not in staged]
        os.kill(second.pid, signal.SIGKILL)
        second.wait(timeout=60)
        # its worker ends with it (the pool's and submitit's jobs watch the driver, Ray ends a dead
        # driver's tasks), so nothing renames that staging folder behind a later --resume
        _wait_for(lambda: _gone(int(partial.name.rpartition("-")[2])), 60, "the stalled worker ended")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(second.pid, signal.SIGKILL)  # Ray's helpers in the driver's session, if any
    assert not (runs / tid / RUN).exists()
    # 3. killed while it writes the report (the page written, the rest not), then resumed
    if launcher == "pool":
        third = _driver(broken, *args, "--resume", fault="board-kill-page:report/leaderboard.md")
        assert third.wait(timeout=300) == -signal.SIGKILL
        assert (broken / "report" / "leaderboard.md").is_file()
        assert not (broken / "report" / "leaderboard" / "scores.json").exists()
    last = _driver(broken, *args, "--resume")
    assert last.wait(timeout=300) == 0, last.stderr.read().decode()
    # every run once, no staging folder left, the page as the uninterrupted sweep's
    done = sorted(p.parent.relative_to(broken) for p in runs.rglob(MANIFEST_FILE))
    assert done == sorted(p.parent.relative_to(whole) for p in (whole / "runs").rglob(MANIFEST_FILE))
    assert len(done) == 2 and not list(runs.rglob(".*.partial-*"))
    assert _result_files(runs) == _result_files(whole / "runs")
    # the manifests too (each launcher's, through the kills), but for what was measured
    assert _untimed_manifests(runs) == _untimed_manifests(whole / "runs")
    assert _body(broken / "report" / "leaderboard.md") == _body(whole / "report" / "leaderboard.md")
    assert not list((broken / "report").rglob("*.tmp"))
    data = json.loads((broken / "report" / "leaderboard" / "marl_eval.json").read_text())
    assert len(data["uavrl"][tid]["mec_hover"]) == 2  # 2 layouts x 1 seed, none doubled
