"""A task's row set regenerated from scratch: compared with the stored runs field by field, timed by
its one invocation, and the whole page's cost extrapolated from it (uavrl.experiments.board.regen)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from uavrl.experiments.board import regen

from uavrl.core.errors import ConfigError

TASK = "paper-rate-v1"


def _run(root: Path, name: str, result: dict, own_s: float) -> None:
    d = root / "runs" / TASK / name
    d.mkdir(parents=True)
    (d / "result.json").write_text(json.dumps(result))
    (d / "manifest.json").write_text(
        json.dumps({"timing": {"wall_time_s": own_s}, "code": {"commit": "abc123"}})
    )


def _dirs(tmp_path: Path) -> tuple[Path, Path]:
    scratch, out = tmp_path / "scratch", tmp_path / "out"
    rows = {"points": [{"budget": 1, "layouts": {"1000": [0.5]}}], "fresh": {"split_seed": 1}}
    _run(out, "ppo_batch/seed0", {**rows, "train_layouts_seen": [2]}, 100.0)
    _run(out, "mec_hover/seed0", {**rows, "fresh": {"split_seed": 2}}, 20.0)
    _run(scratch, "ppo_batch/seed0", {**rows, "train_layouts_seen": [0, 1], "fresh": {"split_seed": 9}}, 50.0)
    _run(scratch, "mec_hover/seed0", {**rows, "fresh": {"split_seed": 2}}, 10.0)
    entry = {"tasks": [TASK], "runs_run": 2, "runs_by_task": {TASK: 2}, "wall_time_s": 90.0}
    entry.update(load_start=[4.0, 3.0, 2.0], load_end=[6.0, 5.0, 4.0], jobs=1, launcher="local")
    (scratch / "invocations.json").write_text(json.dumps({"invocations": [entry]}))
    return scratch, out


def test_the_runs_are_compared_field_by_field_and_the_timing_comes_from_the_one_invocation(tmp_path) -> None:
    scratch, out = _dirs(tmp_path)
    entry = regen.timing_entry(scratch, out, TASK, "uavrl leaderboard --tasks paper-rate-v1")
    assert (entry["runs"], entry["identical"], entry["missing"]) == (2, 1, [])
    assert entry["differing"] == {"fresh": 1, "train_layouts_seen": 1}
    assert (entry["runs_own_wall_s"], entry["stored_runs_own_wall_s"]) == (60.0, 120.0)
    assert (entry["wall_time_s"], entry["commit"], entry["jobs"]) == (90.0, "abc123", 1)
    text = regen.record_sentence([entry], page_own_wall_s=7200.0, page_runs=30)
    # 90 s measured for 120 s of stored own wall-clock: ratio 0.75; 0.75 x 7200 s = 1.5 h
    assert "took 1.5 min end to end at 1-minute load 4.0 to 6.0" in text
    assert (
        "identical in every field but `fresh` (1: its layouts are drawn at run time), "
        "`train_layouts_seen` (1: " in text
    )
    assert "the fields the scores are computed from (`points`, `absolute`) identical in every run" in text
    assert (
        "Extrapolated, not measured: the page's 30 runs" in text and "(0.75) would take about 1.5 h" in text
    )


def test_a_scratch_directory_not_written_by_one_invocation_of_the_whole_row_set_is_refused(tmp_path) -> None:
    scratch, out = _dirs(tmp_path)
    inv = json.loads((scratch / "invocations.json").read_text())
    inv["invocations"].append(inv["invocations"][0])  # a resumed second invocation
    (scratch / "invocations.json").write_text(json.dumps(inv))
    with pytest.raises(ConfigError, match="--scratch"):
        regen.timing_entry(scratch, out, TASK, "c")
    _run(out, "dqn_batch/seed0", {"points": []}, 5.0)  # a stored run the scratch directory lacks
    with pytest.raises(ConfigError, match="dqn_batch/seed0"):
        regen.timing_entry(scratch, out, TASK, "c")


def test_the_record_keeps_one_entry_per_task_and_the_command_line_writes_it(tmp_path, capsys) -> None:
    scratch, out = _dirs(tmp_path)
    argv = ["--scratch", str(scratch), "--out", str(out), "--task", TASK, "--command", "cmd", "--record"]
    assert regen.main(argv) == 0
    assert regen.main(argv) == 0
    (entry,) = regen.read_record(out)
    assert entry["task"] == TASK and entry["command"] == "cmd"
    assert "fresh: differs in 1 of 2 runs" in capsys.readouterr().out
    assert regen.read_record(tmp_path) == [] and regen.record_sentence([], 1.0, 1) == ""
