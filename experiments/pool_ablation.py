"""A quick ablation on training layouts only: train on a task's standard training pool less its last
``--validation`` layouts (a new layout every episode), score greedily on those held-back pool
layouts beside the circle centres. The evaluation layouts are never touched.

``python -m uavrl.experiments.pool_ablation --task paper-voice-v1 --agent mappo_batch
-p observation=ego_fine --episodes 240``

Prints one line per ``--eval-every`` episodes: UAV transitions, training seconds, the mean metric
over the held-back layouts and its mean difference to the circle centres there; ``--out`` writes
them as JSON.
"""

from __future__ import annotations

import functools
import json
from typing import Any

import numpy as np
from uavrl.experiments.board.references import single_layout_sim
from uavrl.experiments.learner_results import score, score_circle

from uavrl.core.errors import ConfigError
from uavrl.tasks.layouts import LayoutPerEpisode
from uavrl.tasks.registry import get_task, held_out_split


def run(
    task_id: str,
    agent_name: str,
    params: dict[str, Any],
    episodes: int,
    every: int,
    validation: int,
    seed: int = 0,
) -> dict[str, Any]:
    """The ablation's curve: see the module docstring."""
    from uavrl.agents import registry

    task = get_task(task_id)
    pool = [int(k) for k in held_out_split(task).train_pool]
    if not 1 <= validation < len(pool):
        raise ConfigError(
            "--validation", validation, f"1..{len(pool) - 1} (the pool has {len(pool)} layouts)"
        )
    val, train = pool[-validation:], pool[:-validation]
    sims = {k: single_layout_sim(task, k, seed) for k in val}
    circle = score_circle(task, sims)
    world = functools.partial(LayoutPerEpisode, task.config(seed), train)
    agent = registry.make_barred(agent_name, world, params, seed)  # a learner trains on its env view
    agent.plan(episodes)
    out: dict[str, Any] = {"task": task_id, "agent": agent_name, "params": params, "seed": seed}
    out.update(train=train, validation=val, circle=float(np.mean(list(circle.values()))), curve=[])
    target = 0
    while agent.episode < episodes:
        target = min(target + every, episodes)
        agent.learn(target)
        got = score(agent, task, sims)
        row = {
            "episodes": agent.episode,
            "uav_transitions": int(agent.env_steps * agent.simulator.n_uavs),
            "train_s": round(agent.elapsed_s, 1),
            "mean": float(np.mean(list(got.values()))),
            "minus_circle": float(np.mean([got[k] - circle[k] for k in val])),
        }
        out["curve"].append(row)
        print(json.dumps(row), flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the ablation; exit 0."""
    from uavrl.experiments.agent_params import check_schema, parse_agent
    from uavrl.experiments.commands.common import Parser, int_at_least, path_arg

    from uavrl.core.io import atomic_write_text, check_output_file

    ap = Parser(prog="python -m uavrl.experiments.pool_ablation", description=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument("--agent", default="mappo_batch")
    ap.add_argument("--param", "-p", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--episodes", type=int_at_least(1, "--episodes"), default=240)
    ap.add_argument("--eval-every", type=int_at_least(1, "--eval-every"), default=240)
    ap.add_argument(
        "--validation",
        type=int_at_least(1, "--validation"),
        default=3,
        help="held-back pool layouts (default 3)",
    )
    ap.add_argument("--seed", type=int_at_least(0, "--seed"), default=0)
    ap.add_argument("--out", type=path_arg, default=None)
    args = ap.parse_args(argv)
    if args.out is not None:  # before the training, not after it
        check_output_file("--out", args.out)
    entry = parse_agent(args.agent, "--agent")  # NAME or NAME@FILE (agents/configs/ by stem)
    params = dict(entry.params)
    for kv in args.param:
        key, sep, value = kv.partition("=")
        if not sep or not key.strip():
            raise ConfigError("--param", kv, "KEY=VALUE, e.g. observation=ego_fine")
        try:  # numbers, true/false, lists as JSON; anything else is a string
            params[key] = json.loads(value)
        except json.JSONDecodeError:
            params[key] = value
    check_schema(entry.name, params)
    out = run(args.task, entry.name, params, args.episodes, args.eval_every, args.validation, args.seed)
    if args.out is not None:
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
