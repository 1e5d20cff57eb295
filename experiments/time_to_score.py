"""Time-to-score of the batched learners: training until the first greedy evaluation at the circle centres.

``python -m uavrl.experiments.time_to_score --task paper-voice-v1 --layouts 1002,1003,1004
--agents ppo_batch,mappo_batch,dqn_batch,vdn_batch --episodes 480 --eval-every 80
--md docs/learners/time-to-score.md --out docs/learners/time-to-score.json``

For each learner and each named evaluation layout (the per-layout protocol: trained from scratch
on that layout itself, seed ``--seed``), every ``--eval-every`` training episodes the greedy
policy plays the task's evaluation episodes on the layout (:func:`learner_results.score`), and
training stops at the first evaluation whose mean metric reaches the circle centres'
(``mec_hover``, built for the layout) on the same episodes, or at ``--episodes``. Reported per
(learner, layout): the training episodes, the UAV transitions of those episodes and the
training wall-clock (evaluations excluded) at that evaluation, or "not within" the budget with
the best evaluation reached. The page states the machine's load at the start and the end.
"""

from __future__ import annotations

import argparse
import functools
import sys
from typing import Any

import numpy as np
from uavrl.agents import registry
from uavrl.experiments.bench import load_now, load_sentence
from uavrl.experiments.board.references import single_layout_sim
from uavrl.experiments.commands.common import Parser, check_report_files, int_at_least, path_arg
from uavrl.experiments.learner_results import EvalLayouts, score, score_circle

from uavrl.core.errors import ConfigError, UavrlError
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.tasks.registry import TaskSpec, get_task, make_simulator


def time_to_score(
    task: TaskSpec, agent_name: str, layout: int, seed: int, episodes: int, every: int
) -> dict[str, Any]:
    """Train ``agent_name`` on evaluation layout ``layout`` until its greedy evaluation reaches
    the circle centres' there, or ``episodes``; the evaluations and the first one that reached."""
    bar = score_circle(task, {layout: single_layout_sim(task, layout, seed)})[layout]
    world = functools.partial(make_simulator, task, layout=layout, seed=seed, split="eval")
    agent = registry.make_barred(agent_name, world, {}, seed)  # a learner trains on its env view
    agent.plan(episodes)
    curve: list[dict[str, Any]] = []
    with EvalLayouts(task, [layout], seed, agent) as sims:  # a learner's: in the evaluation worker
        _train_to(agent, task, sims, layout, episodes, every, bar, agent_name, curve)
    first = curve[-1] if curve and curve[-1]["mean"] >= bar else None
    return {
        "agent": agent_name,
        "layout": layout,
        "seed": seed,
        "circle": bar,
        "curve": curve,
        "first": first,
    }


def _train_to(
    agent: Any,
    task: TaskSpec,
    sims: EvalLayouts,
    layout: int,
    episodes: int,
    every: int,
    bar: float,
    agent_name: str,
    curve: list[dict[str, Any]],
) -> None:
    """Train ``agent`` ``every`` episodes at a time, scoring it on ``sims`` after each, until it
    reaches ``bar`` or ``episodes``; each evaluation appended to ``curve``."""
    while agent.episode < episodes:
        agent.learn(min(agent.episode + every, episodes))
        curve.append(
            {
                "episodes": agent.episode,
                "uav_transitions": int(agent.uav_steps),
                "train_seconds": agent.elapsed_s,
                "mean": score(agent, task, sims)[layout],
            }
        )
        print(f"{agent_name} layout {layout}: {curve[-1]} (circle centres {bar:.3f})", flush=True)
        if curve[-1]["mean"] >= bar:
            break


def warm_up(task: TaskSpec, layout: int, agent_name: str) -> None:
    """One short episode of a 2-copy batch, so the engine's compiled kernels are loaded (or
    compiled) before any training is timed: otherwise the first learner's first evaluation
    carries them (about a minute on a loaded machine)."""
    world = functools.partial(make_simulator, task, layout=layout, seed=0, split="eval")
    registry.make_barred(agent_name, world, {"n_envs": 2}, 0).learn(1)


def page(task: TaskSpec, rows: list[dict[str, Any]], command: str, budget: int, load: str) -> list[str]:
    """The Markdown page of the runs."""
    out = [
        f"# Time-to-score of the batched learners on `{task.id}`",
        "",
        f"Written by `{command}`.",
        "",
        "Each learner is trained from scratch on each evaluation layout (the per-layout protocol, "
        "with its defaults) and evaluated greedily every few episodes on the task's evaluation "
        "episodes of that layout; training stops at the first evaluation whose mean "
        f"`{task.metric}` reaches the circle centres' (`mec_hover`) on the same episodes, or at "
        f"{budget} episodes. UAV transitions are those of the recorded training episodes (joint "
        "steps x UAVs); seconds are training wall-clock, evaluations excluded, after a warm-up "
        "that loads the engine's compiled kernels, on 2 shared cores: " + load,
        "",
        "| learner | layout | circle centres | reached | episodes | UAV transitions | training s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        f = r["first"]
        if f:
            out.append(
                f"| `{r['agent']}` | {r['layout']} | {r['circle']:.3f} | {f['mean']:.3f} | {f['episodes']} | "
                f"{f['uav_transitions']:,} | {f['train_seconds']:.0f} |"
            )
        else:
            best = max(c["mean"] for c in r["curve"])
            last = r["curve"][-1]
            out.append(
                f"| `{r['agent']}` | {r['layout']} | {r['circle']:.3f} | not within {budget} episodes "
                f"(best {best:.3f}) | {last['episodes']} | {last['uav_transitions']:,} | "
                f"{last['train_seconds']:.0f} |"
            )
    return out + ["", *best_lines(rows)]


def best_lines(rows: list[dict[str, Any]]) -> list[str]:
    """Per learner, its best evaluation minus the circle centres on each layout (the metric's
    units), averaged over the layouts, with two 95% bootstrap CIs: the (layout, seed) pairs
    resampled (:func:`~uavrl.experiments.stats.paired_difference`) and the two-level one, layouts
    then each layout's seeds (:func:`~uavrl.experiments.stats.paired_difference_two_level`), the
    one to read since the circle centres have one value per layout."""
    from uavrl.experiments.stats import paired_difference, paired_difference_two_level

    def ci(d: dict[str, Any]) -> str:
        return "n/a" if not np.isfinite(d["low"]) else f"[{d['low']:+.3f}, {d['high']:+.3f}]"

    out = [
        "Best evaluation minus the circle centres, mean over the layouts [95% CI, pairs resampled; "
        "two-level, layouts then seeds: the one to read, the circle centres having one value per layout]:",
        "",
        "| learner | layouts | best - circle centres | CI (pairs) | CI (two-level) |",
        "|---|---|---|---|---|",
    ]
    for name in dict.fromkeys(r["agent"] for r in rows):
        mine = [r for r in rows if r["agent"] == name]
        best = [max(c["mean"] for c in r["curve"]) for r in mine]
        bar = [r["circle"] for r in mine]
        pairs = paired_difference(best, bar)
        two = paired_difference_two_level(best, bar, [r["layout"] for r in mine])
        out.append(f"| `{name}` | {len(mine)} | {pairs['mean']:+.3f} | {ci(pairs)} | {ci(two)} |")
    return out


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    ap = Parser(prog="python -m uavrl.experiments.time_to_score", description=__doc__)
    ap.add_argument("--task", default="paper-voice-v1")
    ap.add_argument("--layouts", required=True, help="evaluation layouts, comma-separated")
    ap.add_argument("--agents", default="ppo_batch,mappo_batch,dqn_batch,vdn_batch")
    ap.add_argument(
        "--episodes", type=int_at_least(1, "--episodes"), default=480, help="the budget per (learner, layout)"
    )
    ap.add_argument("--eval-every", type=int_at_least(1, "--eval-every"), default=80)
    ap.add_argument("--seed", type=int_at_least(0, "--seed"), default=0)
    ap.add_argument("--out", type=path_arg, required=True, help="the JSON file to write")
    ap.add_argument("--md", type=path_arg, default=None, help="the Markdown page to write")
    args = ap.parse_args(argv)
    try:
        return _run(args, argv)
    except UavrlError as exc:  # bad input: one line and exit 2, like every ``uavrl`` command
        message = " ".join(str(exc).split())
        print(f"time_to_score: {getattr(exc, 'label', 'error')}: {message}", file=sys.stderr)
        return exc.exit_status


def _layouts(text: str, task: TaskSpec) -> list[int]:
    """``--layouts``: comma-separated evaluation layouts of ``task`` (at least one, no repeats)."""
    allowed = f"comma-separated evaluation layouts of {task.id}: {list(task.eval_layouts)}"
    parts = [x.strip() for x in text.split(",")]
    if not all(x.lstrip("-").isdigit() for x in parts):
        raise ConfigError("--layouts", text, allowed)
    layouts = [int(x) for x in parts]
    bad = [x for x in layouts if x not in task.eval_layouts]
    if bad or len(set(layouts)) != len(layouts):
        raise ConfigError("--layouts", text, allowed + ", each once")
    return layouts


def _run(args: argparse.Namespace, argv: list[str] | None) -> int:
    task = get_task(args.task)
    if args.eval_every > args.episodes:
        raise ConfigError("--eval-every", args.eval_every, f"an integer in [1, --episodes = {args.episodes}]")
    layouts = _layouts(args.layouts, task)
    agents = args.agents.split(",")
    for name in agents:
        registry.get(name)  # an unknown name fails here, before anything trains
    # the outputs are checked before hours of training, not when they are written
    check_report_files(args.out, args.md)
    warm_up(task, layouts[0], agents[0])
    load_start = load_now()
    rows = [
        time_to_score(task, name, layout, args.seed, args.episodes, args.eval_every)
        for name in agents
        for layout in layouts
    ]
    command = "python -m uavrl.experiments.time_to_score " + " ".join(argv or sys.argv[1:])
    text = "\n".join(page(task, rows, command, args.episodes, load_sentence(load_start, load_now())))
    print(text)
    record = {"task": task.id, "command": command, "rows": rows, "mean_reached": _reached(rows)}
    atomic_write_text(args.out, strict_json(record, indent=1) + "\n")  # a NaN mean is null
    if args.md:
        atomic_write_text(args.md, text + "\n")
    return 0


def _reached(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Per learner, the share of layouts reached within the budget."""
    names = dict.fromkeys(r["agent"] for r in rows)
    return {n: float(np.mean([r["first"] is not None for r in rows if r["agent"] == n])) for n in names}


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
