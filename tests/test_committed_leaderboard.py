"""The committed standard leaderboard re-renders, byte for byte, from the runs committed beside it.

The page's own command (in ``docs/leaderboard/scores.json``) names the committed run directory
(``--out docs/leaderboard/runs/standard``); with ``--read-only --resume`` it trains nothing and
writes the same page. Run in a copy of ``docs/`` (the working directory a copy of the repository's
root), so the committed files are never written by the test; every file of the copy (the run
directory, the plan cache, the marl-eval export) must come out unchanged, so re-rendering in a
checkout leaves ``git status`` clean.
"""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import pytest
from uavrl.experiments.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RUNS = DOCS / "leaderboard" / "runs" / "standard"
PAGES = ("leaderboard.md", "leaderboard/standard.md", "leaderboard.html", "leaderboard/scores.json")


def _tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_the_committed_page_re_renders_byte_identical_from_the_committed_runs(tmp_path, monkeypatch) -> None:
    command = json.loads((DOCS / "leaderboard" / "scores.json").read_text())["command"]
    args = shlex.split(command)
    assert args[:2] == ["uavrl", "leaderboard"] and "--docs" in args
    assert args[args.index("--out") + 1] == RUNS.relative_to(ROOT).as_posix()
    shutil.copytree(DOCS, tmp_path / "docs")
    monkeypatch.chdir(tmp_path)
    assert main([*args[1:], "--read-only", "--resume"]) == 0
    for page in PAGES:
        assert (tmp_path / "docs" / page).read_bytes() == (DOCS / page).read_bytes(), page
    assert _tree(tmp_path / "docs" / RUNS.relative_to(DOCS)) == _tree(RUNS)
    # nothing else under docs/ changed either (the plan cache, marl_eval.json): git status stays clean
    got, want = _tree(tmp_path / "docs"), _tree(DOCS)
    assert sorted(got) == sorted(want)
    assert [name for name in want if got[name] != want[name]] == []
