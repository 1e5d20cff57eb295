"""Plan the fresh split's layouts of stored leaderboard runs, so the page can normalise them.

A run's fresh layouts are drawn at run time (:func:`uavrl.experiments.board.runs._fresh`), so the
reference planner has not seen them and the page shows their coverage raw. This command reads the
fresh layouts of the stored runs of the tasks named, runs the reference planner on those the plan
cache lacks (:func:`uavrl.experiments.board.references.reference`, the same plan and cache key as a
published layout's, raised to any placement the bound cache stores) and merges each plan into the
committed plan cache under its lock as soon as it is made, so a stopped call keeps what it planned.
Dynamic tasks are skipped (their score 1 is rolled out in the changing world). Each plan's
wall-clock is printed and kept in its entry (``seconds``).

    python -m uavrl.experiments.board.fresh_refs --out docs/leaderboard/runs/standard \\
        --tasks city-urban-generalize-v1,paper-voice-v1 [--limit 20] [--docs docs]
"""

from __future__ import annotations

import functools
import json
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from uavrl.experiments.board.references import (
    docs_cache_path,
    is_dynamic,
    read_references,
    reference,
    reference_key,
    write_references,
)
from uavrl.experiments.board.runs import RESULT_FILE
from uavrl.experiments.board.sweep import RUNS_DIR

from uavrl.core.errors import ConfigError, run_module
from uavrl.tasks.registry import TaskSpec, get_task


def fresh_layouts(out: Path, task: TaskSpec, skipped: list[Path] | None = None) -> list[int]:
    """The fresh layouts of every stored run of ``task`` under ``out``, each once, cell by cell
    (:func:`cell_layouts`, agents in name order)."""
    return list(dict.fromkeys(k for ks in cell_layouts(out, task, skipped).values() for k in ks))


def cell_layouts(out: Path, task: TaskSpec, skipped: list[Path] | None = None) -> dict[str, list[int]]:
    """Per cell (the agent's folder), the fresh layouts of its stored runs of ``task`` under
    ``out`` (sorted, each once). An unreadable result is skipped (the run is redone by the board,
    on layouts drawn anew) and appended to ``skipped``; one whose ``fresh.layouts`` is not keyed
    by layout ids (integers >= 0) is refused in one line naming the file."""
    found: dict[str, set[int]] = {}
    for path in sorted((Path(out) / RUNS_DIR / task.id).glob(f"*/*/{RESULT_FILE}")):
        try:
            result = json.loads(path.read_text())
        except (OSError, ValueError):
            if skipped is not None:
                skipped.append(path)
            continue
        fresh = result.get("fresh") if isinstance(result, dict) else "not a dict"
        layouts = (fresh or {}).get("layouts") if isinstance(fresh, dict | None) else "not a dict"
        if not isinstance(layouts, dict | None) or not all(
            isinstance(k, str) and k.isascii() and k.isdigit() for k in layouts or ()
        ):
            raise ConfigError(
                "--out", str(path), "a leaderboard run result (fresh.layouts keyed by layout ids >= 0)"
            )
        found.setdefault(path.parent.parent.name, set()).update(int(k) for k in layouts or ())
    return {cell: sorted(ks) for cell, ks in found.items()}


def planning_order(cells: dict[str, list[int]], planned: Any) -> list[int]:
    """The unplanned layouts (``planned(layout)``: whether one is cached), cell by cell, the cells
    with the fewest left first: a call stopped part-way leaves the most cells whole (the page
    normalises a cell only when every one of its layouts is planned), not a part of every cell."""
    left = {cell: [k for k in ks if not planned(k)] for cell, ks in cells.items()}
    order: dict[int, None] = {}
    for cell in sorted(left, key=lambda c: (len(left[c]), c)):
        order.update(dict.fromkeys(left[cell]))
    return list(order)


def plan_fresh(
    out: Path,
    docs: Path,
    tasks: Sequence[TaskSpec],
    limit: int | None = None,
    say: Any = None,
    warn: Any = None,
) -> dict[str, list[float]]:
    """Plan the uncached fresh layouts of ``tasks`` (at most ``limit`` in all); per task the
    wall-clock of each plan made (s). ``say`` (default: a line on stdout, flushed) is told of
    each plan; ``warn`` (default: a line on stderr) of every unreadable run result skipped,
    naming the file (its run's fresh layouts stay unplanned)."""
    say = say or functools.partial(print, flush=True)
    warn = warn or functools.partial(print, file=sys.stderr, flush=True)
    path = docs_cache_path(docs)
    cache = read_references(path)
    made: dict[str, list[float]] = {}
    left = limit
    for task in tasks:
        if is_dynamic(task):
            say(f"{task.id}: dynamic, skipped (its fresh cells stay raw)")
            continue
        skipped: list[Path] = []
        cells = cell_layouts(out, task, skipped)
        todo = planning_order(cells, lambda L, task=task: reference_key(task, L) in cache)
        for bad in skipped:
            warn(f"{bad}: unreadable run result, skipped (its fresh layouts are not planned)")
        say(f"{task.id}: {len(todo)} fresh layouts to plan")
        for layout in todo:
            if left is not None and left <= 0:
                return made
            t0 = time.perf_counter()
            entry = reference(task, layout, cache, stored=docs)
            wall = time.perf_counter() - t0
            write_references(path, {reference_key(task, layout): entry})  # merged under the lock
            made.setdefault(task.id, []).append(wall)
            left = None if left is None else left - 1
            say(f"{task.id} fresh layout {layout}: planner {entry['planner']:.3f} ({wall:.1f} s)")
    return made


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    from uavrl.experiments.commands.common import Parser, int_at_least, path_arg

    p = Parser(prog="python -m uavrl.experiments.board.fresh_refs", description=__doc__)
    p.add_argument("--out", type=path_arg, required=True, help="the leaderboard's run directory")
    p.add_argument("--tasks", required=True, help="comma-separated task ids")
    p.add_argument("--docs", type=path_arg, default=Path("docs"), help="the docs folder of the plan cache")
    p.add_argument("--limit", type=int_at_least(1, "--limit"), default=None, help="plan at most this many")
    args = p.parse_args(argv)
    names = [t for t in args.tasks.split(",") if t]
    if not names or len(set(names)) != len(names):
        raise ConfigError("--tasks", args.tasks, "comma-separated task ids, each once")
    tasks = [get_task(n) for n in names]
    if not (args.out / RUNS_DIR).is_dir():
        raise ConfigError("--out", str(args.out), "a leaderboard run directory (with runs/)")
    if not docs_cache_path(args.docs).is_file():
        raise ConfigError("--docs", str(args.docs), "a docs folder holding the plan cache")
    made = plan_fresh(args.out, args.docs, tasks, args.limit)
    for task_id, walls in made.items():
        print(
            f"{task_id}: {len(walls)} plans, {statistics.mean(walls):.1f} s mean, "
            f"{statistics.median(walls):.1f} s median, {max(walls):.1f} s max per fresh layout"
        )
    return 0


if __name__ == "__main__":
    run_module(main)
