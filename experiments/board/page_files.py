"""The leaderboard's page files written as one set: staged, then swapped in, with a page manifest.

The report is several files (``leaderboard.md``, a page per track, ``leaderboard.html``,
``marl_eval.json``, ``scores.json``). Written one after another, a kill between two left them from
different invocations, each file valid and nothing saying they disagree. Here every file is first
written into a staging folder beside them (``.leaderboard-staging-PID/``), then the page manifest
(:data:`PAGE_MANIFEST`: the runs digest the set was rendered from and the SHA-256 of every file),
which marks the staged set complete; only then are the files renamed into place one by one, the
manifest last. A kill before the manifest is staged leaves the old set untouched (the staging
folder is removed by the next write, unless the process named in its name still runs: two
invocations writing one page folder never remove each other's set); a kill during the renames
leaves a complete staged set, which :func:`finish_staged` (called before every write) renames into
place, so the set is never
mixed after the next invocation starts, and :func:`check_page` names any file that is not the one
the manifest lists. A writer holds :func:`page_lock` for the whole write, so two invocations writing
one page folder take turns, and the temporary files a killed writer left beside the page are
removed only while no live writer holds it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from uavrl.core.io import atomic_write_text, fsync_dir, strict_json

PAGE_MANIFEST = "leaderboard/page.json"
"""The page manifest, relative to the page folder: ``{"runs_digest": ..., "files": {path: sha256}}``."""
STAGING_PREFIX = ".leaderboard-staging-"


@contextlib.contextmanager
def page_lock(page_dir: Path, wait: bool = True) -> Iterator[bool]:
    """An exclusive ``fcntl`` lock on the page folder's ``leaderboard/`` directory itself (no lock
    file is left beside the page) while the block runs: yields True once held; with
    ``wait=False`` yields False at once where a live writer holds it. The kernel releases it when
    its holder dies, a SIGKILL included, so a killed writer never leaves the page locked."""
    folder = Path(page_dir) / Path(PAGE_MANIFEST).parent
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        yield True
    finally:
        os.close(fd)  # releases the lock


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def write_page(page_dir: Path, files: Mapping[str, str], runs_digest: str, fault: Any = None) -> Path:
    """Write ``files`` (path relative to ``page_dir`` -> text) as one set with the page manifest;
    ``fault``: called with each file's path after it is renamed into place (the kill tests' hook).
    Returns the manifest's path. Holds :func:`page_lock` throughout (a second writer waits)."""
    page_dir = Path(page_dir)
    with page_lock(page_dir):
        finish_staged(page_dir)
        staging = page_dir / f"{STAGING_PREFIX}{os.getpid()}"
        if staging.exists():
            shutil.rmtree(staging)
        staging.mkdir(parents=True)
        manifest = {"runs_digest": runs_digest, "files": {}}
        for rel, text in files.items():
            (staging / rel).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(staging / rel, text)
            manifest["files"][rel] = _sha(text.encode())
        (staging / PAGE_MANIFEST).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(staging / PAGE_MANIFEST, strict_json(manifest, indent=1, sort_keys=True) + "\n")
        fsync_dir(staging)
        _swap(staging, page_dir, list(files), fault)
    return page_dir / PAGE_MANIFEST


def _swap(staging: Path, page_dir: Path, order: list[str], fault: Any = None) -> None:
    """Rename the staged files into ``page_dir`` (those still staged), the manifest last."""
    for rel in [*order, PAGE_MANIFEST]:
        src = staging / rel
        if not src.is_file():  # renamed already by the write a kill stopped
            continue
        (page_dir / rel).parent.mkdir(parents=True, exist_ok=True)
        os.replace(src, page_dir / rel)
        fsync_dir((page_dir / rel).parent)
        if fault is not None and rel != PAGE_MANIFEST:
            fault(page_dir / rel)
    shutil.rmtree(staging, ignore_errors=True)


def finish_staged(page_dir: Path) -> int:
    """Complete the writes a kill stopped under ``page_dir``: a staged set whose manifest is staged
    is renamed into place; one without (killed while staging: nothing was renamed) is removed.
    Returns the number of sets completed."""
    done = 0
    for staging in sorted(Path(page_dir).glob(f"{STAGING_PREFIX}*")):
        if _writing(staging):  # another invocation is writing it now: neither removed nor renamed
            continue
        manifest = staging / PAGE_MANIFEST
        if not manifest.is_file():
            shutil.rmtree(staging, ignore_errors=True)
            continue
        try:
            listed = [str(rel) for rel in json.loads(manifest.read_text())["files"]]
        except (OSError, ValueError, KeyError, TypeError):
            listed = None
        if listed is None or not all(_inside(rel) for rel in listed):  # damaged: never renamed
            shutil.rmtree(staging, ignore_errors=True)
            continue
        _swap(staging, Path(page_dir), listed)
        done += 1
    return done


def _writing(staging: Path) -> bool:
    """Whether the staging folder belongs to another process still running (its PID is in its name)."""
    pid = staging.name[len(STAGING_PREFIX) :]
    if not pid.isdigit() or int(pid) == os.getpid():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except OSError:  # alive, another user's
        return True
    return True


def _inside(rel: str) -> bool:
    """A manifest's file path that stays below the page folder (relative, no ``..``)."""
    parts = Path(rel).parts
    return bool(parts) and not Path(rel).is_absolute() and ".." not in parts


def check_page(page_dir: Path) -> list[str]:
    """Every way the page files under ``page_dir`` disagree with their manifest (one line each: a
    file missing or not the one the manifest lists); [] when the set is the one it names."""
    page_dir = Path(page_dir)
    path = page_dir / PAGE_MANIFEST
    try:
        manifest = json.loads(path.read_text())
        listed = dict(manifest["files"])
    except (OSError, ValueError, KeyError, TypeError):
        return [f"{PAGE_MANIFEST}: missing or unreadable"]
    problems = []
    for rel, sha in sorted(listed.items()):
        if not _inside(str(rel)):
            problems.append(f"{rel}: not a path below the page folder")
            continue
        target = page_dir / rel
        if not target.is_file():
            problems.append(f"{rel}: missing")
        elif _sha(target.read_bytes()) != sha:
            problems.append(f"{rel}: not the file rendered from runs digest {manifest.get('runs_digest')}")
    return problems
