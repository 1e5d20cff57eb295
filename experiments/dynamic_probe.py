"""Where a closed-loop learner loses to a fixed placement on a dynamic task: a probe on training layouts.

``python -m uavrl.experiments.dynamic_probe --task mobile-v1 --layouts 10 [--agent A --episodes E]``

On the first ``--layouts`` layouts of the standard track's training pool (never the evaluation
layouts; :func:`uavrl.tasks.registry.held_out_split`, so a paper-track task is probed as well: a
study, not a ranking), one greedy evaluation episode each (``eval_seed(0)``), in the task's metric:

- ``planner_static`` (the first state's reference plan flown and hovered, never re-planned) and the
  circle centres (``mec_hover``: each UAV flies to its area's centre at its best level, then hovers);
- the circle centres at the lowest level (no altitude search), and moved a fraction ``f`` of the way
  to the nearest crashed TBS (``--shift``, at the lowest level): fixed placements that test where the
  walkers go;
- with ``--agent`` (``-p KEY=VALUE`` overrides): the learner trained ``--episodes`` on the training
  pool (the standard track's, a new layout every episode), played through, and
  played ``--freeze`` steps then hovered (what following the world after that is worth);
- the system coverage at steps 10, 40, 100, 200 and the last of every played policy (placement at
  arrival against coverage kept at the end);
- the walk: per UAV, how far its cluster's centroid (of the targets it owned at the start) moved
  from the first step to the last (m), and the fraction of its distance to the nearest crashed TBS
  that closed.

Writes JSON (``--out``) and prints a Markdown summary.
"""

from __future__ import annotations

import functools
import json
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray
from uavrl.agents import registry
from uavrl.agents.base import handed
from uavrl.agents.baselines import MECHoverAgent
from uavrl.experiments.board.references import load_references, reference, single_layout_sim, stats_metric
from uavrl.experiments.commands.common import Parser, check_report_files, int_at_least, number_list, path_arg
from uavrl.experiments.learner_results import train_simulator
from uavrl.experiments.plan_cache import committed_docs
from uavrl.experiments.runner import eval_seed

from uavrl.core.errors import ConfigError
from uavrl.core.io import atomic_write_text
from uavrl.tasks.registry import TaskSpec, get_task, held_out_split
from uavrl.world.grid import HOVER, towards

SAMPLE_STEPS = (10, 40, 100, 200)
"""Steps (1-based) at which the coverage is sampled, besides the last."""


def shifted_targets(
    targets: NDArray[np.int64], tbs_xy_m: NDArray[np.float64], cell_m: float, fraction: float
) -> NDArray[np.int64]:
    """(N, 3) ``targets`` (grid nodes) moved ``fraction`` of the way to the nearest of the TBSs at
    ``tbs_xy_m`` (m), at the lowest level; the nearest node to the moved point (``cell_m`` m a node)."""
    xy = targets[:, :2] * cell_m
    near = tbs_xy_m[np.argmin(((xy[:, None, :] - tbs_xy_m[None, :, :]) ** 2).sum(axis=2), axis=1)]
    out = np.zeros_like(targets)
    out[:, :2] = np.rint((xy + fraction * (near - xy)) / cell_m).astype(np.int64)
    return out


def play(
    task: TaskSpec, sim: Any, act: Any, seed: int, reset: Any = None, freeze: int = 0
) -> tuple[float, list[float]]:
    """One episode of ``act(sim)`` (hovering from step ``freeze`` on, when > 0); the metric and the
    coverage at :data:`SAMPLE_STEPS` and the last step."""
    sim.reset(seed=seed)
    if reset is not None:
        reset(sim)
    coverage, t = [], 0
    while not sim.done:
        action = np.full(sim.n_uavs, HOVER) if freeze and t >= freeze else act(sim)
        coverage.append(sim.coverage(sim.step(action).served))
        t += 1
    samples = [coverage[s - 1] for s in SAMPLE_STEPS if s <= len(coverage)] + [coverage[-1]]
    return stats_metric(task, sim.stats, sim.n_uavs), samples


def start_targets_at_end(
    users0: NDArray[np.int64], users1: NDArray[np.int64], xy1: NDArray[np.float64]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Where the start's targets (UE indices ``users0``) stand at the end, from the end's target set
    (UE indices ``users1`` at ``xy1``, metres): (which start targets are still targets, their end
    positions). An aftershock appends targets and a repair removes some, so the two sets differ."""
    order = np.argsort(users1, kind="stable")
    at = np.searchsorted(users1[order], users0)
    at = np.minimum(at, max(len(users1) - 1, 0))
    kept = (users1[order][at] == users0) if len(users1) else np.zeros(len(users0), dtype=bool)
    return kept, xy1[order[at[kept]]]


def drift(sim: Any, seed: int) -> list[dict[str, float]]:
    """Per UAV: its start cluster's centroid shift over a hovered episode (m) and the fraction of the
    distance to the nearest crashed TBS it closed (the start targets still targets at the end; the
    ones an aftershock adds are not the start cluster's)."""
    sim.reset(seed=seed)
    dep = sim.deployment
    xy0, owner = dep.targets_xy_m.copy(), dep.target_owner.copy()
    users0 = np.asarray(dep.target_users).copy()
    while not sim.done:
        sim.step(np.full(sim.n_uavs, HOVER))
    end = sim.deployment
    kept, xy_kept = start_targets_at_end(users0, np.asarray(end.target_users), end.targets_xy_m)
    xy1 = np.full_like(xy0, np.nan)
    xy1[kept] = xy_kept
    crashed = dep.scenario.tbs_xy_m[~dep.scenario.tbs_working]
    out = []
    for n in range(sim.n_uavs):
        mine = (owner == n) & kept
        if not mine.any() or len(crashed) == 0:
            continue
        c0, c1 = xy0[mine].mean(axis=0), xy1[mine].mean(axis=0)
        d0 = float(np.min(np.linalg.norm(crashed - c0, axis=1)))
        d1 = float(np.min(np.linalg.norm(crashed - c1, axis=1)))
        out.append({"shift_m": float(np.linalg.norm(c1 - c0)), "closed": (d0 - d1) / d0 if d0 > 0 else 0.0})
    return out


def probe_layout(
    task: TaskSpec, layout: int, seed: int, shifts: list[float], cache: dict, agent: Any, freeze: int
):
    """Every policy of the module's docstring on one training layout; a JSON-able row."""
    from uavrl.tasks import replan

    sim = single_layout_sim(task, layout, seed)
    ep = eval_seed(0)
    row: dict[str, Any] = {"layout": layout, "metric": {}, "coverage": {}}

    def record(name: str, result: tuple[float, list[float]]) -> None:
        row["metric"][name], row["coverage"][name] = result

    plan = np.asarray(reference(task, layout, cache)["positions"])
    policy = replan.ReplanningPlanner(sim, initial=plan, replan=False, hold="hover")
    record("planner_static", play(task, sim, policy.act, ep, policy.reset_episode))
    mec = MECHoverAgent(sim)
    centres = mec.targets.copy()
    record("circle", play(task, sim, lambda s: towards(s.positions, centres), ep))
    crashed = sim.deployment.scenario.tbs_xy_m[~sim.deployment.scenario.tbs_working]
    for f in [0.0, *shifts]:
        goal = shifted_targets(centres, crashed, sim.grid.cell_m, f) if len(crashed) else centres
        record(f"circle_lowest_shift{f:g}", play(task, sim, lambda s, g=goal: towards(s.positions, g), ep))
    if agent is not None:

        def act(s: Any) -> Any:
            return agent.act(agent.observe(s), handed(agent, s))

        def reset(s: Any) -> None:
            agent.reset_episode(handed(agent, s))

        record("learner", play(task, sim, act, ep, reset))
        record(f"learner_hover_from{freeze}", play(task, sim, act, ep, reset, freeze=freeze))
    row["drift"] = drift(sim, ep)
    return row


def summary_lines(task: TaskSpec, record: dict[str, Any], command: str) -> list[str]:
    """A Markdown page of the probe's ``record``: each policy's mean, its difference to
    ``planner_static`` with two 95% bootstrap CIs (the pairs resampled, and the two-level one:
    layouts, then each layout's seeds, the one to read since the baseline has one value per
    layout), on how many layouts it is ahead, its mean coverage over time; the walk."""
    from uavrl.experiments.stats import paired_difference, paired_difference_two_level

    rows = record["rows"]
    base = np.array([r["metric"]["planner_static"] for r in rows])
    overrides = "".join(f" -p {kv}" for kv in record["params"])
    agent = f"; learner `{record['agent']}{overrides}`, {record['episodes']} pool episodes"
    out = [
        f"# Dynamic probe: {task.id} on training layouts {record['layouts']}",
        "",
        f"Written by `{command}`. Seed {record['seed']}, one greedy episode per layout (`eval_seed(0)`)"
        + (agent if record["agent"] else "")
        + ".",
        "",
        f"| policy ({task.metric}) | mean | - planner_static | CI (pairs) | CI (two-level) | ahead "
        f"| coverage at steps {', '.join(map(str, SAMPLE_STEPS))} and the last |",
        "|---|---|---|---|---|---|---|",
    ]
    layouts = [int(k) for k in record["layouts"]]
    for name in rows[0]["metric"]:
        v = np.array([r["metric"][name] for r in rows])
        cov = np.mean([r["coverage"][name] for r in rows], axis=0)
        cis = [paired_difference(v, base), paired_difference_two_level(v, base, layouts)]
        ci = " | ".join(
            "n/a" if not np.isfinite(c["low"]) else f"[{c['low']:+.3f}, {c['high']:+.3f}]" for c in cis
        )
        out.append(
            f"| {name} | {v.mean():.3f} | {np.mean(v - base):+.3f} | {ci} | "
            f"{int((v > base).sum())} of {len(v)} | {', '.join(f'{c:.3f}' for c in cov)} |"
        )
    d = [x for r in rows for x in r["drift"]]
    if d:
        shift = np.mean([x["shift_m"] for x in d])
        out += [
            "",
            f"The walk (UAVs hovering): each start cluster's centroid moved {shift:.0f} m "
            f"on average over the episode, closing {np.mean([x['closed'] for x in d]):.2f} of its distance "
            f"to the nearest crashed TBS ({len(d)} clusters).",
        ]
    return out


def _shifts(text: str) -> list[float]:
    """``--shift``: comma-separated fractions in (0, 1], each once (0 is always played)."""
    return number_list(
        "--shift",
        text,
        "comma-separated fractions in (0, 1], each once, e.g. 0.2,0.4",
        lambda v: all(0.0 < f <= 1.0 for f in v) and len(set(v)) == len(v),  # NaN fails too
    )


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    ap = Parser(prog="python -m uavrl.experiments.dynamic_probe", description=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument(
        "--layouts",
        type=int_at_least(1, "--layouts"),
        default=10,
        help="the first K layouts of the training pool",
    )
    ap.add_argument("--seed", type=int_at_least(0, "--seed"), default=0)
    ap.add_argument("--shift", default="0.2,0.4", help="fractions of the way to the nearest crashed TBS")
    ap.add_argument("--agent", default=None, help="NAME or NAME@FILE, trained on the training pool")
    ap.add_argument("--param", "-p", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--episodes", type=int_at_least(1, "--episodes"), default=480)
    ap.add_argument(
        "--freeze", type=int_at_least(1, "--freeze"), default=100, help="the learner hovers from this step on"
    )
    ap.add_argument("--out", type=path_arg, required=True, help="the JSON file to write")
    ap.add_argument("--md", type=path_arg, default=None, help="also write the Markdown summary here")
    args = ap.parse_args(argv)
    argv_used = list(sys.argv[1:] if argv is None else argv)
    task = get_task(args.task)
    pool = list(held_out_split(task).train_pool)  # a study: any track, as learner_results
    if args.layouts > len(pool):
        raise ConfigError("--layouts", args.layouts, f"an integer in [1, {len(pool)}] (the training pool)")
    layouts = pool[: args.layouts]
    shifts = _shifts(args.shift)
    if args.param and not args.agent:
        raise ConfigError("--param", args.param, "given with --agent (the learner's overrides)")
    # the outputs are checked before anything trains or plays, not when they are written
    check_report_files(args.out, args.md)
    agent = None
    if args.agent:
        from uavrl.experiments.agent_params import params_with_overrides, parse_agent

        entry = parse_agent(args.agent, "--agent")
        params = params_with_overrides(entry, args.param)
        world = functools.partial(train_simulator, task, args.seed, "standard")
        agent = registry.make_barred(entry.name, world, params, args.seed)  # a learner: on its env view
        agent.plan(args.episodes)
        agent.learn(args.episodes)
    cache = load_references(committed_docs())
    rows = [probe_layout(task, k, args.seed, shifts, cache, agent, args.freeze) for k in layouts]
    record = {
        "task": task.id,
        "layouts": layouts,
        "seed": args.seed,
        "agent": args.agent,
        "params": args.param,
        "episodes": args.episodes if args.agent else 0,
        "rows": rows,
    }
    atomic_write_text(args.out, json.dumps(record, indent=1))
    text = "\n".join(
        summary_lines(task, record, " ".join(["python -m uavrl.experiments.dynamic_probe", *argv_used]))
    )
    print(text)
    if args.md:
        atomic_write_text(args.md, text + "\n")
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
