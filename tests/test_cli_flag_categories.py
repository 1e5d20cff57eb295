"""Bad values of the newer flags, by category, through the ``uavrl`` command itself: every numeric
flag given 0, a negative, NaN, infinity, a huge or a non-numeric value or nothing, and every output
path given a file where a folder goes (or the reverse), a read-only folder or a path below a file,
is refused with exit 2 in one to three lines naming the flag, before anything is computed, and
nothing already in the folder is changed (tests/refusals.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from refusals import refused
from uavrl.experiments import leaderboard

BAD_NUMBERS = ["-1", "nan", "inf", "-inf", "1e999", str(10**30), "ten", "", "1.5"]
"""What no count flag takes (0 is added where the flag's range starts at 1)."""

COUNT_FLAGS = {
    # flag: (argv before it, the smallest value allowed)
    "--fresh": (["leaderboard", "--standard", "--read-only", "--tasks", "paper-v1"], 0),
    "--layouts": (["leaderboard", "--read-only", "--tasks", "paper-v1"], 1),
    "--jobs": (["leaderboard", "--read-only", "--tasks", "paper-v1"], 1),
    "--first": (["headroom", "--tasks", "paper-v1"], 0),
    "--episodes": (["train", "--agent", "dqn_batch", "--task", "paper-voice-v1"], 1),
    "--seed": (["train", "--agent", "ppo_batch", "--task", "paper-voice-v1"], 0),
}
CASES = [
    (flag, value)
    for flag, (_, low) in COUNT_FLAGS.items()
    for value in BAD_NUMBERS + (["0"] if low >= 1 else [])
]


def _out_flag(argv: list[str], folder: Path) -> list[str]:
    command = argv[0]
    if command == "leaderboard":
        return ["--out", str(folder / "lb")]
    if command == "headroom":
        return ["--docs", str(folder / "docs"), "--out", str(folder / "hr")]
    return ["--out", str(folder / "run")]


@pytest.mark.parametrize(("flag", "value"), CASES)
def test_every_count_flag_refuses_every_bad_number(tmp_path, capsys, flag, value):
    argv, _ = COUNT_FLAGS[flag]
    (tmp_path / "kept.txt").write_text("x")
    refused(capsys, [*argv, *_out_flag(argv, tmp_path), flag, value], flag, root=tmp_path)


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf", "abc", "", "1,,2", "10,5", "1e999"])
def test_budget_steps_refuses_every_bad_list(tmp_path, capsys, value):
    refused(
        capsys,
        [
            "leaderboard",
            "--read-only",
            "--tasks",
            "paper-v1",
            "--out",
            str(tmp_path / "lb"),
            "--budget-steps",
            value,
        ],
        "--budget-steps",
        root=tmp_path,
    )


def _path_kinds(tmp: Path) -> dict[str, Path]:
    (tmp / "a file").write_text("x")
    ro = tmp / "read only"
    ro.mkdir()
    (ro / "kept.txt").write_text("x")
    ro.chmod(0o555)
    return {
        "a file where a folder goes": tmp / "a file",
        "below a file": tmp / "a file" / "sub",
        "a read-only folder": ro / "sub",
    }


FOLDER_FLAGS = {
    "leaderboard --out": ["leaderboard", "--read-only", "--tasks", "paper-v1", "--out"],
    "headroom --out": ["headroom", "--tasks", "paper-v1", "--out"],
    "headroom --docs": ["headroom", "--tasks", "paper-v1", "--docs"],
    "headroom --bounds-only --docs": ["headroom", "--bounds-only", "--tasks", "paper-v1", "--docs"],
    "train --out": ["train", "--agent", "dqn_batch", "--task", "paper-voice-v1", "--episodes", "1", "--out"],
}


@pytest.mark.parametrize("where", sorted(FOLDER_FLAGS))
@pytest.mark.parametrize("kind", ["a file where a folder goes", "below a file", "a read-only folder"])
def test_every_folder_flag_refuses_a_path_that_cannot_be_a_folder(tmp_path, capsys, monkeypatch, where, kind):
    from uavrl.experiments.board import certified

    monkeypatch.setattr(
        certified, "bound_entry", lambda *a: pytest.fail("a bound searched before the refusal")
    )
    path = _path_kinds(tmp_path)[kind]
    argv = [*FOLDER_FLAGS[where], str(path)]
    refused(capsys, argv, where.split()[-1], root=tmp_path)


def test_a_read_only_leaderboard_of_unfinished_runs_computes_no_reference(tmp_path, capsys, monkeypatch):
    """--read-only refuses a sweep not finished before the planner runs on any layout (minutes
    per task) and before its plan cache is written."""
    monkeypatch.setattr(leaderboard, "task_references", lambda *a, **k: pytest.fail("planner ran"))
    out = tmp_path / "lb with spaces é"
    out.mkdir()
    (out / "kept.txt").write_text("x")
    refused(
        capsys,
        ["leaderboard", "--read-only", "--tasks", "paper-v1", "--agents", "random_walk", "--out", str(out)],
        "--read-only",
        "not finished",
        root=tmp_path,
    )


@pytest.mark.parametrize(
    "old",
    [
        {"static": [{"task": "paper-v1"}], "dynamic": {}},
        {"static": [{"task": "paper-v1", "verdict": 3}], "dynamic": {"mobile-v1": {"rows": [{}]}}},
        {"static": ["x", 3, None], "dynamic": {"mobile-v1": {"min": "x"}}},
        {"static": {"a": 1}, "dynamic": []},
        [],
        "text",
    ],
    ids=[
        "row missing fields",
        "rows of wrong types",
        "rows not mappings",
        "tables swapped",
        "a list",
        "a string",
    ],
)
def test_headroom_drops_an_old_tables_damaged_rows(tmp_path, capsys, old):
    """A damaged headroom.json beside the new rows: its rows that cannot be rendered are dropped
    (said in one line), never a traceback after the measurements."""
    import json

    from uavrl.experiments.commands import headroom

    path = tmp_path / "headroom.json"
    path.write_text(json.dumps(old))
    merged = headroom._merge(path, [], {})
    assert merged == {"static": [], "dynamic": {}}
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("mode", ["--single", "--worlds", "--learners", "--batched", "--channels", None])
@pytest.mark.parametrize("kind", ["a directory", "below a file", "a read-only folder"])
def test_every_bench_mode_refuses_an_unwritable_out_before_measuring(
    tmp_path, capsys, monkeypatch, mode, kind
):
    from uavrl.experiments import bench

    monkeypatch.setattr(bench, "load_now", lambda: pytest.fail("measured before checking --out"))
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    out = {
        "a directory": tmp_path / "adir",
        "below a file": tmp_path / "afile" / "x.md",
        "a read-only folder": ro / "x.md",
    }
    argv = ["bench", "--quick", *([mode] if mode else []), "--out", str(out[kind])]
    refused(capsys, argv, "--out", root=tmp_path)
