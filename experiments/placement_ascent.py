"""How far a placement search with short moves climbs from the circle centres: a diagnostic of a
static task's reward landscape, on its standard training pool only.

``python -m uavrl.experiments.placement_ascent --task paper-rate-v1 --layouts 5 --windows 1,3,10``

A learner moves one UAV one grid node (or one altitude level) per action. Whether a policy can
climb from the circle centres to the reference planner's placement by steps it is paid for depends
on the landscape of the served-UE count under such moves. Per training-pool layout (seed 0's
world), this measures, in the leaderboard's normalised score (0 = hovering at the deployment,
1 = the reference planner, 3 restarts):

- the circle centres (``mec_hover``'s targets, :func:`uavrl.tasks.planner.circle_centres`);
- from there (and from the deployment), the planner's coordinate ascent on the team's served
  count restricted to windows of +-w nodes around each UAV, every altitude level (``_Search.ascend``
  with ``local_only``): w = 1 is what one action of one UAV can reach; each accepted move must
  serve strictly more UEs in total (ties: a higher r_sys);
- the planner's full ascent from the circle centres without restarts (its lattice scans of the
  whole area, then the window), and how far the reference's placement is from the circle centres
  (the larger of the two horizontal node offsets, mean over UAVs; altitude levels).

A search reads the model (it is the planning track's tool, never an agent's); the evaluation
layouts are never touched.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from uavrl.experiments.board.references import is_dynamic, reference, single_layout_sim, static_score
from uavrl.experiments.board.scores import normalised
from uavrl.experiments.commands.common import Parser, check_report_files, int_at_least, path_arg

from uavrl.core.errors import ConfigError
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.tasks import planner
from uavrl.tasks.registry import TaskSpec, get_task, held_out_split


def window_ascent(sim: Any, start: np.ndarray, window: int, max_sweeps: int = 50) -> np.ndarray:
    """(N, 3) the planner's coordinate ascent from ``start`` with every UAV's candidates the nodes
    within +-``window`` nodes of it (every altitude level); a move is kept only where the team
    serves strictly more UEs (ties: a higher r_sys). Ends at a placement no such move improves."""
    search = planner._Search(sim, None, 3, int(window))
    pos, _, _ = search.ascend(np.asarray(start, dtype=np.int64), max_sweeps=max_sweeps, local_only=True)
    return pos


def layout_row(task: TaskSpec, layout: int, windows: list[int]) -> dict[str, Any]:
    """One training layout's normalised scores (see the module docstring)."""
    t0 = time.perf_counter()
    sim = single_layout_sim(task, layout, 0)
    ref = reference(task, layout, {}, stored=None)
    hover = static_score(sim, sim.fixed_start, task.metric)

    def score(pos: np.ndarray) -> float:
        return normalised(static_score(sim, pos, task.metric), hover, ref["planner"])

    centres = planner.circle_centres(sim)
    best = np.asarray(ref["positions"], dtype=np.int64)
    row: dict[str, Any] = {
        "layout": int(layout),
        "planner": float(ref["planner"]),
        "hover": float(hover),
        "circle": score(centres),
        "reference_offset_nodes": float(np.abs(best[:, :2] - centres[:, :2]).max(axis=1).mean()),
        "reference_offset_levels": float(np.abs(best[:, 2] - centres[:, 2]).mean()),
        "from_circle": {},
        "from_deployment": {},
    }
    for w in windows:
        row["from_circle"][str(w)] = score(window_ascent(sim, centres, w))
        row["from_deployment"][str(w)] = score(window_ascent(sim, sim.fixed_start, w))
    full, _, _ = planner._Search(sim, None, 3, 3).ascend(centres)
    row["full_ascent"] = score(full)
    row["seconds"] = time.perf_counter() - t0
    return row


def lines(task: TaskSpec, rows: list[dict[str, Any]], windows: list[int]) -> list[str]:
    """A Markdown table, one row per layout and the mean."""
    heads = [f"circle + w{w}" for w in windows] + [f"deploy + w{w}" for w in windows]
    head = (
        "| layout | circle centres | " + " | ".join(heads) + " | full ascent | offset nodes | offset levels |"
    )
    out = [head, "|---" * (head.count("|") - 1) + "|"]

    def cells(r: dict[str, Any]) -> list[float]:
        return [
            r["circle"],
            *(r["from_circle"][str(w)] for w in windows),
            *(r["from_deployment"][str(w)] for w in windows),
            r["full_ascent"],
        ]

    for r in rows:
        vals = " | ".join(f"{v:.3f}" for v in cells(r))
        offsets = f"{r['reference_offset_nodes']:.1f} | {r['reference_offset_levels']:.1f}"
        out.append(f"| {r['layout']} | {vals} | {offsets} |")
    mean = np.mean([cells(r) for r in rows], axis=0)
    nodes = np.mean([r["reference_offset_nodes"] for r in rows])
    levels = np.mean([r["reference_offset_levels"] for r in rows])
    out.append(f"| mean | {' | '.join(f'{v:.3f}' for v in mean)} | {nodes:.1f} | {levels:.1f} |")
    return out


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    ap = Parser(prog="python -m uavrl.experiments.placement_ascent", description=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument("--layouts", type=int_at_least(1, "--layouts"), default=5, help="first K pool layouts")
    ap.add_argument("--windows", default="1,3,10", help="window half-widths in nodes (default 1,3,10)")
    ap.add_argument("--out", type=path_arg, default=None, help="write the rows as JSON here")
    ap.add_argument("--md", type=path_arg, default=None, help="write a Markdown page here")
    args = ap.parse_args(argv)
    try:
        windows = [int(w) for w in args.windows.split(",")]
    except ValueError:
        windows = []
    if not windows or any(w < 1 for w in windows) or len(set(windows)) != len(windows):
        raise ConfigError("--windows", args.windows, "comma-separated integers >= 1, each once")
    task = get_task(args.task)
    if is_dynamic(task):
        raise ConfigError("--task", args.task, "a static task (its world does not change)")
    pool = list(held_out_split(task).train_pool)
    if args.layouts > len(pool):
        raise ConfigError("--layouts", args.layouts, f"an integer in [1, {len(pool)}] (its pool)")
    check_report_files(args.out, args.md)  # each named by its own flag
    rows = []
    for layout in pool[: args.layouts]:
        rows.append(layout_row(task, layout, windows))
        print(strict_json(rows[-1]), flush=True)
    command = "python -m uavrl.experiments.placement_ascent " + " ".join(
        argv if argv is not None else __import__("sys").argv[1:]
    )
    text = "\n".join(
        [
            f"# Window ascents from the circle centres on {task.id}'s training pool",
            "",
            f"Written by `{command}`.",
            "",
            "Normalised score (0 = hovering at the deployment, 1 = the reference planner, 3 restarts) "
            "of the circle centres and of the planner's coordinate ascent on the team's served count "
            "restricted to +-w nodes around each UAV (every level), from the circle centres and from "
            "the deployment; the planner's full ascent from the circle centres (no restarts); the "
            "reference placement's mean offset from the circle centres (nodes, the larger axis; "
            f"levels). Training-pool layouts {pool[: args.layouts]}, seed 0's world.",
            "",
            *lines(task, rows, windows),
        ]
    )
    print(text)
    if args.out is not None:
        atomic_write_text(args.out, strict_json({"task": task.id, "command": command, "rows": rows}) + "\n")
    if args.md is not None:
        atomic_write_text(args.md, text + "\n")
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
