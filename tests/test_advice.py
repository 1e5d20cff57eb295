"""Advice that works: every refusal says what to do, and following it once ends the loop.

Each case: the refusal (exit status 2, at most 3 lines on stderr, no traceback, nothing outside
the run touched, the run's status not flipped to failed), then the advice followed once, then the
command that was refused runs (exit 0). Symbolic links inside a run directory are never followed
out of it. (The sweep-plan advice is followed in test_sweep_plans, the --extend advice in
test_budgets.)
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from refusals import refused
from uavrl.experiments.cli import main

TRAIN = ["train", "--episodes", "2", "--eval-episodes", "1", "--checkpoint-every", "1"]
TRAIN += ["-o", "uav.battery_steps=5", "-o", "users.n_users=40", "--no-planner"]


def _unfinish(run: Path) -> dict:
    path = run / "checkpoint" / "commit.json"
    commit = {**json.loads(path.read_text()), "finished": False}
    path.write_text(json.dumps(commit))
    return commit


def _status(run: Path) -> str:
    return json.loads((run / "run.json").read_text())["status"]


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("advice")
    for agent in ("tabular", "cem_placement"):
        assert main([*TRAIN, "--agent", agent, "--out", str(d / agent)]) == 0
    return d


def _copy(made: Path, tmp_path: Path, agent: str) -> Path:
    run = tmp_path / "run"
    shutil.copytree(made / agent, run)
    return run


def test_a_cem_checkpoint_counter_ahead_of_its_commit_advises_overwrite_which_ends_the_loop(
    made, tmp_path, capsys
):
    run = _copy(made, tmp_path, "cem_placement")
    commit = _unfinish(run)
    path = run / "checkpoint" / commit["checkpoint"] / "agent"
    with np.load(path) as z:
        data = dict(z)
    data["episode"] = np.array(99)
    with open(path, "wb") as fh:
        np.savez(fh, **data)
    status = _status(run)
    err = refused(capsys, ["train", "--resume", str(run)], "ahead of the commit", "--overwrite")
    assert "--resume" not in err.split("allowed:")[1]  # never the advice that repeats the error
    assert _status(run) == status
    assert main([*TRAIN, "--agent", "cem_placement", "--out", str(run), "--overwrite"]) == 0  # the advice
    assert main(["train", "--resume", str(run)]) == 0
    assert _status(run) == "finished"


@pytest.mark.parametrize("agent", ["tabular", "cem_placement"])
def test_tb_made_a_file_is_refused_without_flipping_the_run_and_the_advice_works(
    made, tmp_path, capsys, agent
):
    run = _copy(made, tmp_path, agent)
    _unfinish(run)
    shutil.rmtree(run / "tb")
    (run / "tb").write_text("not a directory")
    status = _status(run)
    refused(capsys, ["train", "--resume", str(run)], "tb/ is a file", f"rm {run / 'tb'}")
    assert _status(run) == status != "failed"
    (run / "tb").unlink()  # the advice
    assert main(["train", "--resume", str(run)]) == 0
    assert _status(run) == "finished"
    assert main(["train", "--resume", str(run)]) == 0  # the loop has ended


@pytest.mark.parametrize("name", ["checkpoint", "tb"])
def test_a_symlink_inside_the_run_is_never_followed_out_of_it(made, tmp_path, capsys, name):
    run = _copy(made, tmp_path, "tabular")
    _unfinish(run)
    outside = tmp_path / "outside"
    shutil.move(str(run / name), outside)
    (outside / "keep").mkdir()
    (outside / "keep" / "file").write_text("precious")
    (run / name).symlink_to(outside)
    before = sorted(str(p.relative_to(outside)) for p in outside.rglob("*"))
    refused(capsys, ["train", "--resume", str(run)], f"{name}/ is a symbolic link", "rm")
    assert sorted(str(p.relative_to(outside)) for p in outside.rglob("*")) == before
    (run / name).unlink()  # the advice
    assert main(["train", "--resume", str(run)]) == 0
    assert _status(run) == "finished"
    assert (outside / "keep" / "file").read_text() == "precious"
    assert sorted(str(p.relative_to(outside)) for p in outside.rglob("*")) == before


def test_resuming_an_sb3_run_says_it_is_not_exact_and_a_tabular_run_says_nothing(made, tmp_path, capsys):
    for agent, exact in (("ppo", False), ("tabular", True)):
        run = tmp_path / agent
        if agent == "tabular":  # the module's run (the same TRAIN), copied
            shutil.copytree(made / agent, run)
        else:
            assert main([*TRAIN, "--agent", agent, "--out", str(run)]) == 0
        capsys.readouterr()
        assert main(["train", "--resume", str(run), "--extend", "3"]) == 0
        out = capsys.readouterr().out
        assert ("not bit-exact" in out) is not exact, out
