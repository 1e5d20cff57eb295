"""A damaged checkpoint of a learner, by category (each file of it empty, truncated, of the wrong
JSON type, a count of the wrong type or sign, held episodes damaged, a directory in a file's
place, the network file not torch's): the resume stops with one line naming the checkpoint
(a FileError), never a traceback, and a sound checkpoint still restores."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from uavrl.agents import registry
from uavrl.experiments.runner import restore_checkpoint

from uavrl.core.errors import UavrlError
from uavrl.tasks.registry import get_task, make_simulator


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    sim = make_simulator(get_task("paper-voice-v1"), layout=1002, seed=0, split="eval")
    agent = registry.make_direct("dqn_batch", sim, {"n_envs": 2, "buffer_size": 2000}, 0)
    agent.plan(2)
    agent.learn(1)  # a batch mid-episode, so the ring and the snapshot are in the checkpoint
    where = tmp_path_factory.mktemp("ck") / "agent"
    agent.checkpoint(where)
    return sim, where


def _counters(where: Path) -> dict:
    return json.loads((where / "counters.json").read_text())


def _damage(where: Path, kind: str) -> None:
    c = _counters(where)
    counters, state = where / "counters.json", where / "state.pt"
    edits = {
        "episode -1": {"episode": -1},
        "episode a string": {"episode": "2"},
        "elapsed negative": {"elapsed": -1.0},
        "pos a string": {"pos": "a"},
        "pos past the ring": {"pos": 10**12},
        "filled negative": {"filled": -3},
        "held a mapping": {"held": {}},
        "held damaged": {"held": [{"a": 1}]},
        "batch_rng junk": {"batch_rng": [1, 2]},
        "meta of another network": {"meta": {"hidden": 3}},
    }
    if kind in edits:
        counters.write_text(json.dumps({**c, **edits[kind]}))
    elif kind == "counters empty":
        counters.write_text("")
    elif kind == "counters truncated":
        counters.write_text(json.dumps(c)[:30])
    elif kind == "counters a list":
        counters.write_text("[]")
    elif kind == "counters without steps":
        counters.write_text(json.dumps({k: v for k, v in c.items() if k != "steps"}))
    elif kind == "state empty":
        state.write_bytes(b"")
    elif kind == "state truncated":
        state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    elif kind == "state not torch's":
        state.write_bytes(b"PK\x03\x04" + os.urandom(200))
    elif kind in ("state a directory", "counters a directory"):
        p = state if kind.startswith("state") else counters
        p.unlink()
        p.mkdir()
    elif kind == "state missing":
        state.unlink()
    else:
        raise AssertionError(kind)


KINDS = [
    "episode -1",
    "episode a string",
    "elapsed negative",
    "pos a string",
    "pos past the ring",
    "filled negative",
    "held a mapping",
    "held damaged",
    "batch_rng junk",
    "meta of another network",
    "counters empty",
    "counters truncated",
    "counters a list",
    "counters without steps",
    "counters a directory",
    "state empty",
    "state truncated",
    "state not torch's",
    "state a directory",
    "state missing",
]


@pytest.mark.parametrize("kind", KINDS)
def test_a_damaged_checkpoint_is_refused_in_one_line(saved, tmp_path, kind):
    sim, where = saved
    copy = tmp_path / "agent"
    shutil.copytree(where, copy)
    _damage(copy, kind)
    agent = registry.make_direct("dqn_batch", sim, {"n_envs": 2, "buffer_size": 2000}, 0)
    with pytest.raises(UavrlError) as exc:  # a FileError; another network's is a ConfigError
        restore_checkpoint(agent, copy)
    text = str(exc.value)
    assert "checkpoint" in text and len(text.splitlines()) == 1 and len(text) < 500


def test_a_sound_checkpoint_still_restores(saved):
    sim, where = saved
    agent = registry.make_direct("dqn_batch", sim, {"n_envs": 2, "buffer_size": 2000}, 0)
    restore_checkpoint(agent, where)
    assert agent.episode == _counters(where)["episode"]
