"""The certified-bound cache (``<docs>/leaderboard/bounds.json``) as untrusted input, by category:
every kind of damaged file is read as "nothing cached" (said in one line) and never yields a wrong
bound; a path that cannot hold the cache is refused in one line and left as it was; a write killed
at any moment, or failing before its rename, keeps the previous file; two writers lose nothing."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from uavrl.experiments import plan_cache
from uavrl.experiments.board import certified
from uavrl.experiments.board.certified import (
    bound_key,
    bounds_path,
    certified_bound,
    mean_certified_bound,
    read_bounds,
    write_bounds,
)

from uavrl.core.errors import ConfigError
from uavrl.tasks.registry import get_task

TASK = get_task("paper-v1")
GOOD = {
    "served": 176,
    "targets": 200,
    "coverage": 0.88,
    "interference_free": 180,
    "found": 170,
    "known": 176,
    "complete": True,
    "splits": 36,
    "propagations": 1,
    "seconds": 1.5,
}
KEY = bound_key(TASK, 1000)


def _text(entries: dict) -> str:
    return json.dumps(entries, indent=1, sort_keys=True)


FULL = _text({KEY: GOOD})
DAMAGED_TEXT = {
    "empty": "",
    "whitespace": " \n",
    "truncated": FULL[: len(FULL) // 2],
    "invalid JSON": "{not json",
    "a list": json.dumps([GOOD]),
    "a number": "3",
    "null": "null",
    "NaN literal": FULL.replace("0.88", "NaN"),
    "Infinity literal": FULL.replace("1.5", "Infinity"),
    "not UTF-8": "\udcff",
    "nested too deeply": "[" * 100_000 + "]" * 100_000,
    "stale version": _text({KEY.replace(f"bound{certified.BOUND_VERSION}", "bound0"): GOOD}),
    "another config": _text({"0" * 16 + KEY[KEY.index("/") :]: GOOD}),
}
# every field of an entry given a value of the wrong type or outside its range
WRONG_FIELD = {
    f"{field}={value!r}": _text({KEY: {**GOOD, field: value}})
    for field in sorted(GOOD)
    for value in ["1", None, [], {}, -1, True, 10**30, 1e308]
    if value != GOOD[field]
    and not (field in ("seconds", "splits", "propagations") and value in (10**30, 1e308))
}  # (a long search's duration and statistics are as large as they are)
WRONG_FIELD["missing field"] = _text({KEY: {k: v for k, v in GOOD.items() if k != "served"}})
WRONG_FIELD["extra field"] = _text({KEY: {**GOOD, "extra": 1}})
WRONG_FIELD["coverage not served/targets"] = _text({KEY: {**GOOD, "coverage": 0.99}})
WRONG_FIELD["served above targets"] = _text(
    {KEY: {**GOOD, "served": 201, "interference_free": 201, "coverage": 201 / 200}}
)


def _write_damaged(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if text == "\udcff":
        path.write_bytes(b"\xff\xfe{")
    else:
        path.write_text(text)


@pytest.mark.parametrize("kind", sorted({**DAMAGED_TEXT, **WRONG_FIELD}))
def test_a_damaged_cache_gives_no_bound_and_is_rewritten_sound(tmp_path, capsys, kind):
    text = {**DAMAGED_TEXT, **WRONG_FIELD}[kind]
    path = bounds_path(tmp_path)
    _write_damaged(path, text)
    assert KEY not in read_bounds(path)  # nothing of it is trusted for this layout
    assert math.isnan(certified_bound(TASK, 1000, docs=tmp_path, compute=False))
    assert math.isnan(mean_certified_bound(TASK, [1000], docs=tmp_path))
    if kind not in ("stale version", "another config"):
        err = capsys.readouterr().err
        assert "bound cache" in err and "Traceback" not in err, (kind, err)
        assert all(len(line) < 400 for line in err.splitlines())
    merged = write_bounds(path, {KEY: GOOD})  # a fresh bound replaces the damaged file
    assert merged[KEY] == GOOD and read_bounds(path)[KEY] == GOOD


def _refused_paths(tmp: Path) -> dict[str, Path]:
    """Docs folders whose bound cache path can never be written, each made here."""
    out = {}
    d = tmp / "dir" / "leaderboard" / "bounds.json"
    d.mkdir(parents=True)
    out["a directory"] = tmp / "dir"
    elsewhere = tmp / "elsewhere.json"
    elsewhere.write_text(FULL)
    (tmp / "link" / "leaderboard").mkdir(parents=True)
    (tmp / "link" / "leaderboard" / "bounds.json").symlink_to(elsewhere)
    out["a symlink to elsewhere"] = tmp / "link"
    (tmp / "file").write_text("x")
    out["below a file"] = tmp / "file"
    ro = tmp / "ro" / "leaderboard"
    ro.mkdir(parents=True)
    ro.chmod(0o555)
    out["read-only"] = tmp / "ro"
    os.mkfifo(tmp / "fifo.json")
    (tmp / "fifo" / "leaderboard").mkdir(parents=True)
    os.symlink(tmp / "fifo.json", tmp / "fifo" / "leaderboard" / "bounds.json")
    out["a symlink to a FIFO"] = tmp / "fifo"
    return out


@pytest.mark.parametrize(
    "kind", ["a directory", "a symlink to elsewhere", "below a file", "read-only", "a symlink to a FIFO"]
)
def test_a_path_that_cannot_hold_the_cache_is_refused_before_any_search(tmp_path, monkeypatch, kind):
    docs = _refused_paths(tmp_path)[kind]
    before = {p: (p.lstat().st_ino, p.lstat().st_mtime_ns) for p in tmp_path.rglob("*")}
    monkeypatch.setattr(certified, "bound_entry", lambda *a: pytest.fail("searched before checking the path"))
    with pytest.raises(ConfigError, match="bound cache") as exc:
        certified.bound_table([TASK], docs, report=lambda row: None)
    assert len(str(exc.value).splitlines()) == 1
    with pytest.raises(ConfigError, match="bound cache"):
        certified_bound(TASK, 1000, docs=docs)
    with pytest.raises(ConfigError, match="bound cache"):
        write_bounds(bounds_path(docs), {KEY: GOOD})
    assert {p: (p.lstat().st_ino, p.lstat().st_mtime_ns) for p in tmp_path.rglob("*")} == before
    assert (tmp_path / "elsewhere.json").read_text() == FULL  # a link's target is never written


def test_a_failed_rename_keeps_the_previous_cache_and_no_temporary_file(tmp_path, monkeypatch):
    path = bounds_path(tmp_path)
    write_bounds(path, {KEY: GOOD})
    before = path.read_bytes()

    def fail(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    monkeypatch.setattr(os, "rename", fail)
    other = {**GOOD, "found": 176}
    with pytest.raises(ConfigError, match="bound cache"):
        write_bounds(path, {bound_key(TASK, 1001): other})
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["bounds.json", "bounds.json.lock"]


WRITER = f"""
import sys
from pathlib import Path
from uavrl.experiments.board.certified import write_bounds
path, prefix, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
good = {GOOD!r}
for i in range(n):
    write_bounds(path, {{f"{{prefix}}/{{i}}": good}})
print("done", flush=True)
"""


def _writer(path: Path, prefix: str, n: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path), prefix, str(n)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_two_writers_filling_the_cache_lose_nothing(tmp_path):
    path = bounds_path(tmp_path)
    procs = [_writer(path, p, 40) for p in ("a", "b")]
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0 and "done" in out, err
    cached = read_bounds(path)
    assert set(cached) == {f"{p}/{i}" for p in "ab" for i in range(40)}


def test_a_writer_killed_at_any_moment_leaves_a_sound_cache_with_what_was_there(tmp_path):
    """SIGKILL at spread moments of a writer's loop: the file is always valid JSON holding every
    entry written before the kill was sent (the first one at least), never a half-written file."""
    path = bounds_path(tmp_path)
    write_bounds(path, {"kept/0": GOOD})
    for delay in (0.3, 0.6, 0.9, 1.2, 1.6):
        p = _writer(path, f"k{delay}", 10_000)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
        raw = path.read_text()
        data = json.loads(raw)  # never truncated
        assert data["kept/0"] == GOOD
        assert read_bounds(path, warn=False) == data  # every entry it holds is sound
    write_bounds(path, {"kept/1": GOOD})  # the next writer clears what the killed ones left
    assert not [q for q in path.parent.iterdir() if q.name not in ("bounds.json", "bounds.json.lock")]


def test_the_lock_file_in_the_way_is_named(tmp_path):
    path = bounds_path(tmp_path)
    (path.parent / "bounds.json.lock").mkdir(parents=True)
    with pytest.raises(ConfigError, match="lock|cache"):
        write_bounds(path, {KEY: GOOD})
    assert plan_cache.read_cache(path) == {}


def test_a_shadowed_task_is_skipped_with_its_reason_not_a_traceback(tmp_path, monkeypatch, capsys):
    """urban-3gpp-v2 has no offset power table (its UAV-UE loss depends on where the UE stands),
    so the bound cannot be taken there: the command says so in one row and searches nothing."""
    from uavrl.experiments.cli import main

    monkeypatch.setattr(certified, "bound_entry", lambda *a, **k: pytest.fail("a bound was searched"))
    task = get_task("urban-3gpp-v2")
    assert task.config().channel.a2g_shadowing != "off"
    rc = main(["headroom", "--bounds-only", "--tasks", "urban-3gpp-v2", "--docs", str(tmp_path)])
    out = capsys.readouterr().out.strip().splitlines()
    assert rc == 0
    assert [json.loads(line) for line in out] == [{"task": "urban-3gpp-v2", "skipped": certified.SHADOWED}]
    assert not (tmp_path / "bounds.json").exists()
