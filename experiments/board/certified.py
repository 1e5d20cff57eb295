"""The certified upper bound on each static task's coverage, per evaluation layout, cached.

:func:`certified_bound` (task, layout) is the coverage no placement of that layout can beat
(:func:`uavrl.tasks.certified.coverage_bound`: a branch and bound over the UAVs' served counts
with interference floors, over every node of every area at every level). It is computed once per
(first-state config, bound version, layout) and kept in ``<docs>/leaderboard/bounds.json``
beside the plan cache, read as untrusted input (only sound entries are used, the rest is
computed again) and written under the plan cache's lock, merged, atomically.

Where the planner's plan of the layout is cached, its served count is handed to the search (it
stops as soon as no open box beats it: the plan is then optimal, and the bound equals it).

Entries of an earlier version of the search (:data:`SOUND_VERSIONS`) are proven bounds too (another
search or budget, not a wrong one), so a layout's bound is its *tightest* sound entry over those
versions; ``uavrl headroom --bounds-only`` computes the current version where it is missing.
An entry may carry ``positions``, the placement the search found (when it served more than the
planner's plan), so the reference can be raised to it.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from uavrl.experiments import plan_cache
from uavrl.experiments.board.references import config_hash, is_dynamic, reference_key, single_layout_sim

from uavrl.core.errors import ConfigError, FileError
from uavrl.core.io import atomic_write_text
from uavrl.core.loaders import parse_json, read_bytes
from uavrl.tasks.certified import BOUND_VERSION
from uavrl.tasks.registry import TaskSpec

BOUNDS_CACHE = Path("leaderboard") / "bounds.json"
"""Where the cached bounds sit under a docs folder."""
_FIELDS = {
    "served",
    "targets",
    "coverage",
    "interference_free",
    "found",
    "known",
    "complete",
    "splits",
    "propagations",
    "seconds",
}


SOUND_VERSIONS = (1, BOUND_VERSION)
"""Versions of the search whose cached entries are proven bounds (version 0, before the
monotone-power check was fixed, is not); the tightest entry of a layout is used."""


def bound_key(task: TaskSpec, layout: int, version: int = BOUND_VERSION) -> str:
    """The cache key of one layout's bound: first-state config hash, bound version, layout."""
    return f"{config_hash(task, first_state=True)}/bound{int(version)}/{int(layout)}"


def tightest_entry(task: TaskSpec, layout: int, cache: dict[str, Any]) -> dict[str, Any] | None:
    """The layout's sound cached entry of least ``served`` over :data:`SOUND_VERSIONS` (each a
    proven bound, so the least is one); None when none is cached."""
    entries = [cache[k] for v in SOUND_VERSIONS if (k := bound_key(task, layout, v)) in cache]
    return min(entries, key=lambda e: e["served"], default=None)


def bounds_path(docs: Path) -> Path:
    """The bound cache under a docs folder."""
    return Path(docs) / BOUNDS_CACHE


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def entry_problem(entry: Any) -> str | None:
    """What is wrong with one cached bound, or None when it is sound."""
    if not isinstance(entry, dict) or set(entry) - {"positions"} != _FIELDS:
        return "not a mapping of the bound's fields"
    if "positions" in entry and not (
        isinstance(entry["positions"], list)
        and 0 < len(entry["positions"]) <= 1000
        and all(isinstance(p, list) and len(p) == 3 and all(_count(c) for c in p) for p in entry["positions"])
    ):
        return "positions (a list of [x, y, level] grid nodes)"
    if not all(_count(entry[k]) for k in ("served", "targets", "interference_free", "found", "known")):
        return "counts (non-negative integers)"
    if not all(_count(entry[k]) for k in ("splits", "propagations")) or not isinstance(
        entry["complete"], bool
    ):
        return "search statistics"
    if not (max(entry["found"], entry["known"]) <= entry["served"] <= entry["interference_free"]):
        return "served (between the placements found and the interference-free bound)"
    if entry["interference_free"] > entry["targets"]:
        return "interference_free (at most the targets)"
    cov = entry["coverage"]
    if not isinstance(cov, float) or abs(cov - entry["served"] / max(entry["targets"], 1)) > 1e-12:
        return "coverage (served / targets)"
    sec = entry["seconds"]
    if not isinstance(sec, (int, float)) or isinstance(sec, bool) or not math.isfinite(sec) or sec < 0:
        return "seconds (a duration >= 0)"
    return None


def read_bounds(path: Path, warn: bool = True) -> dict[str, Any]:
    """The sound entries of the bound cache at ``path`` ({} when absent or unreadable). A file
    that is there but cannot be used, or entries dropped as unsound, are said in one line on
    stderr (``warn``): what they held is computed again."""
    try:
        raw = read_bytes(path, "bound cache", plan_cache.MAX_CACHE_BYTES)
    except FileError as exc:
        if warn and os.path.lexists(path):
            print(
                f"bound cache: {' '.join(str(exc).split())}; its bounds are computed again", file=sys.stderr
            )
        return {}
    try:
        data = parse_json(raw, path, "bound cache", dict)
    except FileError as exc:
        if warn:
            print(
                f"bound cache: {' '.join(str(exc).split())}; its bounds are computed again", file=sys.stderr
            )
        return {}
    sound = {k: v for k, v in data.items() if isinstance(k, str) and entry_problem(v) is None}
    if warn and len(sound) < len(data):
        print(
            f"bound cache: {path}: {len(data) - len(sound)} unsound entries dropped (computed again)",
            file=sys.stderr,
        )
    return sound


def check_bounds_path(path: Path) -> Path:
    """``path`` may be written as the bound cache; a one-line ConfigError naming it otherwise
    (checked before a bound is computed, so no search is spent on a cache that cannot be kept)."""
    return plan_cache.check_cache_path(path, "bound cache")


def write_bounds(path: Path, entries: dict[str, Any]) -> dict[str, Any]:
    """Merge ``entries`` into the bound cache at ``path`` under its lock, atomically; returns it.

    Under the lock the file is read again, so the bounds another process saved meanwhile are kept."""
    path = check_bounds_path(path)
    with plan_cache.cache_lock(path):
        plan_cache.clear_stale_temporaries(path)
        plan_cache.set_aside_unreadable(path, "bound cache")  # never replaced by the new bounds alone
        merged = read_bounds(path, warn=False)
        merged.update({k: v for k, v in entries.items() if entry_problem(v) is None})
        try:
            atomic_write_text(path, json.dumps(merged, indent=1, sort_keys=True, allow_nan=False))
        except OSError as exc:
            raise ConfigError(
                "bound cache", str(path), f"a path that can be written ({exc.strerror})"
            ) from None
    return merged


def bound_entry(
    task: TaskSpec,
    layout: int,
    cache: dict[str, Any],
    plans: dict[str, Any] | None = None,
    refine: bool = False,
) -> dict:
    """One layout's tightest bound (:func:`tightest_entry`; cached in ``cache``, computed when
    none is, or with ``refine`` when the current version's is not); ``plans``: a plan cache whose
    planner placement, where present, is handed to the search as a known placement."""
    import numpy as np

    from uavrl.tasks.certified import coverage_bound

    key = bound_key(task, layout)
    held = tightest_entry(task, layout, cache)
    if held is not None and (key in cache or not refine):
        return held
    sim = single_layout_sim(task, layout)
    known = 0
    plan = (plans or {}).get(reference_key(task, layout))
    if plan is not None and plan_cache.fits(plan, sim.grid) and len(plan["positions"]) == sim.n_uavs:
        known = int(sim.evaluate_at(np.asarray(plan["positions"], dtype=np.int64)).sum())
    t0 = time.perf_counter()
    r = coverage_bound(sim, known=known)
    cache[key] = {
        "served": int(r.served),
        "targets": int(sim.n_targets),
        "coverage": float(r.coverage),
        "interference_free": int(r.interference_free),
        "found": int(r.found),
        "known": known,
        "complete": bool(r.complete),
        "splits": int(r.splits),
        "propagations": int(r.propagations),
        "seconds": time.perf_counter() - t0,
    }
    if r.found > known:  # a placement better than the planner's: kept, to raise the reference
        cache[key]["positions"] = [[int(c) for c in p] for p in r.positions]
    return tightest_entry(task, layout, cache) or cache[key]


def certified_bound(task: TaskSpec, layout: int, docs: Path = Path("docs"), compute: bool = True) -> float:
    """The certified upper bound on the coverage of ``task``'s ``layout`` (a fraction of its
    targets): from the cache under ``docs``, else computed (and saved) when ``compute``; NaN for a
    task the bound does not cover (a dynamic world, ``nearest`` association) or, with
    ``compute=False``, a layout not cached."""
    from uavrl.experiments.board.references import is_dynamic, load_references

    if is_dynamic(task):
        return math.nan
    path = bounds_path(docs)
    cache = read_bounds(path)
    held = tightest_entry(task, layout, cache)
    if held is None:
        if not compute:
            return math.nan
        check_bounds_path(path)
        key = bound_key(task, layout)
        try:
            held = bound_entry(task, layout, cache, load_references(docs))
        except ValueError:
            return math.nan
        write_bounds(path, {key: cache[key]})
    return float(held["coverage"])


SHADOWED = (
    "no certified bound with UAV-UE shadowing (channel.a2g_shadowing): the bound needs a "
    "tabulated power that falls with the distance"
)


def bound_table(
    tasks: list[TaskSpec], docs: Path, report: Any = print, layouts_of: Any = None
) -> list[dict[str, Any]]:
    """The certified bound of every evaluation layout of every static task in ``tasks`` (the
    current version computed where it is not cached under ``docs``; saved after each layout), its
    tightest entry beside the planner's coverage where its plan is cached; one row per task (means
    over its layouts), each handed to ``report`` as it is done. ``layouts_of(task)``: the layouts
    to bound instead of the task's evaluation layouts (the standard split's held-out ones)."""
    import numpy as np
    from uavrl.experiments.board.references import is_dynamic, load_references

    plans = load_references(docs)
    path = check_bounds_path(bounds_path(docs))
    cache = read_bounds(path)
    rows = []
    for task in tasks:
        if is_dynamic(task):
            continue
        if task.config().channel.a2g_shadowing != "off":
            report({"task": task.id, "skipped": SHADOWED})
            continue
        entries = {}
        for L in task.eval_layouts if layouts_of is None else layouts_of(task):
            entries[L] = bound_entry(task, L, cache, plans, refine=True)
            key = bound_key(task, L)
            if key in cache:
                write_bounds(path, {key: cache[key]})
        planned = [L for L in entries if reference_key(task, L) in plans]
        row = {
            "task": task.id,
            "layouts": len(entries),
            "bound": float(np.mean([e["coverage"] for e in entries.values()])),
            "interference_free": float(
                np.mean([e["interference_free"] / max(e["targets"], 1) for e in entries.values()])
            ),
            "complete": sum(e["complete"] for e in entries.values()),
            "optimal": sum(e["served"] == max(e["known"], e["found"]) for e in entries.values()),
            "planned_layouts": len(planned),
            "seconds": float(sum(e["seconds"] for e in entries.values())),
        }
        if planned:
            row["planner"] = float(np.mean([plans[reference_key(task, L)]["planner"] for L in planned]))
            row["bound_on_planned"] = float(np.mean([entries[L]["coverage"] for L in planned]))
        rows.append(row)
        report(row)
    return rows


def mean_certified_bound(
    task: TaskSpec, layouts: list[int] | None = None, docs: Path = Path("docs")
) -> float:
    """The mean of :func:`certified_bound` over ``layouts`` (default: the task's evaluation
    layouts), from the cache only; NaN when any of them is not cached (or the task has no bound)."""
    chosen = list(layouts if layouts is not None else task.eval_layouts)
    if is_dynamic(task):
        return math.nan
    cache = read_bounds(bounds_path(docs))  # read once, not once per layout
    held = [tightest_entry(task, L, cache) for L in chosen]
    values = [float(e["coverage"]) if e is not None else math.nan for e in held]
    if not values or any(math.isnan(v) for v in values):
        return math.nan
    return float(sum(values) / len(values))


def placements_above_references(tasks: list[TaskSpec], docs: Path = Path("docs")) -> list[dict[str, Any]]:
    """Every layout of ``tasks`` where the bound cache under ``docs`` holds a placement (an
    entry's ``positions``) serving more than the reference plan cached there (or where no plan is
    cached): the rows a task's reference must be raised to, since it must never be below a
    placement the project has found. Each: task, layout, targets, the placement's served count
    (``found``, re-scored by the simulator), the plan's (``planner``, None when absent), the
    positions."""
    import numpy as np
    from uavrl.experiments.board.references import load_references

    cache = read_bounds(bounds_path(docs))
    plans = load_references(docs)
    out = []
    for task in tasks:
        if is_dynamic(task):
            continue
        for L in task.eval_layouts:
            held = [cache[k] for v in SOUND_VERSIONS if (k := bound_key(task, L, v)) in cache]
            held = [e for e in held if "positions" in e]
            if not held:
                continue
            entry = max(held, key=lambda e: e["found"])
            sim = single_layout_sim(task, L)
            pos = np.asarray(entry["positions"], dtype=np.int64)
            if pos.shape != (sim.n_uavs, 3) or not plan_cache.fits({"positions": pos.tolist()}, sim.grid):
                continue
            found = int(sim.evaluate_at(pos).sum())
            plan = plans.get(reference_key(task, L))
            planner = None if plan is None else round(float(plan["planner"]) * sim.n_targets)
            if planner is None or found > planner:
                out.append(
                    {
                        "task": task.id,
                        "layout": int(L),
                        "targets": int(sim.n_targets),
                        "found": found,
                        "planner": planner,
                        "positions": pos.tolist(),
                    }
                )
    return out


def raise_references(
    tasks: list[TaskSpec], docs: Path = Path("docs"), report: Any = None
) -> list[dict[str, Any]]:
    """Raise every cached plan of the static ``tasks`` under ``docs`` to the best placement stored
    for its layout in the bound cache (:func:`uavrl.experiments.board.incumbents.raised_entry`:
    re-scored by the simulator, kept only where it covers more), merge the raised entries into the
    plan cache under its lock, and update the floors
    (:func:`uavrl.experiments.board.incumbents.update_floors`) of every static plan of these tasks.
    Returns one row per raised layout (task, layout, targets, UEs served before and after), each
    also handed to ``report``."""
    from uavrl.experiments.board import incumbents
    from uavrl.experiments.board.references import (
        PLANNER_VERSION,
        docs_cache_path,
        load_references,
        plan_key,
        write_references,
    )

    cache = load_references(docs)
    stored = incumbents.read_placements(docs)
    raised: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    floors: dict[str, float] = {}
    for task in tasks:
        if is_dynamic(task):
            continue
        digest = config_hash(task, first_state=True)
        for (d, layout), placements in sorted(stored.items()):
            key = plan_key(digest, layout)
            if d != digest or key not in cache or key in raised:
                continue
            sim = single_layout_sim(task, layout)
            new = incumbents.raised_entry(cache[key], sim, placements, task.metric)
            if new is None:
                continue
            raised[key] = new
            row = {
                "task": task.id,
                "layout": int(layout),
                "targets": int(sim.n_targets),
                "before": round(float(cache[key]["planner"]) * sim.n_targets),
                "after": round(float(new["planner"]) * sim.n_targets),
            }
            rows.append(row)
            if report is not None:
                report(row)
        prefix = f"{digest}/planner{PLANNER_VERSION}/"
        floors.update({k: float(v["planner"]) for k, v in cache.items() if k.startswith(prefix)})
    if raised:
        write_references(docs_cache_path(docs), raised)
        floors.update({k: float(v["planner"]) for k, v in raised.items()})
    if floors:
        incumbents.update_floors(docs, floors)
    return rows
