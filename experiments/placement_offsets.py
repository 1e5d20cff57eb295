"""Where the reference planner puts each UAV, as the ``ego`` observation sees it.

``python -m uavrl.experiments.placement_offsets --task paper-voice-v1``

A shared policy on the ``ego`` observation (:mod:`uavrl.engine.ego`) sees its UAV's offset to the
area's centre (the enclosing circle's centre, over the area's radius) and a K x K map of UEs whose
cells are 2 ``uav.coverage_m`` / K metres wide. The circle centres are offset 0; the reference
planner's gain over them lies in how far, and at which altitude, it moves each UAV from there.
This prints, over a task's standard-split evaluation layouts (the committed plan cache's plans,
planned with 3 restarts where it lacks one), the planner's horizontal offset of each UAV from its
area's centre, in metres and over the area's radius, beside the map's cell width, and the
altitude levels the planner and the circle centres use. ``--policy NAME --policy-file FILE``: the
same of a saved policy's final placement after its greedy evaluation episode on each layout
(the episode seed the task's evaluation uses), beside its final coverage and the planner's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from uavrl.experiments.board.references import load_references, reference, single_layout_sim
from uavrl.experiments.commands.common import Parser, int_at_least
from uavrl.experiments.plan_cache import committed_docs

from uavrl.core.errors import ConfigError
from uavrl.engine.ego import EGO_K
from uavrl.tasks.planner import circle_centres
from uavrl.tasks.registry import get_task, standard_split


def offsets(sim: Any, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) horizontal distance (m) of each UAV at grid ``positions`` (N, 3) from its area's
    centre, and the same over the area's radius."""
    xy = np.asarray(positions, dtype=np.float64)[:, :2] * sim.grid.cell_m
    metres = np.linalg.norm(xy - sim.deployment.area_xy_m, axis=1)
    return metres, metres / sim.deployment.area_radius_m


def final_placement(agent: Any, sim: Any) -> tuple[np.ndarray, float]:
    """``agent``'s greedy episode on ``sim`` (the first evaluation episode's seed): the UAVs' final
    grid positions (N, 3) and the final coverage."""
    from uavrl.agents.base import run_episode
    from uavrl.experiments.runner import eval_seed

    run_episode(agent, sim, seed=eval_seed(0))
    return np.asarray(sim.positions, dtype=np.int64).copy(), float(sim.stats.coverage)


def _load_policy(policy: str, policy_file: str | None, sim: Any) -> Any:
    """Agent ``policy`` built on ``sim`` with the network of ``policy_file`` loaded."""
    from uavrl.agents import registry

    agent = registry.make_barred(policy, lambda: sim, {}, 0)  # a learner is built on a view of it
    agent.load(policy_file)
    return agent


def measure(
    task_id: str, layouts: int | None = None, policy: str | None = None, policy_file: str | None = None
) -> dict[str, Any]:
    """The planner's offsets and levels on ``task_id``'s standard evaluation layouts (the first
    ``layouts`` of them), with the ego map's cell width (m); with ``policy`` (an agent's name) and
    ``policy_file`` (its saved network), that policy's final placement instead of the planner's."""
    task = get_task(task_id)
    cache = load_references(committed_docs())
    chosen = list(standard_split(task).eval_layouts)[: layouts or None]
    if policy is not None:  # a file the agent cannot read fails now, before any layout is planned
        _load_policy(policy, policy_file, single_layout_sim(task, chosen[0], 0))
    metres, relative, levels, circle_levels = [], [], [], []
    coverage, planner = [], []
    for layout in chosen:
        sim = single_layout_sim(task, layout, 0)
        ref = reference(task, layout, cache)
        plan = np.asarray(ref["positions"], dtype=np.int64)
        planner.append(float(ref["planner"]))
        if policy is not None:
            agent = _load_policy(policy, policy_file, sim)
            plan, final = final_placement(agent, sim)
            coverage.append(final)
        m, r = offsets(sim, plan)
        metres += list(m)
        relative += list(r)
        levels += [int(z) for z in plan[:, 2]]
        circle_levels += [int(z) for z in circle_centres(sim)[:, 2]]
    cell = 2.0 * task.config(0).uav.coverage_m / EGO_K
    return {
        "task": task.id,
        "who": "the planner" if policy is None else f"{policy} ({policy_file})",
        "coverage": float(np.mean(coverage)) if coverage else None,
        "planner_coverage": float(np.mean(planner)),
        "layouts": chosen,
        "uavs": len(metres),
        "map_cell_m": cell,
        "offset_m": {q: float(np.percentile(metres, q)) for q in (25, 50, 75, 90)},
        "offset_over_radius": {q: float(np.percentile(relative, q)) for q in (25, 50, 75, 90)},
        "within_half_a_cell": float(np.mean(np.asarray(metres) < cell / 2)),
        "planner_levels": np.bincount(levels).tolist(),
        "circle_levels": np.bincount(circle_levels).tolist(),
    }


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    ap = Parser(prog="python -m uavrl.experiments.placement_offsets", description=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument(
        "--layouts",
        type=int_at_least(1, "--layouts"),
        default=None,
        help="only the first K evaluation layouts",
    )
    ap.add_argument("--policy", default=None, help="an agent's name: its saved policy's placement instead")
    ap.add_argument("--policy-file", default=None, help="the saved policy (with --policy)")
    args = ap.parse_args(argv)
    if (args.policy is None) != (args.policy_file is None):
        raise ConfigError("--policy-file", args.policy_file, "given with --policy (both or neither)")
    if args.policy_file is not None and not Path(args.policy_file).is_file():
        raise ConfigError("--policy-file", args.policy_file, "an existing file written by the agent's save")
    out = measure(args.task, args.layouts, args.policy, args.policy_file)
    q = out["offset_m"]
    r = out["offset_over_radius"]
    final = "" if out["coverage"] is None else f" (final coverage {out['coverage']:.3f}, the planner's "
    final += "" if out["coverage"] is None else f"{out['planner_coverage']:.3f})"
    print(
        f"{out['task']}: {out['uavs']} UAVs on {len(out['layouts'])} evaluation layouts; "
        f"{out['who']}{final}: "
        f"offset from the area's centre: quartiles {q[25]:.0f} / {q[50]:.0f} / {q[75]:.0f} m (90%: "
        f"{q[90]:.0f} m), over the area's radius {r[25]:.2f} / {r[50]:.2f} / {r[75]:.2f}; the ego map's "
        f"cell {out['map_cell_m']:.0f} m ({100 * out['within_half_a_cell']:.0f}% of the offsets under half "
        f"a cell); levels used {out['planner_levels']}, by the circle centres "
        f"{out['circle_levels']} (UAVs per level from the lowest)"
    )
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
