"""A quick ablation on training layouts only: train on a task's standard training pool less its last
``--validation`` layouts (a new layout every episode), score greedily on those held-back pool
layouts beside the circle centres. The evaluation layouts are never touched.

``python -m uavrl.experiments.pool_ablation --task paper-voice-v1 --agent mappo_batch
-p observation=ego_fine --episodes 240``

Prints one line per ``--eval-every`` episodes: UAV transitions, training seconds, the mean metric
over the held-back layouts and its mean difference to the circle centres there; ``--out`` writes
them as JSON, ``--md`` as a Markdown page. ``--task T --render FILE --md PAGE`` writes the page of a JSON
file this command wrote, without training.
"""

from __future__ import annotations

import functools
import json
import math
import sys
from typing import Any

import numpy as np
from uavrl.experiments.board.references import single_layout_sim
from uavrl.experiments.learner_results import EvalLayouts, evaluations, score_circle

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
    circle = score_circle(task, {k: single_layout_sim(task, k, seed) for k in val})
    world = functools.partial(LayoutPerEpisode, task.config(seed), train)
    agent = registry.make_barred(agent_name, world, params, seed)  # a learner trains on its env view
    agent.plan(episodes)
    out: dict[str, Any] = {"task": task_id, "agent": agent_name, "params": params, "seed": seed}
    out.update(train=train, validation=val, circle=float(np.mean(list(circle.values()))), curve=[])
    out["circle_layouts"] = {str(k): float(circle[k]) for k in val}
    with EvalLayouts(task, val, seed, agent) as sims:  # a learner's: in the evaluation worker
        for got in evaluations(agent, task, sims, episodes, every):
            row = {
                "episodes": agent.episode,
                "uav_transitions": int(agent.env_steps * agent.simulator.n_uavs),
                "train_s": round(agent.elapsed_s, 1),
                "mean": float(np.mean(list(got.values()))),
                "minus_circle": float(np.mean([got[k] - circle[k] for k in val])),
                "layouts": {str(k): float(got[k]) for k in val},
            }
            out["curve"].append(row)
            print(json.dumps(row), flush=True)
    return out


def difference_cis(row: dict[str, Any], circle: dict[str, float]) -> tuple[dict, dict] | None:
    """A curve row's difference to the circle centres over the held-back layouts (metric units),
    with two 95% bootstrap CIs: the pairs resampled (:func:`~uavrl.experiments.stats.paired_difference`)
    and the two-level one, layouts then each layout's seeds
    (:func:`~uavrl.experiments.stats.paired_difference_two_level`), the one to read where the
    baseline has one value per layout. None for a row written before the per-layout values were
    kept (its page shows the mean alone)."""
    from uavrl.experiments.stats import paired_difference, paired_difference_two_level

    layouts = row.get("layouts")
    if not isinstance(layouts, dict) or not layouts or set(layouts) - set(circle):
        return None
    keys = list(layouts)
    x, y = [layouts[k] for k in keys], [circle[k] for k in keys]
    return paired_difference(x, y), paired_difference_two_level(x, y, keys)


def _ci(d: dict) -> str:
    return "n/a" if not math.isfinite(d["low"]) else f"[{d['low']:+.3f}, {d['high']:+.3f}]"


def page(out: dict[str, Any], command: str) -> list[str]:
    """The Markdown page of one ablation (what :func:`run` returned)."""
    params = json.dumps(out["params"], sort_keys=True)
    lines = [
        f"# Pool ablation: `{out['agent']}` on `{out['task']}`'s training pool",
        "",
        f"Written by `{command}`.",
        "",
        f"- Parameters over the agent's defaults: {params}; agent seed {out['seed']}.",
        f"- Trained on pool layouts {out['train']} (a new one every episode); scored greedily on the "
        f"held-back pool layouts {out['validation']} beside the circle centres "
        f"(mean {out['circle']:.3f}). The task's evaluation layouts are never touched.",
        "",
    ]
    circle = out.get("circle_layouts") if isinstance(out.get("circle_layouts"), dict) else {}
    cis = [difference_cis(row, circle) for row in out["curve"]]
    if any(c is None for c in cis):  # written before the per-layout values were kept
        lines += [
            "| training episodes | UAV transitions | training s | mean | minus the circle centres |",
            "|---|---|---|---|---|",
        ]
        for row in out["curve"]:
            lines.append(
                f"| {row['episodes']} | {row['uav_transitions']:,} | {row['train_s']:.0f} | "
                f"{row['mean']:.3f} | {row['minus_circle']:+.3f} |"
            )
        return lines
    lines[-1:-1] = [
        "- The difference's 95% bootstrap CIs: the (layout, seed) pairs resampled, and two-level "
        "(the layouts drawn with replacement, then each drawn layout's seeds), the one to read: "
        "the circle centres have one value per layout. Wins: held-back layouts above the circle centres.",
    ]
    lines += [
        "| training episodes | UAV transitions | training s | mean | minus the circle centres "
        "| CI (pairs) | CI (two-level) | wins |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row, (pairs, two) in zip(out["curve"], cis, strict=True):
        lines.append(
            f"| {row['episodes']} | {row['uav_transitions']:,} | {row['train_s']:.0f} | "
            f"{row['mean']:.3f} | {row['minus_circle']:+.3f} | {_ci(pairs)} | {_ci(two)} | "
            f"{two['wins']}/{two['n']} |"
        )
    return lines


def _render(path: Any, task_id: str) -> dict[str, Any]:
    """The ablation a JSON file of ``--out`` holds, for ``--render``; a file that is not one, or one
    of another task, is a one-line error."""
    from uavrl.core.errors import FileError

    keys = ("agent", "params", "seed", "train", "validation", "circle", "curve")
    try:
        out = json.loads(path.read_text())
        missing = [k for k in keys if k not in out]
        rows_ok = all(
            isinstance(row[k], int | float) and math.isfinite(row[k])  # a NaN row is no score
            for row in out["curve"]
            for k in ("episodes", "uav_transitions", "train_s", "mean", "minus_circle")
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FileError(
            "--render", path, f"not readable ({type(exc).__name__})", "a JSON file of --out"
        ) from None
    circle = out.get("circle")
    if missing or not rows_ok or not isinstance(circle, int | float) or not math.isfinite(circle):
        raise FileError(
            "--render", path, f"not an ablation (missing {missing or 'numbers'})", "a JSON file of --out"
        )
    curve = out["curve"]
    if not isinstance(curve, list) or not curve:  # run() writes a row per evaluation, one at least
        held = "an empty curve" if not curve else f"a curve of {type(curve).__name__}"
        raise FileError("--render", path, f"not an ablation ({held})", "a JSON file of --out")
    if out.get("task") != task_id:
        raise ConfigError("--task", task_id, f"the task of {path}: {out.get('task')}")
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the ablation; exit 0."""
    from uavrl.experiments.agent_params import params_with_overrides, parse_agent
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
    ap.add_argument("--md", type=path_arg, default=None, help="also write the Markdown page here")
    ap.add_argument("--render", type=path_arg, default=None, help="a JSON file of --out: its --md page only")
    args = ap.parse_args(argv)
    for flag, path in (("--out", args.out), ("--md", args.md)):
        if path is not None:  # before the training, not after it
            check_output_file(flag, path)
    if args.out is not None and args.md is not None and args.md.resolve() == args.out.resolve():
        raise ConfigError("--md", str(args.md), "a file other than --out")  # the page would replace it
    if args.render is not None:
        if args.md is None or args.out is not None:
            raise ConfigError("--render", str(args.render), "with --md PAGE and without --out")
        if args.md.resolve() == args.render.resolve():
            raise ConfigError("--md", str(args.md), "a file other than --render (the page would replace it)")
        out = _render(args.render, args.task)
        command = out.get("command", "python -m uavrl.experiments.pool_ablation (command not recorded)")
        atomic_write_text(args.md, "\n".join(page(out, command)) + "\n")
        return 0
    entry = parse_agent(args.agent, "--agent")  # NAME or NAME@FILE (agents/configs/ by stem)
    params = params_with_overrides(entry, args.param, "observation=ego_fine")
    out = run(args.task, entry.name, params, args.episodes, args.eval_every, args.validation, args.seed)
    out["command"] = "python -m uavrl.experiments.pool_ablation " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    if args.out is not None:
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    if args.md is not None:
        atomic_write_text(args.md, "\n".join(page(out, out["command"])) + "\n")
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
