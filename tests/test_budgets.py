"""Budgets: every number from the command line goes through the bound its spec is read back with,
before anything is written, so a value the reader would refuse is never saved.

Each refusal: exit status 2, at most 3 lines on stderr, no traceback, the run directories as they
were (and still usable: a later ``evaluate`` and ``--resume --extend`` work). The table of integer
flags is built from the parser, so a flag added later is covered.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import pytest
from refusals import refused
from uavrl.experiments.cli import build_parser, main
from uavrl.experiments.commands.common import HIGHEST
from uavrl.experiments.spec import MAX_EPISODES, spec_from_json

TRAIN = ["train", "--agent", "tabular", "--episodes", "2", "--eval-episodes", "1"]
TRAIN += ["-o", "uav.battery_steps=5", "-o", "users.n_users=40", "--no-planner"]
HUGE = "99999999999999"


def _integer_flags() -> list[tuple[str, str]]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    for name, p in sorted(sub.choices.items()):
        for action in p._actions:
            if getattr(action.type, "__qualname__", "").startswith("int_at_least") and action.option_strings:
                out.append((name, action.option_strings[-1]))
    return out


FLAGS = _integer_flags()


def test_the_table_covers_every_integer_flag():
    assert len(FLAGS) >= 30
    assert ("train", "--extend") in FLAGS and ("run", "--extend") in FLAGS


def _above(flag: str) -> str:
    """One more than the flag's largest value (a seed's own bound, else the budgets' bound)."""
    return str(HIGHEST.get(flag, MAX_EPISODES) + 1)


@pytest.mark.parametrize("command, flag", FLAGS, ids=[f"{c} {f}" for c, f in FLAGS])
@pytest.mark.parametrize("value", ["above", "-1", "1e11", "two", str(2**64)])
def test_an_integer_flag_out_of_its_range_is_refused_before_any_work(
    tmp_path, capsys, monkeypatch, command, flag, value
):
    monkeypatch.chdir(tmp_path)
    value = _above(flag) if value == "above" else value
    refused(capsys, [command, flag, value], flag)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("trained") / "run"
    assert main([*TRAIN, "--out", str(out)]) == 0
    return out


@pytest.fixture()
def run(trained, tmp_path) -> Path:
    """A copy of one trained run (trained once per module; each test extends its own copy)."""
    out = tmp_path / "run"
    shutil.copytree(trained, out, symlinks=True)
    return out


def _files(root: Path) -> dict[str, tuple]:
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("value", [HUGE, str(MAX_EPISODES + 1)])
def test_extend_past_the_bound_is_refused_and_the_run_stays_usable(run, capsys, value):
    before = _files(run)
    refused(capsys, ["train", "--resume", str(run), "--extend", value], "--extend")
    assert _files(run) == before
    spec = spec_from_json(json.loads((run / "run_spec.json").read_text()), "run_spec.json")
    assert spec.episodes == 2
    assert main(["evaluate", str(run), "--episodes", "1"]) == 0
    assert main(["train", "--resume", str(run), "--extend", "3"]) == 0


def test_extend_equal_to_the_episodes_done_says_nothing_to_do_and_its_advice_works(run, capsys):
    before = _files(run)
    err = refused(capsys, ["train", "--resume", str(run), "--extend", "2"], "nothing to do", "--extend 4")
    assert _files(run) == before
    assert "--extend 4" in err
    assert main(["train", "--resume", str(run), "--extend", "4"]) == 0  # the advice, once
    rows = (run / "episodes.csv").read_text().splitlines()
    assert len(rows) == 1 + 4


@pytest.mark.parametrize("value", ["mec_hover=1e23", f"mec_hover={HUGE}", "mec_hover=0", "mec_hover=two"])
def test_leaderboard_agent_episodes_out_of_range_isrefused(tmp_path, capsys, value):
    refused(
        capsys,
        [
            "leaderboard",
            "--tasks",
            "paper",
            "--agents",
            "mec_hover",
            "--agent-episodes",
            value,
            "--out",
            str(tmp_path / "lb"),
        ],
        "--agent-episodes",
    )
    assert not (tmp_path / "lb").exists()
