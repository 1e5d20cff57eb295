"""A sweep writes its plan first: ``uavrl run`` puts the full list of planned runs (with their
specs' hashes) in the output directory before the first worker starts, and ``--resume
OUTPUT_DIR`` resumes exactly that list.

Refusals: exit status 2, at most 3 lines on stderr, no traceback, the output directory as it was.
Kill tests: ``uavrl run --jobs 2`` SIGKILLed before, during and after its workers create their
run directories, then ``--resume OUTPUT_DIR``: every planned run finished, every episode once.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from refusals import refused
from uavrl.experiments import sweep_plan
from uavrl.experiments.cli import main
from uavrl.experiments.lock import holder

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENT = """name: {name}
output: {out}
seeds: [0, 1]
budget: {{episodes: {episodes}, eval_episodes: 1, eval_every: 0, checkpoint_every: {every}}}
scenarios: [{{name: p, overrides: {{uav.battery_steps: 5, users.n_users: 40}}}}]
agents: [{agents}]
"""


def _experiment(tmp: Path, name: str = "s", agents: str = "random_walk", episodes: int = 3, every: int = 1):
    exp = tmp / f"{name}.yaml"
    out = tmp / f"{name}_out"
    exp.write_text(EXPERIMENT.format(name=name, out=out, episodes=episodes, every=every, agents=agents))
    return exp, out


def _rows(path: Path) -> list[dict[str, str]]:
    import csv

    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_plan_is_written_before_any_run_and_lists_every_run_with_its_hash(tmp_path, capsys):
    exp, out = _experiment(tmp_path)
    assert main(["run", str(exp), "--no-summary"]) == 0
    plan = json.loads((out / sweep_plan.PLAN_FILE).read_text())
    assert plan["format"] == sweep_plan.PLAN_FORMAT
    assert sorted(e["directory"] for e in plan["runs"]) == ["p/random_walk/seed0", "p/random_walk/seed1"]
    for entry in plan["runs"]:
        spec = json.loads((out / entry["directory"] / "run_spec.json").read_text())
        assert {k: spec[k] for k in sweep_plan._IDENTITY} == entry["spec"]
        assert len(entry["spec_hash"]) == 64
    capsys.readouterr()
    assert main(["run", "--resume", str(out), "--no-summary"]) == 0
    assert "2 planned, 2 finished, 0 unfinished, 0 missing" in capsys.readouterr().out


def test_a_dry_run_writes_no_plan(tmp_path):
    exp, out = _experiment(tmp_path)
    assert main(["run", str(exp), "--dry-run"]) == 0
    assert not out.exists()


def test_a_planned_run_whose_directory_was_never_made_is_run_on_resume(tmp_path, capsys):
    exp, out = _experiment(tmp_path)
    assert main(["run", str(exp), "--no-summary"]) == 0
    shutil.rmtree(out / "p" / "random_walk" / "seed1")  # as if killed before its worker made it
    capsys.readouterr()
    assert main(["run", "--resume", str(out), "--no-summary"]) == 0
    assert "2 planned, 1 finished, 0 unfinished, 1 missing" in capsys.readouterr().out
    assert len(_rows(out / "p" / "random_walk" / "seed1" / "episodes.csv")) == 3


def _plan_edit(change):
    def edit(out: Path) -> None:
        path = out / sweep_plan.PLAN_FILE
        data = json.loads(path.read_text())
        change(data)
        path.write_text(json.dumps(data))

    return edit


def _stray(out: Path) -> None:
    shutil.copytree(out / "p" / "random_walk" / "seed0", out / "p" / "random_walk" / "seed7")


def _foreign(out: Path) -> None:
    spec_file = out / "p" / "random_walk" / "seed0" / "run_spec.json"
    spec = json.loads(spec_file.read_text())
    spec_file.write_text(json.dumps({**spec, "experiment": "other"}))


def _fifo(out: Path) -> None:
    (out / sweep_plan.PLAN_FILE).unlink()
    os.mkfifo(out / sweep_plan.PLAN_FILE)


CASES = {
    "no plan": (lambda out: (out / sweep_plan.PLAN_FILE).unlink(), ["EXPERIMENT.yaml --resume"]),
    "a run directory not in the plan": (_stray, ["seed7", "not in", "move this one out"]),
    "another experiment's run in a planned place": (_foreign, ["'other'", "move it out"]),
    "plan not JSON": (lambda out: (out / sweep_plan.PLAN_FILE).write_text("{"), ["sweep plan", "JSON"]),
    "plan a FIFO": (_fifo, ["sweep plan", "FIFO"]),
    "plan of another format": (_plan_edit(lambda d: d.update(format="x")), ["not a sweep plan"]),
    "plan with no runs": (_plan_edit(lambda d: d.update(runs=[])), ["0 runs"]),
    "hash edited": (
        _plan_edit(lambda d: d["runs"][0].update(spec_hash="0" * 64)),
        ["spec_hash does not match"],
    ),
    "spec edited": (
        _plan_edit(lambda d: d["runs"][0]["spec"]["budget"].update(episodes=99)),
        ["spec_hash does not match"],
    ),
    "seed out of range": (_plan_edit(lambda d: d["runs"][0]["spec"].update(seed=-1)), ["seed"]),
    "budget out of range": (
        _plan_edit(lambda d: d["runs"][0]["spec"]["budget"].update(episodes=10**14)),
        ["budget.episodes"],
    ),
    "directory traversal": (
        _plan_edit(lambda d: d["runs"][0].update(directory="../../x")),
        ["directory", "its spec's"],
    ),
    "a run planned twice": (_plan_edit(lambda d: d["runs"].append(d["runs"][0])), ["directory"]),
    "an entry with a payload": (_plan_edit(lambda d: d["runs"][0].update(extra=1)), ["not a plan entry"]),
}


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> tuple[Path, Path, Path]:
    """One finished sweep for the refusal cases, and a pristine copy of its output directory."""
    tmp = tmp_path_factory.mktemp("sweep")
    exp, out = _experiment(tmp)
    assert main(["run", str(exp), "--no-summary"]) == 0
    pristine = tmp_path_factory.mktemp("pristine") / "out"
    shutil.copytree(out, pristine, symlinks=True)
    return tmp, out, pristine


@pytest.fixture
def sweep(finished_sweep):
    """The finished sweep (its folder and output directory), put back as it was after the test:
    each case damages the same sweep, which is run once, not once per case."""
    tmp, out, pristine = finished_sweep
    yield tmp, out
    shutil.rmtree(out)
    shutil.copytree(pristine, out, symlinks=True)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_resume_of_a_sweep_refuses_what_is_not_its_plan(sweep, capsys, name):
    tmp, out = sweep
    change, words = CASES[name]
    change(out)
    capsys.readouterr()
    refused(capsys, ["run", "--resume", str(out), "--no-summary"], *words, root=tmp)


def test_the_no_plan_advice_works_once_and_ends_the_loop(tmp_path, capsys):
    exp, out = _experiment(tmp_path)
    assert main(["run", str(exp), "--no-summary"]) == 0
    (out / sweep_plan.PLAN_FILE).unlink()  # a sweep from before plans were written
    capsys.readouterr()
    refused(capsys, ["run", "--resume", str(out), "--no-summary"], "--resume", root=tmp_path)
    assert main(["run", str(exp), "--resume", "--no-summary"]) == 0  # the advice
    assert main(["run", "--resume", str(out), "--no-summary"]) == 0


def test_extend_to_the_episodes_done_says_there_is_nothing_to_do(tmp_path, capsys):
    exp, out = _experiment(tmp_path)
    assert main(["run", str(exp), "--no-summary"]) == 0
    capsys.readouterr()
    refused(capsys, ["run", "--resume", str(out), "--extend", "3"], "nothing to do", root=tmp_path)
    refused(capsys, ["run", "--resume", str(out), "--extend", "99999999999999"], "--extend", root=tmp_path)
    assert main(["run", "--resume", str(out), "--extend", "4", "--no-summary"]) == 0  # the advice: more
    assert all(len(_rows(f)) == 4 for f in out.rglob("episodes.csv"))


# ----------------------------------------------------------------------------- kill tests
def _wait(predicate, proc: subprocess.Popen, what: str, timeout: float = 240.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert proc.poll() is None, f"uavrl run ended before {what}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def _kill_and_resume(tmp_path: Path, when: str) -> None:
    # cem_placement pauses (SIGSTOP) in the checkpoint gap of episode 2. "during": 4 runs on 2 workers,
    # the two cem_placement runs paused with their directories made, the two others not yet started;
    # "after": the 2 cem_placement runs only, every directory made; "before": the kill-before-workers
    # fault kills uavrl run once its plan is on disk and before any worker starts
    agents = "cem_placement" if when == "after" else "cem_placement, mec_hover"
    exp, out = _experiment(tmp_path, agents=agents, episodes=4, every=2)
    runs = [out / "p" / a.strip() / f"seed{s}" for a in agents.split(",") for s in (0, 1)]
    fault = "kill-before-workers:0" if when == "before" else "pause-in-checkpoint-gap:2"
    env = dict(os.environ, UAVRL_TEST_FAULT=fault)
    env.pop("PYTHONSAFEPATH", None)
    parent = subprocess.Popen(
        [sys.executable, "-m", "uavrl.experiments.cli", "run", str(exp), "--jobs", "2", "--no-summary"],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        if when == "before":
            parent.wait(timeout=240)
            assert parent.returncode == -signal.SIGKILL
            assert (out / sweep_plan.PLAN_FILE).is_file() and not any(r.exists() for r in runs)
        else:
            paused = [out / "p" / "cem_placement" / f"seed{s}" / "checkpoint" / "000000002" for s in (0, 1)]
            _wait(lambda: all(p.exists() for p in paused), parent, "both cem_placement runs paused")
            parent.kill()  # SIGKILL: the workers die with it
            parent.wait()
            deadline = time.monotonic() + 60
            while any(holder(r) is not None for r in runs if r.exists()):
                assert time.monotonic() < deadline, "a worker outlived its parent"
                time.sleep(0.05)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    made = sum(r.exists() for r in runs)
    assert made == {"before": 0, "during": 2, "after": 2}[when]
    planned = len(runs)
    resumed = subprocess.run(
        [sys.executable, "-m", "uavrl.experiments.cli", "run", "--resume", str(out), "-j2", "--no-summary"],
        cwd=ROOT, env={k: v for k, v in env.items() if k != "UAVRL_TEST_FAULT"}, capture_output=True,
        text=True, timeout=600,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert f"{planned} planned, 0 finished, {made} unfinished, {planned - made} missing" in resumed.stdout
    for r in runs:  # every planned run finished, every episode recorded exactly once
        assert json.loads((r / "run.json").read_text())["status"] == "finished", r
        assert [int(x["episode"]) for x in _rows(r / "episodes.csv")] == [1, 2, 3, 4], r
        assert [int(x["train_episode"]) for x in _rows(r / "eval.csv")] == [4], r
    assert sorted(p.relative_to(out).as_posix() for p in out.glob("*/*/seed*")) == sorted(
        r.relative_to(out).as_posix() for r in runs
    )


@pytest.mark.slow
@pytest.mark.parametrize("when", ["before", "during", "after"])
def test_a_sweep_killed_then_resumed_finishes_every_planned_run_once(tmp_path, when):
    _kill_and_resume(tmp_path, when)
