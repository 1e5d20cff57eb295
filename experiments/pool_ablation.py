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

import argparse
import json
from pathlib import Path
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
    agent = registry.make(agent_name, LayoutPerEpisode(task.config(seed), train), params, seed)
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

    ap = argparse.ArgumentParser(prog="python -m uavrl.experiments.pool_ablation", description=__doc__)
    ap.add_argument("--task", required=True)
    ap.add_argument("--agent", default="mappo_batch")
    ap.add_argument("--param", "-p", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--episodes", type=int, default=240)
    ap.add_argument("--eval-every", type=int, default=240)
    ap.add_argument("--validation", type=int, default=3, help="held-back pool layouts (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out")
    args = ap.parse_args(argv)
    for name in ("episodes", "eval_every"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')}", getattr(args, name), ">= 1")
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
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
