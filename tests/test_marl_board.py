"""The BenchMARL page's command: bad input is one line (no extra needed); a tiny run (marl extra)."""

from __future__ import annotations

import importlib.util

import pytest
from uavrl.experiments.marl_board import main


def test_the_page_file_is_checked_before_any_training(capsys, tmp_path):
    (tmp_path / "leaderboard-benchmarl.md").mkdir()  # a directory where the page goes
    assert main(["--algorithms", "mappo", "--docs", str(tmp_path)]) == 2
    assert "--docs" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--algorithms", "nope"], "--algorithms"),
        (["--algorithms", "mappo,mappo"], "--algorithms"),
        (["--tasks", "generalize-v1"], "--tasks"),  # per-episode
        (["--tasks", "mobile-v1"], "--tasks"),  # users walk
        (["--tasks", "no-such-task"], "task"),
        (["--layouts", "0"], "--layouts"),
        (["--layouts", "13"], "--layouts"),
        (["--episodes", "0"], "--episodes"),
        (["--observation", "local"], "--observation"),
    ],
)
def test_bad_input_is_one_line_naming_the_field(argv, field, capsys, tmp_path):
    assert main([*argv, "--docs", str(tmp_path / "docs")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and field in err
    assert not (tmp_path / "docs").exists()  # nothing written


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("benchmarl") is None, reason="the marl extra is not installed")
@pytest.mark.filterwarnings("ignore::UserWarning", "ignore::DeprecationWarning")
def test_a_tiny_page_scores_mappo_against_the_references(tmp_path):
    assert main(["--algorithms", "mappo", "--layouts", "1", "--episodes", "1", "--docs", str(tmp_path)]) == 0
    text = (tmp_path / "leaderboard-benchmarl.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| `paper-v1`")]
    assert [r.split("|")[2].strip() for r in rows] == ["mappo", "mec_hover"]
    score = float(rows[0].split("|")[4].split()[0])
    assert -5.0 < score < 2.0  # normalised: hovering 0, the planner 1
