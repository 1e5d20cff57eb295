"""``uavrl run``: every (scenario, agent, seed) of an experiment file, then its summary."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

from uavrl.experiments.commands.common import (
    agent_param_args,
    check_device,
    dir_args,
    int_at_least,
    isolation_args,
    missing,
    names,
    path_arg,
    seed_list,
    torch_args,
)
from uavrl.experiments.spec import check_episodes

from uavrl.core.errors import ConfigError

NAME = "run"
HELP = "run an experiment file (scenarios x agents x seeds) and summarize it"


def add_parser(sub: Any) -> None:
    """Add ``run`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Run every (scenario, agent, seed) of a YAML experiment, then write "
        "its summary (IQM, bootstrap CIs, probability of improvement, plots).",
    )
    p.add_argument(
        "experiment",
        type=path_arg,
        nargs="?",
        help="the experiment's YAML file (experiments/configs/*.yaml); leave out with --resume OUTPUT_DIR",
    )
    p.add_argument(
        "--jobs", "-j", type=int_at_least(1, "--jobs"), default=1, help="parallel runs (default 1)"
    )
    p.add_argument(
        "--episodes",
        type=int_at_least(1, "--episodes"),
        help="train every run this many episodes (an agent's own smaller budget is kept)",
    )
    p.add_argument("--seeds", type=seed_list, help="run these seeds instead of the file's, e.g. 0,1")
    p.add_argument("--agents", type=names, help="run only these agents (labels), e.g. tabular,ppo")
    agent_param_args(p, "an agent of the experiment (its label, or its name: every entry of it)")
    p.add_argument("--scenarios", type=names, help="run only these scenarios (names), e.g. paper")
    p.add_argument(
        "--dry-run", action="store_true", help="list the runs and what would happen to each; run nothing"
    )
    torch_args(p)
    isolation_args(p)
    p.add_argument(
        "--launcher",
        choices=["local", "ray", "submitit"],
        default="local",
        help="local process pool (default), Ray (pip install 'uavrl[ray]') or submitit: Slurm where "
        "there is one, else local processes (pip install 'uavrl[slurm]')",
    )
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    p.add_argument("--output", type=path_arg, help="override the experiment's output directory")
    p.add_argument("--no-summary", action="store_true", help="do not summarize afterwards")
    dir_args(p)
    p.set_defaults(func=run)


def _pick(what: str, wanted: list[str] | None, items: tuple, label) -> tuple:
    """The items whose label is in ``wanted`` (all when None), in the file's order."""
    if wanted is None:
        return items
    labels = [label(i) for i in items]
    for name in wanted:
        if name not in labels:
            raise ConfigError(f"--{what}", name, "one of the experiment's: " + ", ".join(labels))
    return tuple(i for i in items if label(i) in wanted)


SCALED_POINTS = 5
"""Evaluations (and checkpoints) a reduced run gets where the file's period exceeds even its own
budget."""


def scaled_budget(budget: Any, episodes: int) -> Any:
    """``budget`` trained ``episodes`` episodes instead, with as many evaluations and checkpoints
    as the file planned: an ``eval_every`` or ``checkpoint_every`` the new budget would never reach
    is scaled down with it (``--episodes 30`` on a file of 500 episodes evaluated every 100:
    every 6), so the evaluation curve keeps its points."""
    import dataclasses

    def scaled(every: int) -> int:
        if every <= 0 or every < episodes:
            return every
        points = budget.episodes // every or SCALED_POINTS  # a file that never reached it: a few
        return max(episodes // points, 1)

    return dataclasses.replace(
        budget,
        episodes=episodes,
        eval_every=scaled(budget.eval_every),
        checkpoint_every=scaled(budget.checkpoint_every),
    )


def reduce_experiment(exp: Any, args: argparse.Namespace) -> Any:
    """The experiment with the command line's --episodes, --seeds, --agents, --scenarios applied."""
    import dataclasses

    changes: dict[str, Any] = {}
    if getattr(args, "output", None):
        changes["output"] = str(args.output)
    if args.seeds is not None:
        changes["seeds"] = tuple(args.seeds)
    changes["scenarios"] = _pick("scenarios", args.scenarios, exp.scenarios, lambda s: s.name)
    agents = _pick("agents", args.agents, exp.agents, lambda a: a.label)
    if args.episodes is not None:
        changes["budget"] = scaled_budget(exp.budget, args.episodes)
        agents = tuple(
            dataclasses.replace(a, episodes=None if a.episodes is None else min(a.episodes, args.episodes))
            for a in agents
        )
    changes["agents"] = _with_agent_params(agents, getattr(args, "agent_param", []) or [])
    return dataclasses.replace(exp, **changes)


def _with_agent_params(agents: tuple, triples: list[tuple[str, str, Any]]) -> tuple:
    """``agents`` with ``--agent-param`` applied (by label, or by name to every entry of it)."""
    import dataclasses

    known = {a.label for a in agents} | {a.name for a in agents}
    for who, key, _ in triples:
        if who not in known:
            raise ConfigError(
                "--agent-param", f"{who}.{key}", "an agent of the run: " + ", ".join(sorted(known))
            )
    from uavrl.experiments.agent_params import check_schema

    out = []
    for a in agents:
        params = dict(a.params)
        for who, key, value in triples:
            if who in (a.label, a.name):
                params[key] = value
        check_schema(a.name, params)
        out.append(dataclasses.replace(a, params=params))
    return tuple(out)


def run(args: argparse.Namespace) -> int:
    """Launch the experiment's runs (or resume them), then summarize."""
    import dataclasses

    from uavrl.experiments.spec import load_experiment

    from uavrl.core.io import check_output_dir

    if isinstance(args.resume, Path) and args.experiment is None and args.resume.suffix in (".yaml", ".yml"):
        args.experiment, args.resume = args.resume, True  # 'uavrl run --resume exp.yaml'
    if isinstance(args.resume, Path):  # 'uavrl run --resume OUTPUT': every run from its own spec
        from uavrl.experiments.launch import launch as _launch
        from uavrl.experiments.summary import headline_lines
        from uavrl.experiments.summary import summarize as _summarize
        from uavrl.experiments.sweep_plan import resume_plan

        if args.experiment is not None:
            raise ConfigError(
                "--resume", str(args.resume), "an output directory, or a flag with an experiment"
            )
        state = resume_plan(args.resume, args.extend)
        print(f"{state.report()} -> {args.resume}")
        args.resume_command = f"uavrl run --resume {shlex.quote(str(args.resume))}"
        _launch(state.runs, jobs=args.jobs, launcher=args.launcher, address=args.address)
        if not args.no_summary:
            print("\n".join(headline_lines(_summarize(args.resume), args.resume / "summary")))
        return 0
    if args.experiment is None:
        raise missing(
            "experiment",
            "name an experiment file, e.g. experiments/configs/smoke.yaml (or --resume OUTPUT_DIR)",
        )
    if args.output:
        check_output_dir("--output", args.output)
    full = load_experiment(args.experiment)
    exp = reduce_experiment(full, args)
    for key in ("eval_every", "checkpoint_every"):
        before, after = getattr(full.budget, key), getattr(exp.budget, key)
        if before != after:
            print(f"{key} {before} -> {after} for --episodes {args.episodes} (the file's points kept)")
    runs = [
        dataclasses.replace(r, device=args.device, torch_threads=args.torch_threads, isolation=args.isolation)
        for r in exp.runs(resume=bool(args.resume), overwrite=args.overwrite)
    ]
    if args.launcher == "local":
        check_device(args.device)
    if args.extend is not None:
        check_episodes("--extend", args.extend)
        if not args.resume:
            raise ConfigError("--extend", args.extend, "with --resume (it continues finished runs)")
        runs = [
            dataclasses.replace(
                r,
                agent=dataclasses.replace(r.agent, episodes=None),
                budget=dataclasses.replace(r.budget, episodes=args.extend),
                extend=True,
            )
            for r in runs
        ]
    print(
        f"{exp.name}: {len(runs)} runs ({len(exp.scenarios)} scenarios x {len(exp.agents)} agents x "
        f"{len(exp.seeds)} seeds) -> {exp.output}"
    )
    if args.dry_run:
        from uavrl.experiments.runner import check_run_dir

        print("scenario             agent            seed  episodes  directory  (would be)")
        for r in runs:
            try:
                action = check_run_dir(r)
            except ConfigError:
                action = "refused: exists (use --resume or --overwrite)"
            print(
                f"{r.scenario.name:20s} {r.agent.label:16s} {r.seed:4d} {r.episodes:9d}  "
                f"{r.run_dir}  ({action})"
            )
        return 0
    from uavrl.experiments.launch import launch
    from uavrl.experiments.summary import headline_lines, summarize
    from uavrl.experiments.sweep_plan import write_plan

    args.resume_command = shlex.join(["uavrl", "run", str(args.experiment), *_filters(args), "--resume"])
    launch(
        runs,
        jobs=args.jobs,
        launcher=args.launcher,
        address=args.address,
        before_start=lambda: write_plan(exp.output, runs),
    )
    if not args.no_summary:
        result = summarize(exp.output, agent_order=[a.label for a in exp.agents])
        print("\n".join(headline_lines(result, Path(exp.output) / "summary")))
    else:
        print(f"runs written to {exp.output} (summarize them with: uavrl summarize {exp.output})")
    return 0


def _filters(args: argparse.Namespace) -> list[str]:
    """The flags of ``args`` that choose the runs, as given (for the resume command)."""
    out: list[str] = []
    if args.output:
        out += ["--output", str(args.output)]
    if args.episodes is not None:
        out += ["--episodes", str(args.episodes)]
    if args.seeds is not None:
        out += ["--seeds", ",".join(map(str, args.seeds))]
    for flag, values in (("--agents", args.agents), ("--scenarios", args.scenarios)):
        if values is not None:
            out += [flag, ",".join(values)]
    return out
