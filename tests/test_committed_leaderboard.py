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


def test_the_committed_page_files_are_one_set_made_from_the_committed_runs() -> None:
    """Every page file is the one its page manifest lists (written as one set: a kill between two
    files cannot leave them from different runs unnoticed), and the manifest's runs digest is the
    one the page states and the committed runs give."""
    from uavrl.experiments.board.manifest import runs_digest
    from uavrl.experiments.board.page_files import PAGE_MANIFEST, check_page

    assert check_page(DOCS) == []
    manifest = json.loads((DOCS / PAGE_MANIFEST).read_text())
    assert set(PAGES) <= set(manifest["files"])
    provenance = json.loads((DOCS / "leaderboard" / "scores.json").read_text())["provenance"]
    assert manifest["runs_digest"] == provenance["runs_digest"]
    command = json.loads((DOCS / "leaderboard" / "scores.json").read_text())["command"].split()
    tasks = command[command.index("--tasks") + 1].split(",")  # the run folder keeps older tasks too
    results = [
        json.loads(p.read_text()) for t in tasks for p in sorted((RUNS / "runs" / t).rglob("manifest.json"))
    ]
    digest = runs_digest(m["result_sha256"] for m in results)
    assert digest == manifest["runs_digest"] and f"`{digest}`" in (DOCS / "leaderboard.md").read_text()
