"""``learner_results``: a study killed between seeds keeps the seeds it finished, and ``--resume``
trains only the others; its result equals the uninterrupted study's.

The training is a stub (one deterministic run per seed), so the test is of the bookkeeping: each
finished run written atomically to ``<out>.seeds/`` before the next starts, read back under the
same settings only, and the folder removed once ``--out`` holds every seed. The kill is a real
SIGKILL of a forked child while it trains a seed (the stub does no numeric work, so no thread
pool is forked).
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import pytest
from uavrl.experiments import learner_results as lr
from uavrl.experiments.seed_files import seeds_folder

from uavrl.core.errors import ConfigError

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="no fork on Windows")

ARGV = ["--task", "paper-voice-v1", "--layouts", "2", "--episodes", "4", "--eval-every", "2"]


def fake_run(task, name, params, seed, episodes, every, layouts, train_on=None, **kwargs) -> dict:
    """A run whose numbers depend on the seed and the layouts only (no training)."""
    agent = {k: 0.5 + 0.01 * seed + 0.001 * k for k in layouts}
    circle = {k: 0.45 + 0.002 * k for k in layouts}
    curve = [
        {
            "episodes": e,
            "uav_transitions": 10 * e,
            "train_seconds": 0.1 * e,
            "mean": sum(agent.values()) / len(agent) - 0.01 * (episodes - e),
            "layouts": {str(k): v - 0.01 * (episodes - e) for k, v in agent.items()},
        }
        for e in range(every, episodes + 1, every)
    ]
    return {
        "seed": seed,
        "trained_on": train_on,
        "curve": curve,
        "agent": agent,
        "circle": circle,
        "baseline": circle,
    }


def _stub(monkeypatch, calls: list, stop_at: tuple | None = None, pipe: int | None = None) -> None:
    """Replace the training by :func:`fake_run`, recording (seed, trained_on) of every call; at
    ``stop_at`` say so on ``pipe`` and wait to be killed."""

    def run_seed(task, name, params, seed, episodes, every, layouts, train_on=None, **kwargs):
        calls.append((seed, train_on))
        if (seed, train_on) == stop_at:
            os.write(pipe, b"training\n")
            signal.pause()
        return fake_run(task, name, params, seed, episodes, every, layouts, train_on, **kwargs)

    monkeypatch.setattr(lr, "run_seed", run_seed)


def _killed_in_child(argv: list[str], prepare, said: bytes) -> None:
    """Run the study in a forked child after ``prepare(pipe)``; SIGKILL it once it writes ``said``."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        try:
            os.close(read_end)
            prepare(write_end)
            lr.main(argv)
            os.write(write_end, b"finished\n")
        finally:
            os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as pipe:
        line = pipe.readline().strip()  # blocks until the child says it is there (or ends)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    assert line == said, line


def _killed_while_training(monkeypatch, argv: list[str], at: tuple) -> None:
    """Run the study in a forked child and SIGKILL it while it trains ``at`` (seed, trained_on)."""
    _killed_in_child(argv, lambda pipe: _stub(monkeypatch, [], stop_at=at, pipe=pipe), b"training")


def _finished(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


def _record(path: Path) -> dict:
    """The result without what differs between any two runs (times, load, the command line)."""
    data = json.loads(path.read_text())
    for key in ("wall_seconds", "machine", "command", "resumed"):
        data.pop(key, None)
    return data


def test_a_study_killed_between_seeds_resumes_from_the_seeds_it_finished(tmp_path, monkeypatch) -> None:
    out = tmp_path / "r.json"
    argv = [*ARGV, "--seeds", "0,1,2", "--out", str(out)]
    _killed_while_training(monkeypatch, argv, at=(1, None))
    folder = seeds_folder(out)
    assert not out.exists() and _finished(folder) == ["seed0.json"]
    layouts = lr.get_task("paper-voice-v1").eval_layouts[:2]
    stored = json.loads((folder / "seed0.json").read_text())["run"]
    assert stored["agent"] == {
        str(k): v for k, v in fake_run(None, "", {}, 0, 4, 2, layouts)["agent"].items()
    }

    with pytest.raises(ConfigError, match="--resume"):  # a rerun without --resume loses nothing
        lr.main(argv)
    assert _finished(folder) == ["seed0.json"]

    calls: list = []
    _stub(monkeypatch, calls)
    assert lr.main([*argv, "--resume"]) == 0
    assert calls == [(1, None), (2, None)]  # seed 0 was not trained again
    assert json.loads(out.read_text())["resumed"] == ["seed0.json"]
    assert not folder.exists()  # every seed is in --out now

    whole = tmp_path / "whole.json"
    lr.main([*ARGV, "--seeds", "0,1,2", "--out", str(whole)])
    assert _record(out) == _record(whole)  # the resumed study's result is the uninterrupted one's


def test_resume_refuses_seeds_of_other_settings(tmp_path, monkeypatch) -> None:
    out = tmp_path / "r.json"
    argv = [*ARGV, "--seeds", "0,1", "--out", str(out)]
    _killed_while_training(monkeypatch, argv, at=(1, None))
    calls: list = []
    _stub(monkeypatch, calls)
    other = [*argv, "--episodes", "6", "--resume"]  # the last --episodes wins
    with pytest.raises(ConfigError, match="episodes=4"):
        lr.main(other)
    assert calls == [] and _finished(seeds_folder(out)) == ["seed0.json"]


def test_a_per_layout_study_resumes_by_seed_and_layout(tmp_path, monkeypatch) -> None:
    out = tmp_path / "r.json"
    argv = [*ARGV, "--seeds", "3", "--per-layout", "--out", str(out)]
    first, second = lr.get_task("paper-voice-v1").eval_layouts[:2]
    _killed_while_training(monkeypatch, argv, at=(3, second))
    assert _finished(seeds_folder(out)) == [f"seed3-layout{first}.json"]
    calls: list = []
    _stub(monkeypatch, calls)
    assert lr.main([*argv, "--resume"]) == 0
    assert calls == [(3, second)]
    assert [r["trained_on"] for r in json.loads(out.read_text())["runs"]] == [first, second]


def test_a_study_killed_while_it_removes_its_seeds_leaves_none_taken_for_finished(tmp_path, monkeypatch):
    """The result is written, then the seed files are removed: a kill between two removals left a
    part of them, which the next run of the command took for an interrupted study's (refused
    without --resume, retrained the removed ones with it). The removal is one unit: the next run
    ends it and starts the study as after a complete removal."""
    out = tmp_path / "r.json"
    argv = [*ARGV, "--seeds", "0,1,2", "--out", str(out)]
    folder = seeds_folder(out)

    def stub_and_stop_in_the_removal(pipe: int) -> None:
        _stub(monkeypatch, [])
        real_unlink = Path.unlink

        def unlink_then_wait(self: Path, missing_ok: bool = False) -> None:
            real_unlink(self, missing_ok=missing_ok)
            if self.name == "seed0.json":  # one seed file removed, two left
                os.write(pipe, b"removing\n")
                signal.pause()

        monkeypatch.setattr(Path, "unlink", unlink_then_wait)

    _killed_in_child(argv, stub_and_stop_in_the_removal, b"removing")
    assert out.exists() and "seed0.json" not in _finished(folder) and "seed1.json" in _finished(folder)
    reported = _record(out)

    calls: list = []
    _stub(monkeypatch, calls)
    assert lr.main(argv) == 0  # not refused: the seeds left are the reported study's
    assert calls == [(0, None), (1, None), (2, None)]
    assert not folder.exists()
    assert _record(out) == reported
