"""The leaderboard's page files are one set: a kill between two files leaves a set the page
manifest shows to be mixed, and the next write completes it (uavrl.experiments.board.page_files)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

from uavrl.experiments.board.page_files import (
    PAGE_MANIFEST,
    STAGING_PREFIX,
    check_page,
    finish_staged,
    write_page,
)
from uavrl.experiments.board.runs import FAULT_ENV

NAMES = ("leaderboard.md", "leaderboard/standard.md", "leaderboard.html", "leaderboard/scores.json")


def _files(tag: str) -> dict[str, str]:
    return {name: f"{name} rendered from runs {tag}\n" for name in NAMES}


def _texts(page_dir) -> dict[str, str]:
    return {name: (page_dir / name).read_text() for name in NAMES}


def test_a_written_set_matches_its_manifest_and_a_changed_file_is_named(tmp_path) -> None:
    write_page(tmp_path, _files("a"), "digest-a")
    assert check_page(tmp_path) == [] and _texts(tmp_path) == _files("a")
    manifest = json.loads((tmp_path / PAGE_MANIFEST).read_text())
    assert manifest["runs_digest"] == "digest-a" and sorted(manifest["files"]) == sorted(NAMES)
    (tmp_path / "leaderboard.html").write_text("edited by hand\n")
    assert check_page(tmp_path) == ["leaderboard.html: not the file rendered from runs digest digest-a"]
    (tmp_path / "leaderboard.html").unlink()
    assert check_page(tmp_path) == ["leaderboard.html: missing"]
    assert not list(tmp_path.glob(f"{STAGING_PREFIX}*"))


def test_a_kill_between_two_files_is_detected_and_the_next_write_completes_the_set(tmp_path) -> None:
    write_page(tmp_path, _files("a"), "digest-a")
    script = (
        "import sys; from pathlib import Path\n"
        "from uavrl.experiments.board.page_files import write_page\n"
        "from uavrl.experiments.board.runs import page_fault\n"
        "files = {n: f'{n} rendered from runs b\\n' for n in sys.argv[2:]}\n"
        "write_page(Path(sys.argv[1]), files, 'digest-b', fault=page_fault)\n"
    )
    env = {**os.environ, FAULT_ENV: "board-kill-page:leaderboard/standard.md"}
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path), *NAMES], env=env, timeout=120)
    assert proc.returncode == -signal.SIGKILL
    # killed after the second file: two files of b, two of a, the manifest still a's
    assert _texts(tmp_path) == {**_files("a"), **{n: _files("b")[n] for n in NAMES[:2]}}
    assert check_page(tmp_path) == [
        "leaderboard.md: not the file rendered from runs digest digest-a",
        "leaderboard/standard.md: not the file rendered from runs digest digest-a",
    ]
    assert finish_staged(tmp_path) == 1  # what the next write does first
    assert check_page(tmp_path) == [] and _texts(tmp_path) == _files("b")
    assert json.loads((tmp_path / PAGE_MANIFEST).read_text())["runs_digest"] == "digest-b"
    assert not list(tmp_path.glob(f"{STAGING_PREFIX}*"))


def test_a_kill_while_staging_leaves_the_old_set_whole(tmp_path) -> None:
    write_page(tmp_path, _files("a"), "digest-a")
    staged = tmp_path / f"{STAGING_PREFIX}99999"  # a write killed before its manifest was staged
    staged.mkdir()
    (staged / "leaderboard.md").write_text("half of another set\n")
    assert finish_staged(tmp_path) == 0 and not staged.exists()
    assert check_page(tmp_path) == [] and _texts(tmp_path) == _files("a")


def test_a_live_writers_temporaries_are_kept_and_a_dead_writers_removed(tmp_path) -> None:
    """The report's stale temporaries (``.NAME.*.tmp``) are removed only while no live writer holds
    the page: during a write (checked from inside it, after its first file is renamed) a temporary
    beside the page is left alone; once the writer has ended it is removed."""
    from uavrl.experiments.leaderboard import clear_stale_writes

    page = tmp_path / "report"
    (page / "leaderboard").mkdir(parents=True)
    temporary = page / ".leaderboard.md.k2j4x9.tmp"
    temporary.write_text("half of a page")
    during = []

    def peek(written) -> None:
        during.append((clear_stale_writes(page), temporary.exists()))

    write_page(page, _files("a"), "digest-a", fault=peek)
    assert during and all(seen == (0, True) for seen in during)
    assert clear_stale_writes(page) == 1 and not temporary.exists()
    assert check_page(page) == []
