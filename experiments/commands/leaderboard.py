"""``uavrl leaderboard``: every agent on every task, normalised between hovering and the planner."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from uavrl.experiments.commands.common import agent_param_args, int_at_least, key_value, names, path_arg

NAME = "leaderboard"
HELP = "score every agent on every task (the page goes to OUT/report/)"


def add_parser(sub: Any) -> None:
    """Add ``leaderboard`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Per task: the reference planner on every evaluation layout, every agent "
        "trained and evaluated with the task's budget, normalised scores (0 = hovering at the "
        "deployment, 1 = the planner), IQM and 95% stratified-bootstrap CIs over layouts x "
        "seeds, probability of improvement, optimality gap; the sensitivity table.",
    )
    p.add_argument("--tasks", type=names, help="comma-separated task names")
    p.add_argument("--agents", type=names, help="comma-separated agent names")
    p.add_argument(
        "--layouts", type=int_at_least(1, "--layouts"), help="use only the first K evaluation layouts"
    )
    p.add_argument(
        "--out",
        type=path_arg,
        default=Path("runs/leaderboard"),
        help="run directory; the page, scores.json and marl_eval.json go to OUT/report/ "
        "(default: %(default)s)",
    )
    p.add_argument(
        "--docs",
        type=path_arg,
        nargs="?",
        const=Path("docs"),
        default=None,
        metavar="DOCS",
        help="also overwrite the committed pages: DOCS/leaderboard.md, DOCS/leaderboard/*.json and "
        "the plan cache DOCS/leaderboard/references.json (DOCS defaults to docs; without --docs "
        "nothing under docs/ is written)",
    )
    p.add_argument(
        "--standard",
        action="store_true",
        help="the standard track's protocol for every task: train on its training pool (a new layout "
        "every episode), evaluate on its held-out layouts (uavrl.tasks.registry.standard_split) with "
        "its seeds",
    )
    p.add_argument(
        "--fresh",
        type=int_at_least(0, "--fresh", 1000),
        default=0,
        metavar="N",
        help="with --standard: also evaluate every run on N layouts drawn at run time (the fresh "
        "split; its seed is recorded in the run's result)",
    )
    p.add_argument("--resume", action="store_true", help="reuse finished runs and cached plans")
    p.add_argument(
        "--read-only",
        action="store_true",
        help="write the page from the runs stored in OUT only: train nothing, and refuse (writing "
        "nothing) when a run of the sweep is not finished",
    )
    p.add_argument("--no-sensitivity", action="store_true", help="skip the sensitivity table")
    p.add_argument(
        "--sensitivity-tasks",
        type=names,
        help="comma-separated tasks of the sensitivity table (default: every task run)",
    )
    p.add_argument(
        "--agent-episodes",
        action="append",
        default=[],
        type=key_value("--agent-episodes"),
        metavar="AGENT=EPISODES",
        help="another training budget for one agent, stated in the page (repeatable)",
    )
    agent_param_args(
        p,
        "an agent's label (e.g. ppo@ppo_tuned_generalize) or its name (every entry of it); agents may "
        "also be given as NAME@FILE in --agents (a YAML file, or the stem of a shipped one)",
    )
    p.add_argument(
        "--budget-steps",
        type=budget_steps,
        metavar="STEPS",
        help="train learners to these budget points in UAV transitions (one UAV's step) and evaluate "
        "at each: a comma-separated list, or one number N for 5 points on a log scale up to N "
        "(default: the task's episodes)",
    )
    p.add_argument(
        "--jobs", "-j", type=int_at_least(1, "--jobs"), default=1, help="parallel runs (default 1)"
    )
    p.add_argument(
        "--launcher",
        choices=["local", "ray", "submitit"],
        default="local",
        help="local process pool (default), Ray (uavrl[ray]) or submitit (uavrl[slurm]: Slurm); "
        "the results do not depend on it",
    )
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument(
        "--submitit-cluster",
        choices=["auto", "slurm", "local", "debug"],
        default="auto",
        help="submitit's executor (default auto: Slurm where there is one, else local processes)",
    )
    p.set_defaults(func=run)


def budget_steps(text: str) -> list[int]:
    """``--budget-steps``: a comma-separated list of UAV transitions, or one number: the top of
    five points on a log scale over two decades (1e6: 1e4, 31623, 1e5, 316228, 1e6)."""
    from uavrl.experiments.leaderboard import log_budgets

    try:  # an empty item ('1,,2', '1,') is a typo, not a list of two
        values = [float(t) for t in text.split(",")]
    except ValueError:
        values = []
    if not values or any(not v.is_integer() or not 1 <= v <= 1e10 for v in values):
        raise argparse.ArgumentTypeError(
            f"--budget-steps = {text!r}; allowed: integers from 1 to 1e10 (UAV transitions), "
            "ascending, separated by commas, or one number"
        )
    ints = [int(v) for v in values]
    return list(log_budgets(ints[0])) if len(ints) == 1 else ints


def _by_agent(triples: list[tuple[str, str, Any]]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for agent, key, value in triples:
        out.setdefault(agent, {})[key] = value
    return out


def run(args: argparse.Namespace) -> int:
    """Train, evaluate and write the page."""
    from uavrl.experiments.leaderboard import run_leaderboard

    run_leaderboard(
        tasks=args.tasks,
        agents=args.agents,
        out=args.out,
        docs=args.docs,
        layouts=args.layouts,
        resume=args.resume,
        sensitivity=not args.no_sensitivity,
        agent_episodes=dict(args.agent_episodes),
        sensitivity_tasks=args.sensitivity_tasks,
        budget_steps=args.budget_steps,
        agent_params=_by_agent(args.agent_param),
        jobs=args.jobs,
        launcher=args.launcher,
        address=args.address,
        cluster=args.submitit_cluster,
        standard=args.standard,
        fresh=args.fresh,
        read_only=args.read_only,
    )
    return 0
