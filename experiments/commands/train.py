"""``uavrl train``: one agent on one scenario (or task) into a run directory."""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path
from typing import Any

from uavrl.experiments.commands.common import (
    add_config_args,
    agent_param_args,
    budget_args,
    check_device,
    dir_args,
    int_at_least,
    isolation_args,
    key_value,
    missing,
    path_arg,
    resolve_config,
    torch_args,
)

from uavrl.core.errors import ConfigError

NAME = "train"
HELP = "train one agent on one scenario into a run directory"


def add_parser(sub: Any) -> None:
    """Add ``train`` to the CLI's subparsers."""
    p = sub.add_parser(
        NAME,
        help=HELP,
        description="Train, evaluate and log one run (CSV, TensorBoard, checkpoints).",
    )
    add_config_args(p)
    p.add_argument("--agent", help="agent name (see 'uavrl agents'); not needed with --resume DIR")
    p.add_argument(
        "--param",
        "-p",
        action="append",
        default=[],
        type=key_value("--param"),
        metavar="KEY=VALUE",
        help="agent hyperparameter (repeatable)",
    )
    agent_param_args(
        p,
        "the agent trained (the same as --param); --agent may also be NAME@FILE: the "
        "hyperparameters of a YAML file, or of a shipped one named by its stem",
    )
    p.add_argument("--seed", type=int_at_least(0, "--seed"), help="run seed (default 0)")
    p.add_argument(
        "--scenario-seed",
        type=int_at_least(0, "--scenario-seed"),
        default=None,
        help="UE layout seed (default 0; with --task its first training layout)",
    )
    p.add_argument("--task", help="a task of 'uavrl tasks' (e.g. paper-voice) instead of a config")
    p.add_argument("--out", type=path_arg, help="the run directory (a new or empty directory)")
    budget_args(p, defaults=False)
    torch_args(p)
    isolation_args(p)
    dir_args(p, "run")
    p.add_argument(
        "--no-summary",
        action="store_true",
        help="skip the closing summary (training coverage, evaluation CI, baselines on the same layout)",
    )
    p.add_argument(
        "--no-planner",
        action="store_true",
        help="leave the reference planner out of the summary (it takes a few seconds per new layout; "
        "its results are cached by config hash and layout, see 'Plan cache' in the README)",
    )
    p.set_defaults(func=run)


def train_spec(args: argparse.Namespace) -> Any:
    """The RunSpec of ``uavrl train``: from the arguments, or (``--resume DIR``) from the run's own
    ``run_spec.json`` with any argument also given checked against it."""
    from uavrl.experiments.resume import config_overrides, resume_train_spec
    from uavrl.experiments.spec import AgentSpec, RunSpec, ScenarioSpec, parse_agent, parse_budget

    budget_args = {
        "episodes": args.episodes,
        "eval_episodes": args.eval_episodes,
        "eval_every": args.eval_every,
        "checkpoint_every": args.checkpoint_every,
    }
    resume_dir = args.resume if isinstance(args.resume, Path) else (args.out if args.resume else None)
    if args.extend is not None and resume_dir is None:
        raise ConfigError("--extend", args.extend, "with --resume DIR (it continues a finished run)")
    if resume_dir is not None:
        if args.out is not None and isinstance(args.resume, Path) and args.out != args.resume:
            raise ConfigError("--out", str(args.out), f"the run being resumed, {args.resume} (or left out)")
        base = None
        if args.config or args.preset is not None:
            from uavrl.core.config import load_yaml, preset

            base = load_yaml(args.config) if args.config else preset(args.preset or "paper")
        return resume_train_spec(
            resume_dir,
            agent=args.agent,
            params=args.param,
            seed=args.seed,
            scenario_seed=args.scenario_seed,
            config=base,
            overrides=dict(args.override),
            budget=budget_args,
            extend=args.extend,
        )
    if args.agent is None:
        raise missing(
            "--agent", "name the agent to train (see 'uavrl agents'), or resume a run: --resume DIR"
        )
    if args.out is None:
        raise missing("--out", "name the run directory to create, e.g. --out runs/my-first-run")
    from uavrl.core.io import check_output_dir

    check_output_dir("--out", args.out)  # named as the flag (the runner checks it again)
    name, params = _agent_and_params(args.agent, args.param, args.agent_param)
    agent = parse_agent({"name": name, "params": params}, "--agent")
    defaults = {"episodes": 1000, "eval_episodes": 10, "eval_every": 0, "checkpoint_every": 500}
    budget = parse_budget({k: defaults[k] if v is None else v for k, v in budget_args.items()})
    if getattr(args, "task", None) is not None:
        from uavrl.experiments.spec import task_scenario

        if args.override or args.config:
            raise ConfigError("--task", args.task, "no --override or --config with a task (a task is frozen)")
        scenario = task_scenario(args.task, args.scenario_seed, where="--task")
    else:
        cfg = resolve_config(args)
        # as in 'uavrl run': the seed deploys the UAVs unless the start seed is set
        overrides = config_overrides(cfg, keep_start_seed="uav.start_seed" in dict(args.override))
        scenario = ScenarioSpec(
            name=scenario_name(args),
            preset="paper",
            overrides=overrides,
            scenario_seed=args.scenario_seed or 0,
        )
    return RunSpec(
        "train",
        str(args.out),
        scenario,
        AgentSpec(agent.name, agent.name, agent.params),
        args.seed or 0,
        budget,
        False,
        args.overwrite,
        directory=str(args.out),
    )


def scenario_name(args: argparse.Namespace) -> str:
    """What a train run's scenario is called (its progress label and ``run.json``): the config
    file's stem or the preset, ``-with-overrides`` when ``--override`` changed it (a valid
    scenario name: letters, digits, ``_``, ``-`` and ``.``)."""
    name = Path(args.config).stem if args.config else (args.preset or "paper")
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", name).lstrip(".-")[:80] or "config"
    return name + ("-with-overrides" if args.override else "")


def _agent_and_params(
    agent: str, param: list[tuple[str, Any]], agent_param: list[tuple[str, str, Any]]
) -> tuple[str, dict[str, Any]]:
    """The registry name and the parameters of ``--agent NAME[@FILE]``, ``--param`` and
    ``--agent-param`` (the file first, then the options; ``--agent-param`` must name this agent)."""
    from uavrl.experiments.agent_params import parse_agent

    entry = parse_agent(agent, "--agent") if "@" in agent else None
    name = entry.name if entry else agent
    params = dict(entry.params) if entry else {}
    for who, key, value in agent_param:
        if who not in (agent, name, entry.label if entry else name):
            raise ConfigError("--agent-param", f"{who}.{key}", f"a parameter of the agent trained, {agent}")
        params[key] = value
    params.update(dict(param))
    return name, params


def resume_note(agent: str) -> None:
    """Say, when resuming, what a resume of ``agent`` does not repeat exactly (its class's
    ``exact_resume`` text; nothing for agents that resume exactly)."""
    from uavrl.agents import registry

    note = getattr(registry.get(agent), "exact_resume", None)
    if note:
        print(f"note: a resumed {agent} run {note}")


def run(args: argparse.Namespace) -> int:
    """Train (or resume) the run, then print its closing summary."""
    import dataclasses

    from uavrl.experiments.runner import run_one

    spec = train_spec(args)
    spec = dataclasses.replace(
        spec, device=args.device, torch_threads=args.torch_threads, isolation=args.isolation
    )
    check_device(args.device)
    args.resume_command = f"uavrl train --resume {shlex.quote(str(spec.run_dir))}"
    if spec.resume:
        resume_note(spec.agent.name)
    status = run_one(spec, show_progress=True)
    print(
        f"{status.get('status')}: {status.get('episodes_done')} episodes in "
        f"{status.get('wall_time_s', 0):.1f} s -> {spec.run_dir}"
    )
    if not args.no_summary:
        from uavrl.experiments.outcome import train_summary

        print("\n".join(train_summary(spec.run_dir, planner=not args.no_planner)))
    return 0
