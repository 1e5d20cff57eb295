"""The plan cache file (``references.json``): read as untrusted input, written by one writer at a time.

A plan cache maps a key (:func:`uavrl.experiments.board.references.plan_key` for a static plan,
``.../planner<v>-replan<w>/<layout>/seed<s>/eval<n>`` for a dynamic task's rollouts,
``.../planner<v>-<policy><w>/<layout>/seed<s>/eval<n>`` for one non-learning policy played on a
dynamic task) to an entry. It is never required: whatever is missing or damaged is computed again. So:

- :func:`read_cache` reads the file through the one reader (:func:`uavrl.core.loaders.read_bytes`: a
  regular file within :data:`MAX_CACHE_BYTES`, so a FIFO or a link to ``/dev/zero`` is refused,
  never waited on or read whole) and keeps only the entries :func:`entry_problem` finds sound:
  every coverage (or service time) in [0, 1], the planner at most the interference-free bound,
  grid positions non-negative integers, one per UAV, every count a non-negative integer, every
  duration a finite number of seconds >= 0, no key missing and none unknown. A damaged entry is
  left out, so it is recomputed and never used;
- :func:`save_cache` takes an exclusive ``fcntl`` lock on ``<file>.lock`` beside the cache, reads
  the file again under it, merges the new entries into it (sound entries only: a damaged entry is
  never written back) and writes it atomically, so two processes sharing one cache (two
  leaderboards, ``uavrl train`` beside ``uavrl evaluate --task``) keep each other's plans;
- :func:`fits` checks an entry's positions against the grid of the simulator it is used on
  (inside its ``nx x ny`` nodes and its levels).

Errors are one line naming the file (a :class:`~uavrl.core.errors.FileError` or
:class:`~uavrl.core.errors.ConfigError`).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import re
import stat
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from uavrl.core.errors import ConfigError, FileError
from uavrl.core.io import atomic_write_text, check_output_file
from uavrl.core.loaders import parse_json, read_bytes

MAX_CACHE_BYTES = 64 * 1024 * 1024
"""The largest plan cache file read (bytes; the committed one is about 0.1 MB)."""
COMMITTED_DOCS = Path(__file__).resolve().parents[1] / "docs"
"""The repository's docs folder, found from this file (not from the current folder): its
``leaderboard/references.json`` is the committed plan cache the studies read."""


def committed_docs() -> Path:
    """:data:`COMMITTED_DOCS`, saying in one line on stderr where it looked when it holds no plan
    cache (every reference is then planned anew, seconds to minutes a layout)."""
    path = COMMITTED_DOCS / "leaderboard" / "references.json"
    if not path.is_file():
        print(f"no plan cache at {path}: the references are planned now", file=sys.stderr)
    return COMMITTED_DOCS


MAX_UAVS = 10_000
MAX_NODE = 1_000_000
"""The largest grid index a cached position may hold (a grid of a million nodes a side)."""

_STATIC_KEY = re.compile(r"^[0-9a-f]{16}/planner\d+/\d+$")
_DYNAMIC_KEY = re.compile(r"^[0-9a-f]{16}/planner\d+-replan\d+/\d+/seed\d+/eval(\d+)$")
_PLAYED_KEY = re.compile(r"^[0-9a-f]{16}/planner\d+-[a-z_]{1,40}\d+/\d+/seed\d+/eval(\d+)$")
_PLAYED_REQUIRED = {"episodes", "value", "seconds"}
_PLAYED_OPTIONAL = {"detail"}
_STATIC_REQUIRED = {"planner", "circle", "bound", "positions", "n_uavs", "levels_used", "seconds"}
_STATIC_OPTIONAL = {"planner_service"}
_DYNAMIC_REQUIRED = {
    "episodes",
    "planner",
    "planner_static",
    "hover",
    "replans",
    "plan_seconds",
    "seconds",
    "total_seconds",
}
_ROLLOUTS = ("planner", "planner_static", "hover")


def _unit(value: Any) -> bool:
    return _real(value) and 0.0 <= value <= 1.0


def _real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _count(value: Any, high: int | None = None) -> bool:
    if not isinstance(value, int) or isinstance(value, bool):
        return False
    return value >= 0 and (high is None or value <= high)


def _seconds(value: Any) -> bool:
    return _real(value) and value >= 0.0


def entry_problem(key: Any, entry: Any) -> str | None:
    """What is wrong with one cache entry (``"planner = 7.5"``), or None when it is sound."""
    if not isinstance(key, str):
        return "a key that is not text"
    if not isinstance(entry, dict):
        return f"{key}: not a mapping"
    dynamic = _DYNAMIC_KEY.match(key)
    if dynamic:
        return _dynamic_problem(entry, int(dynamic.group(1)))
    if _STATIC_KEY.match(key):
        return _static_problem(entry)
    played = _PLAYED_KEY.match(key)
    if played:
        return _played_problem(entry, int(played.group(1)))
    return "an unknown key"


def _keys_problem(entry: dict, required: set[str], optional: set[str]) -> str | None:
    missing = sorted(required - set(entry))
    if missing:
        return f"missing {', '.join(missing)}"
    unknown = sorted(set(entry) - required - optional)
    return f"unknown fields {', '.join(map(str, unknown))}" if unknown else None


def _static_problem(entry: dict) -> str | None:
    problem = _keys_problem(entry, _STATIC_REQUIRED, _STATIC_OPTIONAL)
    if problem:
        return problem
    for name in ("planner", "circle", "bound", *(k for k in _STATIC_OPTIONAL if k in entry)):
        if not _unit(entry[name]):
            return f"{name} = {entry[name]!r:.40} (a coverage in [0, 1])"
    if entry["planner"] > entry["bound"] + 1e-9:
        return "planner above the interference-free bound"
    if not _seconds(entry["seconds"]):
        return "seconds (a duration >= 0)"
    n = entry["n_uavs"]
    if not _count(n, MAX_UAVS) or n == 0:
        return f"n_uavs = {n!r:.40} (1 to {MAX_UAVS})"
    positions = entry["positions"]
    if not isinstance(positions, list) or len(positions) != n:
        return f"positions (a list of {n} grid nodes)"
    for p in positions:
        if not (isinstance(p, list) and len(p) == 3 and all(_count(v, MAX_NODE) for v in p)):
            return "positions (grid nodes [ix, iy, level] of non-negative integers)"
    levels = entry["levels_used"]
    if not isinstance(levels, list) or levels != sorted({p[2] for p in positions}):
        return "levels_used (the sorted levels of the positions)"
    return None


def _dynamic_problem(entry: dict, n_episodes: int) -> str | None:
    problem = _keys_problem(entry, _DYNAMIC_REQUIRED, set())
    if problem:
        return problem
    episodes = entry["episodes"]
    if not isinstance(episodes, dict) or set(episodes) != set(_ROLLOUTS):
        return f"episodes (a mapping of {', '.join(_ROLLOUTS)})"
    for name in _ROLLOUTS:
        values = episodes[name]
        if not isinstance(values, list) or len(values) != n_episodes or not all(_unit(v) for v in values):
            return f"episodes.{name} ({n_episodes} values in [0, 1])"
        if not _unit(entry[name]) or abs(entry[name] - sum(values) / n_episodes) > 1e-9:
            return f"{name} (the mean of its episodes, in [0, 1])"
    if not (isinstance(entry["replans"], list) and len(entry["replans"]) == n_episodes):
        return f"replans ({n_episodes} counts)"
    if not all(_count(v) for v in entry["replans"]):
        return "replans (non-negative integers)"
    for name in ("plan_seconds", "seconds"):
        values = entry[name]
        if not isinstance(values, list) or len(values) != n_episodes:
            return f"{name} ({n_episodes} lists of durations)"
        flat = [v for item in values for v in (item if isinstance(item, list) else [item])]
        if not all(_seconds(v) for v in flat):
            return f"{name} (durations >= 0)"
    if not _seconds(entry["total_seconds"]):
        return "total_seconds (a duration >= 0)"
    return None


def _played_problem(entry: dict, n_episodes: int) -> str | None:
    """A played policy's entry: its episodes' values in [0, 1], their mean, the wall-clock (s), and
    an optional ``detail`` mapping of names to finite numbers (e.g. the hindsight lead)."""
    problem = _keys_problem(entry, _PLAYED_REQUIRED, _PLAYED_OPTIONAL)
    if problem:
        return problem
    values = entry["episodes"]
    if not isinstance(values, list) or len(values) != n_episodes or not all(_unit(v) for v in values):
        return f"episodes ({n_episodes} values in [0, 1])"
    if not _unit(entry["value"]) or abs(entry["value"] - sum(values) / n_episodes) > 1e-9:
        return "value (the mean of its episodes, in [0, 1])"
    if not _seconds(entry["seconds"]):
        return "seconds (a duration >= 0)"
    detail = entry.get("detail", {})
    if not isinstance(detail, dict) or not all(
        isinstance(k, str) and len(k) <= 40 and _real(v) for k, v in detail.items()
    ):
        return "detail (names to finite numbers)"
    return None


def parse_cache(raw: bytes, path: str | Path) -> dict[str, Any]:
    """The sound entries of a plan cache file's bytes ({} for bytes that are not a JSON mapping)."""
    try:
        data = parse_json(raw, path, "plan cache", dict)
    except FileError:
        return {}
    return {k: v for k, v in data.items() if entry_problem(k, v) is None}


def read_cache(path: str | Path) -> dict[str, Any]:
    """The sound entries of the plan cache at ``path``: {} when it is absent, not a regular file,
    too large or not JSON (a cache is never required; what is missing is computed again)."""
    try:
        raw = read_bytes(path, "plan cache", MAX_CACHE_BYTES)
    except FileError:
        return {}
    return parse_cache(raw, path)


def check_cache_path(path: str | Path, what: str = "plan cache") -> Path:
    """``path`` may be written as a cache (a regular file or a new name, in a directory that
    is, or can be made, writable); a ConfigError naming it (as ``what``) otherwise. Creates nothing."""
    path = Path(path)
    check_output_file(what, path)
    if path.is_symlink():  # the rename would replace the link: a cache is never written through one
        raise ConfigError(what, str(path), "a regular file or a new name (it is a symbolic link)")
    return path


@contextlib.contextmanager
def cache_lock(path: str | Path) -> Iterator[None]:
    """An exclusive ``fcntl`` lock on ``<path>.lock`` (blocking: a writer holds it for the time of
    one read and one write). The kernel releases it when the holder dies, a SIGKILL included."""
    path = Path(path)
    lock = path.with_name(path.name + ".lock")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        allowed = f"a file in a writable directory ({exc.strerror})"
        raise ConfigError("plan cache", str(path), allowed) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ConfigError("plan cache lock", str(lock), "a regular file or a new name")
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def clear_stale_temporaries(path: str | Path) -> None:
    """Remove the temporary files a writer of ``path`` killed mid-write left (``.<name>.*.tmp``
    beside it); called under :func:`cache_lock`, when no live writer has one open."""
    path = Path(path)
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        if tmp.is_file() and not tmp.is_symlink():
            with contextlib.suppress(OSError):
                tmp.unlink()


def set_aside_unreadable(path: str | Path, what: str = "plan cache") -> Path | None:
    """Rename a file at ``path`` that is not a JSON mapping (a merge's conflict markers, an edit
    cut short, a file over :data:`MAX_CACHE_BYTES`; not an empty one) to ``<name>.damaged``
    (``.damaged.N`` if taken) beside it, said in one line on stderr; the new name, or None when
    the file reads. Called under :func:`cache_lock` before a merged write, which would otherwise
    replace the file by the new entries alone: every entry it held would be lost."""
    import sys

    path = Path(path)
    if not os.path.lexists(path) or (path.is_file() and path.stat().st_size == 0):
        return None  # nothing to lose
    try:
        parse_json(read_bytes(path, what, MAX_CACHE_BYTES), path, what, dict)
        return None
    except FileError as exc:
        problem = exc.problem
    aside = path.with_name(path.name + ".damaged")
    n = 0
    while os.path.lexists(aside):
        n += 1
        aside = path.with_name(f"{path.name}.damaged.{n}")
    os.replace(path, aside)
    print(f"{what}: {path} was unreadable ({problem}); kept as {aside}, a new one written", file=sys.stderr)
    return aside


def save_cache(path: str | Path, entries: Mapping[str, Any]) -> dict[str, Any]:
    """Merge ``entries`` into the plan cache at ``path`` under its lock and write it atomically.

    Under the lock the file is read again, so entries another process saved meanwhile are kept (a
    file unreadable as a whole is kept aside, :func:`set_aside_unreadable`); only sound entries
    are written (a damaged one, from the file or from ``entries``, is dropped). Returns the cache
    as written. Raises ConfigError (one line, naming the path) when the path cannot hold the file
    (a directory, a device, a folder that is a file, read-only).
    """
    path = check_cache_path(path)
    with cache_lock(path):
        clear_stale_temporaries(path)
        set_aside_unreadable(path)
        merged = read_cache(path)
        merged.update({k: v for k, v in entries.items() if entry_problem(k, v) is None})
        try:
            atomic_write_text(path, json.dumps(merged, indent=1, sort_keys=True, allow_nan=False))
        except OSError as exc:
            allowed = f"a path that can be written ({exc.strerror})"
            raise ConfigError("plan cache", str(path), allowed) from None
    return merged


def fits(entry: Mapping[str, Any], grid: Any) -> bool:
    """Whether a static entry's positions are nodes of ``grid`` (a FlightGrid: ``nx`` x ``ny``
    nodes, ``n_levels`` levels); a plan of another grid is recomputed, never flown."""
    positions = entry.get("positions")
    if not isinstance(positions, list):
        return False
    return all(
        isinstance(p, list)
        and len(p) == 3
        and 0 <= p[0] < grid.nx
        and 0 <= p[1] < grid.ny
        and 0 <= p[2] < grid.n_levels
        for p in positions
    )
