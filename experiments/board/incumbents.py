"""References that hold: a static task's score 1 is the best placement the project has found.

A static task's reference on a layout (the plan cache's ``planner`` coverage and ``positions``,
:mod:`uavrl.experiments.board.references`) is the best of

- the reference planner's plan (:func:`uavrl.tasks.planner.plan`), and
- every placement a search stored for that layout: the certified bound's branch and bound keeps
  the best placement it evaluated when it serves more than the planner's (an entry's
  ``positions`` in ``<docs>/leaderboard/bounds.json``, any version of the search: a placement is a
  placement, whichever search found it).

Every candidate is re-scored with the simulator (:func:`uavrl.experiments.board.references.static_score`
on the layout's own simulator); no stored number is copied. :func:`raised_entry` raises one plan
entry; :func:`uavrl.experiments.board.certified.raise_references` raises every cached plan of the
given tasks and merges them into the plan cache under its lock; ``uavrl headroom
--raise-references`` runs it, and so does ``uavrl headroom --bounds-only`` after its search. A plan
computed later
(:func:`uavrl.experiments.board.references.reference`) is raised the same way when it is made.

The floors (``<docs>/leaderboard/reference_floors.json``): per static plan key, the coverage its
reference has reached (:func:`update_floors`, never lowered by it); and per (dynamic task, layout,
seed), the held reference it has reached (the best shipped non-learning policy's value, the
look-ahead reference included where it was played), so a lost or lowered cache entry of a
dynamic layout is caught too. A test checks that every
floor's entry is still in the plan cache and at least its floor, so a plan recomputed below the
best known placement, or an entry lost when the cache is overwritten, is caught.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.experiments import plan_cache

from uavrl.core.errors import ConfigError, FileError
from uavrl.core.io import atomic_write_text
from uavrl.core.loaders import parse_json, read_bytes

BOUNDS_FILE = Path("leaderboard") / "bounds.json"
"""The certified-bound cache under a docs folder (where the searches' placements are stored)."""
FLOORS_FILE = Path("leaderboard") / "reference_floors.json"
"""The references' floors under a docs folder."""
_BOUND_KEY = re.compile(r"^([0-9a-f]{16})/bound\d+/(\d+)$")
STATIC_FLOOR_KEY = re.compile(r"^[0-9a-f]{16}/planner\d+/\d+$")
"""A static plan's floor key (the plan cache's key); the floors file also holds the dynamic tasks'
held references (:func:`uavrl.experiments.board.held_reference.held_floor_key`), checked by
:func:`uavrl.experiments.board.held_reference.held_floor_violations`."""


def read_placements(docs: Path) -> dict[tuple[str, int], list[list[list[int]]]]:
    """Every placement stored in the bound cache under ``docs``: (first-state config hash, layout)
    -> the placements (lists of [ix, iy, level] nodes). {} when the file is absent or unreadable;
    an entry whose ``positions`` is not a list of 3-integer nodes is skipped (every placement
    used is re-scored by the simulator, so nothing else in the entry is trusted)."""
    try:
        raw = read_bytes(Path(docs) / BOUNDS_FILE, "bound cache", plan_cache.MAX_CACHE_BYTES)
        data = parse_json(raw, Path(docs) / BOUNDS_FILE, "bound cache", dict)
    except FileError:
        return {}
    out: dict[tuple[str, int], list[list[list[int]]]] = {}
    for key, entry in data.items():
        m = _BOUND_KEY.match(key) if isinstance(key, str) else None
        pos = entry.get("positions") if m and isinstance(entry, dict) else None
        if not (isinstance(pos, list) and pos and all(_node(p) for p in pos)):
            continue
        out.setdefault((m.group(1), int(m.group(2))), []).append(pos)
    return out


def _node(p: Any) -> bool:
    return (
        isinstance(p, list)
        and len(p) == 3
        and all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= plan_cache.MAX_NODE for v in p)
    )


def usable(positions: Sequence[Sequence[int]], sim: Any) -> bool:
    """Whether ``positions`` is a placement of ``sim``'s UAVs: one node per UAV, inside its grid."""
    return len(positions) == sim.n_uavs and plan_cache.fits(
        {"positions": [list(p) for p in positions]}, sim.grid
    )


def rescored(sim: Any, positions: Sequence[Sequence[int]], metric: str = "coverage_final") -> float:
    """The metric of ``positions`` held on ``sim``'s layout, evaluated by the simulator
    (``coverage_*``: served / targets; ``service_time``: the mean over the UAVs of
    min(M_n / M_total_n, 1)), as :func:`uavrl.experiments.board.references.static_score`."""
    served = sim.set_positions(np.asarray(positions, dtype=np.int64)).served
    if metric == "service_time":
        return float(np.mean(np.minimum(served / sim.m_total, 1.0)))
    return sim.coverage(served)


def raised_entry(
    entry: dict[str, Any],
    sim: Any,
    placements: Sequence[Sequence[Sequence[int]]],
    metric: str = "coverage_final",
) -> dict[str, Any] | None:
    """``entry`` (a static plan entry of ``sim``'s layout) raised to the best of ``placements``
    that covers more than its own ``positions`` (both re-scored on ``sim``); None when none
    does. The raised entry keeps the plan's circle centres, interference-free bound and
    wall-clock; its ``planner``, ``positions`` and ``levels_used`` are the placement's
    (``planner_service`` re-scored where the entry has one or the task's metric is
    ``service_time``)."""
    if not usable(entry["positions"], sim):
        return None
    best, best_cov = None, rescored(sim, entry["positions"])
    for pos in placements:
        if usable(pos, sim):
            cov = rescored(sim, pos)
            if cov > best_cov + 1e-12:
                best, best_cov = pos, cov
    if best is None:
        return None
    raised = dict(entry)
    raised["planner"] = best_cov
    raised["positions"] = [[int(v) for v in p] for p in best]
    raised["levels_used"] = sorted({int(p[2]) for p in best})
    if "planner_service" in entry or metric == "service_time":
        raised["planner_service"] = rescored(sim, best, "service_time")
    return raised


def floors_path(docs: Path) -> Path:
    """The floors file under a docs folder."""
    return Path(docs) / FLOORS_FILE


def read_floors(docs: Path) -> dict[str, float]:
    """The floors under ``docs``: static plan key -> coverage ({} when absent or unreadable; a
    value that is not a coverage in [0, 1] is skipped)."""
    try:
        raw = read_bytes(floors_path(docs), "reference floors", plan_cache.MAX_CACHE_BYTES)
        data = parse_json(raw, floors_path(docs), "reference floors", dict)
    except FileError:
        return {}
    return {
        k: float(v)
        for k, v in data.items()
        if isinstance(k, str)
        and isinstance(v, (int, float))
        and not isinstance(v, bool)
        and math.isfinite(v)
        and 0.0 <= v <= 1.0
    }


def update_floors(docs: Path, values: dict[str, float]) -> dict[str, float]:
    """Merge ``values`` (static plan key -> the coverage its reference has now) into the floors
    under ``docs``, keeping the larger of the old floor and the new value: a floor is never lowered
    here. Written under the plan cache's lock, atomically; returns the floors."""
    path = floors_path(docs)
    plan_cache.check_cache_path(path, "reference floors")
    with plan_cache.cache_lock(Path(docs) / "leaderboard" / "references.json"):
        plan_cache.set_aside_unreadable(path, "reference floors")  # a floor is never lost to a bad file
        floors = read_floors(docs)
        for k, v in values.items():
            floors[k] = max(floors.get(k, 0.0), float(v))
        try:
            atomic_write_text(path, json.dumps(dict(sorted(floors.items())), indent=1) + "\n")
        except OSError as exc:
            raise ConfigError(
                "reference floors", str(path), f"a path that can be written ({exc.strerror})"
            ) from None
    return floors


def floor_violations(docs: Path) -> list[str]:
    """The floors under ``docs`` their plan cache no longer meets: one line per static plan key
    whose entry is missing, or whose reference coverage is below its floor (empty when all hold)."""
    floors = read_floors(docs)
    cache = plan_cache.read_cache(Path(docs) / "leaderboard" / "references.json")
    out = []
    for key, floor in sorted(floors.items()):
        if not STATIC_FLOOR_KEY.match(key):  # a dynamic task's held reference: its own check
            continue
        if key not in cache:
            out.append(f"{key}: missing from the plan cache (its floor is {floor:.4f})")
        elif float(cache[key]["planner"]) < floor - 1e-12:
            out.append(f"{key}: reference {cache[key]['planner']:.4f} below its floor {floor:.4f}")
    return out
