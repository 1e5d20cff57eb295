"""The plan cache (``references.json``) is untrusted input: every damaged entry is left out (so it
is recomputed, never used and never written back), and a cache file that is a FIFO, a device, a
link out of its folder, a directory, too large or not JSON is read as empty, never waited on.

The command-line cases run ``uavrl train`` (in this process, the planner replaced by a stub so the
cases stay quick) with the user's cache folder holding the damaged cache: exit status 0, at most 3
lines on stderr, no traceback, and the cache either left as it was (what cannot be a cache file
stays what it was) or rewritten with sound entries only.
"""

from __future__ import annotations

import copy
import json
import os
import stat
from pathlib import Path

import pytest
from uavrl.experiments import plan_cache
from uavrl.experiments.board import references
from uavrl.experiments.cli import main

from uavrl.tasks.registry import get_task

STATIC_KEY = "0123456789abcdef/planner1/3"
DYNAMIC_KEY = "0123456789abcdef/planner1-replan1/3/seed0/eval2"
STATIC = {
    "planner": 0.52,
    "circle": 0.39,
    "bound": 0.54,
    "positions": [[1, 2, 0], [3, 4, 2]],
    "n_uavs": 2,
    "levels_used": [0, 2],
    "seconds": 1.5,
}
PLAYED_KEY = "0123456789abcdef/planner1-lookahead1/3/seed0/eval2"
PLAYED = {"episodes": [0.4, 0.6], "value": 0.5, "seconds": 2.0, "detail": {"decisions": 6}}
DYNAMIC = {
    "episodes": {"planner": [0.4, 0.6], "planner_static": [0.3, 0.5], "hover": [0.2, 0.2]},
    "planner": 0.5,
    "planner_static": 0.4,
    "hover": 0.2,
    "replans": [3, 4],
    "plan_seconds": [[0.1, 0.2], [0.3]],
    "seconds": [1.0, 2.0],
    "total_seconds": 3.0,
}


def _static(**change):
    e = copy.deepcopy(STATIC)
    for k, v in change.items():
        if v is _DROP:
            e.pop(k)
        else:
            e[k] = v
    return e


def _dynamic(**change):
    e = copy.deepcopy(DYNAMIC)
    for k, v in change.items():
        if v is _DROP:
            e.pop(k)
        else:
            e[k] = v
    return e


_DROP = object()
DAMAGED = {
    "coverage above 1": (STATIC_KEY, _static(planner=7.5, bound=9.0)),
    "negative coverage": (STATIC_KEY, _static(circle=-0.1)),
    "negative bound": (STATIC_KEY, _static(bound=-1.0, planner=-2.0)),
    "huge bound": (STATIC_KEY, _static(bound=1e308)),
    "planner above the bound": (STATIC_KEY, _static(planner=0.9)),
    "planner as text": (STATIC_KEY, _static(planner="0.5")),
    "planner a bool": (STATIC_KEY, _static(planner=True)),
    "no levels_used": (STATIC_KEY, _static(levels_used=_DROP)),
    "no positions": (STATIC_KEY, _static(positions=_DROP)),
    "wrong levels_used": (STATIC_KEY, _static(levels_used=[0, 1])),
    "position 100 km out": (STATIC_KEY, _static(positions=[[100_000_000, 2, 0], [3, 4, 2]])),
    "negative position": (STATIC_KEY, _static(positions=[[-1, 2, 0], [3, 4, 2]])),
    "fractional position": (STATIC_KEY, _static(positions=[[1.5, 2, 0], [3, 4, 2]])),
    "positions of 2D": (STATIC_KEY, _static(positions=[[1, 2], [3, 4]])),
    "fewer positions than UAVs": (STATIC_KEY, _static(n_uavs=3)),
    "zero UAVs": (STATIC_KEY, _static(n_uavs=0, positions=[], levels_used=[])),
    "negative seconds": (STATIC_KEY, _static(seconds=-1.0)),
    "unknown field": (STATIC_KEY, _static(payload="x")),
    "not a mapping": (STATIC_KEY, [1, 2]),
    "unknown key": ("../../etc/passwd", copy.deepcopy(STATIC)),
    "dynamic: coverage above 1": (DYNAMIC_KEY, _dynamic(planner=7.5)),
    "dynamic: mean not of its episodes": (DYNAMIC_KEY, _dynamic(planner=0.9)),
    "dynamic: episode count not the key's": (
        DYNAMIC_KEY,
        _dynamic(episodes={"planner": [0.5], "planner_static": [0.4], "hover": [0.2]}),
    ),
    "dynamic: NaN-free but negative hover": (
        DYNAMIC_KEY,
        _dynamic(hover=-0.2, episodes={**DYNAMIC["episodes"], "hover": [-0.2, -0.2]}),
    ),
    "dynamic: negative replans": (DYNAMIC_KEY, _dynamic(replans=[-1, 4])),
    "dynamic: missing total_seconds": (DYNAMIC_KEY, _dynamic(total_seconds=_DROP)),
    "dynamic: a rollout missing": (DYNAMIC_KEY, _dynamic(episodes={"planner": [0.4, 0.6]})),
    "played: mean not of its episodes": (PLAYED_KEY, {**PLAYED, "value": 0.7}),
    "played: one episode for eval2": (PLAYED_KEY, {**PLAYED, "episodes": [0.5]}),
    "played: value above 1": (PLAYED_KEY, {**PLAYED, "episodes": [1.5, 1.5], "value": 1.5}),
    "played: negative seconds": (PLAYED_KEY, {**PLAYED, "seconds": -1.0}),
    "played: detail as text": (PLAYED_KEY, {**PLAYED, "detail": {"lead": "half"}}),
    "played: unknown field": (PLAYED_KEY, {**PLAYED, "payload": 1}),
    "played: policy name with a path": (
        "0123456789abcdef/planner1-../x1/3/seed0/eval2",
        copy.deepcopy(PLAYED),
    ),
}


def test_the_sound_entries_are_sound():
    assert plan_cache.entry_problem(STATIC_KEY, STATIC) is None
    assert plan_cache.entry_problem(DYNAMIC_KEY, DYNAMIC) is None
    assert plan_cache.entry_problem(PLAYED_KEY, PLAYED) is None


def test_every_entry_of_the_committed_cache_is_sound():
    path = references.docs_cache_path(Path(__file__).resolve().parents[1] / "docs")
    data = json.loads(path.read_text())
    assert data and all(plan_cache.entry_problem(k, v) is None for k, v in data.items())


@pytest.mark.parametrize("name", sorted(DAMAGED))
def test_a_damaged_entry_is_left_out_and_never_written_back(tmp_path, name):
    key, entry = DAMAGED[name]
    assert plan_cache.entry_problem(key, entry) is not None
    path = tmp_path / "references.json"
    good_key = "fedcba9876543210/planner1/0"
    path.write_text(json.dumps({good_key: STATIC, key: entry}))
    assert plan_cache.read_cache(path) == {good_key: STATIC}
    # a write merges sound entries only: the damaged one is dropped, from the file and the caller
    new_key = "fedcba9876543210/planner1/1"
    written = plan_cache.save_cache(path, {new_key: STATIC, key: entry})
    assert written == {good_key: STATIC, new_key: STATIC}
    assert json.loads(path.read_text()) == written


def test_a_damaged_entry_is_recomputed_not_used(monkeypatch):
    task = get_task("paper")
    key = references.reference_key(task, 1000)
    computed = {**STATIC, "planner": 0.11, "bound": 0.2}
    monkeypatch.setattr(references, "plan_entry", lambda sim, restarts=3: computed)
    far = {**STATIC, "positions": [[10_000, 2, 0], [3, 4, 2]]}  # sound in itself, off this grid
    cache = {key: far}
    assert references.reference(task, 1000, cache) is computed
    assert cache[key] is computed


def _fifo(path: Path) -> None:
    os.mkfifo(path)


def _zero_link(path: Path) -> None:
    path.symlink_to("/dev/zero")


def _outside_link(path: Path) -> None:
    outside = path.parent.parent / "outside.json"
    outside.write_text(json.dumps({"fedcba9876543210/planner1/0": STATIC}))
    path.symlink_to(outside)


FILES = {
    "a FIFO": _fifo,
    "a link to /dev/zero": _zero_link,
    "a link out of its folder": _outside_link,
    "a directory": lambda p: p.mkdir(),
    "not JSON": lambda p: p.write_text('{"k": '),
    "a JSON list": lambda p: p.write_text("[1, 2]"),
    "NaN literals": lambda p: p.write_text('{"' + STATIC_KEY + '": {"planner": NaN}}'),
    "not UTF-8": lambda p: p.write_bytes(b"\xff\xfe{}"),
    "nested too deeply": lambda p: p.write_text("[" * 100_000 + "]" * 100_000),
}


@pytest.mark.parametrize("name", sorted(FILES))
def test_a_cache_file_that_is_not_a_cache_reads_as_empty(tmp_path, name):
    folder = tmp_path / "cache"
    folder.mkdir()
    path = folder / "references.json"
    FILES[name](path)
    assert plan_cache.read_cache(path) == {}


def test_a_cache_larger_than_the_cap_reads_as_empty(tmp_path, monkeypatch):
    path = tmp_path / "references.json"
    path.write_text(json.dumps({"fedcba9876543210/planner1/0": STATIC}))
    monkeypatch.setattr(plan_cache, "MAX_CACHE_BYTES", 100)
    assert plan_cache.read_cache(path) == {}


TRAIN = ["train", "--agent", "mec_hover", "--episodes", "1", "--eval-episodes", "1"]
TRAIN += ["-o", "uav.battery_steps=5", "-o", "users.n_users=40"]


def _kind(path: Path) -> int | None:
    try:
        return stat.S_IFMT(os.lstat(path).st_mode)
    except (FileNotFoundError, NotADirectoryError):
        return None


CLI = {
    **{f"cache {k}": (lambda folder, f=f: f(folder / "references.json")) for k, f in FILES.items()},
    "cache folder a file": lambda folder: (folder.rmdir(), folder.write_text("x")),
    "damaged entries": lambda folder: (folder / "references.json").write_text(
        json.dumps({k: e for k, e in DAMAGED.values()})
    ),
}


@pytest.mark.parametrize("name", sorted(CLI))
def test_train_with_a_damaged_user_cache_ends_well(tmp_path, monkeypatch, capsys, name):
    folder = tmp_path / "cache"
    folder.mkdir()
    CLI[name](folder)
    monkeypatch.setenv(references.CACHE_DIR_ENV, str(folder))
    monkeypatch.setattr(references, "plan_entry", lambda sim, restarts=3: {**STATIC, "seconds": 0.0})
    path = folder / "references.json"
    kind = _kind(path)
    code = main([*TRAIN, "--out", str(tmp_path / "run")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert len(err.strip().splitlines()) <= 3 and "Traceback" not in err, err
    if kind in (stat.S_IFIFO, stat.S_IFDIR, stat.S_IFLNK) or name == "cache folder a file":
        assert _kind(path) == kind  # what cannot be a cache file stays what it was
        assert name != "cache folder a file" or folder.read_text() == "x"
        assert "not cached" in out and str(folder) in out, out
    else:  # rewritten with sound entries only
        cache = json.loads(path.read_text())
        assert cache and all(plan_cache.entry_problem(k, v) is None for k, v in cache.items())
        assert "cached in" in out
