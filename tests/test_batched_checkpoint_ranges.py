"""A batched learner's checkpoint whose counts or tensors are out of range (a negative or
fractional update count, the batch's observation of another shape, NaN in it, a value outside its
observation space, a replay ring that would broadcast): ``uavrl train --resume`` refuses it in
one line naming the checkpoint file, with exit 2, and changes nothing, instead of accepting it
and failing or training on garbage later; a sound checkpoint still resumes."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch
from refusals import refused, snapshot
from uavrl.experiments.cli import main

TRAIN = ["train", "--episodes", "2", "--eval-episodes", "1", "--no-planner", "--no-summary"]
TINY = ["-o", "uav.battery_steps=5", "-o", "users.n_users=40"]
AGENTS = {
    "ppo_batch": ["-p", "n_envs=2", "-p", "rollout_steps=4", "-p", "hidden=8"],
    "mappo": ["-p", "n_envs=2", "-p", "hidden=8"],
    "dqn_batch": ["-p", "n_envs=2", "-p", "hidden=8", "-p", "buffer_size=400"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("runs")
    for agent, params in AGENTS.items():
        assert main([*TRAIN, *TINY, "--agent", agent, *params, "--out", str(d / agent)]) == 0
    return d


def _agent_dir(run: Path) -> Path:
    """The committed checkpoint's agent folder, the commit marked unfinished (resumable)."""
    path = run / "checkpoint" / "commit.json"
    commit = json.loads(path.read_text())
    path.write_text(json.dumps({**commit, "finished": False}))
    return run / "checkpoint" / commit["checkpoint"] / "agent"


def _counter(key, value):
    def change(where: Path) -> None:
        counters = json.loads((where / "counters.json").read_text())
        (where / "counters.json").write_text(json.dumps({**counters, key: value}))

    return change


def _tensor(edit):
    def change(where: Path) -> None:
        state = torch.load(where / "state.pt", weights_only=True)
        edit(state)
        torch.save(state, where / "state.pt")

    return change


def _set(key, value):
    def edit(state):
        state[key].view(-1)[0] = value

    return edit


def _ring_set(key, value):
    def edit(state):
        state["ring"][key].view(-1)[0] = value

    return edit


def _narrow(state):
    state["batch_obs"] = state["batch_obs"][..., :-1].clone()


def _ring_broadcast(state):
    state["ring"]["obs"] = state["ring"]["obs"][:1].clone()  # copy_ would broadcast it


CASES = {
    "ppo_batch updates -1": ("ppo_batch", _counter("updates", -1), "updates"),
    "ppo_batch updates a string": ("ppo_batch", _counter("updates", "3"), "updates"),
    "ppo_batch updates 1.5": ("ppo_batch", _counter("updates", 1.5), "updates"),
    "ppo_batch observation of another size": ("ppo_batch", _tensor(_narrow), "batch_obs"),
    "ppo_batch observation NaN": ("ppo_batch", _tensor(_set("batch_obs", float("nan"))), "NaN"),
    "ppo_batch observation 7": ("ppo_batch", _tensor(_set("batch_obs", 7.0)), "batch_obs spans"),
    "mappo observation of another size": ("mappo", _tensor(_narrow), "batch_obs"),
    "mappo observation -3": ("mappo", _tensor(_set("batch_obs", -3.0)), "batch_obs spans"),
    "dqn_batch ring that broadcasts": ("dqn_batch", _tensor(_ring_broadcast), "obs"),
    "dqn_batch ring action 9": ("dqn_batch", _tensor(_ring_set("actions", 9)), "actions spans"),
    "dqn_batch ring observation NaN": ("dqn_batch", _tensor(_ring_set("obs", float("nan"))), "NaN"),
    "dqn_batch pos -1": ("dqn_batch", _counter("pos", -1), "pos"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_an_out_of_range_checkpoint_is_refused_on_resume(runs, tmp_path, capsys, name):
    agent, change, words = CASES[name]
    run = tmp_path / agent
    shutil.copytree(runs / agent, run)
    change(_agent_dir(run))
    refused(capsys, ["train", "--resume", str(run)], "checkpoint", words, root=run)


@pytest.mark.parametrize("agent", sorted(AGENTS))
def test_a_sound_checkpoint_still_resumes(runs, tmp_path, agent):
    run = tmp_path / agent
    shutil.copytree(runs / agent, run)
    _agent_dir(run)
    before = snapshot(run / "checkpoint")
    assert main(["train", "--resume", str(run), "--no-summary"]) == 0
    assert snapshot(run / "checkpoint") != before  # the resumed run committed again
